"""Adaptive filters and closed-loop control (Section 3.2): behavioural tests, seeded."""

import json
import math

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import (
    ALGORITHMS,
    LMS,
    NLMS,
    AdaptiveAlgorithm,
    FxLMS,
    MultiFxLMS,
    MultiNLMS,
    algorithm_class,
    nlms_identify,
    run_adaptive,
    secondary_path,
)
from activemount.adaptive.diagnosis import tones
from activemount.cli import main
from activemount.errors import ActivemountError
from activemount.model.statespace import state_space
from activemount.studies.hong2024 import REFERENCE_COMPONENTS_HZ
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize

SINE = signals.sine(10.0, 400.0, -math.pi / 2)  # Eq. 40: 10 sin(2 pi 400 t)


@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


def _att_db(r, j=0):
    b, a = r.rms()
    return 20 * math.log10(b[j] / a[j])


@pytest.mark.parametrize("normalized,mu", [(True, 0.5), (False, 0.05)])
def test_identifies_known_fir(normalized, mu):
    rng = np.random.default_rng(7)
    h = rng.normal(size=8)
    x = rng.normal(size=20000)
    d = np.convolve(x, h)[: x.size]
    w, y, e = nlms_identify(x, d, 8, mu, normalized=normalized)
    # noise-free data: the error decays geometrically; 1e-6 leaves a wide margin
    assert np.abs(w - h).max() < 1e-6 * np.abs(h).max()
    assert np.sqrt(np.mean(e[-1000:] ** 2)) < 1e-6 * np.sqrt(np.mean(d**2))


def test_identification_divergence_is_reported():
    rng = np.random.default_rng(1)
    x = rng.normal(size=5000)
    with pytest.raises(ActivemountError, match="diverged"):
        nlms_identify(x, x, 4, 50.0, normalized=False)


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


def test_single_tone_nlms_attenuates_error_sensor(m5):
    r = run_adaptive(m5, SINE, NLMS())
    assert r.diverged_at is None
    assert _att_db(r) > 40.0  # stated: at least 40 dB at P1 in the 4.0-4.05 s window
    # it converges to the Case 1 solution (P1 zeroed), so the other positions follow it
    from activemount.studies.hong2024.cases import run_cases

    case1 = run_cases(m5, 400.0, 10.0, cases=[1])[0]
    b, a = r.rms()
    assert a[1] / b[1] == pytest.approx(case1.rms_after[1] / case1.rms_before[1], rel=1e-3)
    cv = r.convergence()
    assert cv["final_attenuation_db"] > 40 and 0 < cv["time_to_90pct_s"] < 2.0


def test_sine_attenuated_more_than_am_and_fm(m5):
    """The paper's finding, with one NLMS filter at the carrier (same settings for all)."""
    s = NLMS()
    att = {name: _att_db(run_adaptive(m5, sig, s)) for name, sig in
           (("sine", SINE), ("am", signals.am()), ("fm", signals.fm()))}
    assert att["sine"] > att["am"] > 0 and att["sine"] > att["fm"] > 0


def test_multi_nlms_cancels_am_completely_unlike_the_paper(m5):
    """Eq. 41 is exactly the three reference tones 380/400/420 Hz: multi-NLMS removes it.
    The paper's weaker AM result (17.67 %) is not reproduced; FM (infinitely many
    components) stays partly uncancelled.  The tones come from the signal: the paper's."""
    s = MultiNLMS()
    r = run_adaptive(m5, signals.am(), s)
    assert r.algorithm.frequencies_hz == REFERENCE_COMPONENTS_HZ
    assert _att_db(r) > 40.0
    assert 0 < _att_db(run_adaptive(m5, signals.fm(), s)) < 20.0


def test_fxlms_converges_where_nlms_does_not(m5):
    """At P4 the secondary path's phase (about -68 deg at 400 Hz) is more than 90 deg away
    from the -180 deg that Eq. 39's sign assumes: plain NLMS drives the error up until the
    guard stops it; FxLMS with the model's S^ converges."""
    nl = run_adaptive(m5, SINE, NLMS(), RunSettings(error_sensor="P4"))
    assert nl.diverged_at is not None
    assert not np.isnan(nl.error[: nl.n_done]).any()
    with pytest.raises(ActivemountError, match="diverged"):
        nl.rms()
    fx = run_adaptive(m5, SINE, FxLMS(1e-3), RunSettings(error_sensor="P4"))
    assert fx.diverged_at is None and _att_db(fx, 3) > 20.0


@pytest.mark.parametrize("phase,converges", [(60.0, True), (120.0, False)])
def test_fxlms_phase_mismatch(m5, phase, converges):
    s = FxLMS(1e-3, secondary_path_phase_deg=phase)
    r = run_adaptive(m5, SINE, s, RunSettings(duration=2.05, window=(2.0, 2.05)))
    if converges:
        assert r.diverged_at is None and _att_db(r) > 20.0
    else:
        assert r.diverged_at is not None or _att_db(r) < 0.0


def test_noise_limits_attenuation(m5):
    r = run_adaptive(m5, SINE, FxLMS(1e-2), RunSettings(snr_db=20.0, seed=3))
    att = r.convergence()["final_attenuation_db"]
    # the moving RMS of the *measured* error cannot drop below the 20 dB noise floor
    assert 15.0 < att < 21.0
    assert _att_db(r) > 20.0  # the true position is attenuated further


def test_unstable_step_is_reported_not_nan(m5):
    r = run_adaptive(m5, SINE, LMS(1e9))
    assert r.diverged_at is not None and r.diverged_at < 0.01
    assert r.convergence()["diverged_at_s"] == r.diverged_at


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


@pytest.mark.parametrize("signal,needle", [
    (signals.noise(duration=0.1), "^signal: noise has no tonal reference"),
    (signals.Sampled("file", 7500.0, np.cos(2 * np.pi * 400.0 * np.arange(1500) / 15000.0)),
     r"^frequencies_hz: the file excitation 'file' has no known tone; .* `frequencies_hz` 400$"),
    (lambda t: np.sin(t), "^frequencies_hz: the excitation has no known tone"),
])
def test_the_references_come_from_the_excitation(m5, signal, needle):
    """No ``frequencies_hz``: a sine's frequency, the carrier (nlms) or the carrier and first
    sidebands (multi-) of AM and FM; an excitation without tones needs them given (a file's
    strongest line is the example)."""
    short = RunSettings(duration=0.1, window=(0.05, 0.1))
    with pytest.raises(ActivemountError, match=needle):
        run_adaptive(m5, signal, MultiNLMS(), short)
    assert NLMS().reference_frequencies(signals.am(carrier_hz=300.0)) == (300.0,)
    assert MultiFxLMS().reference_frequencies(signals.fm(carrier_hz=300.0, mod_hz=25.0)) == (
        275.0, 300.0, 325.0)
    assert MultiNLMS().reference_frequencies(SINE) == (400.0,)
    assert MultiNLMS(frequencies_hz=(1.0, 2.0)).reference_frequencies(None) == (1.0, 2.0)


def test_nlms_cli_json(capsys):
    assert main(["nlms", "--signal", "am", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["signal"] == "am" and doc["algorithm"] == "multi-nlms"
    assert doc["error_sensor"] == "P1" and set(doc["positions"]) >= {"P1", "P2", "P4"}
    assert set(doc["positions"]["P1"]) >= {"rms_before_um", "rms_after_um", "change_pct"}
    assert doc["convergence"]["final_attenuation_db"] > 40


@pytest.mark.parametrize("argv,needle", [
    (["--mu", "0"], "--mu"), (["--mu", "abc"], "--mu"), (["--mu", "-2"], "--mu"),
    (["--algorithm", "lms", "--mu", "1e9"], "diverged"),
    (["--signal", "noise"], "tonal reference"),
    (["--error-sensor", "P9"], "--error-sensor"),
])
def test_nlms_cli_errors(capsys, argv, needle):
    try:
        code = main(["nlms", "--duration", "0.2", "--window", "0.1:0.15", *argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and needle in err


def test_multichannel_fxlms_zeroes_two_sensors_with_two_actuators():
    """both-active, sensors P1 and P4, actuators f_ac1 and f_ac2: a square 2x2 problem, so
    the controller converges to the least-squares (here exact) solution zeroing both."""
    from activemount.control.least_squares import least_squares_control

    model = am.Model("both-active")
    s = MultiFxLMS(1e-2, frequencies_hz=(400.0,))
    # the 2x2 path matrix is ill-conditioned: its weak direction converges slowly (8 s)
    r = run_adaptive(model, SINE, s, RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"),
                                                 duration=8.05, window=(8.0, 8.05)))
    assert r.diverged_at is None and r.errors.shape[1] == 2 and r.forces.shape[1] == 2
    assert _att_db(r, 0) > 40.0 and _att_db(r, 3) > 40.0
    ls = least_squares_control(model, 400.0, ["P1", "P4"])
    b, a = r.rms()
    assert np.allclose(a[[1, 4]] / b[[1, 4]], ls.rms_after[[1, 4]] / ls.rms_before[[1, 4]],
                       rtol=1e-2)


def test_multichannel_needs_fxlms(m5):
    with pytest.raises(ActivemountError, match="fxlms"):
        run_adaptive(m5, SINE, NLMS(), RunSettings(("P1", "P2"), duration=0.1,
                                                   window=(0.05, 0.1)))


# --- the algorithm classes ----------------------------------------------------------------------
def test_registry():
    assert tuple(ALGORITHMS) == ("lms", "nlms", "multi-nlms", "fxlms", "multi-fxlms")
    for name, cls in ALGORITHMS.items():
        assert issubclass(cls, AdaptiveAlgorithm) and cls.name == name
        assert algorithm_class(name) is cls and algorithm_class(cls) is cls
    assert [c.filtered_x for c in ALGORITHMS.values()] == [False, False, False, True, True]
    assert [c.normalized for c in ALGORITHMS.values()] == [False, True, True, True, True]
    assert [c.multi_component for c in ALGORITHMS.values()] == [False, False, True, False, True]
    assert FxLMS.parameter_names() == NLMS.parameter_names() + (
        "secondary_path_gain", "secondary_path_phase_deg", "secondary_path", "update",
        "regularization")
    with pytest.raises(ActivemountError, match="^algorithm: .* is not one of"):
        algorithm_class(AdaptiveAlgorithm)
    # parameters are normalised on construction and the instances are immutable
    alg = NLMS(step_size=3, length=np.int64(4), frequencies_hz=400)
    assert alg.parameters() == {"step_size": 3.0, "length": 4, "leakage": 1.0, "offset": 0.0,
                                "frequencies_hz": (400.0,), "max_force": 1e4}
    with pytest.raises(AttributeError):
        alg.step_size = 1.0


@pytest.mark.parametrize("name,signal,min_db", [
    # measured at 2.05 s: lms 17.6, nlms 91, fxlms 57, multi-nlms 78, multi-fxlms 58 dB; the
    # bounds leave >= 5 dB margin (LMS, unnormalised, converges slowly: 16 dB at 1 s, 21 at 4 s)
    ("lms", SINE, 12.0), ("nlms", SINE, 60.0), ("fxlms", SINE, 40.0),
    ("multi-nlms", signals.am(), 60.0), ("multi-fxlms", signals.am(), 40.0),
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


def test_cli_runs_the_registered_class(capsys):
    """`activemount nlms --algorithm multi-fxlms` = MultiFxLMS with the excitation's tones."""
    argv = ["nlms", "--signal", "am", "--algorithm", "multi-fxlms", "--sp-phase-deg", "30",
            "--duration", "0.55", "--window", "0.5:0.55", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    r = run_adaptive(am.Model("paper-5dof"), signals.am(),
                     MultiFxLMS(secondary_path_phase_deg=30.0),
                     RunSettings(duration=0.55, window=(0.5, 0.55)))
    b, a = r.rms()
    assert doc["algorithm"] == "multi-fxlms" and doc["settings"]["step_size"] == 2e-3
    assert doc["settings"]["reference_hz"] == list(REFERENCE_COMPONENTS_HZ)
    assert doc["settings"]["secondary_path_phase_deg"] == 30.0
    for j, name in enumerate(r.outputs):
        assert doc["positions"][name]["rms_after_um"] == pytest.approx(a[j] * 1e6, rel=1e-12)


def test_diagnostics_are_computed_when_first_asked_and_match_the_eager_formulas():
    """run_adaptive does not pay for the diagnosis (secondary paths, tone fit) until it is
    asked; what it then gives is the model's secondary path and the uncontrolled tones."""
    model = am.Model("paper-5dof")
    r = run_adaptive(model, signals.sine(10.0, 400.0), NLMS(),
                     RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05)))
    assert not {"secondary_path", "sensor_components"} & set(vars(r.diagnostics))
    S = secondary_path(model, "f_ac1", "P1", [400.0], 15000.0)
    np.testing.assert_array_equal(r.secondary_path, S[None, None, :])
    np.testing.assert_array_equal(
        r.sensor_components, tones(r.y_before[:, [r.outputs.index("P1")]], r.timepts,
                                    [400.0], 1.05))
    assert r.diagnosis().secondary_path["P1"]["f_ac1"]["freq_hz"] == [400.0]
