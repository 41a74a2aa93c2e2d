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


def interpreted(fn):
    """``fn`` as plain Python, compiling nothing: an njit dispatcher's ``py_func`` whose global
    njit callees are replaced by their plain Python too (recursively).

    For the generated straight-line code this is the same arithmetic as the compiled kernel
    when it is given Python floats, complexes, lists and dicts, or float64 arrays (CPython's
    complex product, quotient and ``z**2`` are the ones Numba lowers, no fastmath): bit-identical
    results, checked in tests/test_startup.py.  A real base to a literal integer power
    (``x**2``, ``x**(-2)``) is rewritten to Numba's unrolled product (:func:`numba_power`):
    CPython's ``pow(x, 2.0)`` differs from ``x*x`` in the last bit for about 1 in 1200 x.
    CPython raises ``ArithmeticError`` (division by zero, overflow in ``**``) where the kernel
    returns inf or nan, and ``ValueError`` for a negative base to a fractional power.
    """
    py = getattr(fn, "py_func", fn)
    glob = dict(py.__globals__)
    for name in py.__code__.co_names:
        if hasattr(glob.get(name), "py_func"):
            glob[name] = interpreted(glob[name])
    code = _literal_powers_as_products(py)
    for name in code.co_names:
        if name.startswith("_power_") and name not in glob:
            n = name[7:-1]
            glob[name] = _Power(-int(n[1:]) if n[0] == "m" else int(n))
    return types.FunctionType(code, glob, py.__name__, py.__defaults__, py.__closure__)


class _Power:
    """A literal integer exponent that a real base defers to: ``x ** _Power(2)`` is
    :func:`numba_power` ``(x, 2)`` (``float.__pow__`` refuses the object, so Python calls
    ``__rpow__``; numpy scalars defer through ``__array_ufunc__ = None``)."""

    __array_ufunc__ = None

    def __init__(self, n: int):
        self.n = n

    def __rpow__(self, x):
        return numba_power(x, self.n)


def numba_power(x, n: int):
    """``x ** n`` for a literal integer n as Numba compiles it for a real x: the product of
    repeated squares, lowest bit first (``numba.cpython.numbers.static_power_impl``), inverted
    for n < 0; any other x (complex, integer) by CPython's ``**``."""
    if not isinstance(x, float):  # numpy.float64 is a float
        return x ** n
    r, e = 1.0, abs(n)
    while e:
        if e & 1:
            r = r * x
        e >>= 1
        x = x * x
    return 1.0 / r if n < 0 else r


#: ``** 2``, ``**(-2)``, ``** -2``: a literal integer exponent (not ``**2.5``, ``**2j``, ``**(-2 + a)``)
_LITERAL_POWER = re.compile(r"\*\*\s*(?:(-\s*)?(\d+)(?![\w.])|\(\s*(-)\s*(\d+)\s*\))")


def _literal_powers_as_products(py) -> types.CodeType:
    """``py``'s code with every ``a ** <literal int>`` computed by :func:`numba_power`: its
    source with the exponent made a :class:`_Power` constant (``a ** _power_2_``: same parse,
    the base is untouched), recompiled, or its own code where it has no such power.
    ``ValueError`` where it has a power but no source lines (or a closure).  Globals
    ``_power_<n>_`` hold the exponents."""
    code = py.__code__
    if not _has_power(code):
        return code
    lines = linecache.getlines(code.co_filename)
    last = max((p[1] for p in code.co_positions() if p[1] is not None), default=0)
    if py.__closure__ or not lines or last > len(lines):
        raise ValueError(f"{py.__qualname__}: no source to run its powers as Numba does")
    first = code.co_firstlineno
    src = "".join(lines[first - 1:last])
    exponents = set()

    def name(m):
        n = -int(m[4]) if m[4] else -int(m[2]) if m[1] else int(m[2])
        exponents.add(n)
        return f"**{_power_name(n)}"

    new = _LITERAL_POWER.sub(name, src)
    if not exponents:
        return code
    try:
        module = compile("\n" * (first - 1) + textwrap.dedent(new), code.co_filename, "exec")
    except SyntaxError:
        return code
    return next(c for c in module.co_consts
                if isinstance(c, types.CodeType) and c.co_name == code.co_name)


def _has_power(code) -> bool:
    """Whether ``code`` computes a ``**`` (CPython 3.11+ ``BINARY_OP`` 8 or its in-place 21)."""
    ops = np.frombuffer(code.co_code, dtype=np.uint8).reshape(-1, 2)  # (opcode, arg) units
    return bool(np.any((ops[:, 0] == dis.opmap["BINARY_OP"]) & np.isin(ops[:, 1], (8, 21))))


def _power_name(n: int) -> str:
    return f"_power_{'m' if n < 0 else ''}{abs(n)}_"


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
        new = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__,
                                 fn.__closure__)
        new.__qualname__ = f"{name}__{tag}"
        new.__module__ = fn.__module__
        new.__doc__ = fn.__doc__
        return njit(**opts)(new)

    for name, fn in functions.items():
        out[name] = shared[name] = compile_one(name, fn, shared)
    for name, (base, slots) in (variants or {}).items():
        glob = dict(shared)
        glob.update({slot: namespace[target] for slot, target in slots.items()})
        out[name] = compile_one(name, functions[base], glob)
    return out
