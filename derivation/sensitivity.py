"""Derived parameter sensitivities of the coefficient vector: dM/dp, dC/dp, dK/dp, dB/dp, ...

The generated ``coefficients(p, c)`` kernel fills the coefficient vector c (NCOEF,) with the
dense row-major blocks M, C, K, B, L, Q, T and Pi.  This module differentiates every
structurally non-zero entry with respect to every parameter in SymPy, so the generated
``coefficient_jacobian(p, dc)`` kernel fills dc (NPARAM, NCOEF) = dc/dp exactly — the input
of the runtime's dH/dp = -Z^-1 (dZ/dp) Z^-1 B u (``activemount.fit``), with no finite
differences.

Many rows of dc/dp repeat each other block by block: C and K are assembled from the same
element geometry, so dC/dc_i (in the C block) equals dK/dk_i (in the K block) for every
element, and identical elements give identical rows.  :func:`split_repeated_segments` finds
those repeats at derivation time, so the kernel computes each distinct segment once and
fills the others by a slice copy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from .model import SymbolicModel


def coefficient_sensitivities(model: SymbolicModel,
                              layout: Sequence[tuple[int, sp.Expr]]) -> list[tuple[int, int, sp.Expr]]:
    """Sparse dc/dp of the coefficient vector.

    Parameters
    ----------
    model : SymbolicModel
        Its ``params`` (topology order) are the differentiation variables.
    layout : sequence of (int, Expr)
        ``(coefficient index, expression)`` of every structurally non-zero coefficient (the
        flat layout that ``kernel_spec`` renders into ``coefficients``).

    Returns
    -------
    list of (param index, coefficient index, Expr)
        Every non-zero derivative, ordered by parameter then coefficient.
    """
    out, done = [], {}
    for pi, sym in enumerate(model.params):
        for ci, expr in layout:
            if sym not in expr.free_symbols:
                continue
            if (expr, sym) not in done:  # mirrored entries of symmetric blocks: once
                done[expr, sym] = sp.diff(expr, sym)
            d = done[expr, sym]
            if d != 0:
                out.append((pi, ci, d))
    return out


@dataclass(frozen=True)
class SegmentCopy:
    """``dc[row, start:stop] = dc[src_row, src_start:src_start + stop - start]``: a segment
    of one block of row ``row`` equal, entry for entry, to one already computed."""

    row: int
    start: int
    stop: int
    src_row: int
    src_start: int


def split_repeated_segments(entries: Sequence[tuple[int, int, sp.Expr]],
                            blocks: Sequence[tuple[int, int]]
                            ) -> tuple[list[tuple[int, int, sp.Expr]], list[SegmentCopy]]:
    """Separate the distinct segments of dc/dp from those that repeat one of them.

    A segment is the part of one row (parameter) that falls in one block of c.  Two segments
    repeat each other when their blocks have the same size and they hold the same
    expressions at the same positions within the block (dC/dc_i and dK/dk_i, or the rows of
    two identical elements).  Only segments of two or more entries are copied.

    Parameters
    ----------
    entries : sequence of (param index, coefficient index, Expr)
        From :func:`coefficient_sensitivities`, ordered by parameter then coefficient.
    blocks : sequence of (start, size)
        The blocks of c (emitters.layout.BLOCK_ORDER), covering every coefficient index.

    Returns
    -------
    explicit : list of (param index, coefficient index, Expr)
        The entries to compute, in the order of ``entries``.
    copies : list of SegmentCopy
        Slice copies whose sources are all among ``explicit``, in row order.
    """
    def block_of(ci):
        return next((s, n) for s, n in blocks if s <= ci < s + n)

    segments: dict = {}
    for pi, ci, e in entries:
        segments.setdefault((pi, block_of(ci)), []).append((ci, e))
    seen: dict = {}
    explicit, copies = [], []
    for (pi, (start, size)), seg in segments.items():
        key = (size, tuple((ci - start, e) for ci, e in seg))
        if len(seg) >= 2 and key in seen:
            src_row, src_block = seen[key]
            lo, hi = seg[0][0] - start, seg[-1][0] - start + 1
            copies.append(SegmentCopy(pi, start + lo, start + hi, src_row, src_block + lo))
            continue
        seen.setdefault(key, (pi, start))
        explicit += [(pi, ci, e) for ci, e in seg]
    return explicit, copies
