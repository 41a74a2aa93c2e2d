"""activemount.orders.steady: the secondary-path tables at the order frequencies and the
per-rpm least-squares optimum, against adaptive.secondary_path and least_squares_control."""

import numpy as np
import pytest

from activemount.adaptive.secondary import secondary_path
from activemount.control.least_squares import least_squares_control
from activemount.model.statespace import state_space
from activemount.orders import OrderExcitation, RpmProfile
from activemount.orders.steady import SP_TABLE_RTOL, order_optimum, path_table
from activemount.timedomain.simulate import discretize

FS = 15000.0


def test_secondary_path_table_matches_adaptive_and_the_discrete_plant(mb):
    """The interpolated table against adaptive.secondary_path (same closed form, exact at the
    grid) and the exact ZOH-discretised transfer function at random frequencies."""
    rng = np.random.default_rng(4)
    sensors, acts = ("P1", "P4"), ("f_ac1", "f_ac2")
    tab = path_table(mb, 40.0, 400.0, sensors, acts, FS)
    assert tab.max_interp_error <= SP_TABLE_RTOL
    ss = state_space(mb, "linear")
    disc = discretize(ss, FS, "zoh")
    scale = np.abs(tab.S).max()
    for f in rng.uniform(40, 400, 8):
        got = tab(f)
        z = np.exp(2j * np.pi * f / FS)
        X = np.linalg.solve(z * np.eye(ss.A.shape[0]) - disc.Phi, disc.G[0])
        for i, sen in enumerate(sensors):
            for j, act in enumerate(acts):
                ref = secondary_path(mb, act, sen, [f], FS)[0]
                # linear interpolation between grid points: within twice the midpoint check
                assert abs(got[i, j] - ref) <= 2 * SP_TABLE_RTOL * scale
                exact = ss.C[mb.outputs.index(sen)] @ X[:, mb.inputs.index(act)]
                # the hold factor neglects aliased images (~(f/fs)^3, see adaptive/test_secondary.py)
                assert abs(got[i, j] - exact) <= 3e-4 * scale


def test_order_optimum_is_least_squares_control(mb):
    """Vectorised per-rpm optimum against optimize.least_squares_control (3 sensors, 2
    actuators: a non-zero residual), order amplitudes on the rpm2 law."""
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 1.0), (2.0, 3.5), (8.0, 2.0), "rpm2",
                          3000.0)
    sensors, acts = ("P1", "P4", "P2"), ("f_ac1", "f_ac2")
    rpm = np.array([1300.0, 2750.0, 5100.0])
    opt = order_optimum(mb, exc, sensors, acts, rpm)
    amp = exc.order_amplitudes(rpm)
    for i, n in enumerate(rpm):
        for k, o in enumerate(exc.orders):
            ls = least_squares_control(mb, o * n / 60, sensors, force=float(amp[i, k]),
                                       actuators=acts)
            want = np.array([ls.forces[a] for a in acts])
            assert np.allclose(opt.forces[i, k], want, rtol=1e-9, atol=1e-12 * abs(want).max())
            J = float(np.sum(np.abs(opt.residual[i, k]) ** 2))
            assert J == pytest.approx(ls.objective_after, rel=1e-9)
            assert J > 1e-6 * ls.objective_before  # three sensors, two actuators: not zero
