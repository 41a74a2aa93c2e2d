"""Errors the CLI reports as one line and exit code 2."""

import re

#: ``"name: ..."``, ``"name/other: ..."`` or ``"name['key']: ..."`` at the start of a message:
#: the API argument(s) it is about.
LEADING_ARG = re.compile(r"([A-Za-z_]\w*(?:/[A-Za-z_]\w*)*)(\[[^\]]*\])?:(?=\s|$)")
#: A backticked argument name inside a message, e.g. ``make `duration` at least 6 s``.
QUOTED_ARG = re.compile(r"`([A-Za-z_]\w*)`")


class ActivemountError(ValueError):
    """Bad input: the message names the field and the fix, on one line.

    Messages start with the API argument they are about (``"freq_hz: must be finite and > 0
    Hz, got -1"``) and refer to other arguments in backticks (``"make `duration` at least
    6 s"``).  ``arg`` is that argument (or file field) at fault, e.g. ``"freq_hz"``: given, or
    read from the message's leading ``identifier:``.  The command line maps argument names to
    its flags (``activemount.cli.flags``); library messages never name a flag.

    Parameters
    ----------
    message : str
        The one-line message: ``"name: what is wrong; the fix"``.
    arg : str or None
        The argument (or file field) at fault; default the message's leading
        ``identifier:`` (the part before a ``/`` of ``"name/other:"``), None without one.

    Attributes
    ----------
    arg : str or None
        The argument at fault, as given or read from the message.
    """

    def __init__(self, message: str, arg: str | None = None):
        super().__init__(message)
        if arg is None:
            m = LEADING_ARG.match(str(message))
            arg = m.group(1).split("/")[0] if m else None
        self.arg = arg
