"""activemount._kernels.simd: the vector-width hint on the function it is called from, and
nothing else (the same results)."""

import numpy as np
from numba import njit

from activemount._kernels.simd import WIDE, prefer_wide_vectors


@njit(cache=False)
def _wide(x, y):
    prefer_wide_vectors()
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = x[i] * y[i] + x[i]
    return out


@njit(cache=False)
def _plain(x, y):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = x[i] * y[i] + x[i]
    return out


def test_the_hint_changes_no_result():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=1003), rng.normal(size=1003)
    assert np.array_equal(_wide(x, y), _plain(x, y))
    assert np.array_equal(_wide(x, y), x * y + x)


def test_the_hint_marks_the_calling_function_only():
    """The preferred width stands in the optimised IR of the function that called the
    intrinsic, not in the other one (LLVM recomputes ``min-legal-vector-width`` itself, so
    only the preference is looked for)."""
    x = np.ones(4)
    _wide(x, x)
    _plain(x, x)
    wide_ir = "\n".join(_wide.inspect_llvm().values())
    plain_ir = "\n".join(_plain.inspect_llvm().values())
    assert WIDE[0] == '"prefer-vector-width"="512"'
    assert WIDE[0] in wide_ir and "vector-width" not in plain_ir
