"""Tests of activemount.adaptive, one module per module."""
