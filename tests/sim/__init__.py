"""Tests of coopctl.sim."""
