"""activemount.orders.control: the order controllers, a registry of classes (a class is
accepted as it is), each validating the same parameters on construction."""

import math

import numpy as np
import pytest

import activemount as am
from activemount.control.zeroing import zeroing_force
from activemount.errors import ActivemountError
from activemount.orders import (
    ALGORITHMS,
    BroadbandFxLMS,
    NoControl,
    OptimalControl,
    OrderController,
    OrderExcitation,
    OrderFxLMS,
    RpmProfile,
    controller_class,
    run_runup,
)
from activemount.orders.steady import order_optimum
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import simulate


def test_registry_maps_names_to_classes():
    assert list(ALGORITHMS) == ["fxlms", "broadband", "none", "optimal"]
    assert list(ALGORITHMS.values()) == [OrderFxLMS, BroadbandFxLMS, NoControl, OptimalControl]
    for name, cls in ALGORITHMS.items():
        assert issubclass(cls, OrderController) and cls.name == name
        assert controller_class(name) is cls and controller_class(cls) is cls
    with pytest.raises(ActivemountError, match="^algorithm: 'fxlm' is not one of fxlms, "
                                               "broadband, none, optimal"):
        controller_class("fxlm")


def test_defaults_and_validation():
    assert OrderFxLMS().step_size == 0.001 and BroadbandFxLMS().step_size == 0.002
    assert NoControl().step_size == 0.0 and OptimalControl().step_size == 0.0
    assert OrderFxLMS(step_size=3e-3).step_size == 3e-3
    assert OrderFxLMS().details() == ["mu 0.001", "auto update"]  # resolved by the run
    assert BroadbandFxLMS().details() == ["mu 0.002"] and OptimalControl().details() == []
    assert OrderFxLMS().parameters() == {
        "step_size": 0.001, "leakage": 1.0, "offset": 0.0, "taps": 32,
        "secondary_path_gain": 1.0, "secondary_path_phase_deg": 0.0, "force_limit": 200.0,
        "update": "auto", "regularization": 0.01}
    for kw, needle in (({"step_size": 0.0}, "^step_size:"), ({"leakage": 0.0}, "^leakage:"),
                       ({"taps": 0}, "^taps:"), ({"update": "newton"}, "^update: 'newton'"),
                       ({"force_limit": -1.0}, "^force_limit:"),
                       ({"secondary_path_gain": 0.0}, "^secondary_path_gain:"),
                       ({"regularization": -1.0}, "^regularization:")):
        with pytest.raises(ActivemountError, match=needle):
            BroadbandFxLMS(**kw)


def test_estimate_is_the_mistuned_path_or_the_preconditioner():
    S = np.array([[1.0 + 1.0j, 0.5], [0.2j, 2.0]])
    np.testing.assert_allclose(OrderFxLMS(secondary_path_phase_deg=90.0,
                                          update="normalized").estimate(S), 1j * S)
    Q = OrderFxLMS(update="preconditioned", regularization=0.0).estimate(S)
    np.testing.assert_allclose(Q.conj().T @ S, np.eye(2), atol=1e-12)


def test_run_runup_takes_a_name_a_class_or_an_instance():
    m = am.Model("paper-5dof")
    exc = OrderExcitation(RpmProfile.constant(3000, 1.2), (2.0,), (10.0,))
    run = RunSettings(fs=4000.0)
    docs = [run_runup(m, exc, c, run, skip_s=0.2).to_dict()
            for c in ("optimal", OptimalControl, OptimalControl())]
    assert docs[0] == docs[1] == docs[2] and docs[0]["orders"]["2"]["attenuation_db"] > 20
    r = run_runup(m, exc, "none", run, skip_s=0.2)
    assert r.algorithm == "none" and r.force_limit == 200.0
    assert r.settings_dict()["error_sensor"] == ["P1"]
    with pytest.raises(ActivemountError, match="^controller: expected an order controller"):
        run_runup(m, exc, 3, run)
    with pytest.raises(ActivemountError, match=r"^switch_on: must be in \[0, duration\)"):
        run_runup(m, exc, "none", RunSettings(fs=4000.0, switch_on=2.0))


FS = 15000.0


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
