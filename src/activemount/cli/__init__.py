"""Command-line interface: ``activemount COMMAND``, one module per command family."""

from __future__ import annotations

import argparse
import re
import sys

from .._version import __version__
from ..errors import ActivemountError
from .flags import to_flags
from .parsing import Parser, PlotFailed, fail
from .registry import COMMANDS, module_of


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``command`` (a command name: the full parsers of the commands its module
    defines), or with None the command list alone (``activemount --help``: every command's
    line, no command module imported)."""
    ap = Parser(prog="activemount",
                 description="Active engine-mount models (Hong, Moon & Kim 2024) with "
                             "generated Numba kernels.")
    ap.add_argument("--version", action="version", version=f"activemount {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser,
                            metavar="COMMAND")
    if command is None:
        for c in COMMANDS.values():
            sub.add_parser(c.name, help=c.summary)
    else:
        module_of(command).add_parsers(sub)
    return ap


def command_parser(command: str) -> argparse.ArgumentParser:
    """The full parser of one command (``activemount COMMAND``'s options, defaults, help)."""
    sub = next(a for a in build_parser(command)._actions if a.dest == "command")
    return sub.choices[command]


def _command_of(argv) -> str | None:
    """The command name of a command line (its first word, when it is one), else None."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return argv[0] if argv and argv[0] in COMMANDS else None


def handler(command: str):
    """The function that runs ``command`` (from its module's ``COMMANDS``)."""
    return module_of(command).COMMANDS[command]


def main(argv=None) -> int:
    import gc
    import warnings

    if argv is None:  # the process's command: what exists now (the imports) lives to the end,
        gc.freeze()   # the collector need not walk it again (nor at exit, once more below)
    args = build_parser(_command_of(argv)).parse_args(argv)
    import numpy as np  # after the arguments: `activemount --help` answers without it
    failed = False
    # floating-point over/underflow inside the numerics is not a message: every result is
    # checked for finite values before it is printed or written (an error names the input)
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        try:
            code = _run_checked(args)
        except PlotFailed as exc:  # the results stand (printed, their warnings shown below)
            code = fail(to_flags(" ".join(str(exc).split()), args.command))
        except ActivemountError as exc:
            failed = True  # one line: warnings about a result never produced are dropped
            code = fail(to_flags(" ".join(str(exc).split()), args.command))
        except KeyboardInterrupt:
            print("activemount: interrupted", file=sys.stderr)
            code = 130
        except BrokenPipeError:  # e.g. `activemount cases --json | head`
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            code = 0
        except OSError as exc:  # a file system refusal while writing outputs
            failed = True
            where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
            code = fail(f"cannot write{where}: {exc.strerror or exc}; choose another path")
        finally:
            seen = set()
            for w in caught if not failed else ():
                msg = to_flags(" ".join(str(w.message).split()), args.command)
                if issubclass(w.category, (RuntimeWarning, UserWarning)) and msg not in seen:
                    seen.add(msg)
                    print(f"activemount: warning: {msg}", file=sys.stderr)
    if argv is None:
        gc.freeze()  # exiting: the final collection has nothing to find (0.1-0.2 s)
    return code


#: an inf or NaN as Python, NumPy or JSON print it ("inf", "-nan", "Infinity", "NaN")
NON_FINITE = re.compile(r"(?<![\w.])[-+]?(?:nan|inf|infinity)(?!\w)", re.IGNORECASE)
#: how a perfect cancellation reads in a table (``units.format_change``): not an overflow
PERFECT_ZERO_DB = "(-inf dB)"
#: commands whose output streams while they run and takes no numeric input (Table 1 only)
STREAMING = {"reproduce"}


def _run_checked(args) -> int:
    """Run a command with its standard output held back until it is done: printed only if it
    holds no inf or NaN (the last guard: every numeric path checks its own results first),
    so an error never follows a partial table."""
    import contextlib
    import io

    if args.command in STREAMING:
        return handler(args.command)(args)
    buf = io.StringIO()
    late = None  # a figure that failed after the results were printed: they are shown first
    with contextlib.redirect_stdout(buf):
        try:
            code = handler(args.command)(args)
        except PlotFailed as exc:
            late, code = exc, 2
    text = buf.getvalue()
    m = NON_FINITE.search(text.replace(PERFECT_ZERO_DB, ""))
    if m:
        raise ActivemountError(f"the result holds a non-finite number ({m.group(0)}): the "
                               f"inputs are outside the range this model can compute; give "
                               f"realistic values (excitation, frequency, parameters)")
    sys.stdout.write(text)
    sys.stdout.flush()
    if late is not None:
        raise late
    return code


if __name__ == "__main__":
    sys.exit(main())
