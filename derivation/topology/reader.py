"""The checks of one field of a topology file, each raising the file's one-line error.

A topology file is untrusted input: every expression goes through the restricted grammar of
:mod:`derivation.expr` (never ``sympify``/``eval``), every name is an ASCII identifier, every
free text is a bounded single line without quotes or backslashes, and an error quotes at most
a bounded snippet of the offending text.
"""

from __future__ import annotations

import difflib
import unicodedata
from pathlib import Path

import sympy as sp

from ..expr import RESERVED_NAMES, ExpressionError, parse_expression, snippet, valid_name
from ..limits import MAX_ITEMS, MAX_TEXT
from .structure import TopologyError


def suggest(name, choices) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``choices`` (difflib), or ``""``.

    Parameters
    ----------
    name : object
        What the file gave (only a string gets a suggestion).
    choices : iterable
        The names allowed there.

    Returns
    -------
    str
    """
    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class FileReader:
    """One topology file being read: field checks that raise its one-line error.

    Parameters
    ----------
    path : Path
        The file; messages start with its name.
    """

    def __init__(self, path: Path):
        self.path = path
        self.file = path.name

    def fail(self, msg: str):
        """Raise :class:`TopologyError` ``"<file>: <msg>"``."""
        raise TopologyError(f"{self.file}: {msg}")

    def require(self, table: dict, key: str, where: str, kind=str):
        """``table[key]``, present and of type ``kind`` (a type or a tuple of types)."""
        if key not in table:
            self.fail(f"{where} has no {key!r}; add {key} = ...")
        value = table[key]
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            self.fail(f"{where}.{key} must be a {names}, got {snippet(value)}")
        return value

    def check_keys(self, table, allowed: set[str], where: str) -> None:
        """``table`` is a table whose keys are all ``allowed``."""
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table, got {snippet(table)}")
        for key in table:
            if key not in allowed:
                self.fail(f"unknown field {where}.{snippet(key, 30)}{suggest(key, allowed)}; "
                          f"allowed: {', '.join(sorted(allowed))}")

    def name(self, value, where: str, what: str = "name") -> str:
        """``value``, an ASCII identifier the expression grammar does not reserve."""
        if not valid_name(value):
            reserved = (" (reserved by the expression grammar)"
                        if isinstance(value, str) and value in RESERVED_NAMES else "")
            self.fail(f"{where}: {what} {snippet(value)}{reserved} must be an ASCII identifier "
                      f"([A-Za-z][A-Za-z0-9_]*, at most 64 characters); rename it")
        return value

    def text(self, value, where: str) -> str:
        """``value``, one bounded line of plain text (no quotes, backslashes, controls)."""
        if not isinstance(value, str):
            self.fail(f"{where} must be a string, got {snippet(value)}")
        if len(value) > MAX_TEXT:
            self.fail(f"{where} has {len(value)} characters (limit {MAX_TEXT}); shorten it")
        bad = [ch for ch in value if unicodedata.category(ch)[0] == "C" or ch in "\"'\\`"]
        if bad:
            self.fail(f"{where} contains {snippet(bad[0])}; write one line of plain text without "
                      f"quotes, backslashes or control characters")
        return value

    def expr(self, value, names, where: str, point_fn=None) -> sp.Expr:
        """``value`` parsed by the restricted grammar over ``names`` (:mod:`derivation.expr`)."""
        try:
            return parse_expression(value, names, point_fn)
        except ExpressionError as exc:
            self.fail(f"{where}: {exc}")

    def items(self, raw, key: str, kind) -> list | dict:
        """``raw[key]`` (default empty), a ``kind`` (dict or list) of at most MAX_ITEMS."""
        value = raw.get(key, kind())
        if not isinstance(value, kind):
            self.fail(f"{key} must be a {'table' if kind is dict else 'list of tables'}, got "
                      f"{snippet(value)}")
        if len(value) > MAX_ITEMS:
            self.fail(f"{key} has {len(value)} entries (limit {MAX_ITEMS})")
        return value
