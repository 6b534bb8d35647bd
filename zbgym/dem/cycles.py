"""The processor's time-stamp counter, readable from compiled code: the kernel times each
thread's share of the pair forces with it (kernels.balance_rows), and zbgym.verify.regions
times every pass. Constant-rate on x86 hosts with `constant_tsc` (lscpu); only differences
within one run are used, never absolute times."""
from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def cycles(typingctx):
    """llvm.readcyclecounter: rdtsc on x86."""
    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


@njit(cache=True)
def now():
    """The counter, called from Python."""
    return cycles()
