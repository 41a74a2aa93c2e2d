"""activemount.topologies: the shipped topologies listed by name."""

from __future__ import annotations

from conftest import TOPOLOGIES


def test_topologies_listed():
    assert {"paper", "paper-5dof", "both-active"} <= set(TOPOLOGIES)
