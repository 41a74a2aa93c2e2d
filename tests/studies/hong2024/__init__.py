"""Tests of activemount.studies.hong2024, one module per module."""
