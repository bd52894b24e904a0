"""A team of worker threads that stays together for a whole kernel call: phases of chunks.

numba's ``prange`` opens a parallel region per loop: the OpenMP runtime wakes the worker
threads and joins them again at its end, several µs per region on this host's two cores
(benchmarks/sittings/2026-12-22-amd-6/barrier_1.md, written by benchmarks/barrier.py; a step
had two regions). The step loop of kernels/integrate.py instead opens one region per call,
``for w in prange(threads)``, and its threads run the steps' phases (the pair forces, the
per-grain pass) side by side, meeting at the end of each phase as LAMMPS's ranks do.

A phase is cut into chunks (ranges of pairs or grains). Each chunk is *claimed* before it is
run: ``claim(sync, c, phase)`` raises the chunk's claim stamp to the phase's number with one
atomic maximum and succeeds for the one thread that raised it. A worker runs its own chunks
first, then claims any chunk still unclaimed (a late thread's share goes to the one that is
free). Every run chunk is counted on one cumulative counter; the thread whose count ends the
phase (the *finisher*) does the serial work between phases (events, the rebuild decision,
the next phase's set-up) and *publishes* the next phase's word (number, kind, chunk count);
the other threads spin until it changes.

No thread ever waits for a chunk that nobody has claimed, only for chunks being run by a
thread that is running, and for the finisher: the protocol cannot deadlock even if numba ran
the ``prange`` iterations one after the other (then the first does all the work and the
others find the team dismissed). Which thread runs a chunk does not change its result: a
pair's forces go to its own row, a grain's update to its own state, and the finisher
combines the chunks' partial results in chunk order.

``sync`` (int64) holds the counters, each on a cache line of its own (8 int64 apart): the
phase's word (its number, kind and chunk count; < 0: dismissed), the run-chunk count, the
count that ends the phase, then the claim stamp of each chunk.
"""

import numba as nb
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from .options import INNER

LINE = 8  # int64 per cache line
GEN = 0
DONE = LINE
TARGET = 2 * LINE
CLAIMS = 3 * LINE
DISMISSED = -1

# chunks per worker: a late or slowed thread's chunks can go to the other (a finer cut costs
# a claim, one atomic, per chunk)
CHUNKS_PER_WORKER = 4


def sync_size(threads):
    """Length of the ``sync`` array for a team of ``threads``."""
    return CLAIMS + LINE * CHUNKS_PER_WORKER * max(1, threads)


def _item_pointer(context, builder, signature, args):
    ary_type = signature.args[0]
    ary = context.make_array(ary_type)(context, builder, args[0])
    return cgutils.get_item_pointer(context, builder, ary_type, ary, [args[1]])


def _int64_rmw(op):
    """An intrinsic ``f(array, index, value)``: the atomic read-modify-write ``op`` of
    ``array[index]`` with ``value`` (sequentially consistent); returns the value before."""

    @intrinsic
    def rmw(typingctx, array, index, value):
        if not (isinstance(array, types.Array) and array.dtype == types.int64):
            return None

        def codegen(context, builder, signature, args):
            ptr = _item_pointer(context, builder, signature, args)
            return builder.atomic_rmw(op, ptr, args[2], "seq_cst")

        return types.int64(array, types.int64, types.int64), codegen

    return rmw


fetch_add = _int64_rmw("add")
fetch_max = _int64_rmw("max")
exchange = _int64_rmw("xchg")


@intrinsic
def spin_pause(typingctx):
    """The CPU's spin-wait hint (x86 ``pause``: the spinning core yields its pipeline to a
    sibling and to the hypervisor); nothing on other targets."""

    def codegen(context, builder, signature, args):
        if builder.module.triple.startswith(("x86_64", "i686", "i386")):
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), []), "llvm.x86.sse2.pause")
            builder.call(fn, [])
        return context.get_dummy_value()

    return types.none(), codegen


@nb.njit(**INNER)
def load(sync, index):
    """``sync[index]`` read atomically (an add of 0)."""
    return fetch_add(sync, index, 0)


# a phase's word (sync[GEN]): its number, its kind and its chunk count in one int64, so that
# a thread reads the three together with one atomic load (a thread that comes late may find
# the next phase's set-up written already: it must not mix the two)
_KIND_BIT = 1 << 20
_NUMBER = 1 << 21


@nb.njit(inline="always", **INNER)
def phase_word(number, kind, chunks):
    return number * _NUMBER + kind * _KIND_BIT + chunks


@nb.njit(inline="always", **INNER)
def number_of(word):
    return word // _NUMBER


@nb.njit(inline="always", **INNER)
def kind_of(word):
    return (word // _KIND_BIT) % 2


@nb.njit(inline="always", **INNER)
def chunks_of(word):
    return word % _KIND_BIT


@nb.njit(**INNER)
def start(sync, kind, chunks):
    """Set the team's counters for a new region whose first phase is of ``kind`` (0 or 1)
    with ``chunks`` chunks (< 2²⁰; called before the region opens, by one thread)."""
    for k in range(sync.shape[0]):
        sync[k] = 0
    sync[TARGET] = chunks
    exchange(sync, GEN, phase_word(1, kind, chunks))


@nb.njit(**INNER)
def claim(sync, chunk, number):
    """Claim ``chunk`` of phase ``number``: True for the one thread that gets it."""
    return fetch_max(sync, CLAIMS + LINE * chunk, number) < number


@nb.njit(**INNER)
def chunk_done(sync):
    """Count a run chunk; True for the thread whose chunk ended the phase (the finisher)."""
    return fetch_add(sync, DONE, 1) == load(sync, TARGET) - 1


@nb.njit(**INNER)
def publish(sync, number, kind, chunks):
    """The finisher of phase ``number`` starts the next, of ``kind`` with ``chunks`` chunks
    (its inputs written before this call are seen by every thread that sees the new word)."""
    exchange(sync, TARGET, load(sync, TARGET) + chunks)
    exchange(sync, GEN, phase_word(number + 1, kind, chunks))


@nb.njit(**INNER)
def dismiss(sync):
    """The finisher ends the region: every thread returns."""
    exchange(sync, GEN, DISMISSED)


@nb.njit(**INNER)
def wait(sync, seen):
    """Spin until the phase word differs from ``seen``; returns it (< 0: dismissed)."""
    while True:
        word = load(sync, GEN)
        if word != seen:
            return word
        spin_pause()


@nb.njit(inline="always", **INNER)
def nth_chunk(w, i, threads, chunks):
    """The ``i``-th chunk worker ``w`` tries to claim: its own share [lo, hi) first, in
    order, then the others' from the far end (where their owners come last)."""
    per = -(-chunks // threads)
    lo = min(chunks, w * per)
    hi = min(chunks, lo + per)
    mine = hi - lo
    if i < mine:
        return lo + i
    if i - mine < chunks - hi:
        return chunks - 1 - (i - mine)
    return lo - 1 - (i - mine - (chunks - hi))
