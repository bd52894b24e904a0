"""Broadphase: cell lists, grain-level Verlet pairs and vertex–edge level feature lists.

Every grain carries its own half-skin h_i, set at each build from its speed (a falling grain
gets a wide one, a grain at rest in a pile a narrow one); pair (i, j) is listed, with its
features, up to a gap of h_i + h_j, and a grain–wall pair up to 2 h_i. The lists are rebuilt
(in parallel, into a deterministic order) as soon as some pair may have closed its gap: with
the slack σ_i = h_i − (displacement of grain i since the build), when the two smallest slacks
sum to less than zero, or one grain moved more than 2 h_i. Between builds every contact that
can form is already in the lists, whatever the skins. Cost: O(N) for the cell list, and per
close pair O(n_i + n_j + close features): vertices are first filtered against the other body's
bounding circle, then look up the other body's edge grid, so the cost grows about linearly with
vertices per grain.

Tangential springs survive a rebuild: every feature has a key (i, j, side, vertex, edge); the
old and new lists are both sorted by key, and a merge copies each surviving spring. Each
feature's state is a row of ``f_spring`` ``[F, 2]``: the spring [length] and the entry codes of
the vertex pairs it hosts (kernels.contact), carried over together.

Outputs are written into preallocated arrays; if one is too small the function returns a
nonzero code and the size it needs, and the Python side grows the arrays and calls again.
"""

import math

import numba as nb
import numpy as np

from .contact import KIND_GRAIN, KIND_WALL
from .frames import frame_now, write_world_vertices
from .options import INNER

OK = 0
OVERFLOW_PAIRS = 1
OVERFLOW_FEATURES = 2
OUT_OF_DOMAIN = 3

# walls are keyed as body WALL_KEY + w: above every grain index, whatever N is, so that keys
# stay sorted (grains, then walls) and survive grains being added
WALL_KEY = 1 << 20


@nb.njit(cache=True, inline="always")
def feature_key(i, j, side, v, e):
    """Sortable int64 key of one feature: i < 2²⁰, j < 2²¹, v < 2¹⁰, e + 1 < 2¹¹."""
    return (((((np.int64(i) << 21) | np.int64(j)) << 1 | np.int64(side)) << 10
             | np.int64(v)) << 11) | np.int64(e + 1)


@nb.njit(cache=True, inline="always")
def _point_segment_distance2(px, py, ax, ay, bx, by, cut2):
    """Squared distance from P to segment AB if it is below ``cut2``, else ∞ [length²].

    Squared, against a squared cut-off: no square root in the candidate search; and no
    division for a candidate that fails (most of them): P projects inside the segment when
    0 < (P − A)·E < |E|², and then the test d² = ((P − A) × E)²/|E|² < cut² is made as
    ((P − A) × E)² < cut²|E|².
    """
    ex = bx - ax
    ey = by - ay
    wx = px - ax
    wy = py - ay
    dot = wx * ex + wy * ey
    if dot <= 0.0:  # A is the closest point (also for a zero-length edge)
        d2 = wx * wx + wy * wy
        return d2 if d2 < cut2 else math.inf
    ll = ex * ex + ey * ey
    if dot >= ll:  # B is
        dx = px - bx
        dy = py - by
        d2 = dx * dx + dy * dy
        return d2 if d2 < cut2 else math.inf
    cross = wx * ey - wy * ex
    cc = cross * cross
    return cc / ll if cc < cut2 * ll else math.inf


@nb.njit(cache=True, inline="always")
def _owner_point(side, kind, j, v, owner_off, wv, wall_a, wall_b):
    """World position of the owner's vertex v (a wall end point when a wall owns it)."""
    if side == 1 and kind == KIND_WALL:
        if v == 0:
            return wall_a[j, 0], wall_a[j, 1]
        return wall_b[j, 0], wall_b[j, 1]
    return wv[owner_off + v, 0], wv[owner_off + v, 1]


@nb.njit(**INNER)
def _add_features(i, j, jkey, kind, side, owner_off, owner_n, owner_r, other_off, other_n, other_r,
                  other_x, other_y, other_reach, owner_x, owner_y, owner_reach, wv, wall_a,
                  wall_b, skin, f_side, f_v, f_e, f_key, f_gap, nf, cap, vbuf, ebuf, other_s,
                  other_cos, other_sin, grid_meta, grid_start, grid_cells, grid_edges):
    """Append candidate (vertex of owner, edge of other) features; returns the new count.

    Owner vertices are first filtered against the other body's bounding circle. For a polygon
    other body, each remaining vertex is taken into that body's frame and looks up the edges
    listed in its cell of the shape's edge grid (see build_edge_grids): the cost is
    about linear in vertices, not vertices × edges.

    ``f_gap`` receives each feature's gap now, distance − (r_owner + r_other), less a margin
    of 1e-9 of that reach for rounding [length]: the force kernel skips the feature while the
    two bodies have moved less than its gap since this build (see kernels.contact).
    """
    reach = owner_r + other_r
    cut = reach + skin
    cut2 = cut * cut
    reach_safe = reach * (1.0 + 1e-9)
    reach2 = (other_reach + owner_r + skin) ** 2
    use_grid = other_n >= 3 and not (kind == KIND_WALL and side == 0)
    # the grid of the smaller margin if it covers this cut-off, else the larger one; beyond
    # both (not made by Simulation) every edge is a candidate
    gs = other_s
    all_edges = False
    if use_grid and cut > grid_meta[gs, 4]:
        gs = other_s + grid_start.shape[0] // 2
        if cut > grid_meta[gs, 4]:
            use_grid = False
            all_edges = True
    nv = 0
    for v in range(owner_n):
        px, py = _owner_point(side, kind, j, v, owner_off, wv, wall_a, wall_b)
        if kind == KIND_WALL and side == 0:
            d2 = _point_segment_distance2(px, py, wall_a[j, 0], wall_a[j, 1], wall_b[j, 0],
                                          wall_b[j, 1], cut2)
            if d2 < cut2:
                vbuf[nv] = v
                nv += 1
        elif (px - other_x) ** 2 + (py - other_y) ** 2 < reach2:
            vbuf[nv] = v
            nv += 1
    if nv == 0:
        return nf
    ne = 0
    if all_edges:
        for e in range(other_n):
            ebuf[e] = e
        ne = other_n
    elif not use_grid:  # a disk (its centre, e = −1), a pill (one edge) or a wall
        n_edges = 1 if (kind == KIND_WALL and side == 0) else other_n - 1
        if n_edges == 0:
            ebuf[0] = -1
            ne = 1
        else:
            ebuf[0] = 0
            ne = 1
    inv_cell = 1.0 / grid_meta[gs, 2] if use_grid else 0.0
    for a in range(nv):
        v = vbuf[a]
        px, py = _owner_point(side, kind, j, v, owner_off, wv, wall_a, wall_b)
        first = 0
        last = ne
        if use_grid:
            # the vertex in the other body's frame, and its grid cell
            dx = px - other_x
            dy = py - other_y
            bx = other_cos * dx + other_sin * dy
            by = -other_sin * dx + other_cos * dy
            g = int(grid_meta[gs, 3])
            cx = int(math.floor((bx - grid_meta[gs, 0]) * inv_cell))
            cy = int(math.floor((by - grid_meta[gs, 1]) * inv_cell))
            if cx < 0 or cy < 0 or cx >= g or cy >= g:
                continue
            c = grid_start[gs] + cx * g + cy
            first = grid_cells[c]
            last = grid_cells[c + 1]
        for b in range(first, last):
            e = grid_edges[b] if use_grid else ebuf[b]
            if e < 0:
                d2 = (px - other_x) ** 2 + (py - other_y) ** 2
            elif kind == KIND_WALL and side == 0:
                d2 = _point_segment_distance2(px, py, wall_a[j, 0], wall_a[j, 1], wall_b[j, 0],
                                              wall_b[j, 1], cut2)
            else:
                ia = other_off + e
                ib = ia + 1 if e + 1 < other_n else other_off
                d2 = _point_segment_distance2(px, py, wv[ia, 0], wv[ia, 1], wv[ib, 0],
                                              wv[ib, 1], cut2)
            if d2 < cut2:
                if nf < cap:
                    f_side[nf] = side
                    f_v[nf] = v
                    f_e[nf] = e
                    f_key[nf] = feature_key(i, jkey, side, v, e)
                    f_gap[nf] = math.sqrt(d2) - reach_safe
                nf += 1
    return nf


def build_edge_grids(vertices, offsets, counts, margins):
    """Per polygon shape and for each of two margins, a G×G grid over its core's box (grown
    by the margin) in the body frame, listing for each cell the edges that may lie within the
    margin of it.

    A vertex–edge candidate search with cut-off r_i + r_j + skin uses the grid of the smallest
    margin that covers it: grains at rest in a pile have the base skin and look up a grid
    with fewer edges per cell; grains moving fast (a wide skin) use a coarser one.

    Args:
      vertices, offsets, counts: the packed shapes (``spheropoly.shapes.PackedShapes``).
      margins: two vertex–edge cut-offs r_i + r_j + skin [length]: with the smallest pair
        skin, and the largest cut-off of the scene.

    Returns:
      (meta ``[M·S, 5]`` = x0, y0, cell size, G, margin — row k·S + s is shape s with margin
      k; start ``[M·S]`` first cell of each; cells ``[C + 1]`` CSR offsets; edges ``[E]`` edge
      indices, ascending within a cell).
    """
    if len(margins) != 2:
        raise ValueError(f"build_edge_grids: two margins expected, got {margins!r}")
    n_shapes = len(counts)
    meta = np.zeros((len(margins) * n_shapes, 5))
    start = np.zeros(len(margins) * n_shapes, dtype=np.int64)
    cells = [0]
    edges = []
    for k, margin in enumerate(margins):
        for s, (off, n) in enumerate(zip(offsets, counts)):
            row = k * n_shapes + s
            start[row] = len(cells) - 1
            if n < 3:
                meta[row] = (0.0, 0.0, 1.0, 0, margin)
                continue
            v = vertices[off:off + n]
            lo = v.min(axis=0) - margin
            hi = v.max(axis=0) + margin
            # about √n cells a side, or cells as small as the margin if that is finer (a
            # cell lists the edges within the margin of it: a cell much larger than the
            # margin lists most edges of a hexagon); at most 16
            extent = float((hi - lo).max())
            g = int(min(16, max(1, math.ceil(math.sqrt(n)), math.ceil(extent / margin))))
            size = extent / g
            meta[row] = (lo[0], lo[1], size, g, margin)
            a, b = v, np.roll(v, -1, axis=0)
            for cx in range(g):
                for cy in range(g):
                    box_lo = lo + size * np.array([cx, cy]) - margin
                    box_hi = box_lo + size + 2 * margin
                    hit = _segments_meet_box(a, b, box_lo, box_hi)
                    edges.extend(np.flatnonzero(hit).tolist())
                    cells.append(len(edges))
    return (meta, start, np.array(cells, dtype=np.int64),
            np.array(edges if edges else [0], dtype=np.int64))


def _segments_meet_box(a, b, lo, hi):
    """Which segments a→b meet the axis-aligned box [lo, hi] (Liang–Barsky clipping)."""
    d = b - a
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    ok = np.ones(len(a), dtype=bool)
    for k in range(2):
        for p, q in ((-d[:, k], a[:, k] - lo[k]), (d[:, k], hi[k] - a[:, k])):
            parallel = p == 0
            ok &= ~(parallel & (q < 0))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(parallel, 0.0, q / np.where(parallel, 1.0, p))
            t0 = np.where(~parallel & (p < 0), np.maximum(t0, r), t0)
            t1 = np.where(~parallel & (p > 0), np.minimum(t1, r), t1)
    return ok & (t0 <= t1)


@nb.njit(**INNER)
def _grain_lists(i, write, pair_base, f_base, pos, ang, g_rot, active, shape_of, gvoff, wv,
                 s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell,
                 cell_head, cell_next, g_skin, pair_i, pair_j, pair_kind, f_start, f_side, f_v,
                 f_e, f_key, f_gap, cap_p, cap_f, vbuf, ebuf, partners, grid_meta, grid_start,
                 grid_cells, grid_edges):
    """Pairs (i, j > i) and walls of grain i with their features, in key order.

    With ``write`` false only counts; with ``write`` true fills the lists from the given
    offsets, writing nothing at or beyond index ``cap_p`` (pairs) / ``cap_f`` (features).
    Returns the true (pairs, features) of grain i, written or not: a caller compares them
    with the room it gave. ``g_skin``: each grain's half-skin [length].
    """
    # integer constants as int64 values, not literals: numba compiles a callee once per
    # distinct argument type, and each literal (0, 1, KIND_WALL, …) is a type of its own — the
    # four calls below compiled twelve copies of _add_features (cold compile +60 s)
    zero = np.int64(0)
    side0 = zero
    side1 = np.int64(1)
    two = np.int64(2)
    grain_kind = np.int64(KIND_GRAIN)
    wall_kind = np.int64(KIND_WALL)
    ncx = cell_head.shape[0]
    ncy = cell_head.shape[1]
    si = shape_of[i]
    xi = pos[i, 0]
    yi = pos[i, 1]
    ri = s_rad[si]
    bi = s_bound[si]
    hi = g_skin[i]
    cx = min(ncx - 1, int((xi - xmin) / cell))
    cy = min(ncy - 1, int((yi - ymin) / cell))
    m = 0
    for ax in range(max(0, cx - 1), min(ncx, cx + 2)):
        for ay in range(max(0, cy - 1), min(ncy, cy + 2)):
            j = cell_head[ax, ay]
            while j >= 0:
                if j > i:
                    sj = shape_of[j]
                    reach = bi + s_bound[sj] + hi + g_skin[j]  # squared: hypot is a call
                    if (pos[j, 0] - xi) ** 2 + (pos[j, 1] - yi) ** 2 < reach * reach:
                        partners[m] = j
                        m += 1
                j = cell_next[j]
    for a in range(1, m):  # insertion sort: m is small, and key order needs sorted j
        key = partners[a]
        b = a - 1
        while b >= 0 and partners[b] > key:
            partners[b + 1] = partners[b]
            b -= 1
        partners[b + 1] = key
    cap = cap_f if write else 0
    cap_pairs = cap_p if write else 0
    nf = f_base
    np_ = 0
    # the frame the world vertices were made with, only to look up a polygon's edge grid
    ci, sn_i = frame_now(i, ang, g_rot) if s_cnt[si] >= 3 else (1.0, 0.0)
    for a in range(m):
        j = partners[a]
        sj = shape_of[j]
        if pair_base + np_ < cap_pairs:
            pair_i[pair_base + np_] = i
            pair_j[pair_base + np_] = j
            pair_kind[pair_base + np_] = KIND_GRAIN
            f_start[pair_base + np_] = nf
        if s_cnt[si] == 1 and s_cnt[sj] == 1:
            # two disks: the pair test above is the feature test, one centre–centre feature
            if nf < cap:
                f_side[nf] = 0
                f_v[nf] = 0
                f_e[nf] = -1
                f_key[nf] = feature_key(i, j, 0, 0, -1)
                f_gap[nf] = -math.inf  # the disk path tests its one feature directly
            nf += 1
            np_ += 1
            continue
        skin = hi + g_skin[j]  # this pair's gap
        cj, sn_j = frame_now(j, ang, g_rot) if s_cnt[sj] >= 3 else (1.0, 0.0)
        nf = _add_features(i, j, j, grain_kind, side0, gvoff[i], s_cnt[si], ri, gvoff[j],
                           s_cnt[sj], s_rad[sj], pos[j, 0], pos[j, 1], s_bound[sj], xi, yi,
                           bi, wv, wall_a, wall_b, skin, f_side, f_v, f_e, f_key, f_gap, nf, cap,
                           vbuf, ebuf, sj, cj, sn_j, grid_meta, grid_start, grid_cells,
                           grid_edges)
        if s_cnt[si] >= 2:  # vertices of j on edges of i
            nf = _add_features(i, j, j, grain_kind, side1, gvoff[j], s_cnt[sj], s_rad[sj],
                               gvoff[i], s_cnt[si], ri, xi, yi, bi, pos[j, 0], pos[j, 1],
                               s_bound[sj], wv, wall_a, wall_b, skin, f_side, f_v, f_e, f_key,
                               f_gap, nf, cap, vbuf, ebuf, si, ci, sn_i, grid_meta, grid_start,
                               grid_cells, grid_edges)
        np_ += 1
    skin = 2.0 * hi  # a wall does not move: the whole gap is the grain's
    for w in range(wall_a.shape[0]):
        if not wall_on[w]:
            continue
        if _point_segment_distance2(xi, yi, wall_a[w, 0], wall_a[w, 1], wall_b[w, 0],
                                    wall_b[w, 1], (bi + wall_r[w] + skin) ** 2) == math.inf:
            continue
        if pair_base + np_ < cap_pairs:
            pair_i[pair_base + np_] = i
            pair_j[pair_base + np_] = w
            pair_kind[pair_base + np_] = KIND_WALL
            f_start[pair_base + np_] = nf
        nf = _add_features(i, w, WALL_KEY + w, wall_kind, side0, gvoff[i], s_cnt[si], ri, zero,
                           two, wall_r[w], 0.0, 0.0, 0.0, xi, yi, bi, wv, wall_a, wall_b, skin,
                           f_side, f_v, f_e, f_key, f_gap, nf, cap, vbuf, ebuf, zero, 1.0, 0.0,
                           grid_meta, grid_start, grid_cells, grid_edges)
        if s_cnt[si] >= 2:  # wall end points on edges of i
            wx = 0.5 * (wall_a[w, 0] + wall_b[w, 0])
            wy = 0.5 * (wall_a[w, 1] + wall_b[w, 1])
            half = 0.5 * math.hypot(wall_b[w, 0] - wall_a[w, 0], wall_b[w, 1] - wall_a[w, 1])
            nf = _add_features(i, w, WALL_KEY + w, wall_kind, side1, zero, two, wall_r[w],
                               gvoff[i],
                               s_cnt[si], ri, xi, yi, bi, wx, wy, half, wv, wall_a, wall_b,
                               skin, f_side, f_v, f_e, f_key, f_gap, nf, cap, vbuf, ebuf, si, ci,
                               sn_i, grid_meta, grid_start, grid_cells, grid_edges)
        np_ += 1
    return np_, nf - f_base


@nb.njit(cache=True, parallel=True)
def rebuild(grains, shapes, walls, lists, staging, n_old):
    """Rebuild pair and feature lists; returns (code, n_pairs, n_features, culprit).

    The arguments are the named tuples of kernels/records.py and ``staging`` (below);
    ``n_old``: the features of the previous lists, whose keys and springs are in
    ``lists.old_key``/``old_spring``. The features are generated once: each grain writes its
    pairs and features into its own slot of the ``staging`` lists (tuple: pair i, j, kind,
    first feature, feature side, vertex, edge, key, gap), a slot sized from that grain's
    counts at the previous build plus a margin; a parallel copy then packs the slots in grain
    order. The few grains that outgrew their slot are generated again straight into place.
    The lists come out the same, in the same (key) order, as a serial build, for any thread
    count. Inactive grains (``active[i] == 0``: removed from a silo) and switched-off walls
    (``wall_on[w] == 0``: an opened gate) take no part. ``scratch`` is int64
    ``[threads, 2·max vertices + N]`` (per-thread buffers); ``g_count`` is int64
    ``[7, N + 1]``: rows 0–1 pair and feature offsets, rows 2–3 each grain's counts (kept for
    the next build), rows 4–5 slot offsets, row 6 the previous feature offsets.
    ``domain`` = (xmin, ymin, xmax, ymax, cell size) [length]. ``skin_rule`` = (smallest
    pair skin, largest pair skin [length], horizon [time]): each grain's half-skin, written
    to ``g_skin``, is its speed (|v| + |ω|(b − r): the fastest any of its points can move)
    times the horizon, or its displacement ``g_disp`` over the interval that ends now if
    larger, kept within half those bounds; equal bounds give one fixed skin. The cell size
    must cover twice the bounding radius plus the largest pair skin.
    """
    # the records' fields as locals (kernels/records.py): the parallel loops are handed only
    # the arrays they use
    pos, ang, g_rot, vel, omg = grains.pos, grains.ang, grains.rot, grains.vel, grains.omg
    active, shape_of, gvoff, wv = grains.active, grains.shape_of, grains.gvoff, grains.wv
    s_cnt, s_rad, s_bound = shapes.counts, shapes.radii, shapes.bounds
    sv, s_off = shapes.vertices, shapes.offsets
    grid_meta, grid_start = shapes.grid_meta, shapes.grid_start
    grid_cells, grid_edges = shapes.grid_cells, shapes.grid_edges
    wall_a, wall_b, wall_r, wall_on = walls.a, walls.b, walls.r, walls.on
    domain, skin_rule, g_skin, g_disp = lists.domain, lists.skin_rule, lists.skin, lists.disp
    pos_ref, ang_ref = lists.pos_ref, lists.ang_ref
    cell_head, cell_next = lists.cell_head, lists.cell_next
    pair_i, pair_j, pair_kind, f_start = lists.pair_i, lists.pair_j, lists.pair_kind, lists.f_start
    f_side, f_v, f_e, f_key, f_gap = lists.f_side, lists.f_v, lists.f_e, lists.f_key, lists.f_gap
    f_spring, old_key, old_spring = lists.f_spring, lists.old_key, lists.old_spring
    g_pstart, g_plist = lists.g_pstart, lists.g_plist
    scratch, g_count = lists.scratch, lists.g_count
    t_pi, t_pj, t_pk, t_fs, t_side, t_v, t_e, t_key, t_gap = staging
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
        # the world vertices now (kernels.frames.frame_now: nothing stored, so the frames
        # and the trajectory do not depend on when lists are built), for this search only
        c, sn = (1.0, 0.0) if s_cnt[s] == 1 else frame_now(i, ang, g_rot)
        write_world_vertices(sv, (s_off[s], pos[i, 0], pos[i, 1], c, sn), s_cnt[s], wv, gvoff[i])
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
    maxv = (scratch.shape[1] - n) // 2
    # slots from the previous counts, a quarter more plus a few (none fit at the first build:
    # then every grain is generated twice, as in a two-pass build)
    g_count[4, 0] = 0
    g_count[5, 0] = 0
    for i in range(n):
        g_count[4, i + 1] = g_count[4, i] + g_count[2, i] + g_count[2, i] // 4 + 2
        g_count[5, i + 1] = g_count[5, i] + g_count[3, i] + g_count[3, i] // 4 + 8
    staged = g_count[4, n] <= t_pi.shape[0] and g_count[5, n] <= t_side.shape[0]
    # typed values, not literals, for _grain_lists: one compiled copy for all three calls
    # (see the note in _grain_lists)
    yes = np.bool_(True)
    no = np.bool_(False)
    zero = np.int64(0)
    for i in nb.prange(n):
        g_count[2, i] = 0
        g_count[3, i] = 0
        if not active[i]:
            continue
        t = nb.get_thread_id()
        if staged:
            np_i, nf_i = _grain_lists(
                np.int64(i), yes, g_count[4, i], g_count[5, i], pos, ang, g_rot, active,
                shape_of, gvoff, wv, s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on,
                xmin, ymin, cell,
                cell_head, cell_next, g_skin, t_pi, t_pj, t_pk, t_fs, t_side, t_v, t_e, t_key,
                t_gap, g_count[4, i + 1], g_count[5, i + 1], scratch[t, :maxv],
                scratch[t, maxv:2 * maxv], scratch[t, 2 * maxv:], grid_meta, grid_start,
                grid_cells, grid_edges)
        else:
            np_i, nf_i = _grain_lists(
                np.int64(i), no, zero, zero, pos, ang, g_rot, active, shape_of, gvoff, wv, s_cnt,
                s_rad, s_bound,
                wall_a, wall_b, wall_r, wall_on, xmin, ymin, cell, cell_head, cell_next, g_skin,
                pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key, f_gap, zero, zero,
                scratch[t, :maxv], scratch[t, maxv:2 * maxv], scratch[t, 2 * maxv:],
                grid_meta, grid_start, grid_cells, grid_edges)
        g_count[2, i] = np_i
        g_count[3, i] = nf_i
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
    for i in nb.prange(n):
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
            t = nb.get_thread_id()
            _grain_lists(
                np.int64(i), yes, g_count[0, i], g_count[1, i], pos, ang, g_rot, active,
                shape_of, gvoff, wv, s_cnt, s_rad, s_bound, wall_a, wall_b, wall_r, wall_on,
                xmin, ymin, cell,
                cell_head, cell_next, g_skin, pair_i, pair_j, pair_kind, f_start, f_side, f_v,
                f_e, f_key, f_gap, max_pairs, cap_f, scratch[t, :maxv], scratch[t, maxv:2 * maxv],
                scratch[t, 2 * maxv:], grid_meta, grid_start, grid_cells, grid_edges)
    f_start[np_] = nf
    # carry tangential springs over by key. Both lists are sorted and a grain's features
    # (keys starting with its index) are one run in each: merge the runs grain by grain. If
    # the old offsets do not describe the old list (lists reallocated, grains added), a
    # binary search over the whole old list per feature.
    if g_count[6, n] == n_old:
        for i in nb.prange(n):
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
