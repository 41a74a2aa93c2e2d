"""Static analysis (activemount.model.static) against numpy on a non-paper topology with
several inputs and on powertrain-3d (weights and torques balanced by the mounts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from activemount import Model
from activemount.errors import ActivemountError
from activemount.model.static import STANDARD_GRAVITY, StaticLoads, static_analysis

CAB = Path(__file__).resolve().parents[1] / "data" / "cab_on_frame.toml"
DATA = CAB.parent


def _K_numpy(model):
    """K assembled independently: sum over elements of (Ga - Gb)^T R^T k R (Ga - Gb)."""
    p = model.params
    t = np.deg2rad(15.0)
    a, b, h, L_f = p["a"], p["b"], p["h"], p["L_f"]

    def G(body, rx, rz):
        g = np.zeros((3, 5))
        if body == "cab":
            g[0, 0], g[0, 2], g[2, 1], g[2, 2] = 1.0, rz, 1.0, -rx
        else:
            g[2, 3], g[2, 4], g[0, 4] = 1.0, -rx, rz
        return g
    Rf = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    Rr = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    km = np.diag([p["k_mx"], 0, p["k_mz"]])
    ks = np.diag([0, 0, p["k_s"]])
    parts = [(G("frame", a, 0) - G("cab", a, -h), Rf, km),
             (G("frame", -b, 0) - G("cab", -b, -h), Rr, km),
             (G("frame", L_f, 0), np.eye(3), ks), (-G("frame", -L_f, 0), np.eye(3), ks)]
    return sum(D.T @ R.T @ k @ R @ D for D, R, k in parts), parts


@pytest.mark.parametrize("seed", [11, 12])
def test_static_deflection_against_numpy(seed):
    """u = K^-1 f with K, f assembled by numpy; element forces -k delta + actuator; relative
    tolerance 1e-10 (two LU solves of a matrix with condition number below 1e5)."""
    base = Model(CAB)
    rng = np.random.default_rng(seed)
    model = base.with_params(**{n: base.params[n] * rng.uniform(0.6, 1.6)
                                for n in base.kernels.PARAM_NAMES})
    K, parts = _K_numpy(model)
    np.testing.assert_allclose(model.K, K, rtol=1e-12, atol=1e-9 * np.abs(K).max())
    p = model.params
    res = static_analysis(model, StaticLoads(gravity=True, drives={"f_act": 120.0,
                                                                   "M_frame": -35.0}))
    f = np.zeros(5)
    f[1] = -p["m_c"] * STANDARD_GRAVITY
    f[3] = -p["m_f"] * STANDARD_GRAVITY
    f[4] += -35.0  # a moment about y on the frame's pitch
    # the actuator on mr pushes frame_rear (a) by +120 along the mount's z, cab_rear by -120
    D, R, _ = parts[1]
    f += D.T @ R.T @ np.array([0, 0, 120.0])
    np.testing.assert_allclose(res.force, f, rtol=1e-12, atol=1e-9)
    u = np.linalg.solve(K, f)
    np.testing.assert_allclose(res.displacement, u, rtol=1e-10, atol=1e-12)
    for name, (D, R, k) in zip(("mf", "mr", "sf", "sr"), parts, strict=True):
        delta = -(R @ D @ u)
        force = -k @ delta + (np.array([0, 0, -120.0]) if name == "mr" else 0.0)
        np.testing.assert_allclose(res.elements[name]["deflection_m"], delta, rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(res.elements[name]["force_n"], force, rtol=1e-9, atol=1e-9)
    # Newton: the ground carries the weights (the moment and the actuator are internal)
    total = res.outputs["ground_force"][0]
    assert total == pytest.approx(-(p["m_c"] + p["m_f"]) * STANDARD_GRAVITY, rel=1e-10)
    assert "cab_vz" not in res.outputs and res.outputs["f_mf_z"][1] == "N"


def test_powertrain_weight_and_roll():
    """The bushings carry the whole weight; an engine torque rolls the engine (positive
    torque, positive roll) and adds no net vertical force."""
    m = Model("powertrain-3d")
    w = (m.params["m_e"] + m.params["m_s"]) * STANDARD_GRAVITY
    grav = static_analysis(m, StaticLoads(gravity=True))
    assert grav.outputs["body_force_z"][0] == pytest.approx(-w, rel=1e-10)
    torque = static_analysis(m, StaticLoads(drives={"T_eng": 150.0}))
    roll = torque.displacement[m.dofs.index("e_roll")]
    assert roll > 0
    assert abs(torque.outputs["body_force_z"][0]) < 1e-9 * 150.0
    doc = torque.to_dict()
    assert doc["dofs"]["e_roll"]["unit"] == "rad" and doc["gravity"] is None
    assert doc["dofs"]["e_roll"]["deg"] == pytest.approx(np.degrees(roll))


def test_singular_stiffness_names_the_dof():
    with pytest.raises(ActivemountError, match=r"^topology: the stiffness matrix is singular, "
                                               r"\w+ \(\w+ \w+\) is unconstrained") as err:
        static_analysis(Model("paper"), StaticLoads(gravity=True))
    assert "\n" not in str(err.value)


def test_declared_gravity_direction(tmp_path):
    """The topology file's ``gravity`` key sets the direction of the weight (its static
    deflection is the mirror image of the default's under ``gravity = "+z"``: K u = f is
    linear, round-off); the caller's direction overrides it; undeclared the default -z is
    used and said so; a direction outside the six axes is a one-line error naming the key."""
    text = (DATA / "load_cell.toml").read_text()
    assert 'gravity = "-z"' in text
    up = tmp_path / "load_cell_up.toml"
    up.write_text(text.replace('gravity = "-z"', 'gravity = "+z"'))
    none = tmp_path / "load_cell_none.toml"
    none.write_text(text.replace('gravity = "-z"\n', ""))
    down, flipped, default = (static_analysis(Model(p), StaticLoads(gravity=True))
                              for p in (DATA / "load_cell.toml", up, none))
    assert (down.loads.direction, down.gravity_source) == ("-z", "declared")
    assert (flipped.loads.direction, flipped.gravity_source) == ("+z", "declared")
    assert (default.loads.direction, default.gravity_source) == ("-z", "default")
    np.testing.assert_allclose(flipped.displacement, -down.displacement, rtol=1e-12)
    np.testing.assert_allclose(default.displacement, down.displacement, rtol=1e-12)
    assert down.displacement[0] < 0  # the engine sinks under its weight along -z
    assert "declared by the topology file" in down.table()
    assert "the default; the topology file declares no gravity" in default.table()
    given = static_analysis(Model(up), StaticLoads(gravity=True, direction="-z"))
    assert given.gravity_source == "given"
    np.testing.assert_allclose(given.displacement, down.displacement, rtol=1e-12)
    bad = tmp_path / "load_cell_bad.toml"
    bad.write_text(text.replace('gravity = "-z"', 'gravity = "down"'))
    with pytest.raises(Exception, match="gravity 'down' must name the direction gravity acts"):
        Model(bad)
