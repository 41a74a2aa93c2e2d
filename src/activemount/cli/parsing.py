"""What the command line needs before it knows which command runs: the parser class with
one-line errors, the error line, and the failure of a figure after the results.

Imports nothing heavy (no numpy, no numba): ``activemount --help``, ``--version`` and an
unknown command answer from here and the command table alone.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import ActivemountError


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2, no usage dump)."""

    def _get_values(self, action, arg_strings):
        # argparse drops a value "--" (``--force=--``) and then skips the type check
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            raise argparse.ArgumentError(action, "'--' is not a value")
        return super()._get_values(action, arg_strings)

    def error(self, message):
        if "expected one argument" in message:
            message += "; for a value starting with '-', write it as --option=VALUE"
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(msg: str) -> int:
    """Print ``activemount: error: MSG`` on standard error; returns the exit code 2."""
    print(f"activemount: error: {msg}", file=sys.stderr)
    return 2


class PlotFailed(ActivemountError):
    """A figure could not be drawn after the command's results were printed and its other
    files written: the results stand (printed, warnings shown), the command exits 2 with this
    one line."""
