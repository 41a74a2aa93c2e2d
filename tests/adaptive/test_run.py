"""activemount.adaptive.run: one closed-loop run of any registered algorithm, its settings
checked in API terms, its kernel arguments against a per-sample numpy loop; seeded."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import (
    LMS,
    NLMS,
    FxLMS,
    MeasuredPath,
    MultiNLMS,
    algorithm_class,
    run_adaptive,
    secondary_path,
)
from activemount.adaptive.base import build_algorithm
from activemount.errors import ActivemountError
from activemount.model.loads import Loads, resolve_loads
from activemount.model.statespace import state_space
from activemount.studies.hong2024 import REFERENCE_COMPONENTS_HZ
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize

from .conftest import SINE, _att_db


def test_nlms_zero_signal_in_the_library():
    m = am.Model("paper-5dof")
    sig = am.timedomain.signals.sine(0.0, 400.0)
    with pytest.raises(ActivemountError, match="^signal: the excitation leaves P1 at rest"):
        am.adaptive.run_adaptive(m, sig, am.adaptive.NLMS(),
                                 am.timedomain.RunSettings(duration=0.2, window=(0.1, 0.2)))


def test_noise_limits_attenuation(m5):
    r = run_adaptive(m5, SINE, FxLMS(1e-2), RunSettings(snr_db=20.0, seed=3))
    att = r.convergence()["final_attenuation_db"]
    # the moving RMS of the *measured* error cannot drop below the 20 dB noise floor
    assert 15.0 < att < 21.0
    assert _att_db(r) > 20.0  # the true position is attenuated further


@pytest.mark.parametrize("make,kw,needle", [
    (lambda: algorithm_class("rls")(), {}, "^algorithm: 'rls' .*did you mean 'lms'"),
    (lambda: NLMS(step_size=0.0), {}, "^step_size:"),
    (lambda: NLMS(-1.0), {}, "^step_size:"),
    (lambda: FxLMS(step_size=float("nan")), {}, "^step_size:"),
    (lambda: LMS(step_size="1e3"), {}, "^step_size:"),
    (lambda: NLMS(length=0), {}, "^length:"),
    (lambda: NLMS(length=2.0), {}, "^length:"),
    (lambda: NLMS(leakage=1.5), {}, "^leakage:"),
    (lambda: NLMS(offset=-1e-3), {}, "^offset:"),
    (lambda: NLMS(max_force=0.0), {}, "^max_force:"),
    (lambda: NLMS(frequencies_hz=(0.0,)), {}, "^frequencies_hz:"),
    (lambda: NLMS(frequencies_hz=()), {}, "^frequencies_hz:"),
    (lambda: FxLMS(secondary_path_gain=0.0), {}, "^secondary_path_gain:"),
    (lambda: FxLMS(secondary_path_phase_deg=math.inf), {}, "^secondary_path_phase_deg:"),
    (lambda: "nlms", {}, "^algorithm: expected an adaptive algorithm"),
    (NLMS, {"error_sensor": "P6"}, "^error_sensor: .*did you mean"),
    (NLMS, {"error_sensor": "P5_horiz"}, "^error_sensor: .*quadratic"),
    (NLMS, {"error_sensor": ("P1", "P1")}, "^error_sensor: .*distinct"),
    (NLMS, {"actuator": "f_ac9"}, "^actuator: 'f_ac9' is not an actuator"),
    (NLMS, {"fs": 500.0}, "^fs: .*below twice"),
    (NLMS, {"window": (0.1, 0.05)}, "^window:"),
    (NLMS, {"duration": 0.07}, "^duration: .*shorter than the RMS window"),
    (NLMS, {"switch_on": 0.2}, "^switch_on:"),
    (NLMS, {"snr_db": math.nan}, "^snr_db:"),
    (NLMS, {"seed": -1}, "^seed:"),
])
def test_bad_settings(m5, make, kw, needle):
    """Errors name the API parameter (the CLI maps them to its flags)."""
    args = {"duration": 0.1, "window": (0.05, 0.1), **kw}
    with pytest.raises(ActivemountError, match=needle) as exc:
        run_adaptive(m5, SINE, make(), RunSettings(**args))
    assert "\n" not in str(exc.value)


def test_multichannel_needs_fxlms(m5):
    with pytest.raises(ActivemountError, match="fxlms"):
        run_adaptive(m5, SINE, NLMS(), RunSettings(("P1", "P2"), duration=0.1,
                                                   window=(0.05, 0.1)))


@pytest.mark.parametrize("name,signal,min_db", [
    # measured at 2.05 s: lms 17.6, nlms 91, fxlms 57, multi-nlms 78, multi-fxlms 58 dB; the
    # bounds leave >= 5 dB margin (LMS, unnormalised, converges slowly: 16 dB at 1 s, 21 at 4 s)
    ("lms", SINE, 12.0), ("nlms", SINE, 60.0), ("fxlms", SINE, 40.0),
    ("multi-nlms", signals.am(carrier_hz=400.0), 60.0), ("multi-fxlms", signals.am(carrier_hz=400.0), 40.0),
])
def test_every_algorithm_cancels_its_excitation(m5, name, signal, min_db):
    """Each registered algorithm, with its default step size (and the excitation's tones,
    the paper's 380/400/420 Hz, for the multi-component ones), reduces the error sensor's
    steady-state RMS."""
    cls = algorithm_class(name)
    r = run_adaptive(m5, signal, cls(), RunSettings(duration=2.05, window=(2.0, 2.05)))
    assert r.diverged_at is None and r.sensors == ("P1",) and r.actuators == ("f_ac1",)
    assert _att_db(r) > min_db
    assert r.algorithm.frequencies_hz == ((400.0,) if not cls.multi_component
                                          else REFERENCE_COMPONENTS_HZ)


@pytest.mark.parametrize("alg", [
    LMS(),
    NLMS(leakage=0.9999, offset=0.05),
    MultiNLMS(3e4, length=3, frequencies_hz=(380.0, 400.0, 420.0)),
    FxLMS(secondary_path_gain=1.3, secondary_path_phase_deg=25.0, offset=1e-14),
])
def test_kernel_arguments_drive_the_update_of_a_numpy_loop(m5, alg):
    """Independent path: the update of Eq. 38/39 (FxLMS: reference filtered through
    S^ = gain e^{i phase} S) written as a per-sample numpy loop on the dense ZOH plant
    x_{k+1} = Phi x_k + G u_k.  The fused kernel steps real modal blocks instead, so the two
    agree to round-off amplified by the feedback loop: error signal and final weights within
    1e-10 of their peaks (measured 1e-13 to 3.4e-13 for these four)."""
    fs, duration = 15000.0, 0.1
    r = run_adaptive(m5, SINE, alg, RunSettings(duration=duration, fs=fs, window=(0.05, 0.1)))
    nt = r.timepts.size
    t = np.arange(nt) / fs
    freqs = alg.frequencies_hz or (400.0,)
    refs = np.sin(2 * np.pi * np.outer(t, freqs))
    if alg.filtered_x:
        S = secondary_path(m5, "f_ac1", "P1", freqs, fs) * alg.secondary_path_gain \
            * np.exp(1j * math.radians(alg.secondary_path_phase_deg))
        xf = np.imag(S[None, :] * np.exp(2j * np.pi * np.outer(t, freqs)))
    else:
        xf = -refs
    ss = state_space(m5, "linear")
    disc = discretize(ss, fs, "zoh")
    Phi, G = disc.Phi, disc.G[0]
    C = ss.C[m5.outputs.index("P1")]
    n, nc = alg.length, len(freqs)
    x, w = np.zeros(Phi.shape[0]), np.zeros((nc, n))
    e_loop = np.empty(nt)
    for k in range(nt):
        e = C @ x
        e_loop[k] = e
        lags = [k - i for i in range(n)]
        tx = np.array([xf[i] if i >= 0 else np.zeros(nc) for i in lags])  # (n, nc)
        tr = np.array([refs[i] if i >= 0 else np.zeros(nc) for i in lags])
        for c in range(nc):
            power = alg.offset + tx[:, c] @ tx[:, c]
            if alg.normalized and power == 0:
                continue
            mu = alg.step_size / power if alg.normalized else alg.step_size
            w[c] = alg.leakage * w[c] - mu * e * tx[:, c]
        u = np.array([SINE(t[k]), np.sum(w * tr.T)])
        x = Phi @ x + G @ u
    scale = np.abs(e_loop).max()
    assert np.abs(r.error - e_loop).max() < 1e-10 * scale
    assert np.abs(r.weights[0] - w).max() < 1e-10 * np.abs(w).max()


def test_an_inert_controller_is_warned_about(m5):
    """The issue's cases: `--offset 1e308` and FIR taps of 1e300 ran a controller that never
    adapted (0.0 dB) without a word.  Before the run a loop gain below 1e-9 warns; after it,
    a force that never left ~0 says so.  A working run is quiet."""
    settings = RunSettings(duration=0.6, window=(0.5, 0.6))

    def caught(alg):
        with warnings.catch_warnings(record=True) as ws:
            warnings.simplefilter("always")
            r = run_adaptive(m5, SINE, alg, settings)
        return r, [str(w.message) for w in ws if issubclass(w.category, RuntimeWarning)]

    r, msgs = caught(NLMS(offset=1e308))
    assert np.max(np.abs(r.forces)) < 1e-300
    assert any(m.startswith("the controller never adapted: its force peaked at") and
               "(weights unchanged, 0.0 dB)" in m for m in msgs), msgs
    huge = MeasuredPath(lambda s, a, f, fs: np.full((len(s), len(a), len(f)), 1e300 + 0j))
    r, msgs = caught(FxLMS(secondary_path=huge))
    assert any(m.startswith("step_size: the loop gain per sample is") and "below 1e-09" in m
               for m in msgs), msgs
    assert any("never adapted" in m for m in msgs) and any("differs from the model's" in m
                                                           for m in msgs)
    r, msgs = caught(NLMS())
    assert not [m for m in msgs if "never adapted" in m or "loop gain" in m], msgs
    assert np.max(np.abs(r.forces)) > 0.1


def test_several_drives_superpose_in_the_adaptive_run():
    """Two driven excitations (a force and a moment, a quarter period apart) on a user
    topology: the uncontrolled run's steady RMS is the phasor response's to both (zoh hold:
    the sinc(f/fs) factor, 7e-5 at 100 Hz / 15 kHz, plus the start-up transient left over
    1.5-2 s; 1e-2 bounds both), and FxLMS on both sensors with both actuators cancels it."""
    v4 = am.Model(str(Path(__file__).parents[1] / "data" / "v4_cradle.toml"))
    loads = resolve_loads(v4, Loads.parse(["F_2nd=10", "T_roll=50 N*m@90"]))
    s = RunSettings(("m1_z", "m2_z"), ("f_m1", "f_m2"), 2.0, 15000.0, (1.5, 2.0))
    drives = signals.drive_signals("sine", loads, s, freq_hz=100.0)
    alg = build_algorithm("fxlms", drives["F_2nd"], model=v4, settings=s,
                          update="preconditioned")
    r = run_adaptive(v4, drives, alg, s)
    ref = v4.frequency_response(freq=[100.0], loads=loads).rms[0]
    j = v4.outputs.index("m1_z")
    before, after = r.rms()
    assert abs(before[j] / ref[j] - 1) < 1e-2
    assert after[j] < 0.1 * before[j]
