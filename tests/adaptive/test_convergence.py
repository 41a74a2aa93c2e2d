"""activemount.adaptive.convergence: the conditioning of the secondary paths against numpy, the
update it chooses, the modes of the averaged update against a closed form, the least-squares
optimum against an independent solve; on powertrain-3d (two active mounts, two sensors) the
run's conditioning against the model's paths solved with numpy."""

import math
import warnings

import numpy as np
import pytest
from conftest import ACTS, P3D, SENSORS, _independent_path

from activemount.adaptive import FxLMS, run_adaptive
from activemount.adaptive.convergence import (
    CONDITION_LIMIT,
    choose_update,
    optimum_attenuation,
    path_conditioning,
    weight_modes,
)
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings


def _random_paths(rng, nf, ne, na):
    return rng.normal(size=(nf, ne, na)) + 1j * rng.normal(size=(nf, ne, na))


@pytest.mark.parametrize("seed,ne,na", [(0, 2, 2), (1, 3, 2), (2, 2, 3), (3, 1, 1)])
def test_condition_number_is_numpys_of_the_column_normalised_matrix(seed, ne, na):
    """Seeded random complex paths; numpy's 2-norm condition number of S with unit columns
    (rtol 1e-10: two SVDs of the same matrix)."""
    rng = np.random.default_rng(seed)
    S = _random_paths(rng, 4, ne, na) * rng.uniform(1e-9, 1e-6, size=(1, 1, na))  # m/N scales
    c = path_conditioning(S, [50.0, 100.0, 150.0, 200.0])
    for f in range(4):
        Sn = S[f] / np.linalg.norm(S[f], axis=0)
        assert c.condition_number[f] == pytest.approx(np.linalg.cond(Sn), rel=1e-10)
        if ne >= na:  # the normalised update's relative mode rates sum to NA
            assert sum(c.lambdas[f]) == pytest.approx(na, rel=1e-12)
    assert c.worst == max(c.condition_number)
    assert c.worst_freq_hz == [50.0, 100.0, 150.0, 200.0][int(np.argmax(c.condition_number))]
    assert c.ill == (c.worst > CONDITION_LIMIT)
    doc = c.to_dict()
    assert doc["condition_number_max"] == c.worst and isinstance(doc["ill_conditioned"], bool)


def test_an_actuator_that_reaches_no_sensor_is_infinitely_ill_conditioned():
    S = np.array([[[1.0, 0.0], [2.0, 0.0]]], complex)
    c = path_conditioning(S, [100.0])
    assert math.isinf(c.worst) and c.ill and c.slow_lambda == 0.0
    assert c.to_dict()["condition_number_max"] is None  # inf is null in JSON
    assert "condition number inf at 100 Hz (limit 2)" == c.describe()


def test_the_update_is_chosen_by_the_conditioning():
    well = path_conditioning(np.array([[[1.0, 0.0], [0.0, 1.2]]], complex), [100.0])
    ill = path_conditioning(np.array([[[1.0, 1.0], [0.0, 0.1]]], complex), [100.0])
    assert not well.ill and ill.ill
    assert choose_update("auto", well) == ("normalized", f"auto: {well.describe()}")
    assert choose_update("auto", ill) == ("preconditioned", f"auto: {ill.describe()}")
    # an online path has no estimate before the run: kept normalised (the run warns)
    assert choose_update("auto", ill, can_precondition=False)[0] == "normalized"
    assert choose_update("normalized", ill) == ("normalized", "")  # an explicit choice stays
    assert choose_update("preconditioned", well) == ("preconditioned", "")
    assert choose_update("auto", None) == ("normalized", "auto")


@pytest.mark.parametrize("seed,ne,na", [(4, 3, 2), (5, 2, 2), (6, 4, 1)])
def test_optimum_is_the_least_squares_residual(seed, ne, na):
    """Against numpy's lstsq per component: the residual power per sensor (rtol 1e-9), the
    other tones and the noise on both sides; a square system zeroes the sensors (capped)."""
    rng = np.random.default_rng(seed)
    nc = 2
    S = _random_paths(rng, nc, ne, na).transpose(1, 2, 0)  # (NE, NA, NC)
    D = rng.normal(size=(ne, nc)) + 1j * rng.normal(size=(ne, nc))
    other, noise = rng.uniform(0, 0.1, ne), np.full(ne, 0.01)
    opt = optimum_attenuation(S, D, other, noise)
    resid = np.zeros(ne)
    for c in range(nc):
        u = np.linalg.lstsq(S[:, :, c], -D[:, c], rcond=None)[0]
        resid += np.abs(D[:, c] + S[:, :, c] @ u) ** 2 / 2
    np.testing.assert_allclose(opt.power_after, resid + other + noise, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(opt.power_before, np.sum(np.abs(D) ** 2, 1) / 2 + other + noise)
    want = 10 * math.log10(opt.power_before.sum() / opt.power_after.sum())
    assert opt.attenuation_db == pytest.approx(want)
    if ne == na:
        assert optimum_attenuation(S, D).attenuation_db == 300.0


def test_modes_of_the_averaged_update_against_the_closed_form():
    """One actuator, a cos and a sin column, one tap each, not normalised, the true response
    equal to the reference: M = <x x^T> = I / 2, so both modes decay at mu / 2 per sample
    (leakage 1), time constant 2 / (mu fs).  rtol 1e-3: the average over a whole number of
    periods is exact up to the end effect of 2 s of samples."""
    fs, f, mu = 1000.0, 50.0, 1e-3
    t = np.arange(int(2.5 * fs)) / fs
    x = np.stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)], -1)[:, None, None, :]
    modes = weight_modes(x, x, 1, mu, (False, 0.0, 1.0), fs)
    np.testing.assert_allclose(modes.rates.real, mu / 2, rtol=1e-3)
    assert modes.slow_time_constant_s == pytest.approx(2 / (mu * fs), rel=1e-3)
    # the wrong sign (a path estimate 180 deg off) does not decay: no time constant
    assert weight_modes(x, -x, 1, mu, (False, 0.0, 1.0), fs).slow_time_constant_s is None


@pytest.fixture(scope="module")
def p3d_runs(p3d):
    """100 Hz sine on powertrain-3d, fxlms, both active mounts, the subframe-side sensors, 2 s."""
    run = RunSettings(SENSORS, ACTS, duration=2.05, window=(2.0, 2.05))
    sig = signals.sine(10.0, 100.0)
    auto = run_adaptive(p3d, sig, FxLMS(), run)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        normalized = run_adaptive(p3d, sig, FxLMS(update="normalized"), run)
    return auto, normalized, [str(w.message) for w in caught]


def test_the_runs_conditioning_is_the_models_paths_and_auto_preconditions(p3d, p3d_runs):
    """The conditioning the run reports is that of the model's secondary paths at 100 Hz
    (numpy solve, ZOH; rtol 1e-6 for the two solves), > 2 there (measured 3.75): ``auto``
    takes the preconditioned update and says why."""
    auto, _, _ = p3d_runs
    S = np.array([[_independent_path(p3d, a, s, 100.0) for a in ACTS] for s in SENSORS])
    want = np.linalg.cond(S / np.linalg.norm(S, axis=0))
    assert auto.conditioning.worst == pytest.approx(want, rel=1e-6) and want > CONDITION_LIMIT
    assert auto.algorithm.update == "preconditioned"
    doc = auto.to_dict()
    assert doc["settings"]["update"] == "preconditioned"
    assert doc["settings"]["update_reason"].startswith("auto: condition number 3.75 at 100 Hz")
    assert doc["conditioning"]["condition_number_max"] == pytest.approx(want, rel=1e-6)


def test_normalised_on_ill_conditioned_paths_warns_and_is_not_converged(p3d_runs):
    """The explicit normalised update warns with the condition number and the slow mode's
    time constant; its convergence carries the optimum it falls short of (two actuators,
    two sensors: the optimum zeroes both, capped 300 dB) and says not converged, while the
    preconditioned run gets 90 % of the way to it (measured at 2.05 s: -1.6 dB normalised,
    its slow mode 175 s; 22 dB preconditioned, the rest the plant's low modes still ringing
    from the switch-on)."""
    auto, normalized, messages = p3d_runs
    warn = [m for m in messages if m.startswith("update: the secondary paths have condition "
                                                "number 3.75 at 100 Hz (limit 2)")]
    assert len(warn) == 1 and "slowest mode has the time constant" in warn[0]
    cv_n, cv_a = normalized.convergence(), auto.convergence()
    assert cv_n["optimum_attenuation_db"] == cv_a["optimum_attenuation_db"] == 300.0
    assert cv_n["converged"] is False and cv_n["time_to_90pct_of_optimum_s"] is None
    assert cv_n["slow_mode_time_constant_s"] > 10 * 2.05  # far beyond the run
    assert cv_a["converged"] is True and cv_a["time_to_90pct_of_optimum_s"] < 2.05
    assert cv_a["final_attenuation_db"] > cv_n["final_attenuation_db"] + 20
    assert set(cv_n["sensors"]) == set(SENSORS)
    assert normalized.diagnosis().cause == "conditioning"
    assert normalized.diagnosis().argument == "update"
    assert P3D == auto.topology
