"""activemount.adaptive.base: the registry (name -> class, a class accepted as it is) and
build_algorithm, the rules of ``activemount nlms`` in the library (one-line messages in API
terms, the CLI's flags in ``cli/flags.py``)."""

import numpy as np
import pytest

from activemount.adaptive import (
    ALGORITHMS,
    LMS,
    NLMS,
    AdaptiveAlgorithm,
    FxLMS,
    MultiFxLMS,
    MultiNLMS,
    OnlinePath,
    algorithm_class,
    build_algorithm,
    run_adaptive,
    step_size_for,
)
from activemount.adaptive.base import auto_algorithm
from activemount.cli.flags import to_flags
from activemount.errors import ActivemountError
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings

from .conftest import SINE


def test_registry_order_and_lookup():
    assert list(ALGORITHMS) == ["lms", "nlms", "multi-nlms", "fxlms", "multi-fxlms"]
    assert list(ALGORITHMS.values()) == [LMS, NLMS, MultiNLMS, FxLMS, MultiFxLMS]
    for name, cls in ALGORITHMS.items():
        assert algorithm_class(name) is cls and algorithm_class(cls) is cls
    with pytest.raises(ActivemountError, match=r"^algorithm: 'nlm' is not one of lms, nlms, "
                                               r"multi-nlms, fxlms, multi-fxlms \(did you mean"):
        algorithm_class("nlm")
    with pytest.raises(ActivemountError, match="^algorithm: <class 'int'> is not one of"):
        algorithm_class(int)


def test_auto_is_nlms_for_a_sine_and_multi_nlms_otherwise():
    assert auto_algorithm(signals.sine(10.0, 400.0)) == "nlms"
    assert auto_algorithm(signals.am(carrier_hz=400.0)) == "multi-nlms"
    assert auto_algorithm(signals.fm(carrier_hz=400.0)) == "multi-nlms"
    assert isinstance(build_algorithm("auto", signals.sine(10.0, 400.0)), NLMS)
    alg = build_algorithm("auto", signals.am(carrier_hz=400.0))
    assert type(alg) is MultiNLMS and alg.reference_frequencies(signals.am(carrier_hz=400.0)) == (
        380.0, 400.0, 420.0)


def test_options_of_other_algorithms_are_left_out_and_none_is_the_default():
    alg = build_algorithm("nlms", signals.sine(10.0, 400.0), step_size=None, length=3,
                          secondary_path_gain=1.5, update="normalized", regularization=0.1)
    assert alg == NLMS(length=3)
    fx = build_algorithm(FxLMS, signals.sine(10.0, 400.0), secondary_path_gain=1.5, length=None)
    assert fx == FxLMS(secondary_path_gain=1.5)
    with pytest.raises(ActivemountError, match="^stepsize: not a parameter of any adaptive "
                                               "algorithm"):
        build_algorithm("nlms", signals.sine(10.0, 400.0), stepsize=1.0)


@pytest.mark.parametrize("name,kw,message,printed", [
    ("nlms", {"update": "preconditioned"},
     "update: preconditioned needs `algorithm` fxlms or multi-fxlms with a model or measured "
     "`secondary_path`, not nlms",
     "--update: preconditioned needs --algorithm fxlms or multi-fxlms with a model or "
     "measured --secondary-path, not nlms"),
    ("fxlms", {"update": "preconditioned", "secondary_path": OnlinePath()},
     "update: preconditioned needs `algorithm` fxlms or multi-fxlms with a model or measured "
     "`secondary_path`, not online",
     "--update: preconditioned needs --algorithm fxlms or multi-fxlms with a model or "
     "measured --secondary-path, not online"),
    ("multi-nlms", {"secondary_path": OnlinePath()},
     "secondary_path: needs `algorithm` fxlms or multi-fxlms, not multi-nlms",
     "--secondary-path: needs --algorithm fxlms or multi-fxlms, not multi-nlms"),
])
def test_the_rules_of_nlms_in_api_terms(name, kw, message, printed):
    with pytest.raises(ActivemountError) as exc:
        build_algorithm(name, signals.sine(10.0, 400.0), **kw)
    assert str(exc.value) == message
    assert to_flags(message, "nlms") == printed


def test_the_online_rule_holds_on_the_class_too():
    with pytest.raises(ActivemountError, match="^update: preconditioned needs .* not online$"):
        FxLMS(update="preconditioned", secondary_path=OnlinePath())


def test_step_size_normalized_is_step_size_for_the_runs_references(m5):
    run = RunSettings(error_sensor="P1")
    for name, sig in (("nlms", signals.sine(10.0, 400.0)), ("multi-nlms", signals.am(carrier_hz=400.0)),
                      ("lms", signals.sine(10.0, 400.0)), ("fxlms", signals.sine(10.0, 400.0))):
        alg = build_algorithm(name, sig, model=m5, settings=run, step_size_normalized=0.003)
        want = step_size_for(name, 0.003, m5, run, alg.reference_frequencies(sig), alg.length)
        assert alg.step_size == want
    assert build_algorithm("fxlms", signals.sine(10.0, 400.0), model=m5,
                           step_size_normalized=0.003).step_size == 0.003
    with pytest.raises(ActivemountError, match="^step_size_normalized: give it or "
                                               "`step_size`, not both"):
        build_algorithm("nlms", signals.sine(10.0, 400.0), model=m5, step_size=1.0,
                        step_size_normalized=0.003)
    with pytest.raises(ActivemountError, match="^step_size_normalized: needs the `model`"):
        build_algorithm("nlms", signals.sine(10.0, 400.0), step_size_normalized=0.003)
    with pytest.raises(ActivemountError, match=r"^step_size_normalized: must be in \(0, 2\)"):
        step_size_for("nlms", 2.0, m5)


def test_path_gain_per_family():
    import numpy as np

    S = np.array([[[2.0, -4.0j]]])
    assert NLMS.path_gain(S, None, 2) == 4.0
    assert LMS.path_gain(S, None, 6) == 12.0  # |S| length / 2
    assert FxLMS.path_gain(S, None, 2) == 1.0
    assert FxLMS.path_gain(S, 2 * S, 2) == 0.5
    assert NLMS(step_size=10.0).normalized_step(S) == 40.0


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
