"""Tests of activemount.sweep, one module per module."""
