"""The command table: command name -> the module that defines it and its ``--help`` line.

A command's module is imported only when that command runs (pip's command table), so each
command loads what it uses and nothing else; ``activemount --help`` lists the table without
importing any.  A module defines ``add_parsers(sub)`` (the parsers of its commands, built by
:func:`.common.add_command` from each handler's docstring) and ``COMMANDS`` (name ->
handler).  Studies add their commands through :func:`activemount.extensions.register_command`
when :mod:`activemount.studies` is imported.
"""

from __future__ import annotations

import importlib

from .. import studies  # noqa: F401  (imported for its registrations)
from ..extensions import Command, commands

_BUILTIN = (
    ("info", "model", "DOFs, inputs, positions, parameters with units, modes"),
    ("response", "model", "steady-state response of every position to the harmonic loads"),
    ("frf", "model", "frequency-response function of one input: table, Bode, dB, CSV/netCDF"),
    ("control", "control", "zeroing or least-squares control forces on any topology"),
    ("export", "model", "the state space (A, B, C, D, Q, names) as .mat or .json"),
    ("derive", "model", "derive a topology .toml into a generated kernel module"),
    ("static", "static", "static deflection under gravity and constant loads (K u = f)"),
    ("simulate", "time", "state-space time simulation, optionally with a Case"),
    ("nlms", "time", "adaptive control: LMS, NLMS, multi-NLMS, FxLMS"),
    ("runup", "time", "engine orders: rpm run-up, order-tracking control"),
    ("sweep", "sweep", "parameter sweeps: grid/random/LHS, streamed to a store, resumable, Dask"),
    ("plot", "sweep", "plot a sweep dataset (.nc/.zarr): lines or maps"),
    ("fit", "measured", "identify parameters from measured FRFs (least squares)"),
    ("identify-mount", "measured", "one mount's k*, loss factor, half-power k, c"),
    ("design", "design", "mount-system design: rates, positions, angles for decoupling and "
                         "mode placement"),
)

#: Every command, in ``--help`` order: the built-in ones, then those of the studies.
COMMANDS: dict[str, Command] = {
    **{name: Command(name, f"{__package__}.{module}", summary)
       for name, module, summary in _BUILTIN},
    **{c.name: c for c in commands()},
}


def module_of(name: str):
    """The module that defines command ``name`` (imported now)."""
    return importlib.import_module(COMMANDS[name].module)


__all__ = ["COMMANDS", "module_of"]
