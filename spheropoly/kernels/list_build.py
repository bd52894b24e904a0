"""The list build: cell lists, each grain's pairs and features packed, springs carried over.

Cell lists, then each grain's pairs and features (kernels.broadphase) into its slot, packed
in grain order, tangential springs carried over by key, and the per-grain pair lists.

:func:`rebuild` is compiled by numba's plain pipeline; its three parallel passes are small
functions of their own (numba's parallel passes grow with the function they run over, see
kernels.grain_pass). Each pass is a plain compiled function over grains ``i0 … i1 − 1``
(``*_block``) and a small parallel loop over blocks that calls it; block b works with row b
of ``scratch`` (int64 ``[blocks, 2·max vertices + N]``: its buffers), so the block count is
that array's row count. Every grain writes only its own slots, so the lists are the same
for any block count.

The staging lists ``staging`` = (pair i, j, kind, first feature, feature side, vertex, edge,
key, gap) and the counts ``g_count`` are those of :func:`rebuild`.
"""

import math

import numba as nb
import numpy as np

from .broadphase import OK, OUT_OF_DOMAIN, OVERFLOW_FEATURES, OVERFLOW_PAIRS, _grain_lists
from .contact import KIND_GRAIN


@nb.njit(cache=True)
def _stage_block(i0, i1, row, staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad,
                 s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head,
                 cell_next, g_skin, staging, pair_i, pair_j, pair_kind, f_start, f_side, f_v,
                 f_e, f_key, f_gap, g_count, scratch, grid_meta, grid_start, grid_cells,
                 grid_edges):
    """Pairs and features of grains ``i0 … i1 − 1`` into their slots of the staging lists
    (``staged``), or only counted (the slots are too small: the first build); each grain's
    true counts into ``g_count[2:4, i]``."""
    t_pi, t_pj, t_pk, t_fs, t_side, t_v, t_e, t_key, t_gap = staging
    n = pos.shape[0]
    maxv = (scratch.shape[1] - n) // 2
    vbuf = scratch[row, :maxv]
    ebuf = scratch[row, maxv:2 * maxv]
    partners = scratch[row, 2 * maxv:]
    # typed values, not literals, for _grain_lists: one compiled copy for every call
    yes = np.bool_(True)
    no = np.bool_(False)
    zero = np.int64(0)
    for i in range(i0, i1):
        g_count[2, i] = 0
        g_count[3, i] = 0
        if not active[i]:
            continue
        if staged:
            np_i, nf_i = _grain_lists(
                np.int64(i), yes, g_count[4, i], g_count[5, i], pos, g_rot, active, shape_of,
                gvoff, wv, s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell,
                cell_head, cell_next, g_skin, t_pi, t_pj, t_pk, t_fs, t_side, t_v, t_e, t_key,
                t_gap, g_count[4, i + 1], g_count[5, i + 1], vbuf, ebuf, partners, grid_meta,
                grid_start, grid_cells, grid_edges)
        else:
            np_i, nf_i = _grain_lists(
                np.int64(i), no, zero, zero, pos, g_rot, active, shape_of, gvoff, wv, s_cnt,
                s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head,
                cell_next, g_skin, pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key,
                f_gap, zero, zero, vbuf, ebuf, partners, grid_meta, grid_start, grid_cells,
                grid_edges)
        g_count[2, i] = np_i
        g_count[3, i] = nf_i


@nb.njit(cache=True)
def _pack_block(i0, i1, row, staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad,
                s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head,
                cell_next, g_skin, staging, pair_i, pair_j, pair_kind, f_start, f_side, f_v,
                f_e, f_key, f_gap, g_count, scratch, grid_meta, grid_start, grid_cells,
                grid_edges):
    """Copy the slots of grains ``i0 … i1 − 1`` to their places in the lists (offsets in
    ``g_count[0:2]``); a grain that outgrew its slot is generated again in place."""
    t_pi, t_pj, t_pk, t_fs, t_side, t_v, t_e, t_key, t_gap = staging
    n = pos.shape[0]
    maxv = (scratch.shape[1] - n) // 2
    vbuf = scratch[row, :maxv]
    ebuf = scratch[row, maxv:2 * maxv]
    partners = scratch[row, 2 * maxv:]
    yes = np.bool_(True)
    max_pairs = pair_i.shape[0]
    cap_f = f_side.shape[0]
    for i in range(i0, i1):
        if not active[i]:
            continue
        fits = (staged and g_count[2, i] <= g_count[4, i + 1] - g_count[4, i]
                and g_count[3, i] <= g_count[5, i + 1] - g_count[5, i])
        if fits:
            p0 = g_count[4, i]
            q0 = g_count[0, i]
            shift = g_count[1, i] - g_count[5, i]
            for a in range(g_count[2, i]):
                pair_i[q0 + a] = t_pi[p0 + a]
                pair_j[q0 + a] = t_pj[p0 + a]
                pair_kind[q0 + a] = t_pk[p0 + a]
                f_start[q0 + a] = t_fs[p0 + a] + shift
            f0 = g_count[5, i]
            h0 = g_count[1, i]
            for a in range(g_count[3, i]):
                f_side[h0 + a] = t_side[f0 + a]
                f_v[h0 + a] = t_v[f0 + a]
                f_e[h0 + a] = t_e[f0 + a]
                f_key[h0 + a] = t_key[f0 + a]
                f_gap[h0 + a] = t_gap[f0 + a]
        else:
            _grain_lists(
                np.int64(i), yes, g_count[0, i], g_count[1, i], pos, g_rot, active, shape_of,
                gvoff, wv, s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell,
                cell_head, cell_next, g_skin, pair_i, pair_j, pair_kind, f_start, f_side, f_v,
                f_e, f_key, f_gap, max_pairs, cap_f, vbuf, ebuf, partners, grid_meta, grid_start,
                grid_cells, grid_edges)


@nb.njit(cache=True, parallel=True)
def stage_grains(staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound,
                 wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head, cell_next,
                 g_skin, staging, pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key,
                 f_gap, g_count, scratch, grid_meta, grid_start, grid_cells, grid_edges):
    """:func:`_stage_block` over every grain, one block per row of ``scratch``."""
    n = pos.shape[0]
    blocks = scratch.shape[0]
    size = -(-n // blocks)
    for b in nb.prange(blocks):
        i0 = b * size
        _stage_block(i0, min(i0 + size, n), b, staged, pos, g_rot, active, shape_of, gvoff, wv,
                     s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell,
                     cell_head, cell_next, g_skin, staging, pair_i, pair_j, pair_kind, f_start,
                     f_side, f_v, f_e, f_key, f_gap, g_count, scratch, grid_meta, grid_start,
                     grid_cells, grid_edges)


@nb.njit(cache=True, parallel=True)
def pack_slots(staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound,
               wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head, cell_next,
               g_skin, staging, pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key,
               f_gap, g_count, scratch, grid_meta, grid_start, grid_cells, grid_edges):
    """:func:`_pack_block` over every grain, one block per row of ``scratch``."""
    n = pos.shape[0]
    blocks = scratch.shape[0]
    size = -(-n // blocks)
    for b in nb.prange(blocks):
        i0 = b * size
        _pack_block(i0, min(i0 + size, n), b, staged, pos, g_rot, active, shape_of, gvoff, wv,
                    s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell,
                    cell_head, cell_next, g_skin, staging, pair_i, pair_j, pair_kind, f_start,
                    f_side, f_v, f_e, f_key, f_gap, g_count, scratch, grid_meta, grid_start,
                    grid_cells, grid_edges)


@nb.njit(cache=True)
def _carry_block(i0, i1, g_count, f_key, f_gap, f_spring, old_key, old_spring):
    """Tangential springs of grains ``i0 … i1 − 1`` carried over by key: both lists are
    sorted and a grain's features (keys starting with its index) are one run in each, so
    the runs are merged grain by grain (old offsets in ``g_count[6]``, new in
    ``g_count[1]``)."""
    for i in range(i0, i1):
        a = g_count[6, i]
        a_end = g_count[6, i + 1]
        for f in range(g_count[1, i], g_count[1, i + 1]):
            key = f_key[f]
            while a < a_end and old_key[a] < key:
                a += 1
            # a feature apart now has no spring and no vertex pair within reach (the
            # force kernel would zero them in this step, and it may skip the feature)
            keep = a < a_end and old_key[a] == key and f_gap[f] <= 0.0
            f_spring[f, 0] = old_spring[a, 0] if keep else 0.0
            f_spring[f, 1] = old_spring[a, 1] if keep else 0.0


@nb.njit(cache=True, parallel=True)
def carry_springs(blocks, g_count, f_key, f_gap, f_spring, old_key, old_spring):
    """:func:`_carry_block` over every grain in ``blocks`` blocks."""
    n = g_count.shape[1] - 1
    size = -(-n // blocks)
    for b in nb.prange(blocks):
        i0 = b * size
        _carry_block(i0, min(i0 + size, n), g_count, f_key, f_gap, f_spring, old_key, old_spring)


@nb.njit(cache=True)
def rebuild(pos, ang, g_rot, vel, omg, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound,
            wall_a, wall_b, wall_r, wall_on, domain, skin_rule, g_skin, cell_head, cell_next,
            pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key, f_gap, f_spring,
            old_key, old_spring, n_old, g_pstart, g_plist, pos_ref, ang_ref, g_disp, scratch,
            g_count, staging, grid_meta, grid_start, grid_cells, grid_edges):
    """Rebuild pair and feature lists; returns (code, n_pairs, n_features, culprit).

    The features are generated once: each grain writes its pairs and features into its own
    slot of the ``staging`` lists (tuple: pair i, j, kind, first feature, feature side,
    vertex, edge, key, gap), a slot sized from that grain's counts at the previous build plus a
    margin; a parallel copy then packs the slots in grain order. The few grains that
    outgrew their slot are generated again straight into place. The lists come out the same,
    in the same (key) order, as a serial build, for any thread count. Inactive grains
    (``active[i] == 0``: removed from a silo) and switched-off walls (``wall_on[w] == 0``: an
    opened gate) take no part. ``scratch`` is int64 ``[blocks, 2·max vertices + N]``
    (each parallel block's buffers); ``g_count`` is int64 ``[7, N + 1]``: rows 0–1 pair and feature
    offsets, rows 2–3 each grain's counts (kept for the next build), rows 4–5 slot offsets,
    row 6 the previous feature offsets.
    ``domain`` = (xmin, ymin, xmax, ymax, cell size) [length].
    ``skin_rule`` = (smallest pair skin, largest pair skin [length], horizon [time]): each
    grain's half-skin, written to ``g_skin``, is its speed (|v| + |ω|(b − r): the fastest
    any of its points can move) times the horizon, or its displacement ``g_disp`` over the
    interval that ends now if larger, kept within half those bounds; equal bounds give one
    fixed skin. The cell size must cover twice the bounding radius plus the
    largest pair skin.
    """
    t_pi = staging[0]
    t_side = staging[4]
    n = pos.shape[0]
    xmin = domain[0]
    ymin = domain[1]
    cell = domain[4]
    ncx = cell_head.shape[0]
    ncy = cell_head.shape[1]
    h_lo = 0.5 * skin_rule[0]
    h_hi = 0.5 * skin_rule[1]
    horizon = skin_rule[2]
    # the light per-grain loops here are serial: a parallel loop costs a thread wake-up and
    # seconds of compiling, more than a few µs per rebuild of serial work
    for i in range(n):
        # a grain that may travel far before the next build gets a gap to match: the
        # rebuild interval is then set by the horizon, not by the fastest grain of the scene
        s = shape_of[i]
        speed = (math.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
                 + abs(omg[i]) * (s_bound[s] - s_rad[s]))
        g_skin[i] = min(h_hi, max(h_lo, speed * horizon, g_disp[i]))
        if s_cnt[s] == 1:  # a disk's world vertex, its centre, is written here only
            wv[gvoff[i], 0] = pos[i, 0]
            wv[gvoff[i], 1] = pos[i, 1]
    for cx in range(ncx):
        for cy in range(ncy):
            cell_head[cx, cy] = -1
    # insert in reverse so that each cell lists grains in increasing index
    for i in range(n - 1, -1, -1):
        if not active[i]:
            continue
        x = pos[i, 0]
        y = pos[i, 1]
        if not (x >= domain[0] and x <= domain[2] and y >= domain[1] and y <= domain[3]):
            return OUT_OF_DOMAIN, 0, 0, i
        cx = min(ncx - 1, int((x - xmin) / cell))
        cy = min(ncy - 1, int((y - ymin) / cell))
        cell_next[i] = cell_head[cx, cy]
        cell_head[cx, cy] = i
    max_pairs = pair_i.shape[0]
    cap_f = f_side.shape[0]
    # slots from the previous counts, a quarter more plus a few (none fit at the first build:
    # then every grain is generated twice, as in a two-pass build)
    g_count[4, 0] = 0
    g_count[5, 0] = 0
    for i in range(n):
        g_count[4, i + 1] = g_count[4, i] + g_count[2, i] + g_count[2, i] // 4 + 2
        g_count[5, i + 1] = g_count[5, i] + g_count[3, i] + g_count[3, i] // 4 + 8
    staged = g_count[4, n] <= t_pi.shape[0] and g_count[5, n] <= t_side.shape[0]
    stage_grains(staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound, wall_a,
                 wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head, cell_next, g_skin, staging,
                 pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key, f_gap, g_count,
                 scratch, grid_meta, grid_start, grid_cells, grid_edges)
    for i in range(n + 1):  # the old list's per-grain offsets, for carrying springs over
        g_count[6, i] = g_count[1, i]
    g_count[0, 0] = 0
    g_count[1, 0] = 0
    for i in range(n):
        g_count[0, i + 1] = g_count[0, i] + g_count[2, i]
        g_count[1, i + 1] = g_count[1, i] + g_count[3, i]
    np_ = g_count[0, n]
    nf = g_count[1, n]
    if np_ > max_pairs or 2 * np_ > g_plist.shape[0]:
        return OVERFLOW_PAIRS, np_, nf, -1
    if nf > cap_f:
        return OVERFLOW_FEATURES, np_, nf, -1
    # pack the slots in grain order; grains that outgrew theirs are generated in place
    pack_slots(staged, pos, g_rot, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound, wall_a,
               wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head, cell_next, g_skin, staging,
               pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key, f_gap, g_count,
               scratch, grid_meta, grid_start, grid_cells, grid_edges)
    f_start[np_] = nf
    # carry tangential springs over by key (grain by grain, :func:`_carry_block`). If the old
    # offsets do not describe the old list (lists reallocated, grains added), a binary search
    # over the whole old list per feature.
    if g_count[6, n] == n_old:
        carry_springs(scratch.shape[0], g_count, f_key, f_gap, f_spring, old_key, old_spring)
    else:  # rare: the lists were reallocated or grains added
        for f in range(nf):
            key = f_key[f]
            lo = 0
            hi = n_old
            while lo < hi:
                mid = (lo + hi) // 2
                if old_key[mid] < key:
                    lo = mid + 1
                else:
                    hi = mid
            keep = lo < n_old and old_key[lo] == key and f_gap[f] <= 0.0
            f_spring[f, 0] = old_spring[lo, 0] if keep else 0.0
            f_spring[f, 1] = old_spring[lo, 1] if keep else 0.0
    # per-grain CSR of pairs (entry p ≥ 0: grain is i of pair p; −p−1: grain is j)
    for g in range(n + 1):
        g_pstart[g] = 0
    for p in range(np_):
        g_pstart[pair_i[p] + 1] += 1
        if pair_kind[p] == KIND_GRAIN:
            g_pstart[pair_j[p] + 1] += 1
    for g in range(n):
        g_pstart[g + 1] += g_pstart[g]
    fill = g_count[4]  # reuse the slot offsets as per-grain fill cursors
    for g in range(n):
        fill[g] = g_pstart[g]
    for p in range(np_):
        g_plist[fill[pair_i[p]]] = p
        fill[pair_i[p]] += 1
        if pair_kind[p] == KIND_GRAIN:
            g_plist[fill[pair_j[p]]] = -p - 1
            fill[pair_j[p]] += 1
    for g in range(n):
        pos_ref[g, 0] = pos[g, 0]
        pos_ref[g, 1] = pos[g, 1]
        ang_ref[g] = ang[g]
        g_disp[g] = 0.0  # the largest displacement since this build, kept by the step loop
    return OK, np_, nf, -1
