"""What an ``[[actuators]]`` entry declares beyond its place: its model and its limits.

``model``: ``"ideal"`` (the default: the input is the actuator's force, in N or N*m) or
``"piezo"`` (the input is the amplifier's command voltage in V; the stack is derived by
energy with its charge as an extra coordinate, :mod:`derivation.actuator_models`), which
names its constants as parameters of their kinds (:data:`PIEZO_CONSTANTS`).

Limits: ``force_limit`` of an ideal actuator (the largest |force| it applies, in N, N*m for
a moment), ``voltage_limit`` of a piezo (the amplifier's largest |command|, in V); a number
in SI or a string with units, > 0.  The controllers clip their command at it
(:mod:`activemount.timedomain.saturation`); the derivation only records it
(``INPUT_LIMITS`` of the generated module, nan where none is given).
"""

from __future__ import annotations

import dataclasses

from ..expr import snippet
from ..quantities import QuantityError, to_si, validate
from .reader import FileReader
from .structure import INPUT_UNITS, Load, ParameterSet, TopologyError

#: actuator models of ``[[actuators]] model``
ACTUATOR_MODELS = ("ideal", "piezo", "electromagnetic")
#: the constants of a piezo actuator: key -> the kind of the parameter it names
PIEZO_CONSTANTS = {"stiffness": "stiffness", "blocked_force_per_volt": "force_per_voltage",
                   "capacitance": "capacitance", "bandwidth": "frequency"}


def read_actuator_model(ld: FileReader, entry: dict, where: str, load: Load,
                        pset: ParameterSet) -> Load:
    """An actuator's ``model`` and, for a piezo, its constants (each the name of a parameter
    of its kind, :data:`PIEZO_CONSTANTS`) and ``voltage_limit``; then its limits
    (:func:`read_actuator_limits`).

    Parameters
    ----------
    ld : FileReader
        The file.
    entry : dict
        The ``[[actuators]]`` entry.
    where : str
        Its place, e.g. ``"actuators.f_a"``.
    load : Load
        The actuator read by :func:`~derivation.topology.sections.read_load`.
    pset : ParameterSet
        The file's parameters.

    Returns
    -------
    Load
    """
    model = entry.get("model", "ideal")
    if model not in ACTUATOR_MODELS:
        ld.fail(f"{where}.model: {snippet(model)} is not one of {', '.join(ACTUATOR_MODELS)}")
    if model == "electromagnetic":
        ld.fail(f"{where}.model: electromagnetic actuators are not available yet (their "
                f"back-EMF coupling is antisymmetric, which the generated kernels' symmetric "
                f"elimination does not take); use ideal or piezo")
    piezo_keys = [*PIEZO_CONSTANTS, "voltage_limit"]
    if model == "ideal":
        extra = [k for k in piezo_keys if k in entry]
        if extra:
            ld.fail(f"{where}.{extra[0]}: only a piezo actuator takes it; add model = "
                    f"\"piezo\" or remove it")
        return read_actuator_limits(ld, entry, where, load)
    if load.quantity != "force":
        ld.fail(f"{where}.model: a piezo actuator is a force along a direction; a moment or "
                f"a force on a rotation DOF cannot be one")
    if "force_limit" in entry:
        ld.fail(f"{where}.force_limit: a piezo actuator's command is a voltage; give "
                f"voltage_limit instead")
    constants = []
    for key, kind in PIEZO_CONSTANTS.items():
        if key not in entry:
            ld.fail(f"{where}: a piezo actuator needs {key} = \"NAME\", a parameter of kind "
                    f"{kind}")
        name = entry[key]
        if not isinstance(name, str) or name not in pset.kinds:
            ld.fail(f"{where}.{key}: {snippet(name)} is not a parameter; declare one of kind "
                    f"{kind} in [parameters] and name it")
        if pset.kinds[name] != kind:
            ld.fail(f"{where}.{key}: parameter {name!r} is of kind {pset.kinds[name]!r}; it "
                    f"must be of kind {kind!r}")
        constants.append((key, name))
    load = dataclasses.replace(load, model="piezo", constants=tuple(constants),
                               quantity="voltage")
    if "voltage_limit" in entry:
        field = f"{where}.voltage_limit"
        v = read_input_quantity(ld, entry["voltage_limit"], "voltage", field, 150)
        if not v > 0:
            ld.fail(f"{field}: must be finite and > 0 V, got "
                    f"{snippet(entry['voltage_limit'])}; give the amplifier's largest |output|")
        load = dataclasses.replace(load, voltage_limit=float(v))
    return load


def read_actuator_limits(ld: FileReader, entry: dict, where: str, load: Load) -> Load:
    """The limits an ideal actuator declares: ``force_limit`` (> 0, in its input's unit).

    Parameters
    ----------
    ld, entry, where, load
        As :func:`read_actuator_model` (``load`` with its quantity set).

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
