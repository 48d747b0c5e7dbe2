"""Tests of coopctl.app."""
