"""activemount.orders.control: the order controllers, a registry of classes (a class is
accepted as it is), each validating the same parameters on construction."""

import numpy as np
import pytest

import activemount as am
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
from activemount.timedomain.settings import RunSettings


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
    assert OrderFxLMS().details() == ["mu 0.001", "normalized update"]
    assert BroadbandFxLMS().details() == ["mu 0.002"] and OptimalControl().details() == []
    assert OrderFxLMS().parameters() == {
        "step_size": 0.001, "leakage": 1.0, "offset": 0.0, "taps": 32,
        "secondary_path_gain": 1.0, "secondary_path_phase_deg": 0.0, "force_limit": 200.0,
        "update": "normalized", "regularization": 0.01}
    for kw, needle in (({"step_size": 0.0}, "^step_size:"), ({"leakage": 0.0}, "^leakage:"),
                       ({"taps": 0}, "^taps:"), ({"update": "newton"}, "^update: 'newton'"),
                       ({"force_limit": -1.0}, "^force_limit:"),
                       ({"secondary_path_gain": 0.0}, "^secondary_path_gain:"),
                       ({"regularization": -1.0}, "^regularization:")):
        with pytest.raises(ActivemountError, match=needle):
            BroadbandFxLMS(**kw)


def test_estimate_is_the_mistuned_path_or_the_preconditioner():
    S = np.array([[1.0 + 1.0j, 0.5], [0.2j, 2.0]])
    np.testing.assert_allclose(OrderFxLMS(secondary_path_phase_deg=90.0).estimate(S), 1j * S)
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
