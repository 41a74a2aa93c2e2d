"""The design driver: known optima recovered (closed forms of a symmetric block), constraints
met and re-checked, gradients in unit-box coordinates, warnings, bad settings."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from activemount.design import DesignSettings, optimize
from activemount.design.optimize import _Problem
from activemount.design.terms import parse_goal
from activemount.design.variables import design_variables
from activemount.errors import ActivemountError

from .conftest import central5


def _pair_rates(p, alpha):
    s, c = math.sin(alpha), math.cos(alpha)
    return p["k_fq"] * s * s + p["k_fp"] * c * c


def test_bounce_pitch_decoupling_recovers_the_balanced_rear_rate(block):
    """z is a mode when kzz_f a_f = kzz_r a_r: the rear axial rate in closed form."""
    r = optimize(block, DesignSettings(vary="k_rp", objectives="decoupling:z_b", starts=2))
    p = block.params
    s, c = math.sin(p["alpha"]), math.cos(p["alpha"])
    kzz_r = _pair_rates(p, p["alpha"]) * p["a_f"] / p["a_r"]
    exact = (kzz_r - p["k_rq"] * s * s) / (c * c)
    assert r.values["k_rp"] == pytest.approx(exact, rel=1e-5)
    assert r.objectives[0].values_after[0] == pytest.approx(1.0, abs=1e-9)
    assert r.objectives[0].values_before[0] < 0.999
    assert not r.warnings


def test_focalised_inclination_decouples_roll(block):
    """Front and rear alike: roll decouples from lateral at the focalisation angle,
    h (kq cos^2 + kp sin^2) = b (kp - kq) sin cos, the root in the bounds.  The roll and
    lateral modes are close in frequency, so the fraction peaks sharply there (a local
    maximum near 40 deg, another root near 10 deg): the bounds bracket the peak's basin."""
    m = block.with_params(a_r=block.params["a_f"], k_rp=block.params["k_fp"],
                          k_rq=block.params["k_fq"])
    r = optimize(m, DesignSettings(vary="alpha", bounds={"alpha": (math.radians(44),
                                                                   math.radians(54))},
                                   objectives="decoupling:roll_b", starts=2))
    p = m.params
    kp, kq, b, h = p["k_fp"], p["k_fq"], p["half_w"], p["h"]
    roots = np.roots([h * kp, -b * (kp - kq), h * kq])
    exact = [math.atan(t) for t in roots.real if math.radians(44) < math.atan(t)
             < math.radians(54)]
    assert len(exact) == 1
    assert r.values["alpha"] == pytest.approx(exact[0], rel=1e-5)
    assert r.objectives[0].values_after[0] == pytest.approx(1.0, abs=1e-9)


def test_powertrain_roll_decoupling_with_mode_band(powertrain):
    """12 parameters of powertrain-3d: roll decoupled with the engine modes in 5..20 Hz; the
    reported modes are those of a model rebuilt at the returned parameters."""
    bounds = {"x_em3": (-0.1, 0.1), "y_em3": (-0.35, -0.2), "z_em3": (-0.2, 0.0)}
    r = optimize(powertrain, DesignSettings(vary="k_em*,x_em3,y_em3,z_em3", bounds=bounds,
                                            objectives="decoupling:e_roll",
                                            constraints=("band:5:20:1-6",), starts=1))
    assert len(r.variables) == 12
    after = powertrain.with_params(**r.values)
    roll = after.dofs.index("e_roll")
    ke = np.array([m.kinetic_energy_fraction for m in after.modal.modes])
    assert ke[:, roll].max() == pytest.approx(r.objectives[0].values_after[0], abs=1e-9)
    assert ke[:, roll].max() > 0.99
    freq = [m.freq_hz for m in after.modal.modes][:6]
    assert all(5 - 1e-6 <= f <= 20 + 1e-6 for f in freq)
    assert r.satisfied
    d = r.to_dict()
    assert d["constraints"]["satisfied"] is True
    assert d["modes"][0]["freq_hz"] == pytest.approx(freq[0], rel=1e-12)


def test_unit_box_gradients_match_finite_differences(powertrain):
    """The solver's objective and constraint gradients (chain rule through log space)."""
    names = ["k_em1z", "k_em2y", "c_em1z", "x_em1", "m_e"]
    variables = design_variables(powertrain.params, names, {"x_em1": (0.3, 0.45)}, 4.0)
    goals = [parse_goal("decoupling:e_roll+e_z", powertrain, "objective"),
             parse_goal("rms:em1_subframe_z+b1_subframe_z:5:40:12", powertrain, "objective"),
             parse_goal("order:b2_subframe_z:2:900:3000:7@T_eng", powertrain, "objective")]
    cons = [parse_goal("band:6:18:1-6", powertrain, "constraint"),
            parse_goal("separation:1:1-6", powertrain, "constraint")]
    prob = _Problem(powertrain, variables, goals, cons)
    u0 = np.random.default_rng(7).uniform(0.2, 0.8, len(names))
    _, out = prob.evaluate(u0)
    for i, (_vals, jac) in enumerate(out):
        for a in range(len(names)):
            def f(x, a=a, i=i):
                u = u0.copy()
                u[a] = x
                return prob.evaluate(u)[1][i][0]

            fd = central5(f, u0[a], 1e-4)
            scale = max(np.max(np.abs(jac)), 1e-300)
            assert np.max(np.abs(fd - jac[:, a])) <= 1e-6 * scale, (i, names[a])


def test_unmet_constraint_and_pinned_bound_warn(block):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = optimize(block, DesignSettings(vary="k_fp", bounds={"k_fp": (2e5, 2.5e5)},
                                           objectives="frequency:z_b",
                                           constraints=("above:100:z_b",), starts=1))
    text = " ".join(str(w.message) for w in caught)
    assert "not met" in text and "bound" in text
    assert not r.satisfied
    assert r.at_bound["k_fp"] in ("lower", "upper")
    assert len(r.warnings) == 2


@pytest.mark.parametrize("settings,match", [
    (dict(vary="k_nope", objectives="decoupling:z_b"), "vary: unknown parameter"),
    (dict(vary="k_fp", objectives="decoupling:z_b", bounds={"k_fp": (3e5, 1e5)}),
     r"bounds\['k_fp'\]: need LO < HI"),
    (dict(vary="k_fp", objectives="coupling:z_b"), "objective: unknown term"),
    (dict(vary="k_fp", objectives="decoupling:zz"), "unknown DOF"),
    (dict(vary="a_f", objectives="decoupling:z_b"), r"bounds\['a_f'\]: a length"),
    (dict(vary="k_fp", objectives="decoupling:z_b", constraints=("decoupling:z_b",)),
     "needs a bound"),
    (dict(vary="k_fp", objectives="decoupling:z_b>=0.9"), "takes no comparison"),
    (dict(vary="k_fp", objectives=""), "objectives: give one"),
    (dict(vary="k_fp", objectives="decoupling:z_b", starts=0), "starts"),
    (dict(vary="k_fp", objectives="rms:nope:1:10:5"), "unknown or quadratic output"),
])
def test_bad_settings_are_one_line_errors(block, settings, match):
    with pytest.raises(ActivemountError, match=match) as exc:
        optimize(block, DesignSettings(**settings))
    assert "\n" not in str(exc.value)


def test_pareto_front_of_two_objectives(block):
    pytest.importorskip("pymoo")
    r = optimize(block, DesignSettings(vary="k_rp,k_fp", objectives="decoupling:z_b,"
                                       "rms:top_z:5:30:8", starts=1, max_iterations=15,
                                       population=16, seed=1))
    assert r.pareto and len(r.pareto) >= 2
    objs = np.array([list(p["objectives"].values()) for p in r.pareto])
    # a front: sorted by the first objective, the second never improves along it
    assert np.all(np.diff(objs[:, 0]) >= 0) and np.all(np.diff(objs[:, 1]) <= 1e-12)


def test_pareto_without_pymoo_names_the_extra(block, monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *a, **kw):
        if name.startswith("pymoo"):
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    from activemount.design import DesignExtraMissing

    with pytest.raises(DesignExtraMissing, match=r"activemount\[design\]"):
        optimize(block, DesignSettings(vary="k_rp", objectives="decoupling:z_b,"
                                       "frequency:1"))


def test_order_objective_lowers_the_response_and_is_rechecked(block):
    """Lower the block's vertical receptance at order 2 over 600-1500 rpm (20-50 Hz) by its
    axial rates with the bounce mode kept above 8 Hz; the re-check recomputes the RMS by
    Model.frequency_response at the returned parameters."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a rate may end at a bound
        r = optimize(block, DesignSettings(vary="k_fp,k_rp",
                                           objectives="order:top_z+fr_z:2:600:1500:10@F_top",
                                           constraints=("frequency:z_b>=8",), starts=2))
    g = r.objectives[0]
    assert g.after < g.before
    m = block.with_params(**r.values)
    fr = m.frequency_response(freq=2 * np.linspace(600, 1500, 10) / 60, force=0.0,
                              controls={"F_top": 1.0})
    cols = [m.outputs.index(o) for o in ("top_z", "fr_z")]
    assert g.after == pytest.approx(np.sqrt(np.mean(np.abs(fr.y1[:, cols]) ** 2)), rel=1e-9)
    z = m.dofs.index("z_b")
    ke = np.array([x.kinetic_energy_fraction for x in m.modal.modes])
    assert m.modal.modes[int(np.argmax(ke[:, z]))].freq_hz >= 8 - 1e-6


def test_trust_constr_finds_the_balanced_family(block):
    """Both rear rates varied: every (k_rp, k_rq) with kzz_r a_r = kzz_f a_f decouples bounce;
    trust-constr lands on that family with the constraints met."""
    r = optimize(block, DesignSettings(vary="k_rp,k_rq", objectives="decoupling:z_b",
                                       constraints=("band:3:40", "frequency:1>=4"),
                                       method="trust-constr", starts=1))
    p = block.params
    s, c = math.sin(p["alpha"]), math.cos(p["alpha"])
    kzz_r = r.values["k_rq"] * s * s + r.values["k_rp"] * c * c
    assert kzz_r * p["a_r"] == pytest.approx(_pair_rates(p, p["alpha"]) * p["a_f"], rel=1e-6)
    assert r.satisfied and not r.warnings
