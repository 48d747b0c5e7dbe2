"""Tests of coopctl.config."""
