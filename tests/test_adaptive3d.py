"""Multi-channel adaptive control on powertrain-3d: both active mounts, two error sensors.

The cause measured here: the two mounts' secondary paths are nearly collinear (subframe side,
70..200 Hz: cond(S) 2.9..4.3), so with the per-actuator normalised update the two modes of the
weights run at (mu/2) x 1.90 and (mu/2) x 0.10 (80 Hz; 1.78 / 0.22 at 200 Hz): the fast mode
sets the stable step, the slow one takes 8..18x longer.  The preconditioned update
(S^^H S^ + beta I)^-1 S^^H gives both modes the rate mu/2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import MultiFxLMS, run_adaptive
from activemount.adaptive.diagnosis import tones
from activemount.adaptive.secondary import preconditioner
from activemount.model.statespace import state_space
from activemount.orders import OrderExcitation, OrderFxLMS, RpmProfile, run_runup
from activemount.orders.kernel import order_fxlms_reference
from activemount.orders.steady import path_tables, secondary_paths
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import build_signal
from activemount.timedomain.simulate import discretize

P3D = "powertrain-3d"
SENSORS = ("em1_subframe_z", "em2_subframe_z")
ACTS = ("f_em1", "f_em2")
FS = 15000.0
#: both active mounts of powertrain-3d, the subframe-side sensors
MOUNTS = RunSettings(SENSORS, ACTS)


@pytest.fixture(scope="module")
def p3d():
    return am.Model(P3D)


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


@pytest.mark.parametrize("seed", [3])
def test_preconditioned_kernel_matches_the_numpy_reference_loop(seed):
    """The fused kernel with the preconditioned table (step not normalised) against the
    per-sample numpy loop on a seeded random both-active model, 2 orders, 2 x 2, mistuned.
    Tolerance as test_orders_control's kernel test (different rounding of blocks and dense
    stepping inside a closed loop)."""
    rng = np.random.default_rng(seed)
    base = am.Model("both-active")
    m = base.with_params(**{n: base.params[n] * rng.uniform(0.7, 1.3) for n in base.params.names
                            if n[:2] in ("m_", "I_", "k_", "c_")})
    exc = OrderExcitation(RpmProfile.linear(1500, 4000, 0.3), (2.0, 4.0), (10.0, 3.0))
    c = OrderFxLMS(0.003, leakage=0.9999, secondary_path_phase_deg=20.0,
                   update="preconditioned")
    r = run_runup(m, exc, c, RunSettings(("P1", "P4"), ("f_ac1", "f_ac2")), skip_s=0.0)
    assert r.divergence_cause is None
    _, est = path_tables(m, exc.min_freq_hz, exc.max_freq_hz, r.sensors, r.actuators, FS,
                         transform=r.controller.estimate)
    ss = state_space(m, "linear")
    disc = discretize(ss, FS, "zoh")
    C = ss.C[[m.outputs.index("P1"), m.outputs.index("P4")]]
    acts = [m.inputs.index(a) for a in r.actuators]
    e_ref, f_ref, w_ref = order_fxlms_reference(disc.Phi, disc.G[0], C, (0, acts), r.track,
                                                est, c)
    assert np.abs(r.forces - f_ref).max() < 1e-10 * np.abs(f_ref).max()
    w = np.stack([r.weights.real, -r.weights.imag], -1)
    assert np.abs(w - w_ref).max() < 1e-10 * np.abs(w_ref).max()


def test_runup_both_active_mounts_of_powertrain_3d(cli, p3d):
    """The issue's check: 8 s, 1200 -> 6000 rpm, order 2, both active mounts, two error
    sensors: >= 20 dB at each sensor after the first second (CLI).  Measured 31.5 dB (each
    sensor 31.7 / 31.3); the normalised update reaches 10.0 dB at mu 1e-3 and 18.0 at 3e-3."""
    code, out, err = cli("runup", "--topology", P3D, "--rpm", "1200:6000", "--duration", "8",
                         "--orders", "2", "--error-sensor", ",".join(SENSORS), "--actuator",
                         ",".join(ACTS), "--update", "preconditioned", "--mu", "3e-3", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, update="preconditioned"), MOUNTS)
    for p in SENSORS:
        assert r.attenuation_db(2.0, positions=[p]) >= 20.0
        # no out-of-band growth: the broadband RMS falls too
        assert doc["positions"][p]["rms_after_um"] < 0.5 * doc["positions"][p]["rms_before_um"]


@pytest.mark.parametrize("phase_deg", [60.0, -60.0])
def test_preconditioned_with_a_60_deg_mistuned_estimate_converges(p3d, phase_deg):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, secondary_path_phase_deg=phase_deg,
                                       update="preconditioned"), MOUNTS)
    assert r.divergence_cause is None
    assert r.attenuation_db(2.0) > 20.0  # measured 31.6 / 26.8 dB


def test_preconditioned_beyond_90_deg_is_the_reported_cause(p3d):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, secondary_path_phase_deg=-120.0,
                                       update="preconditioned"), MOUNTS)
    assert r.diverged_at is not None
    assert r.divergence_cause.startswith("secondary_path_phase_deg:")
    assert "phase error is 120 deg" in r.divergence_cause


def test_multi_fxlms_steady_sine_on_powertrain_3d(cli, p3d):
    """Steady 100 Hz sine, multi-fxlms, 2 x 2: the preconditioned update cancels the tone at
    both sensors (measured 86 / 87 dB over the last second at 4.05 s; the normalised one
    leaves -0.7 / -2.3 dB there, i.e. worse).  The CLI run agrees with the API's."""
    sig = build_signal("sine", MOUNTS, force=10.0, freq_hz=100.0)
    alg = MultiFxLMS(step_size=3e-3, frequencies_hz=(100.0,), update="preconditioned")
    r = run_adaptive(p3d, sig, alg, MOUNTS)
    assert r.diverged_at is None
    cols = [p3d.outputs.index(p) for p in SENSORS]
    before = tones(r.y_before[:, cols], r.timepts, [100.0], 4.05)
    after = tones(r.y_after[:, cols], r.timepts, [100.0], 4.05)
    assert np.all(20 * np.log10(np.abs(before) / np.abs(after)) > 40.0)
    code, out, err = cli("nlms", "--topology", P3D, "--freq", "100", "--ref-freqs", "100",
                         "--algorithm", "multi-fxlms", "--error-sensor", ",".join(SENSORS),
                         "--actuator", ",".join(ACTS), "--mu", "3e-3", "--update",
                         "preconditioned", "--json")
    assert code == 0, err
    doc = json.loads(out)
    for p in SENSORS:
        assert doc["positions"][p]["rms_after_um"] < 0.05 * doc["positions"][p]["rms_before_um"]


def test_update_flag_needs_a_filtered_x_algorithm(cli):
    code, out, err = cli("nlms", "--algorithm", "nlms", "--update", "preconditioned")
    assert code == 2 and out == "" and err.startswith("activemount: error: --update:")
    code, out, err = cli("runup", "--rpm", "3000", "--duration", "2", "--update", "newton")
    assert code == 2 and out == ""
