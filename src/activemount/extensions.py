"""The hook through which a study adds what belongs to it: notes and command-line commands.

The runtime never imports a study; a study (``activemount.studies.<name>``) imports the
runtime and, when it is imported, registers here

- **notes**: what it says about a run on one of its topologies (``register_note``; e.g. that
  the paper's runs use the sine phase), shown by the command that makes such a run;
- **commands**: its own CLI commands (``register_command``): a name, the module that builds
  their parsers (``add_parsers(sub)``) and runs them (``COMMANDS``), and the ``--help`` line;
- **run defaults**: a value a command takes on one of its topologies when the user gives none
  (``register_run_default``; e.g. the paper's excitation frequency, 400 Hz): the runtime
  itself has no such default, so on any other topology the command asks for it.

Everything else a study needs of a topology (labels, defaults, zeroing cases,
transmissibility pairs) its topology file declares, and the generated module carries.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ActivemountError


@dataclass(frozen=True)
class Command:
    """A command-line command: its name, the module that defines it, its ``--help`` line."""

    name: str
    module: str
    summary: str


_COMMANDS: dict[str, Command] = {}
_NOTES: dict[tuple[str, str], str] = {}
_RUN_DEFAULTS: dict[tuple[str, str], object] = {}


def register_command(name: str, module: str, summary: str) -> Command:
    """Add command ``name``, defined by ``module`` (a dotted module path with
    ``add_parsers(sub)`` and ``COMMANDS``), to the command line."""
    known = _COMMANDS.get(name)
    if known is not None and known.module != module:
        raise ActivemountError(f"name: command {name!r} is registered by {known.module} "
                               f"already; choose another name")
    _COMMANDS[name] = Command(name, module, summary)
    return _COMMANDS[name]


def commands() -> tuple[Command, ...]:
    """The registered commands, in registration order."""
    return tuple(_COMMANDS.values())


def register_note(topologies, key: str, text: str) -> None:
    """Register what a study says (``text``) about runs of kind ``key`` on ``topologies``."""
    for topology in topologies:
        _NOTES[(topology, key)] = text


def note(topology: str, key: str) -> str | None:
    """The note a study registered for ``key`` runs on ``topology``, else None."""
    return _NOTES.get((topology, key))


def register_run_default(topologies, key: str, value) -> None:
    """Register ``value`` as what a run of kind ``key`` (e.g. ``freq_hz``) takes on
    ``topologies`` when the user gives none.

    Parameters
    ----------
    topologies : sequence of str
        Topology names.
    key : str
        What the value is (``freq_hz``: the excitation frequency [Hz]).
    value : object
        The default.
    """
    for topology in topologies:
        _RUN_DEFAULTS[(topology, key)] = value


def run_default(topology: str, key: str):
    """The default a study registered for ``key`` on ``topology``, else None.

    Parameters
    ----------
    topology : str
    key : str

    Returns
    -------
    object or None
    """
    return _RUN_DEFAULTS.get((topology, key))


__all__ = ["Command", "commands", "note", "register_command", "register_note",
           "register_run_default", "run_default"]
