"""Tests of activemount.measured, one module per module."""
