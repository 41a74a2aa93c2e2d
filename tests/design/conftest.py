"""Helpers of the design tests: the non-paper test topology and finite differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from activemount import Model

#: a rigid block on four inclined mounts (a user topology file, not a shipped one)
BLOCK = Path(__file__).resolve().parents[1] / "data" / "design-block.toml"


@pytest.fixture(scope="session")
def block():
    return Model(str(BLOCK))


@pytest.fixture(scope="session")
def powertrain():
    return Model("powertrain-3d")


def central5(f, x, h):
    """The five-point central difference of f at x with step h: truncation O(h^4)."""
    return (-f(x + 2 * h) + 8 * f(x + h) - 8 * f(x - h) + f(x - 2 * h)) / (12 * h)


def randomised(model, rng, names):
    """The model's parameters with ``names`` moved at random: positive kinds by a factor in
    [0.7, 1.4], lengths by up to +-20 mm, angles by up to +-5 degrees."""
    p = model.params.array()
    for n in names:
        i = model.params.names.index(n)
        kind = model.params.kinds[n]
        if kind == "length":
            p[i] += rng.uniform(-0.02, 0.02)
        elif kind == "angle":
            p[i] += np.radians(rng.uniform(-5, 5))
        else:
            p[i] *= rng.uniform(0.7, 1.4)
    return p


def step(model, name, value):
    """A finite-difference step for one parameter: 1e-3 of its value (1e-4 m for a length,
    1e-4 rad for an angle)."""
    kind = model.params.kinds[name]
    return {"length": 1e-4, "angle": 1e-4}.get(kind, 1e-3 * abs(value))
