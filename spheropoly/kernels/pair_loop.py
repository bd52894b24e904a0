"""The pair loop: every listed pair's forces in parallel blocks; each pair's damping.

The forces are kernels.contact's; the damping coefficient is computed once per pair at each
list build.

Each pair writes only its own row of ``out``: no atomics, the same result for any thread
count and block.
"""

import numba as nb
import numpy as np

from .contact import KIND_GRAIN, KIND_WALL, pair_forces
from .laws import damping_coefficient
from .options import HOT


@nb.njit(**HOT)
def pair_damping(n_pairs, pair_i, pair_j, pair_kind, inv_mass, law_gg, law_gw, pair_gamma):
    """Each listed pair's damping coefficient γ_n = 2ζ√(m* k_n) (or the γ_n given)
    [force·time/length], m* = 1/(1/m_i + 1/m_j) (a wall: m_i), into ``pair_gamma``.

    Constant while a pair is listed: computed once per list build, not per contact and step
    (a square root and a division per contact; in a settled pile most listed pairs touch).
    """
    for p in range(n_pairs):
        i = pair_i[p]
        if pair_kind[p] == KIND_GRAIN:
            inv_m = inv_mass[i] + inv_mass[pair_j[p]]
            law = law_gg
        else:
            inv_m = inv_mass[i]
            law = law_gw
        pair_gamma[p] = damping_coefficient(law, 1.0 / inv_m if inv_m > 0.0 else 0.0)


# the fewest pairs per block of the parallel pair loop. A block is one call of pair_forces,
# whose arrays cost ~0.35 µs to pass (measured with its 30 arrays as separate arguments,
# before they came as records: 5 ns a pair at 64 pairs a block, settled disks): the loop
# makes four blocks per thread, none smaller than this
PAIR_BLOCK = 64
BLOCKS_PER_THREAD = 4


@nb.njit(**HOT)
def scatter_rows(p0, p1, pair_i, pair_j, pair_kind, out, sums):
    """Add the rows of pairs ``p0`` … ``p1`` − 1 to their grains' ``sums`` ``[N, 5]`` (force x,
    y, torque [force, force, force·length], worst overlap ratio [-], share of the dissipated
    energy [energy]), the operations of kernels.integrate._sum_pairs in the same order.

    Called with the pairs in increasing order (the serial kernels), each grain receives its
    pairs in increasing order — the order of its list ``g_plist`` (kernels.broadphase) that
    _sum_pairs follows — so the sums are bitwise the same, without the gather: reading a
    grain's rows back, scattered in memory, behind a load of the list entry, was two thirds
    of the per-grain passes of a settled disk step (perf, benchmarks/sittings/2026-12-22-amd-3/).
    """
    for p in range(p0, p1):
        i = pair_i[p]
        wall = pair_kind[p] == KIND_WALL
        share = 1.0 if wall else 0.5
        w = out[p, 6]
        lost = share * out[p, 4]
        sums[i, 0] += out[p, 0]
        sums[i, 1] += out[p, 1]
        sums[i, 2] += out[p, 2]
        if w > sums[i, 3]:
            sums[i, 3] = w
        sums[i, 4] += lost
        if not wall:
            j = pair_j[p]
            sums[j, 0] -= out[p, 0]
            sums[j, 1] -= out[p, 1]
            sums[j, 2] += out[p, 3]
            if w > sums[j, 3]:
                sums[j, 3] = w
            sums[j, 4] += lost


@nb.njit(cache=True, parallel=True)
def all_pair_forces(n_pairs, lists, grains, shapes, walls, laws, consts, out, sums):
    """:func:`pair_forces` of pairs 0 … ``n_pairs`` − 1, in parallel blocks (each pair
    into its own row of ``out``: no atomics, the same result for any thread count and block).
    The records are kernels/records.py's. With ``consts[5]`` > 0 (the serial kernels) each
    block's rows are also added to the grains' ``sums`` (:func:`scatter_rows`).

    Blocks, each a call: numba's parallel passes (fusion, pre-lowering, lowering) grow faster
    than linearly with a loop's body, and the contact code inlined into a parallel loop was
    the largest part of a cold compile (77 s for this loop alone). The block function is
    compiled by the plain pipeline; a few large blocks per thread keep its calls cheap.
    """
    size = max(PAIR_BLOCK, -(-n_pairs // (BLOCKS_PER_THREAD * max(1, int(consts[3])))))
    n_blocks = (n_pairs + size - 1) // size
    scatter = consts[5] > 0.0
    for g in range(sums.shape[0] if scatter else 0):  # (a loop: an array expression here
        for c in range(5):                            # would be one more parallel region)
            sums[g, c] = 0.0
    for b in nb.prange(n_blocks):
        p0 = np.int64(b) * size
        p1 = min(p0 + size, np.int64(n_pairs))
        pair_forces(p0, p1, lists, grains, shapes, walls, laws, consts, out)
        if scatter:  # the serial kernels only: the blocks in order, one thread
            scatter_rows(p0, p1, lists.pair_i, lists.pair_j, lists.pair_kind, out, sums)
