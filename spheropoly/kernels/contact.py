"""Narrow phase: vertex–edge contacts between two spheropolygons (or a grain and a wall).

For a vertex V of one body (the *owner*) and an edge E of the other, the overlap is
δ = ⟨r_owner + r_other − d(V, E)⟩ with d the distance from V to the segment E. The normal N
points from the closest point Q on E towards V, T is N rotated by +90°, and the force acts at
the midpoint of the overlap, R = Q + N (r_other − δ/2). The owner receives +F, the other −F.

Counting rule (docs/contact-model.md). Summing every vertex–edge term counts a corner–corner
touch up to four times. spheropoly takes the pair potential as a sum of C¹ terms: every
vertex–edge contact whose closest point lies inside the edge (weight 1: a vertex in a notch
touching two edges gets two), and every vertex pair (P, W) within reach with the weight

    w = [m₀ = 0] + m₀ − m,

m the number of core edges at P or at W that face the other vertex now (W projects beyond P
onto an edge at P, or the reverse: 0, 1 or 2 per end) and m₀ the same count when the pair came
within reach, kept in the host feature's second spring column (3 bits per end). A vertex–edge
term clamped to an edge end equals the vertex-pair term of that end, so between entry and exit
the potential is Σ U_vertex–edge − c·U_vertex–vertex with c constant: continuous, and F = −∇U
for convex and nonconvex cores alike. At entry a pair counts once if the two vertices face each
other (m₀ = 0: two rounded corners tip to tip, like two disks) and not at all otherwise (a
vertex in an edge's slab: the edge contact already holds it). Pairs of positive weight carry
friction (the spring of their host feature, weighted like the normal force); negative weights
take out the normal law only.

Core crossing: a vertex inside the other's core polygon, or a core edge crossing a pill's or
a wall's core segment, is reported as the overlap ratio CORE_CROSSING (the run stops there).

Everything here is numba, on flat arrays; nothing raises.
"""

import math

import numba as nb

from .laws import dissipated_energy, normal_force_damped, stored_energy, tangential_force
from .frames import frame_now as _frame_now
from .frames import world as _world
from .options import INNER

KIND_GRAIN = 0
KIND_WALL = 1
# the overlap ratio reported for a pair whose cores cross (a vertex passed through a core edge)
CORE_CROSSING = 1e300


@nb.njit(**INNER)
def _faces_from_start(vx, vy, qx, qy, px, py):
    """1 if P projects beyond V onto the core edge V → Q that starts at vertex V, else 0.

    The same arithmetic as the interior test of the feature (P, edge V → Q): the sign of
    (P − V)·(Q − V), so that a vertex–edge term is counted by exactly one of the two (an
    inconsistent rounding would drop or double a whole term, not an ε of it)."""
    return 1 if (px - vx) * (qx - vx) + (py - vy) * (qy - vy) > 0.0 else 0


@nb.njit(**INNER)
def _faces_from_end(ax, ay, vx, vy, inv_len2, px, py):
    """1 if P projects before V onto the core edge A → V that ends at vertex V, else 0: the
    interior test's own t = ((P − A)·(V − A))/|V − A|² < 1, computed as it computes it."""
    return 1 if ((px - ax) * (vx - ax) + (py - ay) * (vy - ay)) * inv_len2 < 1.0 else 0


@nb.njit(**INNER)
def _open_edges(sv, frame, n, e_inv2, v, px, py, wx, wy):
    """How many core edges at vertex v (point P) of a grain face W: W's projection on them is
    not P (0, 1 or 2: a disk has no edge, a pill one — vertex 0 → 1 —, a polygon two) [-].
    ``frame``: the grain's, see kernels.frames.world."""
    if n == 1:
        return 0
    eoff = frame[0]
    if n == 2:
        if v == 0:
            qx, qy = _world(sv, frame, 1)
            return _faces_from_start(px, py, qx, qy, wx, wy)
        ax, ay = _world(sv, frame, 0)
        return _faces_from_end(ax, ay, px, py, e_inv2[eoff], wx, wy)
    nxt = v + 1 if v + 1 < n else 0
    vp = v - 1 if v > 0 else n - 1
    qx, qy = _world(sv, frame, nxt)
    ax, ay = _world(sv, frame, vp)
    return (_faces_from_start(px, py, qx, qy, wx, wy)
            + _faces_from_end(ax, ay, px, py, e_inv2[eoff + vp], wx, wy))


@nb.njit(**INNER)
def _segments_cross(ax, ay, bx, by, cx, cy, dx, dy):
    """True if the segments AB and CD cross properly (each separates the other's ends)."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return d1 * d2 < 0.0 and d3 * d4 < 0.0


@nb.njit(**INNER)
def _inside_core(sv, frame, n, px, py):
    """True if P lies inside the core polygon (n ≥ 3 vertices; ``frame``: see
    kernels.frames.world): crossing number. Called only when P is on the inner side of an
    edge it touches (rare), so O(n) is fine."""
    inside = False
    bx, by = _world(sv, frame, 0)
    for k in range(n):
        ax = bx
        ay = by
        bx, by = _world(sv, frame, k + 1 if k + 1 < n else 0)
        if (ay > py) != (by > py):
            xc = ax + (py - ay) * (bx - ax) / (by - ay)
            if px < xc:
                inside = not inside
    return inside


@nb.njit(**INNER)
def _owner_edge_crosses(sv, frame, n, v, px, py, ax, ay, bx, by):
    """True if a core edge of a grain at its vertex v (point P) crosses the segment AB
    (``frame``: the grain's, see kernels.frames.world)."""
    if n == 1:
        return False
    if n == 2:
        ox, oy = _world(sv, frame, 1 - v)
        return _segments_cross(px, py, ox, oy, ax, ay, bx, by)
    nx, ny = _world(sv, frame, v + 1 if v + 1 < n else 0)
    if _segments_cross(px, py, nx, ny, ax, ay, bx, by):
        return True
    qx, qy = _world(sv, frame, v - 1 if v > 0 else n - 1)
    return _segments_cross(px, py, qx, qy, ax, ay, bx, by)


@nb.njit(**INNER)
def _edge_projection(sv, frame, n, e, inv_len2, px, py):
    """Core edge e of a body (``n`` vertices; ``frame``: see kernels.frames.world): A, B,
    E = B − A, and the parameter t of P's projection on the edge's line, unclamped
    [length ×6, -]. ``inv_len2`` = 1/|E|² (precomputed: no division per feature)."""
    ax, ay = _world(sv, frame, e)
    bx, by = _world(sv, frame, e + 1 if e + 1 < n else 0)  # no integer modulo here
    ex = bx - ax
    ey = by - ay
    return ax, ay, bx, by, ex, ey, ((px - ax) * ex + (py - ay) * ey) * inv_len2


@nb.njit(**INNER)
def _normal_pair(px, py, wx, wy, dist, delta, r_w, xo, yo, vxo, vyo, wo, xt, yt, vxt, vyt,
                 wt, gamma, normal_id, law, dt):
    """Normal force (no friction) of a vertex–vertex overlap between P (owner) and W.

    Returns (fx, fy) on the owner, contact point, energy dissipated this step, stored energy.
    """
    nx = (px - wx) / dist
    ny = (py - wy) / dist
    s = r_w - 0.5 * delta
    rx = wx + nx * s
    ry = wy + ny * s
    vrx = (vxo - wo * (ry - yo)) - (vxt - wt * (ry - yt))
    vry = (vyo + wo * (rx - xo)) - (vyt + wt * (rx - xt))
    rate = -(vrx * nx + vry * ny)
    fn = normal_force_damped(normal_id, law, delta, rate, gamma, dt)
    lost = (fn - law[0] * delta) * rate * dt
    return fn * nx, fn * ny, rx, ry, lost, 0.5 * law[0] * delta * delta


@nb.njit(**INNER)
def _contact(px, py, qx, qy, r_own, r_oth, xo, yo, vxo, vyo, wo, xt, yt, vxt, vyt, wt,
             gamma, spring, normal_id, tangential_id, law, dt):
    """Force of one overlapping vertex–feature pair.

    Returns (fx, fy) on the owner, contact point (rx, ry), updated spring, energy dissipated
    in this step, stored energy, overlap δ; δ ≤ 0 means no contact (all else zero, spring
    reset).
    """
    dx = px - qx
    dy = py - qy
    d = math.sqrt(dx * dx + dy * dy)
    delta = r_own + r_oth - d
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, delta
    if d > 0.0:
        nx = dx / d
        ny = dy / d
    else:  # cores touch: no direction; report as a deep overlap, push along x
        nx = 1.0
        ny = 0.0
    tx = -ny
    ty = nx
    s = r_oth - 0.5 * delta
    rx = qx + nx * s
    ry = qy + ny * s
    # relative velocity of the owner's material point at R with respect to the other's
    vrx = (vxo - wo * (ry - yo)) - (vxt - wt * (ry - yt))
    vry = (vyo + wo * (rx - xo)) - (vyt + wt * (rx - xt))
    vn = vrx * nx + vry * ny
    vt = vrx * tx + vry * ty
    fn = normal_force_damped(normal_id, law, delta, -vn, gamma, dt)
    spring_old = spring
    ft, spring = tangential_force(tangential_id, law, fn, delta, vt, spring, dt)
    fx = fn * nx + ft * tx
    fy = fn * ny + ft * ty
    lost = dissipated_energy(tangential_id, law, fn, delta, -vn, ft, vt, spring_old, spring, dt)
    energy = stored_energy(normal_id, tangential_id, law, delta, spring)
    return fx, fy, rx, ry, spring, lost, energy, delta


@nb.njit(inline="always", **INNER)
def _disk_pair(p, i, j, f, f_spring, pos, vel, omg, ri, rj, law, gamma, normal_id,
               tangential_id, dt, max_overlap_fraction, out):
    """Disk–disk pair ``p`` (one centre–centre feature ``f``, damping coefficient ``gamma``
    [force·time/length]) into ``out[p]``.

    The same laws and the same bookkeeping as the general path, without its vertex/edge
    set-up: the centres are the closest points, N = (x_i − x_j)/d, the contact point is at
    r_j − δ/2 from the centre of j, so the lever arms are (r_i − δ/2)(−N) and (r_j − δ/2)N.
    Apart pairs leave after one squared-distance test (37 → 15 ns per pair against the general
    path, settled pile of 2000 disks, one thread).
    """
    dx = pos[i, 0] - pos[j, 0]
    dy = pos[i, 1] - pos[j, 1]
    d2 = dx * dx + dy * dy
    reach = ri + rj
    if d2 >= reach * reach:
        f_spring[f, 0] = 0.0
        for k in range(8):
            out[p, k] = 0.0
        return
    d = math.sqrt(d2)
    if d > 0.0:
        inv_d = 1.0 / d
        nx = dx * inv_d
        ny = dy * inv_d
    else:  # coincident centres: no direction (a deep overlap, reported by the ratio)
        nx = 1.0
        ny = 0.0
    delta = reach - d
    arm_i = ri - 0.5 * delta  # distance from each centre to the contact point
    arm_j = rj - 0.5 * delta
    # velocity of i's material point at the contact minus j's (ω × r with r_i = −arm_i N)
    wi = omg[i]
    wj = omg[j]
    vrx = (vel[i, 0] + wi * arm_i * ny) - (vel[j, 0] - wj * arm_j * ny)
    vry = (vel[i, 1] - wi * arm_i * nx) - (vel[j, 1] + wj * arm_j * nx)
    vn = vrx * nx + vry * ny
    vt = -vrx * ny + vry * nx
    fn = normal_force_damped(normal_id, law, delta, -vn, gamma, dt)
    spring_old = f_spring[f, 0]
    ft, spring = tangential_force(tangential_id, law, fn, delta, vt, spring_old, dt)
    f_spring[f, 0] = spring
    fx = fn * nx - ft * ny
    fy = fn * ny + ft * nx
    # torques: r × F with r_i = −arm_i N, r_j = +arm_j N; N × F = F_t
    out[p, 0] = fx
    out[p, 1] = fy
    out[p, 2] = -arm_i * ft
    out[p, 3] = -arm_j * ft
    # each grain's half of the pair's energies (see pair_forces)
    out[p, 4] = 0.5 * dissipated_energy(tangential_id, law, fn, delta, -vn, ft, vt,
                                        spring_old, spring, dt)
    out[p, 5] = 0.5 * stored_energy(normal_id, tangential_id, law, delta, spring)
    out[p, 6] = delta / (max_overlap_fraction * min(ri, rj))
    out[p, 7] = 1.0


@nb.njit(**INNER)
def pair_forces(p0, p1, lists, grains, shapes, walls, laws, consts, out):
    """Sum the contact forces of each pair p of ``p0`` … ``p1`` − 1 into ``out[p]``;
    returns the largest overlap ratio ``out[p, 6]`` among them [-] (above 1: a grain of the
    block will be flagged, see kernels.integrate.advance).

    The arguments are the named tuples of kernels/records.py; below, the fields by their
    local names. ``pair_gamma[p]``: the pair's damping coefficient [force·time/length]
    (:func:`pair_damping`).
    ``out[p]`` = (F_x on i, F_y on i, torque on i, torque on j, a grain's share of the energy
    dissipated this step and of the stored energy — half of a grain–grain pair's, all of a
    grain–wall pair's, so that each grain sums its rows without looking up the pair's kind —,
    worst δ / allowed δ — or CORE_CROSSING if the cores cross —, number of active contacts)
    [force, force, force·length, force·length, energy, energy, -, -]. Body j receives −F.
    ``f_spring`` ``[F, 2]``: per feature the tangential spring [length] and the entry codes
    of the vertex pairs it hosts (3 bits per end; see the module docstring).
    ``e_inv2``: 1/|E|² of each packed core edge [1/length²] (saves a division per feature).
    ``wall_rows``: float64 ``[W, 5]`` rows (x_a, y_a, x_b, y_b, radius) [length].
    ``consts`` = (Δt of the laws [time], max_overlap_fraction [-], slack added to the
    displacement budget below [length]: 0, or ∞ to skip nothing; for
    kernels.pair_loop.all_pair_forces, the thread count; and 1 if every grain is a disk,
    else 0). ``g_rad``: each grain's sweep radius [length]. With every grain
    a disk the grain–grain pairs go to the disk path without looking up the two shapes (four
    dependent loads per pair; the settled disk step's gain on one thread is in
    benchmarks/sittings/2026-12-22-amd/compare_disks_only_1thread.txt); the numbers are the
    same.
    ``f_gap``: each feature's gap at the last list build [length]; ``g_disp``: the largest
    displacement of any point of each grain since that build [length]. The distance from a
    vertex to a segment changes by at most the two bodies' displacements, so a feature whose
    gap exceeds them is still apart: it is skipped without touching its geometry (its spring
    was zeroed at the build). In a settled pile that is most features.
    """
    # the records' fields as locals (kernels/records.py)
    pair_i, pair_j, pair_kind, pair_gamma = (lists.pair_i, lists.pair_j, lists.pair_kind,
                                             lists.pair_gamma)
    f_start, f_side, f_v, f_e = lists.f_start, lists.f_side, lists.f_v, lists.f_e
    f_gap, f_spring, g_disp = lists.f_gap, lists.f_spring, lists.disp
    pos, vel, omg, g_rad = grains.pos, grains.vel, grains.omg, grains.rad
    shape_of, g_rot, ang, sv = grains.shape_of, grains.rot, grains.ang, shapes.vertices
    s_off, s_cnt, s_rad, e_inv2 = shapes.offsets, shapes.counts, shapes.radii, shapes.edge_inv_len2
    wall_rows = walls.rows
    law_gg, law_gw, normal_id, tangential_id = laws.grain, laws.wall, laws.normal, laws.tangential
    dt = consts[0]
    max_overlap_fraction = consts[1]
    disks_only = consts[4] > 0.0  # every grain a disk: no shape to look up (see below)
    deepest = 0.0  # the largest overlap ratio out[p, 6] of the block (returned)
    for p in range(p0, p1):
        i = pair_i[p]
        j = pair_j[p]
        kind = pair_kind[p]
        # one call site of the inlined disk routine: each copy of it (with its laws) costs
        # seconds of a cold compile; g_rad[i] is s_rad[shape_of[i]], the same number
        if kind == KIND_GRAIN and (disks_only or (s_cnt[shape_of[i]] == 1
                                                  and s_cnt[shape_of[j]] == 1)):
            _disk_pair(p, i, j, f_start[p], f_spring, pos, vel, omg, g_rad[i], g_rad[j], law_gg,
                       pair_gamma[p], normal_id, tangential_id, dt, max_overlap_fraction, out)
            deepest = max(deepest, out[p, 6])
            continue
        # a pair whose listed features are all still apart (most pairs of a settled pile that are
        # not in contact) leaves before its bodies are loaded
        if kind == KIND_GRAIN:
            budget = g_disp[i] + g_disp[j] + consts[2]
        else:
            budget = g_disp[i] + consts[2]  # a wall does not move
        f_first = f_start[p]
        f_end = f_start[p + 1]
        while f_first < f_end and f_gap[f_first] > budget:
            f_first += 1
        if f_first == f_end:
            for k in range(8):
                out[p, k] = 0.0
            continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = omg[i]
        si = shape_of[i]
        ni = s_cnt[si]
        ri = s_rad[si]
        eoffi = s_off[si]
        # the grain's frame now for its world vertices (kernels.frames: its stored frame
        # turned, only for pairs whose features may touch; a disk's is never stored nor used)
        ci, sni = _frame_now(i, ang, g_rot) if ni > 1 else (1.0, 0.0)
        fri = (eoffi, xi, yi, ci, sni)
        if kind == KIND_GRAIN:
            xj = pos[j, 0]
            yj = pos[j, 1]
            vxj = vel[j, 0]
            vyj = vel[j, 1]
            wj = omg[j]
            sj = shape_of[j]
            nj = s_cnt[sj]
            rj = s_rad[sj]
            eoffj = s_off[sj]
            cj, snj = _frame_now(j, ang, g_rot) if nj > 1 else (1.0, 0.0)
            frj = (eoffj, xj, yj, cj, snj)
            law = law_gg
        else:
            xj = 0.0
            yj = 0.0
            vxj = 0.0
            vyj = 0.0
            wj = 0.0
            nj = 2
            rj = wall_rows[j, 4]
            eoffj = 0
            frj = (eoffj, 0.0, 0.0, 1.0, 0.0)  # (a wall's ends are in wall_rows)
            law = law_gw
        small = min(ri, rj) if rj > 0.0 else ri
        allowed = max_overlap_fraction * small
        fxi = 0.0
        fyi = 0.0
        ti = 0.0
        tj = 0.0
        lost = 0.0
        energy = 0.0
        worst = 0.0
        active = 0
        gamma = pair_gamma[p]
        # two polygons (or pills): every feature is a vertex against a core edge, so the
        # distance test can run first, branch-free (selects, a clamp); only the few features
        # within reach go on to the exact closest point and the counting rule below
        lean = kind == KIND_GRAIN and ni >= 2 and nj >= 2
        reach2 = (ri + rj) * (ri + rj)
        crossed = False
        for f in range(f_first, f_end):
            if f_gap[f] > budget:  # still apart: no geometry needed
                continue
            side = f_side[f]
            v = f_v[f]
            e = f_e[f]
            s0 = side == 0
            n_o = nj if s0 else ni  # vertices of the body that owns feature e
            # owner point P (a vertex) and the other body's edge A → B (or disk centre)
            if lean:
                px, py = _world(sv, fri if s0 else frj, v)
                ax, ay, bx, by, ex, ey, t = _edge_projection(
                    sv, frj if s0 else fri, n_o, e, e_inv2[(eoffj if s0 else eoffi) + e], px,
                    py)
                tc = min(1.0, max(0.0, t))
                dx = px - ax - tc * ex
                dy = py - ay - tc * ey
                if dx * dx + dy * dy >= reach2:  # the segment is out of reach, so are its ends
                    f_spring[f, 0] = 0.0
                    f_spring[f, 1] = 0.0
                    continue
            else:
                if s0:  # a disk's world vertex is its centre
                    if ni == 1:
                        px = xi
                        py = yi
                    else:
                        px, py = _world(sv, fri, v)
                elif kind == KIND_GRAIN:
                    if nj == 1:
                        px = xj
                        py = yj
                    else:
                        px, py = _world(sv, frj, v)
                else:
                    px = wall_rows[j, 0] if v == 0 else wall_rows[j, 2]
                    py = wall_rows[j, 1] if v == 0 else wall_rows[j, 3]
                if e < 0:  # the other body is a disk: its centre
                    if not s0:  # (P, centre) is a vertex pair, hosted once: from side 0
                        f_spring[f, 0] = 0.0
                        f_spring[f, 1] = 0.0
                        continue
                    ax = xj
                    ay = yj
                    if (px - ax) * (px - ax) + (py - ay) * (py - ay) >= reach2:
                        f_spring[f, 0] = 0.0
                        f_spring[f, 1] = 0.0
                        continue
                    bx = ax
                    by = ay
                    ex = 0.0
                    ey = 0.0
                    t = 0.0
                else:
                    if s0 and kind == KIND_WALL:
                        ax = wall_rows[j, 0]
                        ay = wall_rows[j, 1]
                        bx = wall_rows[j, 2]
                        by = wall_rows[j, 3]
                        ex = bx - ax
                        ey = by - ay
                        t = ((px - ax) * ex + (py - ay) * ey) * (1.0 / (ex * ex + ey * ey))
                    else:
                        ax, ay, bx, by, ex, ey, t = _edge_projection(
                            sv, frj if s0 else fri, n_o, e,
                            e_inv2[(eoffj if s0 else eoffi) + e], px, py)
                    tc = min(1.0, max(0.0, t))
                    dx = px - ax - tc * ex
                    dy = py - ay - tc * ey
                    if dx * dx + dy * dy >= reach2:
                        f_spring[f, 0] = 0.0
                        f_spring[f, 1] = 0.0
                        continue
            spring_used = False
            if e >= 0 and 0.0 < t < 1.0:
                # P inside the edge's slab: always one contact (a vertex in a notch touching two
                # edges gets two). The owner's and the other's state by selects: one inlined copy
                # of the contact law, not one per side.
                fx, fy, rx, ry, spring, pw, en, delta = _contact(
                    px, py, ax + t * ex, ay + t * ey, ri if s0 else rj, rj if s0 else ri,
                    xi if s0 else xj, yi if s0 else yj, vxi if s0 else vxj, vyi if s0 else vyj,
                    wi if s0 else wj, xj if s0 else xi, yj if s0 else yi, vxj if s0 else vxi,
                    vyj if s0 else vyi, wj if s0 else wi, gamma, f_spring[f, 0], normal_id,
                    tangential_id, law, dt)
                if not s0:
                    fx = -fx  # force on i
                    fy = -fy
                f_spring[f, 0] = spring
                spring_used = True
                if delta > 0.0:
                    active += 1
                    fxi += fx
                    fyi += fy
                    ti += (rx - xi) * fy - (ry - yi) * fx
                    tj -= (rx - xj) * fy - (ry - yj) * fx
                    lost += pw
                    energy += en
                    if delta > worst:
                        worst = delta
                # core crossing: P inside the other's core polygon (tested only when P is on the
                # inner side of this edge: CCW cores have their inside on the left), or a core
                # edge at P crossing a pill's or a wall's core segment
                if n_o >= 3:  # (a wall counts as 2 vertices)
                    if ex * (py - ay) - ey * (px - ax) > 0.0 and _inside_core(
                            sv, frj if s0 else fri, n_o, px, py):
                        crossed = True
                elif s0:
                    crossed = crossed or _owner_edge_crosses(sv, fri, ni, v, px, py, ax, ay, bx,
                                                             by)
                elif kind == KIND_GRAIN:
                    crossed = crossed or _owner_edge_crosses(sv, frj, nj, v, px, py, ax, ay, bx,
                                                             by)
                else:  # a wall end against a pill's core
                    crossed = crossed or _segments_cross(wall_rows[j, 0], wall_rows[j, 1], wall_rows[j, 2],
                                                         wall_rows[j, 3], ax, ay, bx, by)
            if s0:
                # vertex pairs (P, W), W a vertex of the other body, each hosted by one feature:
                # a polygon's W at the edge that starts there, a pill's or wall's two ends at its
                # one edge, a disk's centre at its one feature. Weight [m₀ = 0] + m₀ − m, with m
                # the number of core edges at P or at W that face the other vertex now and m₀ the
                # same when the pair came within reach (kept in the feature's second column, 3
                # bits per end: 0 = apart, else m₀ + 1). Between entry and exit the potential is
                # Σ U_vertex–edge − c·U_vertex–vertex with c constant, hence continuous; at entry
                # the pair counts once if the vertices face each other, else not at all
                # (docs/contact-model.md).
                n_w = 1 if (e < 0 or (kind == KIND_GRAIN and nj >= 3)) else 2
                codes = int(f_spring[f, 1])
                new_codes = 0
                for end in range(n_w):
                    wx = ax if end == 0 else bx
                    wy = ay if end == 0 else by
                    dvx = px - wx
                    dvy = py - wy
                    dvv2 = dvx * dvx + dvy * dvy
                    if dvv2 >= reach2:  # the usual case: the vertices are apart
                        continue
                    m = _open_edges(sv, fri, ni, e_inv2, v, px, py, wx, wy)
                    if e >= 0:
                        if n_w == 2:  # a pill's or a wall's one edge A → B
                            if end == 0:
                                m += _faces_from_start(ax, ay, bx, by, px, py)
                            else:
                                inv = (e_inv2[eoffj + e] if kind == KIND_GRAIN
                                       else 1.0 / (ex * ex + ey * ey))
                                m += _faces_from_end(ax, ay, bx, by, inv, px, py)
                        else:  # a polygon's vertex e: edges to its next (B) and from the previous
                            ep = e - 1 if e > 0 else nj - 1
                            qx, qy = _world(sv, frj, ep)
                            m += (_faces_from_start(ax, ay, bx, by, px, py)
                                  + _faces_from_end(qx, qy, ax, ay, e_inv2[eoffj + ep], px, py))
                    code = (codes >> (3 * end)) & 7
                    if code == 0:  # the pair comes within reach now
                        code = m + 1
                    new_codes |= code << (3 * end)
                    m0 = code - 1
                    weight = (1 if m0 == 0 else 0) + m0 - m
                    if weight > 0:  # a vertex–vertex contact with friction (this slot's spring)
                        fx, fy, rx, ry, spring, pw, en, delta = _contact(
                            px, py, wx, wy, ri, rj, xi, yi, vxi, vyi, wi, xj, yj, vxj, vyj, wj,
                            gamma, f_spring[f, 0], normal_id, tangential_id, law, dt)
                        f_spring[f, 0] = spring
                        spring_used = True
                        if delta > 0.0:
                            active += 1
                            fxi += weight * fx
                            fyi += weight * fy
                            ti += weight * ((rx - xi) * fy - (ry - yi) * fx)
                            tj -= weight * ((rx - xj) * fy - (ry - yj) * fx)
                            lost += weight * pw
                            energy += weight * en
                            if delta > worst:
                                worst = delta
                    elif weight < 0 and dvv2 > 0.0:  # overlap counted too often: take it out
                        dvv = math.sqrt(dvv2)
                        fx, fy, rx, ry, pw, en = _normal_pair(
                            px, py, wx, wy, dvv, ri + rj - dvv, rj, xi, yi, vxi, vyi, wi, xj, yj,
                            vxj, vyj, wj, gamma, normal_id, law, dt)
                        fxi += weight * fx
                        fyi += weight * fy
                        ti += weight * ((rx - xi) * fy - (ry - yi) * fx)
                        tj -= weight * ((rx - xj) * fy - (ry - yj) * fx)
                        lost += weight * pw
                        energy += weight * en
                f_spring[f, 1] = new_codes
            if not spring_used:
                f_spring[f, 0] = 0.0
        if crossed:
            worst = CORE_CROSSING
        out[p, 0] = fxi
        out[p, 1] = fyi
        out[p, 2] = ti
        out[p, 3] = tj
        share = 0.5 if kind == KIND_GRAIN else 1.0  # a wall takes no share
        out[p, 4] = share * lost
        out[p, 5] = share * energy
        if worst == CORE_CROSSING:
            pass
        elif active > 0:  # the deepest overlap over the allowed one (one division per pair)
            worst = worst / allowed if allowed > 0.0 else math.inf
        out[p, 6] = worst
        out[p, 7] = active
        deepest = max(deepest, worst)
    return deepest
