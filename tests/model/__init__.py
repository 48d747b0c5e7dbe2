"""Tests of coopctl.model."""
