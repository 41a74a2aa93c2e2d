"""Work sharing between the threads of a parallel kernel.

Numba's ``prange`` hands every thread one equal, contiguous share of the iterations, fixed
before the loop starts (with the OpenMP and workqueue layers alike, whatever
``numba.set_parallel_chunksize`` says: the chunks are still dealt out in advance).  A call is
then as slow as its slowest thread: a thread preempted for a few milliseconds, or on a core
another process or virtual machine is sharing, leaves its whole share waiting.  The batch
sweeps (:mod:`.frequency`) instead start one worker per thread and let each claim the next
small work item from a shared counter, :func:`fetch_add`, until none is left: a delayed
thread claims fewer items and the others finish its share.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic
from numba.np.ufunc.parallel import _launch_threads


@intrinsic
def team_size(typingctx):
    """``numba.get_num_threads()`` for compiled code that Numba can cache: a call of the
    threading layer's ``get_num_threads`` symbol, as the parfor lowering makes (Numba's own
    overload calls it through a ctypes pointer, which keeps a kernel out of the on-disk
    cache)."""
    _launch_threads()

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(cgutils.intp_t, []),
                                            "get_num_threads")
        return builder.call(fn, [])

    return types.intp(), codegen


@intrinsic
def fetch_add(typingctx, counter, value):
    """Atomically ``old = counter[0]; counter[0] += value``; returns ``old``.

    counter : (n,) int64 array shared by the threads; value : integer.  Relaxed (monotonic)
    ordering: each item is claimed by exactly one thread; what the items write is ordered by
    the end of the parallel region, not by this counter.
    """
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, signature.args[0], arr,
                                       [context.get_constant(types.intp, 0)])
        inc = context.cast(builder, args[1], signature.args[1], types.int64)
        return builder.atomic_rmw("add", ptr, inc, "monotonic")

    return types.int64(counter, value), codegen
