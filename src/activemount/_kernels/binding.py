"""Compile the general numerics per topology: rebind plain functions to generated pieces.

A general kernel is written once, as a plain function marked with :func:`kernel`, against
the placeholder names of :mod:`.interface`.  :func:`bind` copies its code object into a new
function whose globals hold one topology's constants and generated functions, and compiles
that with ``numba.njit``.  Numba freezes globals at compile time, so the bound kernel is the
same machine code as if it had been written into the generated module (loops over ``NDOF``
have fixed trip counts, generated calls are inlined), and ``cache=True`` works: a bound
kernel is an ordinary module-level function to Numba.

Numba keys its on-disk cache on the source file, qualified name and bytecode, not on the
globals.  Each bound kernel therefore gets a qualified name carrying the topology and a
token over the generated module's text and the runtime kernel sources
(``frequency_response__paper_3f2a...``), so two topologies, or a re-derived one, never load
each other's cached machine code.
"""

from __future__ import annotations

import dis
import hashlib
import linecache
import math
import re
import textwrap
import types
from pathlib import Path

import numpy as np
from numba import njit

FAST = {"reassoc", "contract", "nsz", "arcp"}  # time stepping: reassociation is harmless


def kernel(**options):
    """Mark a plain function as a general kernel compiled per topology with these njit options.

    ``cache=True`` and ``error_model="numpy"`` are defaults; the function stays plain Python
    until :func:`bind` compiles it.
    """

    def mark(fn):
        fn.njit_options = {"cache": True, "error_model": "numpy", **options}
        return fn

    return mark


def kernels_of(*modules) -> dict:
    """name -> plain function for every :func:`kernel` defined in ``modules``."""
    out = {}
    for mod in modules:
        for name, fn in vars(mod).items():
            if getattr(fn, "njit_options", None) is not None and fn.__module__ == mod.__name__:
                if name in out:
                    raise ValueError(f"kernel {name!r} defined twice")
                out[name] = fn
    return out


def source_token(*paths) -> str:
    """sha256 (hex) over the bytes of ``paths``: changes whenever one of them changes."""
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()


def njit_keyed(fn, *paths, **options):
    """``numba.njit(cache=True, **options)`` of ``fn`` under a qualified name carrying a token
    over ``paths``: Numba's on-disk cache is keyed on ``fn``'s own file, so a function that
    inlines njit code of other files (``paths``) must name their sources, or an edit there
    would leave its cached machine code stale."""
    new = _renamed(fn, fn.__globals__, f"{fn.__qualname__}__{source_token(*paths)[:16]}")
    return njit(cache=True, **options)(new)


def _renamed(fn, glob: dict, qualname: str):
    """A copy of the plain function ``fn`` reading its globals from ``glob``, under the
    qualified name ``qualname`` (which names its Numba cache files)."""
    new = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    new.__qualname__ = qualname
    new.__module__ = fn.__module__
    new.__doc__ = fn.__doc__
    return new


def interpreted(fn):
    """``fn`` as plain Python, compiling nothing: an njit dispatcher's ``py_func`` whose global
    njit callees are replaced by their plain Python too (recursively).

    For the generated straight-line code this is the same arithmetic as the compiled kernel
    when it is given Python floats, complexes, lists and dicts, or float64 arrays (CPython's
    complex product, quotient and ``z**2`` are the ones Numba lowers, no fastmath): bit-identical
    results, checked in tests/_kernels/test_binding.py.  A real base to a literal power (``x**2``,
    ``x**(-2)``, ``x**2.0``, ``x**0.5``) is rewritten to what the kernel computes
    (:func:`numba_power`): CPython's ``pow(x, 2.0)`` differs from Numba's ``x*x`` in the last
    bit for about 1 in 1200 x.  CPython raises ``ArithmeticError`` (division by zero,
    overflow) where the kernel returns inf or nan, and ``ValueError`` for a negative base to
    a fractional literal power; ``ValueError`` too for a function with a literal power but no
    source to rewrite.
    """
    py = getattr(fn, "py_func", fn)
    glob = dict(py.__globals__)
    for name in py.__code__.co_names:
        if hasattr(glob.get(name), "py_func"):
            glob[name] = interpreted(glob[name])
    code, powers = _literal_powers_rewritten(py)
    glob.update(powers)
    return types.FunctionType(code, glob, py.__name__, py.__defaults__, py.__closure__)


class _Power:
    """A literal exponent that a real base defers to: ``x ** _Power(2)`` is
    :func:`numba_power` ``(x, 2)`` (``float.__pow__`` refuses the object, so Python calls
    ``__rpow__``; numpy scalars defer through ``__array_ufunc__ = None``)."""

    __array_ufunc__ = None

    def __init__(self, n):
        self.n = n

    def __rpow__(self, x):
        return numba_power(x, self.n)


def numba_power(x, n):
    """``x ** n`` for a literal exponent n as the compiled kernel computes it for a real x.

    An integer n: the product of repeated squares, lowest bit first, inverted for n < 0
    (``numba.cpython.numbers.static_power_impl``).  A float n calls ``llvm.pow``, which LLVM
    simplifies exactly for 2.0 (x*x), -1.0 (1/x) and 0.5 (|sqrt(x)|, inf at -inf); any other
    float n is C ``pow`` (``math.pow``: ``ValueError`` for a negative x and a fractional n,
    where ``**`` would give a complex and the kernel nan; ``OverflowError`` where the kernel
    gives inf).  Any other x (complex, integer): CPython's ``**``.
    """
    if not isinstance(x, float):  # numpy.float64 is a float
        return x ** n
    if isinstance(n, float):
        if n == 2.0:
            return x * x
        if n == -1.0:
            return 1.0 / x
        if n == 0.5:
            return math.inf if x == -math.inf else abs(math.sqrt(x)) if x >= 0 else math.nan
        return math.pow(x, n)  # a ValueError, not CPython's complex, for a negative x
    r, e = 1.0, abs(n)
    while e:
        if e & 1:
            r = r * x
        e >>= 1
        x = x * x
    return 1.0 / r if n < 0 else r


#: a literal exponent: ``** 2``, ``**(-2)``, ``** -2``, ``**(2)``, ``**2.0``, ``**(-1.0)``
#: (not ``**2j``, ``**2e3``, ``**(-2 + a)``)
_LITERAL_POWER = re.compile(r"\*\*\s*(?:(-\s*)?(\d+(?:\.\d*)?)(?![\w.])"
                            r"|\(\s*(-?)\s*(\d+(?:\.\d*)?)\s*\))")


def _literal_powers_rewritten(py) -> tuple:
    """(code, {global name: :class:`_Power`}): ``py``'s code with every literal power of
    :func:`numba_power` computed by it (its source with the exponent made a ``_Power``
    global, ``a ** _power_2_``: the same parse, the base untouched, recompiled), or its own
    code where it has none.  ``ValueError`` where it has a power but no source lines (or a
    closure)."""
    code = py.__code__
    if not _has_power(code):
        return code, {}
    lines = linecache.getlines(code.co_filename)
    last = max((p[1] for p in code.co_positions() if p[1] is not None), default=0)
    if py.__closure__ or not lines or last > len(lines):
        raise ValueError(f"{py.__qualname__}: no source to run its powers as Numba does")
    first = code.co_firstlineno
    powers = {}

    def name(m):
        sign, digits = (m[3], m[4]) if m[4] else (m[1], m[2])
        n = (float if "." in digits else int)(digits) * (-1 if sign else 1)
        key = f"_power_{'f' if isinstance(n, float) else ''}{repr(n).replace('-', 'm')}_"
        powers[key.replace(".", "p")] = _Power(n)
        return f"**{key.replace('.', 'p')}"

    src = _LITERAL_POWER.sub(name, "".join(lines[first - 1:last]))
    if not powers:
        return code, {}
    try:
        module = compile("\n" * (first - 1) + textwrap.dedent(src), code.co_filename, "exec")
    except SyntaxError as err:
        raise ValueError(f"{py.__qualname__}: its powers cannot be rewritten ({err})") from err
    return next(c for c in module.co_consts
                if isinstance(c, types.CodeType) and c.co_name == code.co_name), powers


def _has_power(code) -> bool:
    """Whether ``code`` computes a ``**`` (CPython 3.11+ ``BINARY_OP`` 8 or its in-place 21)."""
    ops = np.frombuffer(code.co_code, dtype=np.uint8).reshape(-1, 2)  # (opcode, arg) units
    return bool(np.any((ops[:, 0] == dis.opmap["BINARY_OP"]) & np.isin(ops[:, 1], (8, 21))))


def bind(functions: dict, namespace: dict, tag: str, *, variants: dict | None = None,
         cache: bool = True) -> dict:
    """Compile general kernels against one topology.

    Parameters
    ----------
    functions : dict
        name -> plain function marked by :func:`kernel`.  Each is bound under its name, and
        the bound kernels see each other under those names (a kernel may call another).
    namespace : dict
        The topology's constants and generated njit functions (names of :mod:`.interface`).
    tag : str
        Identifier-safe token unique to this topology and its generated code; part of every
        bound kernel's qualified name, hence of its cache file.
    variants : dict, optional
        exported name -> (function name, {slot: namespace name}): the same general kernel
        bound again with some global names pointing elsewhere (e.g. ``blocks_step`` to
        ``blocks_step_zoh``).
    cache : bool
        Numba's on-disk cache (off for throw-away test topologies).

    Returns
    -------
    dict
        name -> numba dispatcher (compiled lazily, on first call).
    """
    if not tag.isidentifier():
        raise ValueError(f"tag {tag!r} must be an identifier")
    shared: dict = {}
    for fn in functions.values():
        shared.update(fn.__globals__)
    shared.update(namespace)
    out = {}

    def compile_one(name, fn, glob):
        opts = dict(fn.njit_options, cache=cache and fn.njit_options.get("cache", True))
        return njit(**opts)(_renamed(fn, glob, f"{name}__{tag}"))

    for name, fn in functions.items():
        out[name] = shared[name] = compile_one(name, fn, shared)
    for name, (base, slots) in (variants or {}).items():
        glob = dict(shared)
        glob.update({slot: namespace[target] for slot, target in slots.items()})
        out[name] = compile_one(name, functions[base], glob)
    return out
