"""Tests of activemount.orders, one module per module."""
