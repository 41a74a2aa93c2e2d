"""Tests of activemount.model, one module per module."""
