"""Tests of activemount.topologies, one module per module."""
