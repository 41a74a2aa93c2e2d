"""Model parameters: defaults, unit strings via pint, files and overrides, validation."""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .errors import ActivemountError
from .validation import (  # noqa: F401  (suggest: re-exported)
    first_line,
    parameter_value,
    snippet,
    suggest,
)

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
    "frequency": "Hz",
    "angle": "rad",
}
#: Display units for reports (the paper's).
DISPLAY_UNITS = {
    "mass": "kg",
    "inertia": "g*m**2",
    "stiffness": "kN/mm",
    "damping": "N*s/m",
    "coupling_stiffness": "kN/mm",
    "coupling_damping": "N*s/m",
    "length": "mm",
}
_UREG = None
#: longest unit string read (a value with units is a few dozen characters)
MAX_QUANTITY_CHARS = 200
#: an integer literal not part of a float or a name (``10`` in ``10**3 kg``, not in ``1e10``)
_INTEGER = re.compile(r"(?<![\w.])(\d+)(?![\w.])")


def _ureg():
    global _UREG
    if _UREG is None:
        import pint  # imported lazily: plain numbers never pay for it

        _UREG = pint.UnitRegistry()
    return _UREG


def to_si(value, kind: str, field: str) -> float:
    """Convert a number (already SI) or a unit string such as ``"5.46 kN/mm"`` to SI.

    Raises
    ------
    ActivemountError
        Non-numeric, non-finite, or of the wrong dimension; the message names ``field``.
    """
    unit = KIND_UNITS[kind]
    if isinstance(value, bool):
        raise ActivemountError(f"{field}: expected a number or a value with units, got "
                               f"{snippet(value)}")
    if isinstance(value, int | float):
        out = float(value)
    elif isinstance(value, str):
        text = value.strip()
        try:
            out = float(text)
        except ValueError:
            out = _parse_quantity(text, unit, kind, field)
    else:
        raise ActivemountError(f"{field}: expected a number or a string such as '1.5 {unit}', "
                               f"got {snippet(value)}")
    if not math.isfinite(out):
        raise ActivemountError(f"{field}: value {snippet(value)} is not finite; give a finite "
                               f"number")
    return out


def _parse_quantity(text: str, unit: str, kind: str, field: str) -> float:
    import pint

    if len(text) > MAX_QUANTITY_CHARS:
        raise ActivemountError(f"{field}: {len(text):,} characters are not a value with units; "
                               f"give a number in {unit} or e.g. '1.5 {unit}'")
    ureg = _ureg()
    try:
        # integer literals as floats: pint evaluates powers, and 10**10**10 in Python integers
        # would run for hours; in floats it overflows at once (and is refused below)
        q = ureg.Quantity(_INTEGER.sub(r"\1.0", text))
    except OverflowError:
        raise ActivemountError(f"{field}: {snippet(text)} is out of range; give a finite value") \
            from None
    except Exception:  # pint's parser raises many types (TokenError, AssertionError, ...)
        raise ActivemountError(
            f"{field}: cannot read {snippet(text)}; give a number in {unit} or a value with units, "
            f"e.g. '1.5 {unit}'"
        ) from None
    try:
        if not isinstance(q, pint.Quantity):
            return float(q)
        return float(q.to(unit).magnitude)
    except pint.errors.DimensionalityError:
        raise ActivemountError(
            f"{field}: {snippet(text)} is not a {kind}; give it in {unit} or a compatible unit"
        ) from None
    except (OverflowError, TypeError, ValueError):
        raise ActivemountError(f"{field}: {snippet(text)} is out of range; give a finite value") \
            from None


def validate(name: str, kind: str, value: float, field: str | None = None) -> None:
    """Physical range of a parameter by its kind: masses and inertias > 0, stiffness and
    damping >= 0, z-x coupling terms of either sign (:func:`activemount.validation.
    parameter_value`, the one rule); the message names ``field`` (default ``name``)."""
    parameter_value(name, kind, value, field)


class Parameters(Mapping):
    """An ordered, validated set of model parameters in SI units.

    Behaves as a read-only mapping ``name -> float``; :meth:`array` gives the vector the
    generated kernels take.

    Parameters
    ----------
    names, kinds : sequence of str
        Parameter symbols (the paper's, e.g. ``k_m1z``) and their kinds (see KIND_UNITS).
    values : mapping
        SI value of every name.
    """

    def __init__(self, names, kinds, values: Mapping[str, float]):
        self.names = tuple(names)
        self.kinds = dict(zip(self.names, kinds, strict=True))
        missing = [n for n in self.names if n not in values]
        if missing:
            raise ActivemountError(f"parameters: no value for {', '.join(missing)}; give it in "
                                   f"`overrides` NAME=VALUE or in the parameter file")
        self._values = {n: float(values[n]) for n in self.names}
        for n in self.names:
            validate(n, self.kinds[n], self._values[n])

    def __getitem__(self, key):
        return self._values[key]

    def __iter__(self):
        return iter(self.names)

    def __len__(self):
        return len(self.names)

    def __repr__(self):
        body = ", ".join(f"{n}={v:g}" for n, v in self._values.items())
        return f"Parameters({body})"

    def array(self) -> np.ndarray:
        """Values as a float64 vector in the kernels' order."""
        return np.array([self._values[n] for n in self.names], dtype=np.float64)

    def unit(self, name: str) -> str:
        return KIND_UNITS[self.kinds[name]]

    def replace(self, overrides: Mapping | None = None, source: str | None = None,
                **kw) -> Parameters:
        """A copy with some values replaced; values may be SI numbers or unit strings.

        Errors name the parameter (``"k_m1z: stiffness must be >= 0 ..."``), after ``source``
        when given (where the values come from, e.g. a file name).
        """
        new = dict(self._values)
        for name, value in {**(overrides or {}), **kw}.items():
            field = f"{source} {name}" if source else name
            if name not in self.kinds:
                raise ActivemountError(
                    f"{source or 'overrides'}: unknown parameter {snippet(name)}"
                    f"{suggest(name, self.names)}; `Model.params.names` lists them"
                )
            new[name] = to_si(value, self.kinds[name], field)
            validate(name, self.kinds[name], new[name], field)
        return Parameters(self.names, [self.kinds[n] for n in self.names], new)

    def with_file(self, parameter_file: str | Path) -> Parameters:
        """A copy updated from a TOML file of ``name = value`` lines (a ``[parameters]`` table
        is also accepted)."""
        return self.replace(read_parameter_file(parameter_file), source=str(parameter_file))


def read_parameter_file(parameter_file: str | Path) -> dict:
    """Raw ``name -> value`` pairs of a TOML parameter file."""
    path = Path(parameter_file)
    if path.is_dir():
        raise ActivemountError(f"parameter_file: {str(path)!r} is a directory; give a TOML "
                               f"file")
    if not path.is_file():
        raise ActivemountError(f"parameter_file: file {str(path)!r} does not exist; give an "
                               f"existing TOML file")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        msg = first_line(exc)
        raise ActivemountError(f"{path}: not valid TOML ({msg}); write name = value lines") \
            from None
    if "parameters" in raw and isinstance(raw["parameters"], dict):
        raw = raw["parameters"]
    for key, value in raw.items():
        if isinstance(value, dict | list):
            raise ActivemountError(f"{path}: {snippet(key)} must be a number or a string with "
                                   f"units")
    return raw


def default_parameters(kernels) -> Parameters:
    """The default parameters of a topology, in SI: the one place defaults come from.

    ``kernels`` is a generated module (or any object with ``PARAM_NAMES``, ``PARAM_KINDS``
    and ``PARAM_DEFAULTS``: SI values aligned with ``PARAM_NAMES``, nan = no default).

    Raises
    ------
    ActivemountError
        A parameter without a default (one line, naming it).
    """
    names, kinds = tuple(kernels.PARAM_NAMES), tuple(kernels.PARAM_KINDS)
    values = {name: float(value) for name, value in zip(names, kernels.PARAM_DEFAULTS, strict=True)
              if not math.isnan(value)}
    where = f"topology {getattr(kernels, 'TOPOLOGY', '')}".rstrip()
    for name in names:
        if name not in values:
            raise ActivemountError(f"parameters: {where} has no default for {name!r}; "
                                   f"give one with `overrides` {name}=VALUE")
    return Parameters(names, kinds, values)
