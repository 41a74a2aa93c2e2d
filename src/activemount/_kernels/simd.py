"""Vector width of the frequency sweep's lane loop.

LLVM's x86 cost model prefers 256-bit vectors even where AVX-512 is present (the
``prefer-256-bit`` tuning of most Intel CPUs, against the clock penalty of heavy 512-bit
code on older cores), so the loop over a block's 16 frequencies (``solve_sym_block``) runs
4 lanes an iteration.  :func:`prefer_wide_vectors` marks the function it is called from with
``"prefer-vector-width"="512"``: on an AVX-512 CPU the loop vectoriser takes 8 lanes of
float64 an iteration, the same operations on each lane; elsewhere the attribute asks for
more than the CPU has and changes nothing.
"""

from __future__ import annotations

from numba import types
from numba.core.extending import intrinsic

#: LLVM string attributes of the calling function
WIDE = ('"prefer-vector-width"="512"', '"min-legal-vector-width"="512"')


@intrinsic
def prefer_wide_vectors(typingctx):
    """Mark the LLVM function lowering this call with :data:`WIDE`; no code."""

    def codegen(context, builder, signature, args):
        attrs = builder.function.attributes
        for attr in WIDE:
            # llvmlite's FunctionAttributes checks names against the enum attributes it
            # knows; a string attribute is written into the IR as it is.  Should a later
            # llvmlite store them otherwise, the hint is skipped (same results, 4 lanes)
            if isinstance(attrs, set):
                set.add(attrs, attr)
        return context.get_dummy_value()

    return types.none(), codegen
