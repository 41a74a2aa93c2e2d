"""Small Numba helpers that generated straight-line code calls.

- ``cinv``, ``cmul``: complex reciprocal and product on (re, im) pairs of floats, for the
  frequency sweep's generated elimination (``sweep_solve_lane``, emitted by
  derivation/lanes.py), which keeps real and imaginary parts apart so that LLVM vectorises
  the loop over a block's frequencies with every value a real scalar.  ``inline="always"``
  inlines them at Numba IR level, where they take the caller's floating-point flags; each
  computes exactly the real operations, in the order, that the generated code wrote out line
  by line before.
- ``add_square_upper``, ``add_sym_outer_upper``: the upper triangle of w w^T, or of
  u v^T + v u^T, added to one row of dc/dp: the derivative of K (or C) by an element's
  stiffness (damping) or by a position, as outer products of the elements' deflection maps
  (``coefficient_jacobian_mck``, derivation/emitters/coefficients.py).

A generated module imports the helpers it calls; its derivation hash covers this file
(derivation/render.py), so changing a helper makes ``make derive`` rewrite the modules that
call it (and so invalidates Numba's cache of them).
"""

from __future__ import annotations

from numba import njit

INLINE = {"cache": True, "error_model": "numpy", "inline": "always"}


@njit(**INLINE)
def cinv(ar, ai):
    """1 / a for a = ar + i ai: (ar q, -ai q) with q = 1 / (ar^2 + ai^2)."""
    q = 1.0 / (ar * ar + ai * ai)
    return ar * q, -ai * q


@njit(**INLINE)
def cmul(ar, ai, br, bi):
    """a b: (ar br - ai bi, ar bi + ai br)."""
    return ar * br - ai * bi, ar * bi + ai * br


@njit(cache=True, error_model="numpy")
def add_square_upper(dc, row, start, n, cols, w):
    """dc[row, start + cols[a] n + cols[b]] += w[a] w[b] for a <= b.

    The upper triangle (cols ascending) of the (n, n) row-major block at ``start`` of row
    ``row`` of dc gains w w^T on the DOFs ``cols``; ``cols`` is a tuple of ints, ``w`` a
    tuple of floats of the same length.
    """
    for a in range(len(cols)):
        base = start + cols[a] * n
        for b in range(a, len(cols)):
            dc[row, base + cols[b]] += w[a] * w[b]


@njit(cache=True, error_model="numpy")
def add_sym_outer_upper(dc, row, start, n, cols, u, v):
    """dc[row, start + cols[a] n + cols[b]] += u[a] v[b] + v[a] u[b] for a <= b: the upper
    triangle of u v^T + v u^T (see :func:`add_square_upper`)."""
    for a in range(len(cols)):
        base = start + cols[a] * n
        for b in range(a, len(cols)):
            dc[row, base + cols[b]] += u[a] * v[b] + v[a] * u[b]
