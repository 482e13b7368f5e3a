"""Memory hints for the event loop: ask for a cache line before it is needed.

A large system (10^5 particles and more) no longer fits in the processor's caches, and the
event loop's loads form chains: the next event names a particle, the particle its neighbour
list, the list its neighbours.  A branch that depends on a loaded value (a pair receding or
not) is mispredicted about half the time, and the processor does not issue the loads behind
a mispredicted branch until the value arrives, so the neighbours' lines come one after the
other.  :func:`prefetch` asks for a line at once, with no branch in between; it changes no
value, so no event changes (docs/generator.md, "How it is fast").
"""

from __future__ import annotations

import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def _prefetch(_typingctx, arr, idx):
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        zero = context.get_constant(types.intp, 0)
        index = context.cast(builder, args[1], sig.args[1], types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [index] + [zero] * (aryty.ndim - 1),
                                       wraparound=False)
        ptr = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [ptr.type, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        # a read (0), kept in every cache level (locality 3), of data (1)
        builder.call(fn, [ptr, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return types.void(arr, idx), codegen


def _no_prefetch(arr, idx):
    """Plain Python (``NUMBA_DISABLE_JIT=1``): a hint has nothing to do."""


#: ``prefetch(arr, i)``: ask for the cache line that holds ``arr[i]`` (``arr[i, 0, ...]`` of an
#: array of more dimensions); an index past the end is harmless (a prefetch never faults)
prefetch = _no_prefetch if numba.config.DISABLE_JIT else _prefetch
