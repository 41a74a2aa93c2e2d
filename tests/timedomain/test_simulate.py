"""activemount.timedomain.simulate: exact discretisation, modal vs dense stepping, time vs phasor
steady state, the sampled inputs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from conftest import as_json
from scipy.integrate import solve_ivp

import activemount as am
from activemount.control.zeroing import zeroing_force, zeroing_sweep
from activemount.errors import ActivemountError
from activemount.studies.hong2024.cases import CASES, run_cases
from activemount.timedomain import signals
from activemount.timedomain import simulate as timesim
from activemount.timedomain.simulate import simulate


def test_sampled_sines_are_the_signal_values():
    """simulate() samples sines in one compiled pass: the values of
    :class:`activemount.signals.Sine` on the row times to the rounding of Sine's own argument
    (<= 2 eps |omega t + phase|, plus 4e-15 for the pass's own error, bounded against mpmath in
    _kernels/test_sampling.py) and the sample times k / fs exactly; other signals as they evaluate
    themselves."""
    names = ("W", "f_ac1", "f_x")
    inputs = {"W": signals.sine(10.0, 400.0), "f_ac1": signals.sine(2.5, 1234.5, 0.7),
              "f_x": signals.am(5.0, 400.0, 20.0)}
    for fs, stride, nt in ((15000.0, 2, 6001), (12345.0, 1, 777)):
        rows = stride * (nt - 1) + 3
        timepts, u = timesim._sample_inputs(names, inputs, fs, stride, nt, rows)
        assert np.array_equal(timepts, np.arange(nt) / fs)
        t_rows = np.arange(rows) / (fs * stride)
        for j, n in enumerate(names):
            sig = inputs[n]
            if isinstance(sig, signals.Sine):
                arg = np.abs(2 * np.pi * sig.freq_hz * t_rows + sig.phase)
                bound = sig.amplitude * (2 * np.finfo(float).eps * arg + 4e-15)
                assert np.all(np.abs(u[:, j] - sig(t_rows)) <= bound), n
        assert np.array_equal(u[:, 2], inputs["f_x"](t_rows))


def test_simulation_and_sweep_to_dict(m5):
    res = simulate(m5, {"W": signals.sine(10.0, 400.0)}, 0.01, 15000.0)
    doc = as_json(res.to_dict())
    assert doc["time_s"] == res.timepts.tolist() and len(doc["time_s"]) == 151
    assert doc["positions_m"]["P4"] == res["P4"].tolist()
    freqs = [200.0, 400.0, 700.0]
    sw = zeroing_sweep(m5, "P2", freqs)
    d = as_json(sw.to_dict())
    for i, f in enumerate(freqs):
        c = zeroing_force(m5, "P2", f)
        assert d["control_force"]["amplitude_n"][i] == c.amplitude_n
    at400 = run_cases(m5, 400.0, 10.0, cases=[3])[0].to_dict()
    assert d["rms_after_um"]["P4"][1] == at400["rms_after_um"]["P4"]
    assert d["rms_before_um"]["P4"][1] == at400["rms_before_um"]["P4"]


FS = 15000.0


def test_zoh_matches_cont2discrete(m5):
    ss = timesim.state_space(m5, "linear")
    disc = timesim.discretize(ss, FS, hold="zoh")
    Ad, Bd, *_ = sig.cont2discrete((ss.A, ss.B, ss.C, ss.D), 1 / FS, method="zoh")
    assert np.abs(disc.Phi - Ad).max() <= 1e-12 * np.abs(Ad).max()
    assert np.abs(disc.G[0] - Bd).max() <= 1e-10 * np.abs(Bd).max()


def test_quadratic_hold_exact_for_quadratic_input(m5):
    """One step with u(t) = a + b t + c t^2 against an accurate ODE solution."""
    ss = timesim.state_space(m5, "linear")
    h = 1e-3  # a long step, so the hold matters
    disc = timesim.discretize(ss, 1 / h, hold="quadratic")
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=(3, ss.B.shape[1]))
    u = lambda t: a + b * t / h + c * (t / h) ** 2  # noqa: E731
    x0 = rng.normal(size=ss.A.shape[0]) * 1e-6
    sol = solve_ivp(lambda t, x: ss.A @ x + ss.B @ u(t), (0, h), x0, rtol=1e-12, atol=1e-18,
                    method="DOP853")
    x1 = disc.Phi @ x0 + sum(disc.G[i] @ u(t) for i, t in enumerate((0, h / 2, h)))
    assert np.abs(x1 - sol.y[:, -1]).max() <= 1e-8 * np.abs(sol.y[:, -1]).max()


@pytest.mark.parametrize("topology", ["paper-5dof", "both-active"])
@pytest.mark.parametrize("hold", ["zoh", "quadratic"])
def test_block_and_modal_equal_dense(topology, hold):
    model = am.Model(topology)
    inp = {"W": signals.am(carrier_hz=400.0), model.actuators[0]: signals.sine(3.0, 410.0, 0.3)}
    ref = timesim.simulate(model, inp, duration=0.2, hold=hold, method="dense")
    for method in ("blocks", "modal"):
        res = timesim.simulate(model, inp, duration=0.2, hold=hold, method=method)
        assert res.method == method
        # both are similarity transforms of the same recursion: round-off only
        assert np.abs(res.y - ref.y).max() <= 1e-9 * np.abs(ref.y).max()
    assert timesim.simulate(model, inp, duration=0.01, hold=hold).method == "blocks"
    end = timesim.simulate(model, inp, duration=0.2, hold=hold, method="blocks").state_end
    assert np.abs(end - ref.state_end).max() <= 1e-8 * np.abs(ref.state_end).max()


@pytest.mark.parametrize("topology", ["paper-5dof", "both-active"])
@pytest.mark.parametrize("freq", [120.0, 400.0, 1000.0])
def test_time_domain_rms_equals_phasor_rms(topology, freq):
    """Steady-state RMS over an integer number of periods after 4 s (transients decayed)."""
    model = am.Model(topology)
    t0, t1 = 4.0, 4.0 + 20 / freq
    res = timesim.simulate(model, {"W": signals.sine(10.0, freq)}, duration=t1)
    rms_t = res.rms(t0, t1)
    rms_f = model.frequency_response(freq=[freq], force=10.0).rms[0]
    # tolerance 1e-4 (the issue's); the quadratic hold's O((omega dt)^3) error is ~1e-6 here
    assert np.all(np.abs(rms_t / rms_f - 1) < 1e-4), rms_t / rms_f - 1


def test_zoh_staircase_error_is_sinc(m5):
    """ZOH of a sine attenuates it by sinc(f/fs): the documented reason for the default hold."""
    res = timesim.simulate(m5, {"W": signals.sine(10.0, 400.0)}, duration=4.05, hold="zoh")
    ratio = res.rms(4.0, 4.05)[0] / m5.frequency_response(freq=[400.0]).rms[0, 0]
    assert ratio == pytest.approx(np.sinc(400.0 / FS), rel=2e-5)


@pytest.mark.parametrize("case", sorted(CASES))
def test_time_domain_zeroing(m5, case):
    target = CASES[case]
    c = zeroing_force(m5, target, 400.0, 10.0)
    ctl = signals.sine(abs(c.force), 400.0, float(np.angle(c.force)))
    before = timesim.simulate(m5, {"W": signals.sine(10.0, 400.0)}, duration=4.05)
    after = timesim.simulate(m5, {"W": signals.sine(10.0, 400.0), "f_ac1": ctl}, duration=4.05)
    j = m5.outputs.index(target)
    assert after.rms(4.0, 4.05)[j] < 1e-6 * before.rms(4.0, 4.05)[j]


def test_zero_stiffness_mode_warns():
    with pytest.warns(RuntimeWarning, match="k_m3x"):
        timesim.simulate(am.Model("paper"), {"W": signals.sine(10.0, 400.0)}, duration=0.01)


def test_bad_input(m5):
    with pytest.raises(ActivemountError, match="twice the highest"):
        timesim.simulate(m5, {"W": signals.sine(10, 400)}, duration=0.1, fs=700)
    res = timesim.simulate(m5, {"W": signals.sine(10.0, 400.0)}, duration=0.1)
    with pytest.raises(ActivemountError, match="^duration: .*shorter than the RMS window"):
        res.rms(4.0, 4.05)
    with pytest.raises(ActivemountError, match="unknown input"):
        timesim.simulate(m5, {"X": signals.sine(10.0, 400.0)}, duration=0.1)
    with pytest.raises(ActivemountError, match="^duration: "):
        timesim.simulate(m5, {"W": signals.sine(10.0, 400.0)}, duration=0)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="needs 80-bit long double")
@pytest.mark.parametrize("hold", ["zoh", "quadratic"])
def test_simulate_sine_inputs_and_response_match_long_double_inputs(m5, hold):
    """simulate() end to end: its sine inputs against cosines evaluated in long double over
    4 s, and its response against the dense kernel fed those inputs.  Inputs to 5e-15 of the
    amplitude (the long-double argument, <= 1e4 rad, is good to ~2e-15; measured 1.5e-15),
    response and end state to 1e-12 of their maximum (measured 1.7e-14; the former np.cos
    inputs, off by 1.4e-12, gave 3-4e-12 here, and 2.7e-9 on ``paper``, whose drifting
    zero-stiffness mode amplifies input round-off)."""
    a, f, ph = 10.0, 400.0, 0.3
    res = timesim.simulate(m5, {"W": signals.sine(a, f, ph)}, duration=4.0, hold=hold,
                           method="dense")
    disc = timesim.discretize(timesim.state_space(m5, "linear"), FS, hold)
    k = m5.kernels
    rows = disc.stride * (res.y.shape[0] - 1) + disc.G.shape[0]
    i = np.arange(rows, dtype=np.longdouble)
    ld = np.longdouble
    u = np.zeros((rows, k.NINPUT))
    u[:, k.INPUT_NAMES.index("W")] = (ld(a) * np.cos(ld(2 * np.pi * f) * i / ld(FS * disc.stride)
                                                     + ld(ph))).astype(float)
    assert np.abs(res.u - u[::disc.stride][:res.y.shape[0]]).max() <= 5e-15 * a
    y, x_end = np.empty_like(res.y), np.empty(2 * k.NDOF)
    k.simulate_dense(disc.Phi, disc.G, disc.stride, m5.coefficients, u, np.zeros(2 * k.NDOF),
                     y, x_end)
    assert np.abs(res.y - y).max() <= 1e-12 * np.abs(y).max()
    assert np.abs(res.state_end - x_end).max() <= 1e-12 * np.abs(x_end).max()


def test_modal_form_built_on_first_use(m5):
    disc = timesim.discretize(timesim.state_space(m5, "linear"), FS)
    assert disc._modal == []  # blocks stepping does not pay for it
    lam, Gm, Vq, _ = disc.modal
    assert disc._modal and disc.modal[0] is lam  # once
    # one eigenvalue of each conjugate pair of Phi's, all of them real or upper half-plane
    assert lam.size == disc.Phi.shape[0] // 2 and np.all(lam.imag >= 0)
    assert all(np.abs(disc.eig[0] - x).min() == 0 for x in lam)
