"""Parameter kinds, their SI units, and values with units read as SI numbers.

What the topology format (:mod:`derivation.topology`) and the runtime
(:mod:`activemount.params`) share, in one dependency-free module: the standard library only,
pint imported when a unit string is read, never SymPy.  Errors are one-line
:class:`QuantityError` messages ``"<field>: <what is wrong>; <the fix>"``; the runtime raises
them as its own error type with the same message.
"""

from __future__ import annotations

import math
import re

#: SI unit of each parameter kind (what every value is converted to).
KIND_UNITS = {
    "mass": "kg",
    "inertia": "kg*m**2",
    "inertia_product": "kg*m**2",
    "stiffness": "N/m",
    "damping": "N*s/m",
    "coupling_stiffness": "N/m",
    "coupling_damping": "N*s/m",
    "length": "m",
    "force": "N",
    "moment": "N*m",
    "frequency": "Hz",
    "angle": "rad",
    "voltage": "V",
    "capacitance": "F",
    "force_per_voltage": "N/V",
    "loss_factor": "dimensionless",
    "fractional_order": "dimensionless",
    "fractional_damping": "N*s**alpha/m",
    "area": "m**2",
    "compliance": "m**5/N",
}
#: kinds whose unit pint cannot express (an exponent that is a parameter): plain SI numbers
NUMBER_ONLY_KINDS = ("fractional_damping",)
#: Parameter kinds and the rule each obeys (``positive``: > 0, ``nonneg``: >= 0, ``any``).
KIND_RULES = {
    "mass": "positive",
    "inertia": "positive",
    "length": "any",
    "stiffness": "nonneg",
    "damping": "nonneg",
    "coupling_stiffness": "any",
    "coupling_damping": "any",
    "inertia_product": "any",
    "force": "any",
    "moment": "any",
    "frequency": "positive",
    "angle": "any",
    "dimensionless": "any",
    "voltage": "any",
    "capacitance": "positive",
    "force_per_voltage": "positive",
    "loss_factor": "nonneg",
    "fractional_order": "open_unit",
    "fractional_damping": "nonneg",
    "area": "positive",
    "compliance": "positive",
}
#: longest unit string read (a value with units is a few dozen characters)
MAX_QUANTITY_CHARS = 200
#: an integer literal not part of a float or a name (``10`` in ``10**3 kg``, not in ``1e10``
#: nor the exponent of ``3e-3``)
_INTEGER = re.compile(r"(?<![\w.])(?<![eE][+-])(\d+)(?![\w.])")
_REGISTRY = None


class QuantityError(ValueError):
    """A parameter value that cannot be read or is physically impossible.

    Parameters
    ----------
    field : str
        What the value is (a parameter name, a file field): the message starts with it.
    reason : str
        What is wrong and the fix.
    """

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def snippet(value, limit: int = 60) -> str:
    """A bounded, printable quotation of untrusted input for an error message.

    Parameters
    ----------
    value : object
        The input quoted: its ``repr`` (a string quoted, its control characters escaped),
        any character that still does not print as ``?``.
    limit : int
        Most characters returned; a longer quotation is cut and ends ``...``.

    Returns
    -------
    str
    """
    text = repr(value)
    text = "".join(ch if ch.isprintable() else "?" for ch in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def unit_registry():
    """The one pint ``UnitRegistry`` of the process, created (and pint imported) on first use.

    Returns
    -------
    pint.UnitRegistry
    """
    global _REGISTRY
    if _REGISTRY is None:
        import pint  # imported lazily: plain numbers never pay for it

        _REGISTRY = pint.UnitRegistry()
    return _REGISTRY


def to_si(value, kind: str, field: str) -> float:
    """Convert a number (already SI) or a unit string such as ``"5.46 kN/mm"`` to SI.

    Parameters
    ----------
    value : int, float or str
        A number in the kind's SI unit, or a value with units.
    kind : str
        A key of :data:`KIND_UNITS`.
    field : str
        What the value is, for the error message.

    Returns
    -------
    float
        The value in ``KIND_UNITS[kind]``.

    Raises
    ------
    QuantityError
        Non-numeric, non-finite, or of the wrong dimension; the message names ``field``.
    """
    unit = KIND_UNITS[kind]
    if isinstance(value, bool):
        raise QuantityError(field, f"expected a number or a value with units, got "
                                   f"{snippet(value)}")
    if isinstance(value, int | float):
        out = float(value)
    elif isinstance(value, str):
        text = value.strip()
        try:
            out = float(text)
        except ValueError:
            if kind in NUMBER_ONLY_KINDS:
                raise QuantityError(field, f"a {kind} takes a plain number in SI ({unit}), "
                                           f"got {snippet(text)}") from None
            out = _parse_quantity(text, unit, kind, field)
    else:
        raise QuantityError(field, f"expected a number or a string such as '1.5 {unit}', got "
                                   f"{snippet(value)}")
    if not math.isfinite(out):
        raise QuantityError(field, f"value {snippet(value)} is not finite; give a finite number")
    return out


def _parse_quantity(text: str, unit: str, kind: str, field: str) -> float:
    """``text`` (a value with units) in ``unit``, read by pint."""
    import pint

    if len(text) > MAX_QUANTITY_CHARS:
        raise QuantityError(field, f"{len(text):,} characters are not a value with units; "
                                   f"give a number in {unit} or e.g. '1.5 {unit}'")
    ureg = unit_registry()
    try:
        # integer literals as floats: pint evaluates powers, and 10**10**10 in Python integers
        # would run for hours; in floats it overflows at once (and is refused below)
        q = ureg.Quantity(_INTEGER.sub(r"\1.0", text))
    except OverflowError:
        raise QuantityError(field, f"{snippet(text)} is out of range; give a finite value") \
            from None
    except Exception:  # pint's parser raises many types (TokenError, AssertionError, ...)
        raise QuantityError(field, f"cannot read {snippet(text)}; give a number in {unit} or a "
                                   f"value with units, e.g. '1.5 {unit}'") from None
    try:
        if not isinstance(q, pint.Quantity):
            return float(q)
        return float(q.to(unit).magnitude)
    except pint.errors.DimensionalityError:
        raise QuantityError(field, f"{snippet(text)} is not a {kind}; give it in {unit} or a "
                                   f"compatible unit") from None
    except (OverflowError, TypeError, ValueError):
        raise QuantityError(field, f"{snippet(text)} is out of range; give a finite value") \
            from None


def validate(name: str, kind: str, value: float, field: str | None = None) -> float:
    """Check the physical range of a parameter value by its kind (:data:`KIND_RULES`).

    Masses, inertias, frequencies, areas and compliances are > 0, stiffnesses, dampings and
    loss factors >= 0, fractional orders in (0, 1), coupling terms,
    products of inertia, lengths, forces and angles of either sign; every value finite.

    Parameters
    ----------
    name : str
        The parameter.
    kind : str
        A key of :data:`KIND_RULES`.
    value : float
        The value in SI.
    field : str, optional
        What the message names (default ``name``).

    Returns
    -------
    float
        ``value``.

    Raises
    ------
    QuantityError
        An unknown kind, a value that is not finite or out of the kind's range.
    """
    field = field or name
    rule = KIND_RULES.get(kind)
    if rule is None:
        raise QuantityError(field, f"unknown parameter kind {kind!r}; use one of "
                                   f"{', '.join(KIND_RULES)}")
    if not math.isfinite(value):
        raise QuantityError(field, f"value {value!r} is not finite; give a finite number")
    if rule == "positive" and not value > 0:
        raise QuantityError(field, f"{kind} must be > 0, got {value:g}; give a positive value")
    if rule == "nonneg" and value < 0:
        raise QuantityError(field, f"{kind} must be >= 0, got {value:g}; give a value >= 0")
    if rule == "open_unit" and not 0 < value < 1:
        raise QuantityError(field, f"{kind} must lie in (0, 1), got {value:g}; give a value "
                                   f"strictly between 0 and 1")
    return value
