"""activemount.timedomain.saturation: actuator limits from the topology file and the run,
the command clipped exactly at them in the adaptive and order controllers, the strategies
that keep the loop bounded, and what a run reports.  On a non-paper 4-DOF file with two
force-limited actuators (tests/data/two_mount_limits.toml)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import FxLMS, OnlinePath, run_adaptive
from activemount.errors import ActivemountError
from activemount.orders.control import OrderFxLMS
from activemount.orders.profiles import OrderExcitation, RpmProfile
from activemount.orders.runup import run_runup
from activemount.timedomain.saturation import (
    STRATEGIES,
    SaturationPlan,
    actuator_limits,
    declared_limits,
    error_attenuation_db,
    limit_items,
)
from activemount.timedomain.settings import RunSettings

FILE = Path(__file__).parents[1] / "data" / "two_mount_limits.toml"
SENSORS, ACTS = ("front_z", "rear_z"), ("f_1", "f_2")
#: limits well below what cancelling the 30 Hz tone needs (about 6 N and 3 N)
LOW = {"f_1": 3.0, "f_2": 1.5}


@pytest.fixture(scope="module")
def model():
    return am.Model(str(FILE))


def _run(model, strategy, limits=None, duration=3.0, max_force=1e4, **kw):
    s = RunSettings(SENSORS, ACTS, duration=duration, fs=4000.0,
                    window=(duration - 0.5, duration), saturation=strategy,
                    actuator_limits=LOW if limits is None else limits, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # not converged: the limits bind
        return run_adaptive(model, am.timedomain.signals.sine(50.0, 30.0),
                            FxLMS(step_size=0.02, max_force=max_force), s)


def test_limits_from_the_file_and_overrides(model):
    assert declared_limits(model.kernels) == {"f_1": 40.0, "f_2": 30.0}  # "0.03 kN"
    assert actuator_limits(model, ACTS).tolist() == [40.0, 30.0]
    lim = actuator_limits(model, ("f_2", "f_1"), limit_items(["f_1=150 N", "f_2=2.5"]))
    assert lim.tolist() == [2.5, 150.0]
    paper = am.Model("paper-5dof")
    assert np.all(np.isinf(actuator_limits(paper, paper.actuators)))  # the paper: none


@pytest.mark.parametrize("limits,needle", [
    (["f_1=0"], "^actuator_limits: f_1: must be finite and > 0"),
    (["f_1=-3 N"], "^actuator_limits: f_1: must be finite and > 0"),
    (["f_9=3"], "^actuator_limits: .*f_9"),
    (["f_1=3 m"], "^actuator_limits:"),
    (["f_1=inf"], "^actuator_limits:"),
])
def test_bad_limits_are_one_line_errors(model, limits, needle):
    with pytest.raises(ActivemountError, match=needle) as exc:
        actuator_limits(model, ACTS, limit_items(limits))
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("kw,needle", [
    ({"actuator_limits": ["f_1"]}, "^actuator_limits: cannot read 'f_1'; give NAME=VALUE"),
    ({"actuator_limits": ["f_1=3", "f_1=4"]}, "^actuator_limits: .*twice"),
    ({"saturation": "wrap"}, "^saturation: 'wrap' is not one of clip, leak, rescale"),
    ({"saturation_leak": 0.0}, "^saturation_leak:"),
    ({"saturation_leak": 1.0}, "^saturation_leak:"),
])
def test_settings_refuse_bad_saturation(kw, needle):
    with pytest.raises(ActivemountError, match=needle):
        RunSettings(**kw)


def test_plan_codes_and_fraction():
    plan = SaturationPlan(np.array([2.0, math.inf]), "leak", 0.1)
    assert [STRATEGIES.index(s) for s in STRATEGIES] == [0, 1, 2] and plan.code == 1
    assert plan.active and not plan.unlimited().active
    f = np.array([[0.0, 5.0], [2.0, 9.0], [-2.0, 1.0], [1.9, 0.0]])
    assert plan.saturated_fraction(f, 0, 4).tolist() == [0.5, 0.0]
    assert plan.saturated_fraction(f, 1, 2).tolist() == [1.0, 0.0]


def test_error_attenuation_db():
    t = np.linspace(0, 1, 101)
    before = np.column_stack([np.sin(t), 2 * np.sin(t)])
    assert error_attenuation_db(before, before / 10, [0, 1], 0, 101) == pytest.approx(20.0)
    after = before.copy()
    after[50] = np.nan
    assert error_attenuation_db(before, after, [0], 0, 101) is None


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_adaptive_force_never_beyond_its_limit(model, strategy):
    """The applied force is at most the limit, exactly, and reaches it; the fraction of the
    controlled samples at it and the attenuation lost are reported (the limits cost
    attenuation: the unlimited run cancels the tone)."""
    r = _run(model, strategy)
    lim = np.array([LOW[a] for a in ACTS])
    assert np.all(np.abs(r.forces) <= lim)
    assert np.array_equal(np.abs(r.forces).max(axis=0), lim)
    rep = r.saturation
    frac = np.mean(np.abs(r.forces) >= lim, axis=0)
    assert rep.saturated_fraction == pytest.approx(tuple(frac), abs=0)
    assert all(0.05 < x < 1 for x in rep.saturated_fraction)
    assert rep.unsaturated_attenuation_db > 60 and rep.attenuation_db < 25
    doc = r.to_dict()["saturation"]
    assert doc["strategy"] == strategy
    assert doc["actuators"]["f_2"] == {"force_limit": 1.5, "unit": "N",
                                       "saturated_fraction": rep.saturated_fraction[1]}
    assert doc["attenuation_lost_db"] == pytest.approx(
        rep.unsaturated_attenuation_db - rep.attenuation_db)


def test_clipping_winds_up_where_the_strategies_stay_bounded(model):
    """Plain clipping leaves the weights integrating the error they cannot cancel: the
    command grows until the divergence guard (here 30 N, 10x the limit) stops the run;
    leakage while saturated and rescaling keep the weights bounded (the command within
    the guard and, rescaled, within 1.5x the limit of the first actuator at the end)."""
    clip = _run(model, "clip", duration=6.0, max_force=30.0)
    assert clip.diverged_at is not None
    assert clip.saturation.attenuation_db is None  # a diverged run has no attenuation
    for strategy in ("leak", "rescale"):
        r = _run(model, strategy, duration=6.0, max_force=30.0)
        assert r.diverged_at is None, strategy
        cmd = np.abs(r.weights).sum(axis=(1, 2))  # |f| <= sum |w| for unit references
        assert np.all(cmd < 30.0), strategy
    r = _run(model, "rescale", duration=6.0, max_force=30.0)
    assert np.abs(r.weights[0]).sum() < 1.5 * LOW["f_1"] * 2  # 2 taps: |w| ~ |f| / sin


def test_without_limits_the_run_is_unchanged(model):
    """Limits no actuator reaches give the unlimited run's forces bit for bit."""
    free = _run(model, "clip", limits={"f_1": 1e9, "f_2": 1e9})
    high = _run(model, "rescale", limits={"f_1": 1e3, "f_2": 1e3})
    assert np.array_equal(free.forces, high.forces)
    assert high.saturation.saturated_fraction == (0.0, 0.0)
    assert high.saturation.attenuation_lost_db == 0.0


def test_paper_run_reports_no_saturation():
    m = am.Model("paper-5dof")
    r = run_adaptive(m, am.timedomain.signals.sine(10.0, 400.0), FxLMS(1e-2),
                     RunSettings(duration=0.3, window=(0.2, 0.3)))
    assert r.saturation is None and r.to_dict()["saturation"] is None


def test_online_path_refuses_limits(model):
    s = RunSettings(SENSORS[:1], ACTS[:1], duration=1.0, fs=4000.0, window=(0.5, 1.0))
    with pytest.raises(ActivemountError, match="^actuator_limits: the online"):
        run_adaptive(model, am.timedomain.signals.sine(50.0, 30.0),
                     FxLMS(secondary_path=OnlinePath()), s)


@pytest.mark.parametrize("strategy", ["clip", "rescale"])
def test_runup_force_never_beyond_its_limit(model, strategy):
    """Narrowband order FxLMS on a run-up: the applied force within its limit exactly, the
    saturated fraction and attenuation lost reported."""
    exc = OrderExcitation(RpmProfile.parse("1200:3000", 3.0), (2.0,), (50.0,))
    s = RunSettings(SENSORS, ACTS, fs=4000.0, saturation=strategy,
                    actuator_limits={"f_1": 0.1, "f_2": 0.05})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = run_runup(model, exc, OrderFxLMS(step_size=0.01), s)
    lim = np.array([0.1, 0.05])
    assert np.all(np.abs(r.forces) <= lim)
    assert np.array_equal(np.abs(r.forces).max(axis=0), lim)
    rep = r.to_dict()["saturation"]
    assert rep["strategy"] == strategy
    assert all(0 < rep["actuators"][a]["saturated_fraction"] <= 1 for a in ACTS)
    assert rep["unsaturated_attenuation_db"] > rep["attenuation_db"]
