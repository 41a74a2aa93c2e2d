"""Every command once on powertrain-3d (12 DOF, no closed form) and on a user .toml file.

Short runs: each must exit 0 with finite numbers in today's JSON shapes.  The physics checks
(torque roll axis, kinetic-energy fractions, damped poles, zeroing, least squares) are against
independent numpy computations.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_topology_files import TINY

from activemount import Model
from activemount.control.least_squares import least_squares_control
from activemount.control.zeroing import zeroing_force
from activemount.topologies.files import CACHE_ENV

P3D = "powertrain-3d"


def finite(doc) -> bool:
    """Every number in a JSON document is finite (None allowed)."""
    if isinstance(doc, dict):
        return all(finite(v) for v in doc.values())
    if isinstance(doc, list):
        return all(finite(v) for v in doc)
    return not isinstance(doc, float) or math.isfinite(doc)


@pytest.fixture(scope="module")
def user_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user")
    p = folder / "tiny.toml"
    p.write_text(TINY, encoding="utf-8")
    return p


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path_factory.getbasetemp() / "p3d-cache"))


def test_powertrain_has_no_closed_form_and_numeric_solves_agree():
    m = Model(P3D)
    k = m.kernels
    assert k.NDOF == 12 and not k.HAS_CLOSED_FORM and not hasattr(k, "closed_form_solve")
    rng = np.random.default_rng(7)
    for f in (3.0, 9.4, 60.0, 400.0):
        w = 2 * np.pi * f
        kappa = -w**2 * m.M + 1j * w * m.C + m.K
        u = m.input_vector(10.0, {"f_em1": complex(*rng.normal(size=2))})
        ref = np.linalg.solve(kappa, m.B @ u)
        x = m.dof_response(w, 10.0, {"f_em1": u[2]})
        assert np.abs(x - ref).max() < 1e-10 * np.abs(ref).max()
        H = m.compliance(w)
        ref_H = (m.T @ np.linalg.inv(kappa))[:, list(k.FORCE_COLUMNS)]
        assert np.abs(H - ref_H).max() < 1e-10 * np.abs(ref_H).max()


def test_torque_roll_axis_decoupling_and_damped_poles():
    m = Model(P3D)
    engine, sub = m.rigid_bodies()
    assert engine.body == "engine" and engine.torque_source == "T_eng"
    J = m.M[3:6, 3:6]
    tra = np.linalg.solve(J, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(engine.torque_roll_axis, tra / np.linalg.norm(tra), rtol=1e-12)
    # the value the topology file quotes for the Jeong & Singh tensor
    np.testing.assert_allclose(engine.torque_roll_axis, [0.9921, 0.0348, -0.1204], atol=1e-4)
    assert sub.torque_source == "x axis"
    modal = m.modal
    ke = np.array([mo.kinetic_energy_fraction for mo in modal.modes])
    np.testing.assert_allclose(ke.sum(axis=1), 1.0, rtol=1e-12)
    # every damped pole belongs to the state matrix's spectrum, one per mode
    n = 12
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(m.M, m.K), -np.linalg.solve(m.M, m.C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    got = np.sort([mo.damped_freq_hz for mo in modal.modes])
    np.testing.assert_allclose(got, np.sort(lam.imag / (2 * np.pi)), rtol=1e-9)
    for mo in modal.modes:
        j = np.argmin(np.abs(lam.imag / (2 * np.pi) - mo.damped_freq_hz))
        assert abs(mo.pole_damping_ratio + lam[j].real / abs(lam[j])) < 1e-9


def test_zeroing_and_least_squares_on_the_active_mounts():
    m = Model(P3D)
    f, pos = 30.0, "em1_engine_z"
    cf = zeroing_force(m, pos, f, force=10.0, actuator="f_em1")
    fr = m.frequency_response(freq=[f], force=10.0, controls={"f_em1": cf.force})
    before = m.frequency_response(freq=[f], force=10.0)
    assert abs(fr[pos][0]) < 1e-9 * abs(before[pos][0])
    ls = least_squares_control(m, f, positions=("em1_engine_z", "em2_engine_z"),
                               actuators=("f_em1", "f_em2"), force=10.0)
    doc = ls.to_dict()
    assert finite(doc)
    after = m.frequency_response(freq=[f], force=10.0, controls=dict(ls.forces))
    # two actuators, two targets: the least-squares optimum zeroes both
    for p in ("em1_engine_z", "em2_engine_z"):
        assert abs(after[p][0]) < 1e-8 * abs(before[p][0])


COMMANDS = [
    ("info",),
    ("response", "--freq", "30"),
    ("frf", "--input", "{act}", "--outputs", "{pos}", "--freq", "5:200:200"),
    ("simulate", "--freq", "30", "--duration", "0.2", "--window", "0.1:0.2", "--fs", "2000"),
    ("nlms", "--freq", "30", "--ref-freqs", "30", "--duration", "0.3", "--window", "0.2:0.3",
     "--fs", "2000", "--algorithm", "multi-fxlms", "--error-sensor", "{sensors}",
     "--actuator", "{acts}", "--mu", "1e-4"),
    ("runup", "--rpm", "1200:3000", "--duration", "1.5", "--fs", "2000", "--algorithm",
     "fxlms", "--error-sensor", "{sensors}", "--actuator", "{acts}", "--mu", "1e-4"),
]


@pytest.mark.parametrize("which", ["powertrain", "user"])
@pytest.mark.parametrize("argv", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_every_command(cli, user_file, tmp_path, which, argv):
    if which == "powertrain":
        top, fill = P3D, {"act": "f_em1", "pos": "em1_engine_z", "acts": "f_em1,f_em2",
                          "sensors": "em1_engine_z,em2_engine_z"}
    else:
        top, fill = str(user_file), {"act": "f_1", "pos": "front_z", "acts": "f_1",
                                     "sensors": "front_z"}
    args = [a.format(**fill) for a in argv]
    code, out, err = cli(*args, "--topology", top, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert finite(doc) and doc["topology"] in (P3D, "tiny-user")


@pytest.mark.parametrize("which", ["powertrain", "user"])
def test_sweep_and_export(cli, user_file, tmp_path, which):
    top, vary, pos = ((P3D, "k_em1z=200e3:300e3:2", "em1_engine_z") if which == "powertrain"
                      else (str(user_file), "k_1=1e5:3e5:2", "front_z"))
    code, out, err = cli("sweep", "--topology", top, "--vary", vary, "--freq", "10:100:3",
                         "--positions", pos, "--out", tmp_path / "s.nc", "--no-progress",
                         "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["points"] == 6 and doc["topology"] in (P3D, "tiny-user")
    code, out, err = cli("export", "--topology", top, "--out", tmp_path / "ss.json", "--json")
    assert code == 0, err
    assert json.loads(out)["shapes"]["A"][0] == 2 * Model(top).kernels.NDOF
