"""activemount._kernels.helpers: the small Numba helpers generated straight-line code calls."""

from __future__ import annotations

import numpy as np

# --- helpers the generated code calls (activemount._kernels.helpers) ----------------------------

def test_pair_helpers_are_complex_arithmetic():
    """cinv and cmul on (re, im) pairs against Python's complex arithmetic at seeded random
    values: relative 4 eps (the same real formulas; CPython's complex division scales)."""
    from activemount._kernels.helpers import cinv, cmul

    rng = np.random.default_rng(5)
    for a, b in rng.standard_normal((50, 2, 2)) * 10.0 ** rng.integers(-3, 4, (50, 2, 1)):
        za, zb = complex(*a), complex(*b)
        for got, want in ((complex(*cinv(*a)), 1 / za), (complex(*cmul(*a, *b)), za * zb)):
            assert abs(got - want) <= 4 * np.finfo(float).eps * abs(want), (a, b)
    assert cmul(1.5, -2.0, 0.25, 4.0) == (1.5 * 0.25 - -2.0 * 4.0, 1.5 * 4.0 + -2.0 * 0.25)
    q = 1.0 / (3.0 * 3.0 + 4.0 * 4.0)
    assert cinv(3.0, 4.0) == (3.0 * q, -4.0 * q)  # exactly the formula lanes.py emitted


def test_outer_helpers_add_to_the_upper_triangle_only():
    """add_square_upper adds w w^T, add_sym_outer_upper u v^T + v u^T, on the given DOFs,
    upper triangle of the block, nothing else (the generated Jacobian mirrors the lower
    triangle itself)."""
    from activemount._kernels.helpers import add_square_upper, add_sym_outer_upper

    n, start, cols = 4, 3, (0, 2, 3)
    w, u = np.array([1.0, -2.0, 0.5]), np.array([0.25, 3.0, -1.5])
    for add, args, full in ((add_square_upper, (tuple(w),), np.outer(w, w)),
                            (add_sym_outer_upper, (tuple(u), tuple(w)),
                             np.outer(u, w) + np.outer(w, u))):
        dc = np.full((2, start + n * n + 2), 7.0)
        add(dc, 1, start, n, cols, *args)
        block = np.full((n, n), 7.0)
        for a, ca in enumerate(cols):
            for b, cb in enumerate(cols):
                if ca <= cb:
                    block[ca, cb] += full[a, b]
        assert np.array_equal(dc[1, start:start + n * n].reshape(n, n), block), add
        assert np.all(dc[0] == 7.0) and np.all(dc[1, :start] == 7.0) and np.all(dc[1, -2:] == 7.0)
