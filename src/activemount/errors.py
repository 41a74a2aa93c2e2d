"""Errors the CLI reports as one line and exit code 2."""


class ActivemountError(ValueError):
    """Bad input: the message names the field and the fix, on one line."""
