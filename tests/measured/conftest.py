"""Shared by the tests of activemount.measured: the model, FRF files of it, the command line, and
the independent numpy receptances synthetic measurements are made of."""

import subprocess
import sys

import numpy as np
import pytest

import activemount as am
from activemount.measured import Measurement, model_frf


def numpy_frf(model, freq, channels):
    """Receptances by dense numpy solves: the independent reference path."""
    M, C, K, B, L = model.M, model.C, model.K, model.B, model.L
    out = np.empty((freq.size, len(channels)), complex)
    for w, f in enumerate(freq):
        om = 2 * np.pi * f
        X = np.linalg.solve(K - om**2 * M + 1j * om * C, B)
        Y = L @ X
        for j, (o, i) in enumerate(channels):
            out[w, j] = Y[model.outputs.index(o), model.inputs.index(i)]
    return out


def random_params(model, rng):
    """Defaults scaled by U(0.7, 1.3); zero-valued positive parameters get a typical value."""
    p = model.params.array()
    kinds = model.params.kinds
    names = model.params.names
    for i, n in enumerate(names):
        if p[i] == 0:
            same = [abs(v) for v, m in zip(p, names, strict=True) if kinds[m] == kinds[n] and v]
            p[i] = np.median(same) * (0.1 if "coupling" in kinds[n] else 1.0)
    return p * rng.uniform(0.7, 1.3, p.size)


FREQ = np.geomspace(20.0, 800.0, 50)


@pytest.fixture(scope="module")
def model():
    return am.Model("paper-5dof")


def frf(model, outputs=("P1", "P4"), inp="W", freq=FREQ):
    m = Measurement(freq, np.ones((freq.size, len(outputs)), complex), tuple(outputs),
                    (inp,) * len(outputs))
    return model_frf(model, m)[0]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "activemount", *args], capture_output=True,
                          text=True)
