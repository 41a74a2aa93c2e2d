"""What an ``[[actuators]]`` entry declares beyond its place: its limits.

``force_limit``: the largest |force| the actuator can apply (in N, N*m for a moment; a
number in SI or a string with units, > 0).  The controllers clip their command at it
(:mod:`activemount.timedomain.saturation`); the derivation only records it
(``INPUT_LIMITS`` of the generated module, nan where none is given).
"""

from __future__ import annotations

import dataclasses

from ..expr import snippet
from ..quantities import QuantityError, to_si, validate
from .reader import FileReader
from .structure import INPUT_UNITS, Load, TopologyError


def read_actuator_limits(ld: FileReader, entry: dict, where: str, load: Load) -> Load:
    """The limits an actuator declares: ``force_limit`` (> 0, in its input's unit).

    Parameters
    ----------
    ld : FileReader
        The file.
    entry : dict
        The ``[[actuators]]`` entry.
    where : str
        Its place, e.g. ``"actuators.f_a"``.
    load : Load
        The actuator read by :func:`~derivation.topology.sections.read_load`, its
        :attr:`~derivation.topology.structure.Load.quantity` set.

    Returns
    -------
    Load
        ``load`` with its :attr:`~derivation.topology.structure.Load.force_limit`.
    """
    if "force_limit" not in entry:
        return load
    field = f"{where}.force_limit"
    si = read_input_quantity(ld, entry["force_limit"], load.quantity, field, 200)
    if not si > 0:
        ld.fail(f"{field}: must be finite and > 0 {INPUT_UNITS[load.quantity]}, got "
                f"{snippet(entry['force_limit'])}; give the largest |force| the actuator "
                f"applies")
    return dataclasses.replace(load, force_limit=float(si))


def read_input_quantity(ld: FileReader, value, quantity: str, field: str,
                        example: float = 10) -> float:
    """A value in an input's unit (N for a force, N*m for a moment): a number in SI or a
    string with units; finite.

    Parameters
    ----------
    ld : FileReader
        The file.
    value : object
        The value given.
    quantity : str
        A key of :data:`~derivation.topology.structure.INPUT_UNITS`.
    field : str
        What the message names (e.g. ``"actuators.f_a.force_limit"``).
    example : float
        The number of the message's example (``'10 N'``).

    Returns
    -------
    float
    """
    unit = INPUT_UNITS[quantity]
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        ld.fail(f"{field}: expected a number in {unit} or a string with units such as "
                f"'{example:g} {unit}', got {snippet(value)}")
    try:
        return validate(field, quantity, to_si(value, quantity, field))
    except QuantityError as exc:
        raise TopologyError(f"{ld.file}: {exc}") from None
