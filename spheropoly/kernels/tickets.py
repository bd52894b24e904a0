"""Blocks of a parallel loop handed out as the threads get free, not fixed in advance.

numba's ``prange`` splits a loop into one equal share per thread (its OpenMP layer's static
schedule). On this project's two-core hosts one core is at times slower than the other (the
free-fall step's two-thread figure is bimodal, benchmarks/sittings/2026-12-22-amd-4/), and
some blocks of pairs cost more than others (pairs in contact against pairs apart): the
faster thread then waits at the loop's end. In benchmarks/peers' hexagon gas the waiting
was 13 % of all samples (benchmarks/profile_step.py, sittings/2026-12-22-amd-6/).

Here the loop runs one ``prange`` iteration per thread, a *worker*, and the blocks are cut
into one run per worker. A worker takes the blocks of its own run first, one by one from a
counter incremented atomically (:func:`take`), then helps with the other runs the same way:
a block is done exactly once, by whoever takes its ticket first. When the threads keep pace
each works through its own run, the grains it had the step before (their cache lines stay
on its core); when one falls behind, the other finishes its run. Which thread does a block
changes no number: each block writes only its own rows, and the loops' reductions (sums of
counts, minima, maxima) do not depend on the order.

``tickets``: int64 ``[8 × workers]``, one counter per run, 64 bytes apart (one cache line
each); zeroed by :func:`reset` before each loop, outside it.
"""

import numba as nb
from numba.core import cgutils, types
from numba.extending import intrinsic

from .options import INNER

# counters this many int64 apart: one 64-byte cache line each
SPACING = 8


@intrinsic
def _fetch_add(typingctx, array, index):
    """``array[index] += 1`` as one atomic step; returns the value before (int64)."""
    if not (isinstance(array, types.Array) and array.dtype == types.int64):
        return None
    sig = types.int64(array, types.int64)

    def codegen(context, builder, signature, args):
        ary_type = signature.args[0]
        ary = context.make_array(ary_type)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, ary_type, ary, [args[1]])
        return builder.atomic_rmw("add", ptr, context.get_constant(types.int64, 1), "monotonic")

    return sig, codegen


@nb.njit(**INNER)
def reset(tickets, workers):
    """Every run's counter to 0 (before a loop, outside it)."""
    for w in range(workers):
        tickets[w * SPACING] = 0


@nb.njit(**INNER)
def take(tickets, run, per_run):
    """The next block of run ``run`` (0 … ``per_run`` − 1), or −1 once all are taken."""
    b = _fetch_add(tickets, run * SPACING)
    return b if b < per_run else -1
