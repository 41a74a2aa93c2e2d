"""Order-tracking control of engine orders: behavioural tests, seeded."""

import math

import numpy as np
import pytest

import activemount as am
from activemount.adaptive.secondary import secondary_path
from activemount.cli import main
from activemount.control.least_squares import least_squares_control
from activemount.control.zeroing import zeroing_force
from activemount.model.statespace import state_space
from activemount.orders import (
    BroadbandFxLMS,
    NoControl,
    OptimalControl,
    OrderExcitation,
    OrderFxLMS,
    RpmProfile,
    run_runup,
)
from activemount.orders.kernel import order_fxlms_reference
from activemount.orders.steady import SP_TABLE_RTOL, order_optimum, path_table
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize, simulate

FS = 15000.0
MIMO = RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"))


@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


@pytest.fixture(scope="module")
def mb():
    return am.Model("both-active")


@pytest.fixture(scope="module")
def runup():
    """The issue's run-up: 8 s, 1200 -> 6000 rpm, order 2 at 10 N."""
    return OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))


def _random_model(name, seed):
    rng = np.random.default_rng(seed)
    base = am.Model(name)
    over = {n: base.params[n] * rng.uniform(0.7, 1.3) for n in base.params.names
            if n[:2] in ("m_", "I_", "k_", "c_")}
    return base.with_params(**over)


# --- the kernel against an independent numpy loop ------------------------------------------
@pytest.mark.parametrize("seed", [1, 2])
def test_kernel_matches_the_numpy_reference_loop(seed):
    """Seeded random masses/stiffnesses/dampings (x0.7-1.3), 2 orders, 2 actuators x 2
    sensors, leakage and offset on: the fused kernel (modal blocks) against a per-sample numpy
    loop (dense Phi, complex filtered references).  Measured 2e-13 relative; 1e-10 allows for
    the different rounding of block and dense stepping inside a closed loop."""
    m = _random_model("both-active", seed)
    exc = OrderExcitation(RpmProfile.linear(1500, 4000, 0.3), (2.0, 4.0), (10.0, 3.0))
    c = OrderFxLMS(step_size=0.003, leakage=0.9999, offset=1e-14)
    r = run_runup(m, exc, c, MIMO, skip_s=0.0)
    assert r.divergence_cause is None
    ss = state_space(m, "linear")
    disc = discretize(ss, FS, "zoh")
    C = ss.C[[m.outputs.index("P1"), m.outputs.index("P4")]]
    acts = [m.inputs.index(a) for a in MIMO.actuator]
    e_ref, f_ref, w_ref = order_fxlms_reference(disc.Phi, disc.G[0], C, (0, acts), r.track,
                                                r.path_table, c)
    assert np.abs(r.forces - f_ref).max() < 1e-10 * np.abs(f_ref).max()
    e = r.y_after[:, [0, 3]]
    assert np.abs(e - e_ref).max() < 1e-10 * np.abs(e_ref).max()
    w = np.stack([r.weights.real, -r.weights.imag], -1)
    assert np.abs(w - w_ref).max() < 1e-10 * np.abs(w_ref).max()


def test_secondary_path_table_matches_adaptive_and_the_discrete_plant(mb):
    """The interpolated table against adaptive.secondary_path (same closed form, exact at the
    grid) and the exact ZOH-discretised transfer function at random frequencies."""
    rng = np.random.default_rng(4)
    sensors, acts = ("P1", "P4"), ("f_ac1", "f_ac2")
    tab = path_table(mb, 40.0, 400.0, sensors, acts, FS)
    assert tab.max_interp_error <= SP_TABLE_RTOL
    ss = state_space(mb, "linear")
    disc = discretize(ss, FS, "zoh")
    scale = np.abs(tab.S).max()
    for f in rng.uniform(40, 400, 8):
        got = tab(f)
        z = np.exp(2j * np.pi * f / FS)
        X = np.linalg.solve(z * np.eye(ss.A.shape[0]) - disc.Phi, disc.G[0])
        for i, sen in enumerate(sensors):
            for j, act in enumerate(acts):
                ref = secondary_path(mb, act, sen, [f], FS)[0]
                # linear interpolation between grid points: within twice the midpoint check
                assert abs(got[i, j] - ref) <= 2 * SP_TABLE_RTOL * scale
                exact = ss.C[mb.outputs.index(sen)] @ X[:, mb.inputs.index(act)]
                # the hold factor neglects aliased images (~(f/fs)^3, see test_adaptive)
                assert abs(got[i, j] - exact) <= 3e-4 * scale


# --- constant speed: the zeroing force of Eq. 32 ---------------------------------------------
@pytest.mark.parametrize("rpm,phase_deg", [(3000, 0.0), (4500, 0.0), (3000, 60.0),
                                           (3000, -60.0), (2400, 60.0), (4500, -60.0)])
def test_constant_rpm_converges_to_the_zeroing_force(m5, rpm, phase_deg):
    """Weights -> Eq. 32's force (amplitude and phase); the residual at P1 over the last
    second -> that of the zeroing force applied in open loop (independent generated kernel).
    A +-60 deg mistuned estimate still converges (at cos 60 deg = half the rate)."""
    dur = 4.0
    exc = OrderExcitation(RpmProfile.constant(rpm, dur), (2.0,), (10.0,))
    r = run_runup(m5, exc, OrderFxLMS(secondary_path_phase_deg=phase_deg))
    assert r.divergence_cause is None
    zf = zeroing_force(m5, "P1", 2 * rpm / 60, 10.0, "f_ac1")
    z = complex(r.weights[0, 0])
    # convergence tolerance after 4 s: 1e-5 relative in amplitude, 1e-3 deg in phase, residual
    # within 1e-4 of the uncontrolled RMS (-80 dB).  Measured: <= 2e-6, <= 7e-5 deg and
    # <= 2e-5 (the slowest, +60 deg at 3000 rpm, is still converging); the zeroing force
    # itself leaves 1e-8..1e-7 (it zeroes the continuous-time response, the controller the
    # sampled one: they differ by the hold's aliased images).
    assert abs(z) == pytest.approx(zf.amplitude_n, rel=1e-5)
    assert math.degrees(abs(np.angle(z / zf.force))) < 1e-3
    sim = simulate(m5, {"W": r.excitation_force,
                        "f_ac1": (zf.force * np.exp(2j * r.theta)).real},
                   dur, FS, hold="zoh")
    last = r.timepts >= dur - 1.0
    before = np.sqrt(np.mean(r.y_before[last, 0] ** 2))
    after = np.sqrt(np.mean(r.y_after[last, 0] ** 2))
    zero = np.sqrt(np.mean(sim.y[last, 0] ** 2))
    assert abs(after - zero) < 1e-4 * before
    assert after < 1e-4 * before


def test_optimal_feedforward_is_eq32_at_constant_speed(m5):
    """`optimal` at constant speed: the per-rpm LS force (Eq. 32 for one actuator and one
    sensor) as feedforward cancels the order (only the start-up transient remains)."""
    exc = OrderExcitation(RpmProfile.constant(3000, 3.0), (2.0,), (10.0,))
    r = run_runup(m5, exc, OptimalControl())
    opt = order_optimum(m5, exc, ("P1",), ("f_ac1",), [3000.0])
    zf = zeroing_force(m5, "P1", 100.0, 10.0, "f_ac1")
    assert complex(opt.forces[0, 0, 0]) == pytest.approx(zf.force, rel=1e-12)
    assert r.attenuation_db(2.0) > 100


def test_order_optimum_is_least_squares_control(mb):
    """Vectorised per-rpm optimum against optimize.least_squares_control (3 sensors, 2
    actuators: a non-zero residual), order amplitudes on the rpm2 law."""
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 1.0), (2.0, 3.5), (8.0, 2.0), "rpm2",
                          3000.0)
    sensors, acts = ("P1", "P4", "P2"), ("f_ac1", "f_ac2")
    rpm = np.array([1300.0, 2750.0, 5100.0])
    opt = order_optimum(mb, exc, sensors, acts, rpm)
    amp = exc.order_amplitudes(rpm)
    for i, n in enumerate(rpm):
        for k, o in enumerate(exc.orders):
            ls = least_squares_control(mb, o * n / 60, sensors, force=float(amp[i, k]),
                                       actuators=acts)
            want = np.array([ls.forces[a] for a in acts])
            assert np.allclose(opt.forces[i, k], want, rtol=1e-9, atol=1e-12 * abs(want).max())
            J = float(np.sum(np.abs(opt.residual[i, k]) ** 2))
            assert J == pytest.approx(ls.objective_after, rel=1e-9)
            assert J > 1e-6 * ls.objective_before  # three sensors, two actuators: not zero


# --- the run-ups ----------------------------------------------------------------------
def test_runup_attenuates_order_2_at_p1(m5, runup):
    r = run_runup(m5, runup, OrderFxLMS())
    assert r.divergence_cause is None
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0  # measured 25.4 dB
    assert doc["positions"]["P1"]["rms_after_um"] < 0.1 * doc["positions"]["P1"]["rms_before_um"]
    # the controller's force per order follows the per-rpm least-squares force (after 1 s)
    idx = r.cut_index()
    late = r.timepts[idx] >= 2.0
    F = np.abs(r.force_amplitudes(2.0)[idx, 0])[late]
    F_ls = np.abs(r.optimum().forces[late, 0, 0])
    assert np.median(np.abs(F - F_ls) / F_ls) < 0.05


def test_runup_multichannel_both_active(mb, runup):
    """Two actuators x two sensors (P1, P4) on both-active."""
    r = run_runup(mb, runup, OrderFxLMS(), MIMO)
    assert r.divergence_cause is None
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0  # measured 24.6 dB
    for p in ("P1", "P4"):
        assert r.attenuation_db(2.0, positions=[p]) > 15.0


def test_narrowband_beats_broadband_on_two_orders(m5):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0, 4.0), (10.0, 2.0))
    nb = run_runup(m5, exc, "fxlms").to_dict()["orders"]
    bb = run_runup(m5, exc, BroadbandFxLMS).to_dict()["orders"]
    # measured: narrowband 25.4 / 29.4 dB, broadband (32 taps on W) 26.0 / 1.2 dB
    assert bb["2"]["attenuation_db"] > 15.0
    assert nb["4"]["attenuation_db"] > bb["4"]["attenuation_db"] + 15.0


def test_none_reports_zero_db(m5, runup):
    r = run_runup(m5, runup, NoControl())
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] == 0.0 and doc["actuator_force_max_n"] == 0.0
    assert np.array_equal(r.y_after, r.y_before)


# --- mistuned estimates and the divergence guard ---------------------------------------------
@pytest.mark.parametrize("phase_deg", [60.0, -60.0])
def test_runup_with_a_60_deg_mistuned_estimate_still_converges(m5, runup, phase_deg):
    r = run_runup(m5, runup, OrderFxLMS(secondary_path_phase_deg=phase_deg))
    assert r.divergence_cause is None
    assert r.to_dict()["orders"]["2"]["attenuation_db"] > 15.0  # measured 27.8 / 18.1 dB


@pytest.mark.parametrize("phase_deg,setup", [(100.0, "siso"), (-120.0, "siso"),
                                              (150.0, "mimo"), (-95.0, "mimo")])
def test_phase_error_beyond_90_deg_is_reported_as_the_cause(m5, mb, runup, phase_deg, setup):
    model, channels = (m5, None) if setup == "siso" else (mb, MIMO)
    r = run_runup(model, runup, OrderFxLMS(secondary_path_phase_deg=phase_deg), channels)
    assert r.diverged_at is not None
    msg = r.divergence_cause
    assert msg.startswith("secondary_path_phase_deg:") and "beyond +-90 deg" in msg
    assert f"phase error is {abs(phase_deg):.0f} deg" in msg
    assert not np.any(np.isnan(r.forces[:r.n_done]))  # never NaN: stopped at the limit
    with pytest.raises(am.ActivemountError, match="beyond"):
        r.to_dict()


def test_force_limit_and_step_size_causes(m5):
    exc = OrderExcitation(RpmProfile.constant(3000, 2.0), (2.0,), (10.0,))
    r = run_runup(m5, exc, OrderFxLMS(force_limit=5.0))
    assert r.divergence_cause.startswith("force_limit:") and "needs up to" in r.divergence_cause
    r = run_runup(m5, exc, OrderFxLMS(step_size=0.5))
    assert (r.divergence_cause.startswith("step_size:")
            and "lower `step_size`" in r.divergence_cause)


def test_cli_reports_the_cause_in_one_line(capsys):
    code = main(["runup", "--rpm", "1200:6000", "--duration", "3", "--sp-phase-deg", "120"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("activemount: error: --sp-phase-deg:")


# --- analysis consistency ---------------------------------------------------------------------
def test_force_per_order_matches_the_weights(m5):
    """The tracked DFT of the actuator force reads back the narrowband weights of each order
    (constant speed, converged)."""
    exc = OrderExcitation(RpmProfile.constant(3600, 3.0), (2.0, 4.0), (10.0, 3.0))
    r = run_runup(m5, exc, OrderFxLMS())
    th, W = r.weight_history
    for k, o in enumerate(exc.orders):
        A = r.force_amplitudes(o)[:, 0]
        i = np.nonzero(np.isfinite(A))[0][-1]
        assert A[i] == pytest.approx(complex(r.weights[0, k]), rel=1e-6)
        assert W[-1, 0, k] == pytest.approx(complex(r.weights[0, k]), rel=1e-6)


def test_the_default_error_sensor_is_the_topologys_first_linear_output(m5, capsys):
    """No ``error_sensor``: ``model.linear_outputs[0]`` (P1 on the paper's topologies, as
    before; the first linear position of any other), in the library and for ``runup``."""
    p3d = am.Model("powertrain-3d")
    assert RunSettings().sensors(m5) == ("P1",)
    first = p3d.linear_outputs[0]
    assert RunSettings().sensors(p3d) == (first,)
    import json

    docs = []
    for extra in ([], ["--error-sensor", first]):
        code = main(["runup", "-t", "powertrain-3d", "--rpm", "1500", "--duration", "1.2",
                     "--fs", "2000", "--algorithm", "optimal", "--json", *extra])
        assert code == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert docs[0] == docs[1] and docs[0]["orders"]["2"]["attenuation_db"] < -20
