"""Tests of activemount.cli, one module per module."""
