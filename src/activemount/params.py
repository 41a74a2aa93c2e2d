"""Model parameters: defaults, unit strings via pint, files and overrides, validation."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from derivation import quantities
from derivation.quantities import KIND_UNITS, QuantityError, unit_registry  # noqa: F401

from .errors import ActivemountError
from .validation import (  # noqa: F401  (suggest: re-exported)
    fail,
    first_line,
    parameter_value,
    snippet,
    suggest,
)

#: Display units for reports (the paper's).
DISPLAY_UNITS = {
    "mass": "kg",
    "inertia": "g*m**2",
    "stiffness": "kN/mm",
    "damping": "N*s/m",
    "coupling_stiffness": "kN/mm",
    "coupling_damping": "N*s/m",
    "length": "mm",
    "angle": "deg",
}


def to_si(value, kind: str, field: str) -> float:
    """Convert a number (already SI) or a unit string such as ``"5.46 kN/mm"`` to SI
    (:func:`derivation.quantities.to_si`).

    Parameters
    ----------
    value : int, float or str
        A number in the kind's SI unit (:data:`KIND_UNITS`), or a value with units.
    kind : str
        The parameter kind.
    field : str
        What the value is, for the error message.

    Returns
    -------
    float

    Raises
    ------
    ActivemountError
        Non-numeric, non-finite, or of the wrong dimension; the message names ``field``.
    """
    try:
        return quantities.to_si(value, kind, field)
    except QuantityError as exc:
        raise fail(exc.field, exc.reason) from None


def validate(name: str, kind: str, value: float, field: str | None = None) -> None:
    """Physical range of a parameter by its kind: masses and inertias > 0, stiffness and
    damping >= 0, z-x coupling terms of either sign (:func:`activemount.validation.
    parameter_value`, the one rule); the message names ``field`` (default ``name``).

    Parameters
    ----------
    name : str
        The parameter symbol.
    kind : str
        Its kind (a key of :data:`KIND_UNITS`).
    value : float
        Its SI value.
    field : str or None
        What the error message names (default ``name``).

    Raises
    ------
    ActivemountError
        The value is outside its kind's physical range.
    """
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

    Raises
    ------
    ActivemountError
        A name without a value, or a value outside its kind's physical range.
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
        """The SI unit of a parameter, by its kind (e.g. ``"N/m"`` for a stiffness).

        Parameters
        ----------
        name : str
            A parameter symbol of :attr:`names`.

        Returns
        -------
        str
            The unit string of :data:`KIND_UNITS`.
        """
        return KIND_UNITS[self.kinds[name]]

    def replace(self, overrides: Mapping | None = None, source: str | None = None,
                **kw) -> Parameters:
        """A copy with some values replaced; values may be SI numbers or unit strings.

        Errors name the parameter (``"k_m1z: stiffness must be >= 0 ..."``), after ``source``
        when given (where the values come from, e.g. a file name).

        Parameters
        ----------
        overrides : mapping or None
            Parameter symbol -> new value: a number in the kind's SI unit or a string with
            units such as ``"5.46 kN/mm"``.
        source : str or None
            Where the values come from (e.g. a file name), put before the parameter name in
            every error message.
        **kw
            More ``name=value`` overrides; they win over ``overrides``.

        Returns
        -------
        Parameters
            A new set; this one is unchanged.

        Raises
        ------
        ActivemountError
            An unknown name (the closest one suggested), a value that is not a number or of
            the wrong dimension, or outside the kind's physical range.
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
        is also accepted).

        Parameters
        ----------
        parameter_file : str or Path
            The TOML file; values are SI numbers or strings with units, as in :meth:`replace`.

        Returns
        -------
        Parameters

        Raises
        ------
        ActivemountError
            The file is missing, a directory or not valid TOML, a value is a table or a
            list, or a value is refused as in :meth:`replace` (the message names the file).
        """
        return self.replace(read_parameter_file(parameter_file), source=str(parameter_file))


def read_parameter_file(parameter_file: str | Path) -> dict:
    """Raw ``name -> value`` pairs of a TOML parameter file.

    Parameters
    ----------
    parameter_file : str or Path
        A TOML file of ``name = value`` lines, or with a ``[parameters]`` table of them.

    Returns
    -------
    dict
        Name -> value as written (a number or a string with units), not yet converted.

    Raises
    ------
    ActivemountError
        The file is missing, a directory or not valid TOML, or a value is a table or a list.
    """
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

    Parameters
    ----------
    kernels : module or KernelSet
        A generated topology module (or any object with ``PARAM_NAMES``, ``PARAM_KINDS``
        and ``PARAM_DEFAULTS``: SI values aligned with ``PARAM_NAMES``, nan = no default),
        e.g. :func:`activemount.topologies.load` or :func:`activemount.topologies.kernels`.

    Returns
    -------
    Parameters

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
