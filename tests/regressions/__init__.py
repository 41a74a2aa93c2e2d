"""Regression tests organised by the issue that found them, one file per theme."""
