"""Tests of activemount.timedomain, one module per module."""
