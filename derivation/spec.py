"""The typed input of the kernel template: a :class:`KernelSpec` of constants and
straight-line :class:`Function` s, and the printing of SymPy expressions and literals into it.

Each function is laid out as inputs, intermediate terms and outputs (like SymForce's
``PrintCodeResult``); ``derivation/templates/kernels.py.j2`` renders a spec without logic of
its own.  Values are code text (printed here), every comment and docstring escaped.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE_DIR = ROOT / "derivation" / "templates"
KERNEL_TEMPLATE = "kernels.py.j2"
MACRO_TEMPLATE = "macros.j2"
INDEX_TEMPLATE = "index.py.j2"
#: runtime module of the small helpers generated code calls (imported by name, and part of
#: the derivation hash: a changed helper rewrites the modules that inline it)
RUNTIME_HELPERS = "activemount._kernels.helpers"
#: ``numba.njit`` options of a generated function
NUMPY = 'error_model="numpy"'
# the unrolled stepping pieces are inlined into the general loops (numba IR level), so they
# take the caller's floating-point flags: fast in plain stepping, exact in the adaptive loop
INLINE = 'error_model="numpy", inline="always"'


class _Printer(PythonCodePrinter):
    def _print_ImaginaryUnit(self, expr):
        return "1j"


_PRINTER = _Printer({"fully_qualified_modules": False, "standard": "python3"})


def code(expr) -> str:
    """Python source of a SymPy expression (or of anything ``sympify`` takes).

    Parameters
    ----------
    expr : sympy.Expr, number or str
        What to print; the imaginary unit prints as ``1j``.

    Returns
    -------
    str
    """
    return _PRINTER.doprint(sp.sympify(expr))


def module_name(topology: str) -> str:
    """The generated module's name of a topology (``paper-5dof`` -> ``paper_5dof``).

    Parameters
    ----------
    topology : str
        The topology name.

    Returns
    -------
    str
    """
    return topology.replace("-", "_")


def comment_text(text: str) -> str:
    """Text safe inside a ``#`` comment (no line breaks, printable ASCII).

    Parameters
    ----------
    text : str
        Any text (a name or label from a topology file).

    Returns
    -------
    str
    """
    return str(text).encode("unicode_escape").decode("ascii")


def docstring_text(text: str) -> str:
    """Text safe inside a triple-quoted docstring.

    Parameters
    ----------
    text : str
        Any text (a topology's description).

    Returns
    -------
    str
    """
    return str(text).replace("\\", "\\\\").replace('"', '\\"')


def _wrap(items, indent: int, width: int = 100) -> str:
    """``a, b, c`` broken into lines of at most ``width`` columns, continuation at ``indent``."""
    lines, cur = [], ""
    for it in items:
        piece = f"{it},"
        if cur and len(cur) + 1 + len(piece) + indent > width:
            lines.append(cur)
            cur = piece
        else:
            cur = f"{cur} {piece}" if cur else piece
    lines.append(cur)
    return ("\n" + " " * indent).join(lines)


def tuple_code(items, indent: int = 8) -> str:
    """A parenthesised tuple of ``items``, one wrapped block at ``indent`` between the brackets
    (a literal, or an unpacking target).

    Parameters
    ----------
    items : iterable of str
        The entries' code.
    indent : int
        Columns of the wrapped entries (8 in a function body, 4 for a module constant).

    Returns
    -------
    str
        One line when it fits in 72 columns after ``indent - 4``, else the wrapped block.
    """
    items = list(items)
    line = "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"
    if indent - 4 + len(line) <= 72:
        return line
    return "(\n" + " " * indent + _wrap(items, indent) + "\n" + " " * (indent - 4) + ")"


@dataclass(frozen=True)
class Line:
    """``target = expr  # comment``: one assignment of a generated function (a call when
    ``target`` is empty)."""

    target: str
    expr: str
    comment: str = ""


@dataclass(frozen=True)
class Function:
    """A straight-line generated function.

    Attributes
    ----------
    name, args : the signature; ``arg_docs`` documents every argument in order.
    summary : first docstring line.
    inputs : values read from the arguments (``m_1 = p[0]``).
    intermediates : derived terms (CSE temporaries, memoised minors, ...).
    outputs : the values the function produces; ``comment`` names the entry each one fills
        (every entry, in order, of a chained assignment of one value).
    result : expression returned, if any.
    options : ``numba.njit`` options besides ``cache=True``.
    """

    name: str
    args: tuple[str, ...]
    summary: str
    arg_docs: tuple[tuple[str, str], ...]
    inputs: tuple[Line, ...] = ()
    intermediates: tuple[Line, ...] = ()
    outputs: tuple[Line, ...] = ()
    result: str = ""
    options: str = NUMPY


@dataclass(frozen=True)
class Constant:
    """``name = value  # comment``: a module constant of the generated module."""

    name: str
    value: str  # a Python literal
    comment: str = ""


@dataclass(frozen=True)
class Section:
    """Constants under one comment heading."""

    title: str
    constants: tuple[Constant, ...]


@dataclass(frozen=True)
class KernelSpec:
    """Everything ``kernels.py.j2`` renders for one topology."""

    topology: str
    topology_file: str
    template: str
    docstring: str
    sympy_version: str
    derivation_hash: str
    sections: tuple[Section, ...]
    functions: tuple[Function, ...]
    #: ``base`` topology and the functions imported from its module (derived code identical)
    base: str = ""
    shared: tuple[Function, ...] = ()
    #: names imported from RUNTIME_HELPERS (those ``functions`` call)
    helpers: tuple[str, ...] = ()
    #: names imported from ``math`` (the grammar's functions that ``functions`` call)
    math_functions: tuple[str, ...] = ()

    @property
    def base_module(self) -> str:
        """The module of the ``base`` topology."""
        return module_name(self.base)

    @property
    def helper_module(self) -> str:
        """The runtime module the ``helpers`` are imported from."""
        return RUNTIME_HELPERS

    @property
    def shared_names(self) -> str:
        """The names imported from the base module, as a (wrapped) parenthesised list."""
        return tuple_code([f.name for f in self.shared], indent=4)

    def sharing(self, base: KernelSpec) -> KernelSpec:
        """This spec with every function whose derived code equals one of ``base``'s moved to
        ``shared`` (the generated module imports it from the base topology's module).

        Parameters
        ----------
        base : KernelSpec
            The spec of the topology's ``base``.

        Returns
        -------
        KernelSpec
        """
        theirs = set(base.functions)
        return dataclasses.replace(
            self, base=base.topology, functions=tuple(f for f in self.functions if f not in theirs),
            shared=tuple(f for f in self.functions if f in theirs))

    def with_hash(self, digest: str) -> KernelSpec:
        """This spec with its derivation hash, also as the ``DERIVATION_HASH`` constant of the
        first section (the module's identity).

        Parameters
        ----------
        digest : str
            The sha256 hex digest (``derivation.render.derivation_hash``).

        Returns
        -------
        KernelSpec
        """
        ident = self.sections[0]
        constants = tuple(Constant(c.name, repr(digest)) if c.name == "DERIVATION_HASH" else c
                          for c in ident.constants)
        return dataclasses.replace(self, derivation_hash=digest, sections=(
            Section(ident.title, constants), *self.sections[1:]))
