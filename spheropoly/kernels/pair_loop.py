"""The pair loop: every listed pair's forces in parallel blocks; each pair's damping.

The forces are kernels.contact's; the damping coefficient is computed once per pair at each
list build.

Each pair writes only its own row of ``out``: no atomics, the same result for any thread
count and block.
"""

import numba as nb
import numpy as np

from .contact import KIND_GRAIN, pair_forces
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


@nb.njit(cache=True, parallel=True)
def all_pair_forces(n_pairs, lists, grains, shapes, walls, laws, consts, out):
    """:func:`pair_forces` of pairs 0 … ``n_pairs`` − 1, in parallel blocks (each pair
    into its own row of ``out``: no atomics, the same result for any thread count and block).
    The records are kernels/records.py's. Returns the largest overlap ratio ``out[p, 6]``
    of all pairs [-] (a max, the same for any block order).

    Blocks, each a call: numba's parallel passes (fusion, pre-lowering, lowering) grow faster
    than linearly with a loop's body, and the contact code inlined into a parallel loop was
    the largest part of a cold compile (77 s for this loop alone). The block function is
    compiled by the plain pipeline; a few large blocks per thread keep its calls cheap.
    """
    size = max(PAIR_BLOCK, -(-n_pairs // (BLOCKS_PER_THREAD * max(1, int(consts[3])))))
    n_blocks = (n_pairs + size - 1) // size
    deepest = 0.0
    for b in nb.prange(n_blocks):
        p0 = np.int64(b) * size
        deepest = max(deepest, pair_forces(p0, min(p0 + size, np.int64(n_pairs)), lists,
                                           grains, shapes, walls, laws, consts, out))
    return deepest
