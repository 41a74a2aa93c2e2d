"""activemount.control.least_squares: multi-target least-squares control, force limits and
reduced authority (issue 3, beyond the paper), against zeroing and direct evaluations."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import P3D, as_json, finite, load_cell_model, load_cell_outputs

import activemount as am
from activemount import Model
from activemount.control.least_squares import LSControlResult, evaluate_objective, least_squares_control
from activemount.control.zeroing import zeroing_force
from activemount.errors import ActivemountError
from activemount.studies.hong2024.cases import CASES

LINEAR = ("P1", "P2", "P4", "P5_vert")


@pytest.fixture(scope="module")
def models():
    return {t: am.Model(t) for t in ("paper", "paper-5dof", "both-active")}


def _j(model, freq, pos, w, forces, authority=None):
    """The objective of commanded forces, evaluated through the model's frequency response."""
    authority = authority or {}
    ctl = {a: authority.get(a, 1.0) * f for a, f in forces.items()}
    return evaluate_objective(model, freq, pos, w, 10.0, ctl)


def _project(forces, limit):
    return {a: f * min(1.0, limit[a] / abs(f)) if abs(f) > 0 else f for a, f in forces.items()}


# --- special case: one actuator, one target is Eq. 32 -------------------------------------------
@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
@pytest.mark.parametrize("freq", [60.0, 400.0, 900.0])
def test_one_actuator_one_target_is_zeroing(models, topology, freq):
    model = models[topology]
    for actuator in model.actuators:
        for target in CASES.values():
            r = least_squares_control(model, freq, [target], actuators=[actuator])
            z = zeroing_force(model, target, freq, 10.0, actuator=actuator)
            assert isinstance(r, LSControlResult)
            assert abs(r.forces[actuator] - z.force) <= 1e-10 * abs(z.force)
            j = r.outputs.index(target)
            assert r.amplitude_after[j] < 1e-12 * r.amplitude_before.max()
            assert r.change_pct[j] == pytest.approx(-100.0, abs=1e-9)
            assert r.objective_after <= 1e-20 * r.objective_before
            # the other actuators of the model stay off
            assert set(r.forces) == {actuator}


def test_two_actuators_two_targets_zero_both(models):
    # k actuators, k targets: generically an exact solution, J = 0
    model = models["both-active"]
    r = least_squares_control(model, 400.0, ["P1", "P5_vert"])
    assert r.objective_after < 1e-20 * r.objective_before
    for p in ("P1", "P5_vert"):
        assert r.amplitude_after[r.outputs.index(p)] < 1e-10 * r.amplitude_before.max()


# --- property: never worse than any single-target case on the same objective --------------------
@pytest.mark.parametrize("topology", ["paper-5dof", "both-active"])
@pytest.mark.parametrize("freq", [60.0, 400.0, 900.0])
def test_ls_never_worse_than_single_target_cases(models, topology, freq):
    model = models[topology]
    rng = np.random.default_rng(20240317 + int(freq))
    subsets = [LINEAR, ("P1", "P4"), ("P2", "P5_vert", "P4")]
    for _ in range(3):
        for pos in subsets:
            w = rng.uniform(0.05, 5.0, len(pos))
            r = least_squares_control(model, freq, pos, w)
            # the reported objective (from the frequency response) matches the LS residual
            assert r.objective_after == pytest.approx(r.objective_unconstrained, rel=1e-9,
                                                      abs=1e-14 * r.objective_before)
            assert r.objective_before == pytest.approx(_j(model, freq, pos, w, {}), rel=1e-12)
            for actuator in model.actuators:
                for target in CASES.values():  # the paper's Cases 1-4 (and with f_ac2)
                    z = zeroing_force(model, target, freq, 10.0, actuator=actuator)
                    j_case = _j(model, freq, pos, w, {actuator: z.force})
                    assert r.objective_after <= j_case * (1 + 1e-9) + 1e-14 * r.objective_before
            assert r.objective_after <= r.objective_before * (1 + 1e-12)


# --- force limits -------------------------------------------------------------------------------
def test_single_actuator_limit_is_radial_projection(models):
    # one actuator: J is isotropic about the optimum, so the constrained optimum is the
    # unconstrained force scaled down to the limit
    model = models["paper-5dof"]
    r0 = least_squares_control(model, 400.0, LINEAR)
    f0 = r0.forces["f_ac1"]
    r = least_squares_control(model, 400.0, LINEAR, force_limit=0.4 * abs(f0))
    assert r.active_constraints == ("f_ac1",)
    assert abs(r.forces["f_ac1"] - 0.4 * f0) <= 1e-9 * abs(f0)
    assert r.unconstrained_forces["f_ac1"] == pytest.approx(f0, rel=1e-14)


@pytest.mark.parametrize("freq", [60.0, 400.0, 900.0])
@pytest.mark.parametrize("limit_kind", ["scalar", "dict", "one", "authority"])
def test_force_limit(models, freq, limit_kind):
    model = models["both-active"]
    rng = np.random.default_rng(7 + int(freq) + len(limit_kind))
    w = rng.uniform(0.1, 3.0, 4)
    authority = {"f_ac2": 0.4} if limit_kind == "authority" else None
    r0 = least_squares_control(model, freq, LINEAR, w, authority=authority)
    f0 = r0.forces
    big = max(abs(f) for f in f0.values())
    if limit_kind in ("scalar", "authority"):
        force_limit = 0.5 * big
        limit = {a: force_limit for a in f0}
    elif limit_kind == "dict":
        limit = {a: 0.3 * abs(f) for a, f in f0.items()}
        force_limit = limit
    else:  # only the larger force is limited
        a_big = max(f0, key=lambda a: abs(f0[a]))
        force_limit = {a_big: 0.5 * abs(f0[a_big])}
        limit = {a: force_limit.get(a, np.inf) for a in f0}
    r = least_squares_control(model, freq, LINEAR, w, force_limit=force_limit,
                              authority=authority)
    assert r.active_constraints
    for a, f in r.forces.items():
        assert abs(f) <= limit[a] * (1 + 1e-9)
        assert r.delivered[a] == pytest.approx(r.authority[a] * f, rel=1e-15)
    for a in r.active_constraints:
        assert abs(r.forces[a]) == pytest.approx(limit[a], rel=1e-6)
    j = r.objective_after
    assert j == pytest.approx(_j(model, freq, LINEAR, w, r.forces, authority), rel=1e-12)
    assert j >= r0.objective_after * (1 - 1e-9)
    j_radial = _j(model, freq, LINEAR, w, _project(f0, limit), authority)
    assert j <= j_radial * (1 + 1e-9)
    assert r.gap_bound <= 1e-9 * j
    # KKT-ish: no feasible perturbation (projected back onto the discs) lowers J
    for scale in (1e-1, 1e-3, 1e-6):
        for _ in range(12):
            d = {a: complex(*rng.normal(size=2)) * scale * big for a in r.forces}
            trial = _project({a: r.forces[a] + d[a] for a in r.forces}, limit)
            assert _j(model, freq, LINEAR, w, trial, authority) >= j * (1 - 1e-9)


def test_limit_not_binding_gives_unconstrained(models):
    model = models["both-active"]
    r0 = least_squares_control(model, 400.0, LINEAR)
    r = least_squares_control(model, 400.0, LINEAR, force_limit=10 * max(map(abs, r0.forces.values())))
    assert r.forces == r0.forces and r.active_constraints == () and r.gap_bound == 0.0


# --- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"positions": ["P1", "P44"]}, "did you mean 'P4'"),
    ({"positions": ["P3"]}, "quadratic"),
    ({"positions": ["P5_horiz"]}, "quadratic"),
    ({"positions": []}, "at least one"),
    ({"positions": ["P1", "P1"]}, "twice"),
    ({"actuators": ["f_ac3"]}, "not an actuator.*did you mean"),
    ({"weights": [1.0, -0.5]}, "finite and >= 0"),
    ({"weights": [1.0]}, "one per position"),
    ({"weights": {"P2": 1.0}}, "not in positions"),
    ({"weights": [0.0, 0.0]}, "all zero"),
    ({"authority": {"f_ac2": 1.5}}, r"\[0, 1\]"),
    ({"authority": {"f_ac2": -0.1}}, r"\[0, 1\]"),
    ({"authority": {"f_ac9": 0.5}}, "not an actuator"),
    ({"force_limit": 0.0}, "force_limit.*> 0"),
    ({"force_limit": -3.0}, "force_limit.*> 0"),
    ({"force_limit": {"f_ac1": 0.0}}, "force_limit.*> 0"),
    ({"force_limit": {"f_ac7": 1.0}}, "not an actuator"),
    ({"freq_hz": 0.0}, "freq_hz.*> 0"),
    ({"freq_hz": -5.0}, "freq_hz.*> 0"),
    ({"force": float("nan")}, "force.*finite"),
])
def test_bad_input_is_one_line(models, kwargs, match):
    args = {"model": models["both-active"], "freq_hz": 400.0, "positions": ["P1", "P4"]}
    args.update(kwargs)
    with pytest.raises(ActivemountError, match=match) as exc:
        least_squares_control(**args)
    assert "\n" not in str(exc.value)


def test_ls_control_to_dict():
    model = am.Model("both-active")
    r = least_squares_control(model, 400.0, ("P1", "P4"), force_limit=2.0)
    doc = as_json(r.to_dict())
    assert doc["objective_m2"] == {"uncontrolled": r.objective_before,
                                   "controlled": r.objective_after,
                                   "unconstrained": r.objective_unconstrained}
    assert doc["forces"] == r.force_rows() and doc["active_constraints"]
    assert [row["position"] for row in doc["table"]] == list(model.outputs)
    assert all(row["commanded_n"] <= 2.0 for row in doc["forces"])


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


@pytest.mark.parametrize("seed", [4, 5])
def test_least_squares_over_transmitted_forces(seed):
    """Least squares over two load cells (weights 1 and 3) on the load-cell file at seeded
    random parameters: the force equals numpy's lstsq on the gains of the outputs written
    from the physics (conftest.load_cell_outputs; round-off, 1e-9), J is in N^2, and a
    target list mixing forces and displacements is refused by name."""
    model = load_cell_model(seed)
    freq, pos, wts = 52.0, ["lc_front", "lc_rear"], np.array([1.0, 3.0])
    w = 2 * np.pi * freq
    g_exc = load_cell_outputs(model, w, np.array([25.0, 0.0]))
    g_act = load_cell_outputs(model, w, np.array([0.0, 1.0]))
    A = np.sqrt(wts)[:, None] * np.array([[g_act[p]] for p in pos])
    b = -np.sqrt(wts) * np.array([g_exc[p] for p in pos])
    f_ref = np.linalg.lstsq(A, b, rcond=None)[0][0]
    r = least_squares_control(model, freq, pos, weights=list(wts), force=25.0)
    assert abs(r.forces["f_act"] / f_ref - 1) < 1e-9
    j_ref = float(np.sum(np.abs(A[:, 0] * f_ref - b) ** 2))
    assert abs(r.objective_after / j_ref - 1) < 1e-9
    doc = as_json(r.to_dict())
    assert doc["objective_unit"] == "N^2"
    row = next(t for t in doc["table"] if t["position"] == "lc_front")
    assert row["unit"] == "N" and "rms_before_um" not in row
    ds = r.to_xarray()
    assert ds["rms_before"].attrs["units"] == "see the unit coordinate"
    assert ds["unit"].sel(output="lc_front").item() == "N"
    assert ds["unit"].sel(output="sub_z").item() == "m"
    with pytest.raises(ActivemountError, match=r"^positions: lc_front \[N\], sub_z \[m\] have "
                                               r"different units"):
        least_squares_control(model, freq, ["lc_front", "sub_z"], force=25.0)
