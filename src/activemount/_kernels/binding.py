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

import hashlib
import types
from pathlib import Path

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

    For the generated straight-line closed forms this is the same arithmetic as the compiled
    kernel when it is given Python floats, complexes, lists and dicts (CPython's complex
    product, quotient and ``z**2`` are the ones Numba lowers, no fastmath): bit-identical
    results, checked in tests/test_startup.py.  CPython raises ``ArithmeticError`` (division
    by zero, overflow in ``**``) where the kernel returns inf or nan.
    """
    py = getattr(fn, "py_func", fn)
    glob = dict(py.__globals__)
    for name in py.__code__.co_names:
        if hasattr(glob.get(name), "py_func"):
            glob[name] = interpreted(glob[name])
    return types.FunctionType(py.__code__, glob, py.__name__, py.__defaults__, py.__closure__)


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
