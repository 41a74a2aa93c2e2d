"""Tests of activemount.plotting, one module per module."""
