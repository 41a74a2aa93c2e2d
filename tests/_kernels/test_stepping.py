"""activemount._kernels.stepping: the dense state step, x <- Phi x + sum_t G[t] u[row + t],
against numpy."""

import numpy as np
import pytest
from numba import njit

from activemount._kernels.stepping import dense_step


@njit(cache=False)
def _steps(Phi, G, u, x, n, stride):
    """``n`` steps of dense_step from ``x`` (a copy), rows ``stride * k``; every state."""
    ns, nin = Phi.shape[0], u.shape[1]
    x = x.copy()
    xn = np.empty_like(x)
    out = np.empty((n, ns))
    for k in range(n):
        dense_step(Phi, G, u, stride * k, x, xn, ns, nin)
        out[k] = x
    return out


@pytest.mark.parametrize("ntap, stride", [(1, 1), (3, 2)])  # the zero-order and quadratic holds
def test_steps_are_the_numpy_recursion(ntap, stride):
    rng = np.random.default_rng(17)
    ns, nin, n = 8, 3, 40
    Phi = 0.3 * rng.normal(size=(ns, ns))  # spectral radius < 1: the states stay O(1)
    G = rng.normal(size=(ntap, ns, nin))
    u = rng.normal(size=(stride * (n - 1) + ntap, nin))
    x0 = rng.normal(size=ns)
    got = _steps(Phi, G, u, x0, n, stride)
    x, want = x0.copy(), []
    for k in range(n):
        x = Phi @ x + sum(G[t] @ u[stride * k + t] for t in range(ntap))
        want.append(x)
    want = np.array(want)
    # the same products summed in another order: a few ulps of the largest term
    assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()


def test_the_step_is_in_place_and_reads_the_state_before_it_changes():
    """Every new entry is computed from the old state (xn is the scratch): a permutation
    matrix rotates the state exactly, which an update in place without scratch would not."""
    ns = 5
    Phi = np.roll(np.eye(ns), 1, axis=0)  # x_{i} <- x_{i-1}
    G = np.zeros((1, ns, 1))
    u = np.zeros((1, 1))
    x0 = np.arange(1.0, ns + 1)
    got = _steps(Phi, G, u, x0, ns, 0)
    for k in range(ns):
        assert np.array_equal(got[k], np.roll(x0, k + 1))
