"""Issue 23: a user's own topology file (tests/data/v4_cradle.toml) with angle parameters
in mount axes (theta_f, theta_r), in an excitation's direction (beta) and in outputs
(m3_axial): the generated module imports the math functions it uses, and the angles can be
swept and fitted like any parameter; checked against an independent numpy solve with the
model's M, C, K, B, L (which the derivation builds from the same file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from activemount import Model
from activemount.measured import FitSettings, Measurement, fit
from activemount.sweep import ComputeOptions, SweepSpec, sweep

V4 = Path(__file__).parents[1] / "data" / "v4_cradle.toml"


def numpy_receptance(model, inp, outputs, freq_hz):
    u = np.zeros(model.B.shape[1])
    u[model.inputs.index(inp)] = 1.0
    rows = [model.outputs.index(o) for o in outputs]
    out = np.empty((len(freq_hz), len(outputs)), complex)
    for i, f in enumerate(freq_hz):
        w = 2 * np.pi * f
        out[i] = model.L[rows] @ np.linalg.solve(model.K - w**2 * model.M + 1j * w * model.C,
                                                 model.B @ u)
    return out


def test_generated_module_imports_what_it_uses(cli):
    code, out, err = cli("info", "-t", str(V4))
    assert code == 0, err
    assert "T_roll (excitation, N·m)" in out


def test_angles_change_the_model_as_numpy_says():
    """An angle in the axes, the direction and an output: the kernel's response at two
    values of each agrees with numpy on the same matrices (1e-9: round-off of two solves),
    and actually changes (a parameter that did nothing would pass the first check)."""
    base = Model(str(V4))
    f = [60.0, 140.0]
    for name in ("theta_f", "theta_r", "beta"):
        prev = None
        for v in (0.3, 0.9):
            m = base.with_params(**{name: v})
            got = m.frequency_response(freq=f).y1
            ref = numpy_receptance(m, "F_2nd", m.outputs, f) * 10.0
            assert np.max(np.abs(got - ref)) < 1e-9 * np.max(np.abs(ref)), name
            if prev is not None:
                assert np.max(np.abs(got - prev)) > 1e-3 * np.max(np.abs(ref)), name
            prev = got


def test_angle_parameter_swept():
    m = Model(str(V4))
    ds = sweep(m, SweepSpec({"theta_f": "20 deg:60 deg:3"}, "100"),
               compute=ComputeOptions(progress=False))
    for i, v in enumerate(ds["theta_f"].values):
        ref = m.with_params(theta_f=float(v)).frequency_response(freq=[100.0]).rms[0]
        got = ds["rms_m"].values[i].ravel()
        assert np.allclose(got, ref, rtol=1e-10), v


def test_angle_parameter_fitted():
    """theta_r from noise-free synthetic FRFs of the rear mounts' axial deflection (an
    output that depends on theta_r itself) and the cradle: recovered to 1e-6 from a start
    15 % off (noise-free data, so only the optimiser's tolerance remains)."""
    truth = 0.61
    m = Model(str(V4))
    freq = np.geomspace(20.0, 300.0, 60)
    outs = ("m3_axial", "b3_z")
    H = numpy_receptance(m.with_params(theta_r=truth), "F_2nd", outs, freq)
    meas = Measurement(freq, H, outs, ("F_2nd",) * len(outs), "synthetic")
    r = fit(m.with_params(theta_r=truth * 0.85), meas, ["theta_r"], FitSettings())
    assert abs(r.values[0] / truth - 1) < 1e-6, r.values
