"""activemount.adaptive.secondary: the secondary-path strategies of FxLMS (the model's, a
measured one, online) and the preconditioner."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import ACTS, SENSORS

from activemount.adaptive import (
    FxLMS,
    MeasuredPath,
    ModelPath,
    OnlinePath,
    run_adaptive,
    secondary_path,
)
from activemount.adaptive.secondary import model_paths, preconditioner
from activemount.errors import ActivemountError
from activemount.model.statespace import state_space
from activemount.orders.steady import secondary_paths
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize

SHORT = RunSettings(duration=0.1, window=(0.05, 0.1))


def test_model_path_is_the_closed_form_per_channel(mb):
    sensors, acts, freqs = ("P1", "P4"), ("f_ac1", "f_ac2"), (380.0, 400.0)
    S = ModelPath().estimate(mb, sensors, acts, freqs, 15000.0)
    assert S.shape == (2, 2, 2)
    for i, s in enumerate(sensors):
        for j, a in enumerate(acts):
            np.testing.assert_array_equal(S[i, j], secondary_path(mb, a, s, freqs, 15000.0))
    np.testing.assert_array_equal(S, model_paths(mb, sensors, acts, freqs, 15000.0))
    assert ModelPath().label is None and FxLMS().secondary_path == ModelPath()


def test_fxlms_mistunes_any_estimate(mb):
    sensors, acts, freqs = ("P1",), ("f_ac1",), (400.0,)
    S = ModelPath().estimate(mb, sensors, acts, freqs, 15000.0)
    got = FxLMS(secondary_path_gain=2.0, secondary_path_phase_deg=90.0).secondary_path_estimate(
        mb, sensors, acts, freqs, 15000.0)
    np.testing.assert_allclose(got, 2j * S, rtol=1e-15, atol=1e-15 * abs(S).max())
    measured = MeasuredPath(lambda s, a, f, fs: np.full((1, 1, 1), 1e-6 + 0j))
    got = FxLMS(secondary_path=measured, secondary_path_gain=3.0).secondary_path_estimate(
        mb, sensors, acts, freqs, 15000.0)
    np.testing.assert_allclose(got, 3e-6)


def test_measured_path_label_and_checks():
    class Source:
        spec = "f_ac1=s.fir.csv"

        def __call__(self, sensors, actuators, freq_hz, fs):
            return np.ones((len(sensors), len(actuators), len(freq_hz)), complex)

    p = MeasuredPath(Source())
    assert p.kind == "measured" and p.label == "f_ac1=s.fir.csv"
    assert p.describe() == "measured (f_ac1=s.fir.csv)"
    assert MeasuredPath(lambda *a: None).label == "measured"
    with pytest.raises(ActivemountError, match="^secondary_path: a measured path must be a "
                                               "callable"):
        MeasuredPath("s.csv")
    bad = MeasuredPath(lambda s, a, f, fs: np.full((1, 1, 1), np.nan))
    with pytest.raises(ActivemountError, match=r"finite: False\); S\^ must be finite"):
        bad.estimate(None, ("P1",), ("f_ac1",), (400.0,), 15000.0)


@pytest.mark.parametrize("kw,needle", [
    ({"aux_noise": 0.0}, "^aux_noise: must be finite and > 0 N"),
    ({"sp_length": 0}, r"^sp_length: must be an integer in \[1, 4096\]"),
    ({"sp_mu": 2.0}, r"^sp_mu: the normalised step size must be in \(0, 2\)"),
    ({"disturbance_mu": -0.1}, r"^disturbance_mu: must be in \[0, 2\)"),
    ({"sp_warmup": -1.0}, "^sp_warmup: must be >= 0 s"),
    ({"sp_track": 1.5}, r"^sp_track: must be in \[0, 1\]"),
])
def test_online_path_checks_its_settings(kw, needle):
    with pytest.raises(ActivemountError, match=needle):
        OnlinePath(**kw)


def test_online_path_runs_through_run_adaptive(mb):
    p = OnlinePath(sp_warmup=0.05)
    assert p.label == "online" and p.describe() == (
        "identified online (0.5 N auxiliary noise, 256 taps, 0.05 s before the control)")
    with pytest.raises(ActivemountError, match=r"^sp_warmup: must be in \[0, duration - "
                                               r"switch_on\) = \[0, 0.1\) s, got 1"):
        run_adaptive(mb, signals.sine(10.0, 400.0), FxLMS(secondary_path=OnlinePath()), SHORT)
    with pytest.raises(ActivemountError, match="^error_sensor: online secondary-path "
                                               "identification takes one"):
        run_adaptive(mb, signals.sine(10.0, 400.0), FxLMS(secondary_path=p),
                     RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"), duration=0.1,
                                 window=(0.05, 0.1)))
    r = run_adaptive(mb, signals.sine(10.0, 400.0), FxLMS(secondary_path=p), SHORT)
    assert r.secondary_path_estimate.shape == (1, 1, 1)
    assert r.to_dict()["settings"]["secondary_path"] == "online"
    with pytest.raises(ActivemountError, match="^secondary_path: an online path is identified"):
        p.estimate(mb, ("P1",), ("f_ac1",), (400.0,), 15000.0)


def test_fxlms_takes_only_a_strategy():
    with pytest.raises(ActivemountError, match="^secondary_path: must be ModelPath()"):
        FxLMS(secondary_path="online")


def test_preconditioner_inverts_the_paths():
    rng = np.random.default_rng(5)
    S = rng.normal(size=(3, 2, 2)) + 1j * rng.normal(size=(3, 2, 2))
    for Sk, Qk in zip(S, preconditioner(S, 0.0), strict=True):
        np.testing.assert_allclose(Qk.conj().T @ Sk, np.eye(2), atol=1e-12)
    lam = np.linalg.eigvals(preconditioner(S[0], 1e-2).conj().T @ S[0])
    assert np.all(lam.real > 0) and np.all(lam.real < 1)


def test_secondary_path_estimate_matches_discrete_plant(m5):
    """S^ = closed-form H'_j3 x ZOH factor vs the exact ZOH-discretised transfer function."""
    fs = 15000.0
    ss = state_space(m5, "linear")
    disc = discretize(ss, fs, "zoh")
    act = m5.inputs.index("f_ac1")
    for sensor in ("P1", "P2", "P4"):
        j = m5.outputs.index(sensor)
        for f in (380.0, 400.0, 420.0):
            z = np.exp(2j * np.pi * f / fs)
            exact = ss.C[j] @ np.linalg.solve(z * np.eye(ss.A.shape[0]) - disc.Phi,
                                              disc.G[0][:, act])
            est = secondary_path(m5, "f_ac1", sensor, [f], fs)[0]
            # the estimate neglects aliased images of the held tone (~(f/fs)^3 here)
            assert abs(est - exact) < 1e-4 * abs(exact)


FS = 15000.0


def test_the_cause_mode_spread_and_its_removal(p3d):
    """Per-actuator normalised: eigenvalues of D S^H S spread > 7x over 70..200 Hz;
    preconditioned: Q^H S = I (beta = 0) and within [0.75, 1] with the default beta."""
    f = np.linspace(70.0, 200.0, 9)
    S = secondary_paths(p3d, f, SENSORS, ACTS, FS)
    for Sk in S:
        D = np.diag(1.0 / np.sum(np.abs(Sk) ** 2, axis=0))
        lam = np.linalg.eigvals(D @ Sk.conj().T @ Sk).real
        assert lam.max() / lam.min() > 7.0  # measured 18 (80 Hz) .. 8.1 (200 Hz)
        Q0 = preconditioner(Sk, 0.0)
        np.testing.assert_allclose(Q0.conj().T @ Sk, np.eye(2), atol=1e-9)
        lam_p = np.linalg.eigvals(preconditioner(Sk, 1e-2).conj().T @ Sk)
        assert np.all(np.abs(lam_p.imag) < 1e-9) and np.all((lam_p.real > 0.75)
                                                             & (lam_p.real <= 1.0))


def test_a_measured_path_far_from_the_model_is_warned_about_before_the_run(p3d):
    """The issue's case: FIR taps of 1e300 ran an inert controller without a word.  An
    estimate within 40 dB of the model's is quiet; 41 dB off (either way) warns, naming the
    channel and the frequency; both actuators of a non-paper topology."""
    fs, freqs = 5000.0, (30.0, 55.0)
    S = model_paths(p3d, SENSORS, ACTS, freqs, fs)
    for factor, loud in ((10 ** (39 / 20), False), (10 ** (-39 / 20), False),
                         (10 ** (41 / 20), True), (10 ** (-41 / 20), True)):
        scaled = S.copy()
        scaled[1, 0, 1] *= factor  # one channel, one component
        p = MeasuredPath(lambda s, a, f, fs_, x=scaled: x)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            np.testing.assert_array_equal(p.estimate(p3d, SENSORS, ACTS, freqs, fs), scaled)
        msgs = [str(w.message) for w in caught]
        if not loud:
            assert msgs == []
        else:
            assert len(msgs) == 1, msgs
            sign = "+" if factor > 1 else "-"
            assert (f"secondary_path: the measured path {ACTS[0]} -> {SENSORS[1]} differs from "
                    f"the model's by {sign}41 dB at 55 Hz") in msgs[0]
