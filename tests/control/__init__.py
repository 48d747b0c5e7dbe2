"""Tests of coopctl.control."""
