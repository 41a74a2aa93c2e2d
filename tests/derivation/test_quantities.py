"""derivation.quantities: parameter kinds and SI units shared by topology files and the
runtime; unit strings read per kind, refusals in one line, no SymPy on import."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from activemount import params
from activemount.errors import ActivemountError
from derivation import quantities
from derivation.quantities import (
    KIND_RULES,
    KIND_UNITS,
    MAX_QUANTITY_CHARS,
    QuantityError,
    to_si,
    validate,
)
from derivation.topology import KINDS


@pytest.mark.parametrize("kind,text,si", [
    ("mass", "1500 g", 1.5),
    ("inertia", "33.402 g*m**2", 33.402e-3),
    ("inertia_product", "-2 g*m**2", -2e-3),
    ("stiffness", "5.46 kN/mm", 5.46e6),
    ("damping", "22 N*s/m", 22.0),
    ("coupling_stiffness", "-0.5 kN/mm", -0.5e6),
    ("coupling_damping", "0.05 kN*s/m", 50.0),
    ("length", "50 mm", 0.05),
    ("force", "0.01 kN", 10.0),
    ("frequency", "1.5 kHz", 1500.0),
    ("angle", "30 deg", math.pi / 6),
])
def test_a_unit_string_of_every_kind_in_si(kind, text, si):
    assert to_si(text, kind, "x") == pytest.approx(si, rel=1e-12)
    assert to_si(f"  {text}  ", kind, "x") == pytest.approx(si, rel=1e-12)


def test_every_kind_has_an_si_unit_and_a_rule():
    assert set(KIND_UNITS) <= set(KIND_RULES)
    assert set(KINDS) <= set(KIND_UNITS)  # every kind a topology file may declare


@pytest.mark.parametrize("value,si", [(3, 3.0), (2.5, 2.5), ("2.5", 2.5), (" 1e3 ", 1000.0),
                                      ("10**3 kg", 1000.0)])
def test_numbers_are_si(value, si):
    assert to_si(value, "mass", "m") == si


@pytest.mark.parametrize("value,kind,needle", [
    (True, "mass", "expected a number or a value with units"),
    (None, "mass", "expected a number or a string such as '1.5 kg'"),
    ([1.0], "length", "expected a number or a string such as '1.5 m'"),
    ("inf", "length", "is not finite; give a finite number"),
    (math.nan, "mass", "is not finite"),
    ("3 parsecs", "mass", "is not a mass; give it in kg or a compatible unit"),
    ("5 kg", "stiffness", "is not a stiffness"),
    ("12 bogons", "mass", "cannot read '12 bogons'; give a number in kg"),
    ("10**10**10 kg", "mass", "is out of range; give a finite value"),
    ("1" * (MAX_QUANTITY_CHARS + 1) + " kg", "mass", "characters are not a value with units"),
])
def test_refusals_are_one_line_naming_the_field(value, kind, needle):
    with pytest.raises(QuantityError) as exc:
        to_si(value, kind, "parameters.m_1.default")
    msg = str(exc.value)
    assert needle in msg and msg.startswith("parameters.m_1.default: ") and "\n" not in msg
    assert exc.value.field == "parameters.m_1.default"
    assert msg == f"{exc.value.field}: {exc.value.reason}"
    assert isinstance(exc.value, ValueError)


def test_a_long_refused_text_is_quoted_bounded():
    with pytest.raises(QuantityError) as exc:
        to_si("x" * 150 + "\n kg", "mass", "m")
    assert len(str(exc.value)) < 200 and "\n" not in str(exc.value)


@pytest.mark.parametrize("kind,value,ok", [
    ("mass", 1.0, True), ("mass", 0.0, False), ("inertia", -1.0, False),
    ("frequency", 0.0, False), ("stiffness", 0.0, True), ("stiffness", -1.0, False),
    ("damping", -0.1, False), ("coupling_stiffness", -5.0, True), ("coupling_damping", -5.0, True),
    ("inertia_product", -2.0, True), ("length", -0.2, True), ("angle", -3.0, True),
    ("length", math.inf, False),
])
def test_validate_by_kind(kind, value, ok):
    if ok:
        assert validate("p", kind, value) == value
    else:
        with pytest.raises(QuantityError, match=r"^p: "):
            validate("p", kind, value)


def test_validate_names_the_field_and_refuses_an_unknown_kind():
    with pytest.raises(QuantityError, match=r"^file\.toml m_1: mass must be > 0, got 0; give a "
                                            r"positive value$"):
        validate("m_1", "mass", 0.0, "file.toml m_1")
    with pytest.raises(QuantityError, match="unknown parameter kind 'volume'; use one of mass"):
        validate("v", "volume", 1.0)


@pytest.mark.parametrize("value,kind", [("3 parsecs", "mass"), ("inf", "length"), (True, "mass")])
def test_the_runtime_raises_the_same_message_as_its_own_error(value, kind):
    with pytest.raises(QuantityError) as ours:
        quantities.to_si(value, kind, "--set m_1")
    with pytest.raises(ActivemountError) as runtime:
        params.to_si(value, kind, "--set m_1")
    assert str(runtime.value) == str(ours.value)
    with pytest.raises(ActivemountError, match=r"^k_1: stiffness must be >= 0"):
        params.validate("k_1", "stiffness", -1.0)


def test_one_unit_registry():
    assert quantities.unit_registry() is quantities.unit_registry()
    assert params.unit_registry is quantities.unit_registry


def _modules_after(code: str) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", f"import sys\n{code}\n"
                           "print(' '.join(sorted(sys.modules)))"],
                          capture_output=True, text=True, timeout=120, check=True)
    return {m.split(".")[0] for m in proc.stdout.split()}


def test_importing_quantities_imports_no_sympy():
    """The runtime imports this module at start-up: no SymPy, Jinja2, pint or runtime."""
    loaded = _modules_after("import derivation.quantities")
    assert not loaded & {"sympy", "jinja2", "pint", "numpy", "activemount"}, loaded
    # a unit string imports pint (which may import dask, and dask jinja2: not ours), no SymPy
    loaded = _modules_after("from derivation.quantities import to_si\n"
                            "assert to_si('5 kN/mm', 'stiffness', 'k') == 5e6")
    assert "pint" in loaded and "sympy" not in loaded and "activemount" not in loaded


def test_negative_exponent_in_a_value_with_units_is_kept():
    """'3e-3 m' is 3 mm: the integer-literal rewrite (which guards pint's powers) must not
    take the exponent's digits (it read such values as 0)."""
    assert to_si("3e-3 m", "length", "x") == pytest.approx(3e-3, rel=1e-15)
    assert to_si("2.5e+3 mm", "length", "x") == pytest.approx(2.5, rel=1e-15)
    assert to_si("3e-11 m**5/N", "compliance", "C1") == pytest.approx(3e-11, rel=1e-15)
    assert to_si("10**3 kg", "mass", "m") == pytest.approx(1e3, rel=1e-15)


def test_element_model_kinds():
    assert validate("a", "fractional_order", 0.5) == 0.5
    for bad in (0.0, 1.0, -0.2):
        with pytest.raises(QuantityError, match="0, 1"):
            validate("a", "fractional_order", bad)
    with pytest.raises(QuantityError, match=">= 0"):
        validate("eta", "loss_factor", -0.1)
    with pytest.raises(QuantityError, match="> 0"):
        validate("C1", "compliance", 0.0)
    with pytest.raises(QuantityError, match="plain number"):
        to_si("5 N*s/m", "fractional_damping", "c")
