"""The validation module: every rule raises in API terms (argument names), never a CLI flag."""

import math

import numpy as np
import pytest

from activemount import validation as v
from activemount.errors import ActivemountError


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, "3", None, [1.0]])
def test_positive_refuses_and_names_the_argument(bad):
    with pytest.raises(ActivemountError) as exc:
        v.positive(bad, "freq_hz", "Hz")
    assert exc.value.arg == "freq_hz"
    assert str(exc.value).startswith("freq_hz: ")
    assert "--" not in str(exc.value)


def test_positive_finite_nonnegative_accept():
    assert v.positive(2, "x") == 2.0
    assert v.finite(-3.5, "x") == -3.5
    assert v.nonnegative(0, "x") == 0.0
    with pytest.raises(ActivemountError):
        v.nonnegative(-1e-300, "x")
    with pytest.raises(ActivemountError):
        v.finite(1e400, "x")


def test_fraction_integer_choice_range():
    assert v.fraction(0.25, "a") == 0.25
    for bad in (-0.1, 1.1, math.nan):
        with pytest.raises(ActivemountError):
            v.fraction(bad, "a")
    assert v.integer(4.0, "n", minimum=1) == 4
    for bad in (4.5, "x", True, 0):
        with pytest.raises(ActivemountError):
            v.integer(bad, "n", minimum=1)
    assert v.choice("zoh", "hold", ("zoh", "quadratic")) == "zoh"
    with pytest.raises(ActivemountError, match="did you mean 'quadratic'"):
        v.choice("quadratc", "hold", ("zoh", "quadratic"))
    with pytest.raises(ActivemountError, match="between 0 and 2"):
        v.in_range(3, "mu", 0, 2)


def test_frequency_grid():
    np.testing.assert_array_equal(v.frequency_grid([1, 2]), [1.0, 2.0])
    for bad in ([], [[1.0, 2.0]], [1.0, -2.0], [np.inf], "abc"):
        with pytest.raises(ActivemountError) as exc:
            v.frequency_grid(bad)
        assert exc.value.arg == "freq_hz"


def test_window():
    assert v.window(0.5, None, 2.0) == (0.5, 2.0)
    for a, b in ((1.0, 0.5), (-1.0, 1.0), (math.nan, 1.0)):
        with pytest.raises(ActivemountError) as exc:
            v.window(a, b, 2.0)
        assert exc.value.arg == "window"
    # a window past the end of the run: the run is too short (its duration is at fault)
    with pytest.raises(ActivemountError, match="make `duration` at least 3 s") as exc:
        v.window(0.0, 3.0, 2.0)
    assert exc.value.arg == "duration"


def test_parameter_value_rules():
    assert v.parameter_value("k", "stiffness", 0.0) == 0.0
    assert v.parameter_value("Jxy", "inertia_product", -2.0) == -2.0
    with pytest.raises(ActivemountError, match="mass must be > 0"):
        v.parameter_value("m_1", "mass", 0.0)
    with pytest.raises(ActivemountError, match="damping must be >= 0"):
        v.parameter_value("c", "damping", -1.0)
    with pytest.raises(ActivemountError, match="not finite"):
        v.parameter_value("l", "length", math.inf)


class _Kern:
    OUTPUT_IS_QUADRATIC = (False, True, False)


class _Model:
    topology = "toy"
    outputs = ("A", "Bq", "C")
    actuators = ("f1", "f2")
    kernels = _Kern()


def test_positions_and_actuators():
    m = _Model()
    assert v.positions(m, "A,C") == ("A", "C")
    assert v.positions(m, ["A"], linear=True) == ("A",)
    with pytest.raises(ActivemountError, match="did you mean 'A'"):
        v.positions(m, "a")
    with pytest.raises(ActivemountError, match="quadratic"):
        v.position(m, "Bq", linear=True)
    with pytest.raises(ActivemountError, match="twice"):
        v.positions(m, "A,A")
    with pytest.raises(ActivemountError, match="at least one"):
        v.positions(m, "")
    assert v.actuators(m, "f1,f2") == ("f1", "f2")
    with pytest.raises(ActivemountError) as exc:
        v.actuator(m, "f3")
    assert exc.value.arg == "actuator"


def test_error_snippets_are_bounded_and_printable():
    with pytest.raises(ActivemountError) as exc:
        v.number("x" * 1000 + "\x1b[2J", "force_n")
    assert len(str(exc.value)) < 120
    assert "\x1b" not in str(exc.value)


def test_snippet_is_the_one_bounded_printable_quotation():
    assert v.snippet("P9") == "'P9'" and v.snippet(1.5) == "1.5"
    assert v.snippet("a\x1b[2Jb") == r"'a\x1b[2Jb'"  # escaped: nothing reaches the terminal
    s = v.snippet("x" * 1000, 24)
    assert len(s) == 24 and s.endswith("...") and s.startswith("'xxx")
    bad = type("Bad", (), {"__repr__": lambda self: "a\u2028b"})()  # a repr that does not print
    assert v.snippet(bad) == "a?b"


def test_step_count_overflow():
    from activemount.validation import MAX_STEPS, check_steps

    assert check_steps(4.05, 15000.0) == 60751 and check_steps(MAX_STEPS - 1, 1.0) == MAX_STEPS
    for d, fs in ((MAX_STEPS, 1.0), (1e304, 1e10)):
        with pytest.raises(ActivemountError, match="^fs/duration: .* exceed"):
            check_steps(d, fs)
