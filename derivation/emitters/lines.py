"""Straight-line code from SymPy expressions: the parameters a kernel reads, one CSE shared
by the kernels of a vector, and one line per distinct value.
"""

from __future__ import annotations

import sympy as sp

from ..model import SymbolicModel
from ..spec import Line, code, tuple_code


def parameter_inputs(model: SymbolicModel, exprs) -> tuple[Line, ...]:
    """The parameters a kernel reads, unpacked from p under their names: one line for every
    run of consecutive parameters (PARAM_NAMES order) that ``exprs`` use.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    exprs : iterable
        The expressions the kernel evaluates.

    Returns
    -------
    tuple of Line
    """
    used = set().union(*(sp.sympify(e).free_symbols for e in exprs))
    names = list(model.topology.parameters)
    idx = [i for i, sym in enumerate(model.params) if sym in used]
    runs: list[list[int]] = []
    for i in idx:
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    return tuple(Line(names[r[0]], f"p[{r[0]}]") if len(r) == 1 else
                 Line(tuple_code(names[r[0]:r[-1] + 1]), f"p[{r[0]}:{r[-1] + 1}]") for r in runs)


#: the documentation of the parameter vector argument of every kernel
P_DOC = ("p", "(NPARAM,) float64, SI: the parameters in PARAM_NAMES order (PARAM_KINDS gives "
               "their kinds); those this kernel uses are read under their names below")


def _needed(repl, exprs) -> list:
    """The CSE terms ``repl`` (in order) that ``exprs`` depend on, directly or through others."""
    need = set().union(*(e.free_symbols for e in exprs))
    out = []
    for sym, val in reversed(repl):
        if sym in need:
            need |= val.free_symbols
            out.append((sym, val))
    return out[::-1]


def straight_line(model, cse, keep, extra=()) -> tuple[tuple[Line, ...], tuple[Line, ...], list]:
    """Inputs, CSE terms and reduced expressions of the entries where ``keep``.

    ``cse`` is :func:`common_subexpressions` over all entries of c (or dc/dp), so every
    kernel evaluates an entry with the same floating-point operations; each emits only the
    terms its kept entries need.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    cse : tuple
        ``(replacements, reduced expressions)`` of all entries.
    keep : sequence of bool
        Which entries this kernel computes.
    extra : iterable
        Further expressions the kernel evaluates (printed by the caller): the inputs cover
        them too.

    Returns
    -------
    inputs, intermediates : tuple of Line
    kept : list
        The reduced expressions of the kept entries, in order.
    """
    repl, reduced = cse
    kept = [e for e, k in zip(reduced, keep, strict=True) if k]
    repl = _needed(repl, kept)
    return (parameter_inputs(model, [v for _, v in repl] + kept + list(extra)),
            tuple(Line(str(s), code(v)) for s, v in repl), kept)


def common_subexpressions(exprs):
    """``sympy.cse(exprs, optimizations="basic")`` with the per-expression pre- and
    post-processing done once per distinct expression (c and dc/dp repeat many: mirrored and
    copied entries); the same steps in the same order, hence the same result.

    Parameters
    ----------
    exprs : list of sympy.Expr

    Returns
    -------
    replacements : list of (Symbol, Expr)
        The terms ``cse_0``, ``cse_1``, ... in order.
    reduced : list of sympy.Expr
    """
    try:
        from sympy.simplify.cse_main import (
            basic_optimizations,
            opt_cse,
            postprocess_for_cse,
            preprocess_for_cse,
            tree_cse,
        )
    except ImportError:  # another SymPy layout: the plain call
        return sp.cse(exprs, symbols=sp.numbered_symbols("cse_"), optimizations="basic")

    def memo(fn):
        done: dict = {}
        return lambda e: done[e] if e in done else done.setdefault(e, fn(e, basic_optimizations))

    pre, post = memo(preprocess_for_cse), memo(postprocess_for_cse)
    reduced = [pre(e) for e in exprs]
    repl, reduced = tree_cse(reduced, sp.numbered_symbols("cse_"), opt_cse(reduced, "canonical"),
                             "canonical", ())
    return [(sym, post(sub)) for sym, sub in repl], [post(e) for e in reduced]


def one_line_per_value(entries, block) -> list[tuple[int, Line]]:
    """One chained assignment per distinct value of a block: ``c[152] = c[174] = cse_33  #
    C[0, 8], C[2, 6]``.

    ``entries`` are ``(index, targets, value, labels)`` in output order: ``index`` the
    entry's place in c (``block(index)`` its block), ``targets`` its place and, in a
    symmetric block, its mirror.  Entries of one block whose reduced expressions are equal
    (after the CSE these are names and numbers) share the line of the first of them, which
    evaluates the value once and states the equality; the comment names every target, in
    order.

    Parameters
    ----------
    entries : list of (index, targets, value, labels)
        The entries in output order.
    block : callable
        Index in c -> start of its block (``Layout.block``).

    Returns
    -------
    list of (int, Line)
        ``(position of the first entry, line)`` in output order.
    """
    groups: dict = {}
    for pos, (index, targets, value, labels) in enumerate(entries):
        group = groups.setdefault((block(index), value), (pos, [], []))
        group[1].extend(targets)
        group[2].extend(labels)
    return [(pos, Line(" = ".join(targets), code(value), ", ".join(labels)))
            for (_, value), (pos, targets, labels) in groups.items()]
