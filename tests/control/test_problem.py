"""activemount.control.problem on a user topology (tests/data/v4_cradle.toml: a force and a
moment excitation, two actuators) against an independent numpy solve with the model's
M, C, K, B, L: zeroing f = -H_w u / H_a, and the 2x2 least squares by numpy.linalg.lstsq."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from activemount import Model
from activemount.control.problem import ControlSettings, ControlSweep, control
from activemount.errors import ActivemountError
from activemount.model.loads import Loads, resolve_loads

V4 = Path(__file__).parents[1] / "data" / "v4_cradle.toml"
#: kernel vs numpy: two LU solves of the same well-conditioned 12x12 system (condition
#: number < 1e6 here) agree to about 1e-10 relative; 1e-8 leaves room across seeds
RTOL = 1e-8


@pytest.fixture(scope="module")
def models():
    """The file's defaults and three seeded random variations (stiffness, damping and the
    V angles each scaled by a factor in [0.5, 2])."""
    base = Model(str(V4))
    rng = np.random.default_rng(23)
    names = ("k_ma", "k_ms", "c_ma", "c_ms", "theta_f", "theta_r", "beta")
    out = [base]
    for _ in range(3):
        out.append(base.with_params(**{n: base.params[n] * rng.uniform(0.5, 2.0)
                                       for n in names}))
    return out


def gains(model, f, loads):
    """(y_w, H_a): the response to the loads and per unit actuator force, by numpy."""
    w = 2 * np.pi * f
    Z = model.K - w**2 * model.M + 1j * w * model.C
    L, B = model.L, model.B
    yw = L @ np.linalg.solve(Z, B @ loads.vector(model))
    cols = [model.inputs.index(a) for a in model.actuators]
    Ha = L @ np.linalg.solve(Z, B[:, cols])
    return yw, Ha


def test_zeroing_matches_numpy(models):
    loads_set = [None, Loads.parse(["F_2nd=10", "T_roll=50 N*m@90"]), Loads.parse("T_roll=20@0")]
    for m in models:
        for loads in loads_set:
            lr = resolve_loads(m, loads)
            for f in (35.0, 100.0, 240.0):
                r = control(m, f, ControlSettings(("m1_z",), ("f_m2",), loads=loads))
                assert r.method == "zeroing"
                yw, Ha = gains(m, f, lr)
                j = m.outputs.index("m1_z")
                ref = -yw[j] / Ha[j, 1]
                assert abs(r.forces["f_m2"] - ref) < RTOL * abs(ref)
                assert r.residual_after < 1e-9 * r.residual_before


def test_least_squares_matches_numpy(models):
    loads = Loads.parse(["F_2nd=10@20", "T_roll=50 N*m@90"])
    targets = ("m1_z", "m2_z", "m3_axial")
    for m in models:
        lr = resolve_loads(m, loads)
        for f in (50.0, 100.0):
            # 2x2: two targets, two actuators: exact cancellation
            r = control(m, f, ControlSettings(targets[:2], loads=loads))
            yw, Ha = gains(m, f, lr)
            idx = [m.outputs.index(t) for t in targets[:2]]
            ref = np.linalg.solve(Ha[idx], -yw[idx])
            got = np.array([r.forces[a] for a in m.actuators])
            assert np.max(np.abs(got - ref)) < RTOL * np.max(np.abs(ref))
            # weighted, three targets: the least-squares optimum
            wts = (1.0, 4.0, 0.25)
            r = control(m, f, ControlSettings(targets, weights=wts, loads=loads))
            idx = [m.outputs.index(t) for t in targets]
            sw = np.sqrt(wts)
            ref = np.linalg.lstsq(sw[:, None] * Ha[idx], -sw * yw[idx], rcond=None)[0]
            got = np.array([r.forces[a] for a in m.actuators])
            assert np.max(np.abs(got - ref)) < RTOL * np.max(np.abs(ref))
            res = np.sqrt(np.sum(wts * np.abs(yw[idx] + Ha[idx] @ ref) ** 2))
            assert abs(r.residual_after - res) < 1e-6 * res


def test_sweep_is_the_single_frequency_result(models):
    m = models[0]
    s = ControlSettings(("m1_z", "m2_z"), loads=Loads.parse(["F_2nd", "T_roll"]))
    grid = np.geomspace(20.0, 200.0, 5)
    sw = control(m, grid, s)
    assert isinstance(sw, ControlSweep) and sw.force.shape == (5, 2)
    for i, f in enumerate(grid):
        one = control(m, float(f), s)
        assert np.allclose(sw.force[i], [one.forces[a] for a in sw.actuators], rtol=1e-14)
        assert np.allclose(sw.rms_after[i], one.rms_after, rtol=1e-12, atol=1e-30)
    doc = sw.to_dict()
    assert doc["freq_hz"] == [float(f) for f in grid]
    assert set(doc["actuators"]) == {"f_m1", "f_m2"}


def test_refusals(models):
    m = models[0]
    for s, part in ((ControlSettings(("nowhere",)), "targets"),
                    (ControlSettings(("m1_z",), ("f_m9",)), "actuators"),
                    (ControlSettings(("m1_z",), loads=Loads.parse("f_m1=3")), "actuator")):
        with pytest.raises(ActivemountError, match=part):
            control(m, 100.0, s)
