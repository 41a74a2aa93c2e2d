"""Tests of activemount._kernels, one module per module."""
