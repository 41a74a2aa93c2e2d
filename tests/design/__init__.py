"""Tests of activemount.design, one module per module."""
