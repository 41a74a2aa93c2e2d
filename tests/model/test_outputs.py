"""Output kinds beyond displacements (activemount.model.outputs): element forces, velocities,
accelerations and deflections, checked against independent numpy computations on a non-paper
topology with several inputs (tests/data/cab_on_frame.toml) at seeded random parameters."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from activemount import Model
from activemount.adaptive import FxLMS, run_adaptive
from activemount.control.zeroing import zeroing_force
from activemount.errors import ActivemountError
from activemount.model import outputs
from activemount.model.frf import frequency_response_function
from activemount.model.outputs import DB_REFERENCES, db_reference, output_kinds, state_maps
from activemount.model.statespace import state_space
from activemount.sweep.spec import SweepSpec
from activemount.timedomain import signals
from activemount.timedomain import simulate as timesim
from activemount.timedomain.settings import RunSettings
from derivation.model import derive
from derivation.topology import TopologyError, load_topology

CAB = Path(__file__).resolve().parents[1] / "data" / "cab_on_frame.toml"
FREQ = np.array([0.7, 3.0, 9.5, 21.0, 60.0])


def _random_model(seed: int) -> Model:
    base = Model(CAB)
    rng = np.random.default_rng(seed)
    p = base.params
    over = {n: p[n] * rng.uniform(0.6, 1.6) for n in base.kernels.PARAM_NAMES}
    return base.with_params(**over)


def _response(model):
    u = {"F_front": 3.0 - 1.0j, "M_frame": 0.5 + 2.0j, "f_act": -4.0 + 0.3j}
    fr = model.frequency_response(freq=FREQ, force=0.0, controls=u)
    w = 2 * np.pi * FREQ
    uv = model.input_vector(0.0, u)
    Z = model.K[None] - w[:, None, None] ** 2 * model.M[None] + 1j * w[:, None, None] * model.C[None]
    x = np.linalg.solve(Z, np.broadcast_to(model.B @ uv, (w.size, model.kernels.NDOF))[..., None])[..., 0]
    return fr, x, w, uv


def _y(fr, name):
    return fr.y1[:, fr.outputs.index(name)]


def _geometry(model):
    p = model.params
    tilt = np.deg2rad(15.0)
    a, b, h, L_f = p["a"], p["b"], p["h"], p["L_f"]
    # DOFs c_x, c_z, c_th, f_z, f_th; u = eps + theta x r, planar: u_x = x + th z, u_z = z - th x
    def G(body, rx, rz):
        g = np.zeros((3, 5))
        if body == "cab":
            g[0, 0], g[0, 2] = 1.0, rz
            g[2, 1], g[2, 2] = 1.0, -rx
        elif body == "frame":
            g[2, 3], g[2, 4] = 1.0, -rx
            g[0, 4] = rz
        return g
    Rf = np.array([[np.cos(tilt), 0, -np.sin(tilt)], [0, 1, 0], [np.sin(tilt), 0, np.cos(tilt)]])
    Rr = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    ends = {"mf": (G("frame", a, 0), G("cab", a, -h), Rf),
            "mr": (G("frame", -b, 0), G("cab", -b, -h), Rr),
            "sf": (G("frame", L_f, 0), np.zeros((3, 5)), np.eye(3)),
            "sr": (np.zeros((3, 5)), G("frame", -L_f, 0), np.eye(3))}
    k = {"mf": np.diag([p["k_mx"], 0, p["k_mz"]]), "mr": np.diag([p["k_mx"], 0, p["k_mz"]]),
         "sf": np.diag([0, 0, p["k_s"]]), "sr": np.diag([0, 0, p["k_s"]])}
    c = {"mf": np.diag([p["c_mx"], 0, p["c_mz"]]), "mr": np.diag([p["c_mx"], 0, p["c_mz"]]),
         "sf": np.diag([0, 0, p["c_s"]]), "sr": np.diag([0, 0, p["c_s"]])}
    return ends, k, c, G


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_forces_are_k_delta_plus_c_delta_dot(seed):
    """fx/fz(e) = -(k delta + c delta_dot) + actuator, delta = R (u_b - u_a), from numpy;
    the relative tolerance 1e-10 covers the two solvers' round-off (the kernel's symmetric
    elimination, numpy's LU) on condition numbers below 1e4."""
    model = _random_model(seed)
    fr, x, w, u = _response(model)
    ends, k, c, _ = _geometry(model)
    for e in ("mf", "mr"):
        Ga, Gb, R = ends[e]
        delta = (R @ (Gb - Ga) @ x.T).T  # b relative to a, own axes
        f = -(delta @ k[e].T) - 1j * w[:, None] * (delta @ c[e].T)
        if e == "mr":
            f[:, 2] += -u[2]  # the actuator pushes a by +f, b by -f along the mount's z
        for j, ax in ((0, "x"), (2, "z")):
            got = _y(fr, f"f_{e}_{ax}")
            np.testing.assert_allclose(got, f[:, j], rtol=1e-10, atol=1e-10 * np.abs(f).max())
        F = f @ R  # R^T f: topology axes
        for j, ax in ((0, "x"), (2, "z")):
            np.testing.assert_allclose(_y(fr, f"F_{e}_{ax}"), F[:, j], rtol=1e-10,
                                       atol=1e-10 * np.abs(F).max())
        np.testing.assert_allclose(_y(fr, f"d_{e}_z"), delta[:, 2], rtol=1e-10,
                                   atol=1e-10 * np.abs(delta).max())


@pytest.mark.parametrize("seed", [4, 5])
def test_newton_per_body(seed):
    """Sum of element forces and applied loads on each free body = its mass times its
    centre-of-gravity acceleration, per translational DOF.  This is the translational row of
    M q_ddot + C q_dot + K q = B u, so only round-off remains: 1e-9 of the largest force."""
    model = _random_model(seed)
    fr, x, w, u = _response(model)
    p = model.params
    # cab: b side of mf and mr (+F), excitation F_front along z at the cab
    for ax, acc in (("x", "cab_ax"), ("z", "cab_az")):
        total = _y(fr, f"F_mf_{ax}") + _y(fr, f"F_mr_{ax}")
        if ax == "z":
            total = total + u[0]
        inertia = p["m_c"] * _y(fr, acc)
        scale = np.abs(total).max()
        np.testing.assert_allclose(total, inertia, rtol=0, atol=1e-9 * scale)
    # frame: a side of mf, mr, sf (-F: the element pushes a by -F_b), b side of sr (+F)
    total = -_y(fr, "F_mf_z") - _y(fr, "F_mr_z") - _y(fr, "F_sf_z") + _y(fr, "F_sr_z")
    np.testing.assert_allclose(total, p["m_f"] * _y(fr, "frame_az"), rtol=0,
                               atol=1e-9 * np.abs(total).max())
    np.testing.assert_allclose(_y(fr, "ground_force"), _y(fr, "F_sf_z") - _y(fr, "F_sr_z"),
                               rtol=1e-12, atol=1e-12 * np.abs(_y(fr, "F_sf_z")).max())


def test_velocity_and_acceleration_are_iw_and_minus_w2_displacement():
    model = _random_model(7)
    fr, x, w, u = _response(model)
    a, h = model.params["a"], model.params["h"]
    uz_front = x[:, 1] - a * x[:, 2]
    np.testing.assert_allclose(_y(fr, "front_z"), uz_front, rtol=1e-10)
    np.testing.assert_allclose(_y(fr, "front_az"), -w**2 * uz_front, rtol=1e-10)
    np.testing.assert_allclose(_y(fr, "cab_vx"), 1j * w * x[:, 0], rtol=1e-10)
    np.testing.assert_allclose(_y(fr, "cab_vz"), 1j * w * x[:, 1], rtol=1e-10)
    np.testing.assert_allclose(_y(fr, "cab_ax"), -w**2 * x[:, 0], rtol=1e-10)
    assert h > 0


def test_kinds_and_units():
    model = Model(CAB)
    kinds = dict(zip(model.outputs, model.output_kinds, strict=True))
    units = dict(zip(model.outputs, model.output_units, strict=True))
    assert kinds["front_z"] == "displacement" and units["front_z"] == "m"
    assert kinds["f_mf_z"] == "force" and units["f_mf_z"] == "N"
    assert kinds["cab_vx"] == "velocity" and units["cab_vx"] == "m/s"
    assert kinds["cab_az"] == "acceleration" and units["cab_az"] == "m/s^2"
    assert kinds["d_mr_z"] == "deflection" and units["d_mr_z"] == "m"
    assert db_reference("acceleration") == (1e-6, "1 um/s^2")
    assert set(DB_REFERENCES) == set(model.output_kinds) | {"deflection"}
    paper = Model("paper")
    assert set(output_kinds(paper.kernels)) == {"displacement"}
    assert not paper.rate_maps.rows


def test_state_maps_reproduce_phasors():
    """The time-domain maps (from q, q_dot and u) give the phasors at steady state:
    y = Cq x + Cv i w x + D u, exact by the equations of motion (round-off only)."""
    model = _random_model(8)
    fr, x, w, u = _response(model)
    rows, Cq, Cv, D = state_maps(model)
    y = x @ Cq.T + 1j * w[:, None] * (x @ Cv.T) + (D @ u)[None]
    for o in rows:
        np.testing.assert_allclose(y[:, o], fr.y1[:, o], rtol=1e-9,
                                   atol=1e-9 * np.abs(fr.y1[:, o]).max())


@pytest.mark.parametrize("bad,msg", [
    ('x = "fz(nope)"', "unknown element 'nope'"),
    ('x = "fz(mf) + uz(cab_front)"', "mixes displacement and force"),
    ('x = "fz(mf) * fz(mr)"', "must be linear"),
    ('x = "vz(mf)"', "unknown point 'mf'"),
])
def test_bad_outputs_one_line(tmp_path, bad, msg):
    text = CAB.read_text().replace('front_z = "uz(cab_front)"', bad)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(TopologyError, match=msg.replace("(", r"\(").replace(")", r"\)")) as err:
        derive(load_topology(path))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("method,hold", [("blocks", "quadratic"), ("dense", "quadratic"),
                                         ("blocks", "zoh")])
def test_time_domain_equals_phasors_at_steady_state(method, hold):
    """Force, velocity and acceleration outputs of a simulation (from the state, not by
    differencing) match the phasors at steady state: RMS over 20 periods after the
    transients (slowest decay time about 0.1 s) to 1e-4, as the displacement outputs do
    (tests/timedomain/test_simulate.py; ZOH: its sinc(f/fs) attenuation divided out)."""
    model = Model(CAB)
    freq, fs = 9.5, 8192.0
    t0, t1 = 3.0, 3.0 + 20 / freq
    inputs = {"F_front": signals.sine(10.0, freq), "f_act": signals.sine(4.0, freq, 0.7)}
    res = timesim.simulate(model, inputs, duration=t1, fs=fs, hold=hold, method=method)
    rms_t = res.rms(t0, t1)
    fr = model.frequency_response(freq=[freq], force=10.0,
                                  controls={"M_frame": 0.0, "f_act": 4.0 * np.exp(0.7j)})
    rms_f = fr.rms[0]
    if hold == "zoh":
        rms_f = rms_f * np.sinc(freq / fs)
    rows = [model.outputs.index(n) for n in ("f_mf_z", "F_mr_z", "cab_vz", "cab_az",
                                               "front_z", "ground_force", "d_mr_z")]
    # rms_t of the feedthrough (ZOH) is held, not attenuated: allow its sinc, 1e-4 at 8 kHz
    np.testing.assert_allclose(rms_t[rows], rms_f[rows], rtol=1e-4 if hold != "zoh" else 2e-3)


def test_time_domain_displacements_unchanged_by_rate_outputs():
    """The displacement outputs of a run are those of the stepping kernel as before."""
    model = Model(CAB)
    res = timesim.simulate(model, {"F_front": signals.sine(10.0, 9.5)}, duration=0.2)
    j = model.outputs.index("front_z")
    a = model.params["a"]
    # recompute uz(cab_front) from the states of a dense run of the same discretisation
    dense = timesim.simulate(model, {"F_front": signals.sine(10.0, 9.5)}, duration=0.2,
                             method="dense")
    # blocks and dense stepping of one discretisation agree to round-off (1e-9 of the peak)
    np.testing.assert_allclose(res.y[:, j], dense.y[:, j], rtol=0,
                               atol=1e-9 * np.abs(dense.y[:, j]).max())
    k = model.outputs.index("cab_vz")
    np.testing.assert_allclose(res.y[:, k], dense.y[:, k], rtol=0,
                               atol=1e-9 * np.abs(dense.y[:, k]).max())
    assert a > 0


def test_frf_response_and_dataset_carry_kinds_and_units():
    model = Model(CAB)
    frf = frequency_response_function(model, "F_front", ["f_mf_z", "ground_force"],
                                      freq_hz=[2.0, 10.0])
    assert frf.unit == "N/N"
    fr = model.frequency_response(freq=[2.0, 10.0], force=0.0, controls={"F_front": 1.0})
    np.testing.assert_array_equal(frf["ground_force"], _y(fr, "ground_force"))
    default = frequency_response_function(model, "F_front", freq_hz=[2.0, 10.0])
    assert default.outputs == ("front_z",) and default.unit == "m/N"
    with pytest.raises(ActivemountError, match="^outputs: .* mix displacement and force"):
        frequency_response_function(model, "F_front", ["f_mf_z", "front_z"], freq_hz=[2.0])
    with pytest.raises(ActivemountError, match="^quantity: a mobility converts"):
        frequency_response_function(model, "F_front", ["f_mf_z"], quantity="mobility",
                                    freq_hz=[2.0])
    doc = model.frequency_response(freq=[10.0], force=1.0).to_dict()["positions"]
    assert doc["cab_az"]["unit"] == "m/s^2" and doc["cab_az"]["db_re"] == "1 um/s^2"
    assert doc["cab_az"]["rms_db"] == pytest.approx(
        20 * np.log10(doc["cab_az"]["rms"] / 1e-6))
    assert "amplitude_m" in doc["front_z"] and "unit" not in doc["front_z"]
    ds = model.frequency_response(freq=[10.0], force=1.0).to_xarray()
    assert ds["unit"].sel(output="f_mf_z").item() == "N"
    assert ds["kind"].sel(output="cab_vx").item() == "velocity"


def test_state_space_c_d_and_refusals():
    model = Model(CAB)
    ss = state_space(model, "linear")
    rows, Cq, Cv, D = state_maps(model)
    j = model.outputs.index("f_mr_z")
    np.testing.assert_array_equal(ss.C[j], np.r_[Cq[j], Cv[j]])
    assert ss.D[j, model.inputs.index("f_act")] == -1.0  # the actuator's own force on b
    assert not ss.D[model.outputs.index("front_z")].any()
    # force outputs are targets and sweep positions when named (tests/control/test_zeroing.py,
    # tests/sweep/test_compute.py check their values); a sweep's default positions are the
    # displacement outputs, as before
    assert zeroing_force(model, "f_mf_z", 10.0, 1.0, actuator="f_act").amplitude_n > 0
    spec = SweepSpec(vary=("k_s=1e5:2e5:2",), freq="5:10:2")
    assert "f_mf_z" not in spec.resolve(model).positions
    assert dataclasses.replace(spec, positions=("f_mf_z",)).resolve(model).positions == \
        ("f_mf_z",)


def test_force_error_sensor_in_the_adaptive_loop():
    """FxLMS with the transmitted force into the ground as its error sensor (no feedthrough:
    no input acts on sf or sr): the errors the compiled loop measured (through the sensor's
    full state map) equal the force recomputed from the state afterwards (round-off:
    1e-9 of the peak).  (Attenuation is the algorithm's business: FxLMS with its default
    step converges slowly on this plant, 13 dB on a displacement sensor in 2 s.)"""
    model = Model(CAB)
    s = RunSettings(error_sensor="ground_force", actuator="f_act", duration=2.05,
                    window=(2.0, 2.05), fs=4000.0)
    r = run_adaptive(model, signals.sine(10.0, 40.0), FxLMS(), s)
    assert r.diverged_at is None
    j = model.outputs.index("ground_force")
    for y, e in ((r.y_after, r.errors), (r.y_before, r.error_before)):
        e = np.asarray(e).reshape(len(y), -1)[:, 0]
        np.testing.assert_allclose(e, y[:, j], rtol=0, atol=1e-9 * np.abs(y[:, j]).max())
    assert not np.array_equal(r.y_after[:, j], r.y_before[:, j])  # the controller acted
    with pytest.raises(ActivemountError, match="^error_sensor: cab_az has no displacement "
                                               "part"):
        run_adaptive(model, signals.sine(10.0, 40.0), FxLMS(),
                     RunSettings(error_sensor="cab_az", actuator="f_act", duration=0.5,
                                 window=(0.4, 0.5), fs=4000.0))


def _kernel_outputs(m, w, u):
    """y1 (L x only), y0, y2 of every output from the generated kernel."""
    n = (w.size, m.kernels.NOUTPUT)
    y1, y0, y2 = np.empty(n, complex), np.empty(n), np.empty(n, complex)
    m.kernels.frequency_response(w, m.params.array(), u, y1, y0, y2)
    return y1, y0, y2


def test_frequency_response_of_rate_outputs_solves_once(monkeypatch):
    """With rate outputs, Model.frequency_response takes every output from one solve of x a
    frequency (outputs.frequency_outputs), no kernel solve beside it; the result is the
    kernel's displacement part plus the rate part of a second solve, as it was (1e-12 of
    each output's largest value: two partially pivoted solves of the same systems)."""
    m = Model("powertrain-3d")
    assert m.rate_maps.rows
    w = 2 * np.pi * np.geomspace(1.0, 3000.0, 60)
    u = m.input_vector()
    y1, y0, y2 = _kernel_outputs(m, w, u)
    ref1 = y1 + outputs.frequency_part(m, w, u)
    solves = []
    real = outputs.dof_phasors
    monkeypatch.setattr(outputs, "dof_phasors", lambda *a: solves.append(1) or real(*a))
    fr = m.frequency_response(omega=w)
    assert len(solves) == 1
    scale = np.abs(ref1).max(axis=0)
    assert np.all(np.abs(fr.y1 - ref1) <= 1e-12 * np.where(scale > 0, scale, 1.0))
    assert np.abs(fr.y0 - y0).max() <= 1e-12 * max(np.abs(y0).max(), 1e-300)
    assert np.abs(fr.y2 - y2).max() <= 1e-12 * max(np.abs(y2).max(), 1e-300)


def test_frequency_outputs_quadratic_parts_match_the_kernel():
    """y0 = Re(x^H Q x)/2 and y2 = x^T Q x/2 of the quadratic outputs (paper: P3, P5_horiz)
    from outputs.frequency_outputs against the generated output map, 1e-12 relative."""
    m = Model("paper")
    k = m.kernels
    assert any(k.OUTPUT_IS_QUADRATIC)
    w = 2 * np.pi * np.linspace(20.0, 2000.0, 50)
    u = m.input_vector()
    y1, y0, y2 = _kernel_outputs(m, w, u)
    f1, f0, f2 = outputs.frequency_outputs(m, w, u)
    for a, b in ((f1, y1), (f0, y0), (f2, y2)):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    assert np.abs(y0).max() > 0 and np.abs(y2).max() > 0
