"""Tests of activemount.studies."""
