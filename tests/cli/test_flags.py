"""activemount.cli.flags: the one table from API argument names to command-line flags (every
flag it names exists; messages printed with the flags)."""

import pytest

from activemount.cli import command_parser
from activemount.cli.flags import COMMAND_FLAGS, FLAGS, flag, to_flags
from activemount.cli.registry import COMMANDS


# --- the one table ----------------------------------------------------------------------------
def _options() -> dict:
    """Command -> its option strings (each command's parser, as its command line builds it)."""
    return {command: {s for act in command_parser(command)._actions for s in act.option_strings}
            for command in COMMANDS}


def test_every_flag_of_the_table_exists():
    opts = _options()
    every = set().union(*opts.values())
    assert set(FLAGS.values()) <= every, set(FLAGS.values()) - every
    for command, table in COMMAND_FLAGS.items():
        assert command in opts
        for name, f in table.items():
            assert f is None or f in opts[command], (command, name, f)


@pytest.mark.parametrize("message,command,printed", [
    ("freq_hz: must be finite and > 0 Hz, got -1", "cases", "--freq: must be finite and > 0 Hz, got -1"),
    ("duration: 0.2 s is shorter than the RMS window end (0.3 s); make `duration` at least 0.3 s",
     "simulate", "--duration: 0.2 s is shorter than the RMS window end (0.3 s); make --duration "
     "at least 0.3 s"),
    ("fs/duration: 9 samples exceed the limit; lower `fs` or `duration`", "nlms",
     "--fs/--duration: 9 samples exceed the limit; lower --fs or --duration"),
    ("weights['P1']: must be finite and >= 0, got -1.0", "failure",
     "--weights: 'P1' must be finite and >= 0, got -1.0"),
    ("step_size: diverged; lower `step_size`", "runup", "--mu: diverged; lower --mu"),
    ("path: x.csv row 3: bad", "runup", "--rpm-file: x.csv row 3: bad"),
    ("path: 'x.txt' must end in .csv or .nc", "frf", "--out: 'x.txt' must end in .csv or .nc"),
    # a name the table does not know, or not at the start, prints as it is
    ("target: P3 is quadratic; see `activemount info`", "cases",
     "target: P3 is quadratic; see `activemount info`"),
    ("position P9 unknown; give `positions`", "failure", "position P9 unknown; give --positions"),
    ("force: must be finite", "runup", "force: must be finite"),
    # an API call a library message points to prints as the command showing the same
    ("overrides: unknown parameter 'x'; `Model.params.names` lists them", "response",
     "--set: unknown parameter 'x'; `activemount info` lists them"),
])
def test_to_flags(message, command, printed):
    assert to_flags(message, command) == printed


def test_flag_lookup():
    assert flag("step_size") == "--mu" and flag("carrier_hz") == "--freq"
    assert flag("path", "runup") == "--rpm-file" and flag("path", "export") == "--out"
    assert flag("no_such_argument") == "no_such_argument"
