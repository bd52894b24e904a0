"""Narrow phase: vertex–edge contacts between two spheropolygons (or a grain and a wall).

For a vertex V of one body (the *owner*) and an edge E of the other, the overlap is
δ = ⟨r_owner + r_other − d(V, E)⟩ with d the distance from V to the segment E. The normal N
points from the closest point Q on E towards V, T is N rotated by +90°, and the force acts at
the midpoint of the overlap, R = Q + N (r_other − δ/2). The owner receives +F, the other −F.

Counting rule (DESIGN.md, "count each vertex–vertex contact once"): a contact whose closest
point is *inside* an edge is always counted (a vertex in a notch touching two edges gets two
forces, as it should). A contact whose closest point is an edge *end* is a vertex–vertex
contact; it is counted once, from side 0 (vertices of the pair's first body), and only when each
vertex lies in the other's vertex (Voronoi) region — otherwise the same touch is already counted
as a vertex–edge contact. So a rounded corner hitting a corner acts like one disk–disk contact.

Crossing corners: when corner P of one body lies inside an edge next to corner W of the
other and W inside an edge next to P, both interior contacts count, and their shared corner
overlap is taken out once by a central term −½k⟨r_i + r_j − |P − W|⟩² between P and W. At
either boundary of that state the term cancels the contact that turns into the (uncounted)
vertex–vertex one exactly — same point, overlap and normal — so the potential and the force
stay continuous and the spring law conserves energy (tests/test_dynamics.py).

Everything here is numba, on flat arrays; nothing raises.
"""

import math

import numba as nb

from .laws import (damping_coefficient, dissipated_energy, normal_force_damped, stored_energy,
                 tangential_force)

KIND_GRAIN = 0
KIND_WALL = 1


@nb.njit(cache=True, inline="always")
def _in_vertex_region(wv, off, n, v, px, py, wx, wy):
    """True if point W lies in the exterior vertex region of vertex v (at P) of a body."""
    if n == 1:
        return True
    if n == 2:
        dx = wv[off + 1, 0] - wv[off, 0]
        dy = wv[off + 1, 1] - wv[off, 1]
        s = (wx - px) * dx + (wy - py) * dy
        return s <= 0.0 if v == 0 else s >= 0.0
    prv = off + (v - 1 + n) % n
    nxt = off + (v + 1) % n
    s_in = (wx - px) * (px - wv[prv, 0]) + (wy - py) * (py - wv[prv, 1])
    s_out = (wx - px) * (wv[nxt, 0] - px) + (wy - py) * (wv[nxt, 1] - py)
    return s_in >= 0.0 and s_out <= 0.0


@nb.njit(cache=True, inline="always")
def _inside_an_edge_at(wv, off, n, v, px, py, wx, wy):
    """True if W projects inside one of the (one or two) edges at vertex v (point P)."""
    for k in range(2 if n >= 3 else 1):
        if n == 2:
            other = off + (1 - v)
        elif k == 0:
            other = off + (v + 1) % n
        else:
            other = off + (v - 1 + n) % n
        ex = wv[other, 0] - px
        ey = wv[other, 1] - py
        ll = ex * ex + ey * ey
        if ll > 0.0:
            u = ((wx - px) * ex + (wy - py) * ey) / ll
            if 0.0 < u < 1.0:
                return True
    return False


@nb.njit(cache=True, inline="always")
def _edge_projection(wv, off, n, e, inv_len2, px, py):
    """Core edge e of a body (its vertices from ``off`` in ``wv``, ``n`` of them): A, B,
    E = B − A, and the parameter t of P's projection on the edge's line, unclamped
    [length ×6, -]. ``inv_len2`` = 1/|E|² (precomputed: no division per feature)."""
    ia = off + e
    ib = ia + 1 if e + 1 < n else off  # no integer modulo here
    ax = wv[ia, 0]
    ay = wv[ia, 1]
    bx = wv[ib, 0]
    by = wv[ib, 1]
    ex = bx - ax
    ey = by - ay
    return ax, ay, bx, by, ex, ey, ((px - ax) * ex + (py - ay) * ey) * inv_len2


@nb.njit(cache=True, inline="always")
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


@nb.njit(cache=True, inline="always")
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


@nb.njit(cache=True, inline="always")
def _disk_pair(p, i, j, f, f_spring, pos, vel, omg, inv_mass, ri, rj, law, normal_id,
               tangential_id, dt, max_overlap_fraction, out):
    """Disk–disk pair ``p`` (one centre–centre feature ``f``) into ``out[p]``.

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
        f_spring[f] = 0.0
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
    inv_m = inv_mass[i] + inv_mass[j]
    fn = normal_force_damped(normal_id, law, delta, -vn,
                             damping_coefficient(law, 1.0 / inv_m), dt)
    spring_old = f_spring[f]
    ft, spring = tangential_force(tangential_id, law, fn, delta, vt, spring_old, dt)
    f_spring[f] = spring
    fx = fn * nx - ft * ny
    fy = fn * ny + ft * nx
    # torques: r × F with r_i = −arm_i N, r_j = +arm_j N; N × F = F_t
    out[p, 0] = fx
    out[p, 1] = fy
    out[p, 2] = -arm_i * ft
    out[p, 3] = -arm_j * ft
    out[p, 4] = dissipated_energy(tangential_id, law, fn, delta, -vn, ft, vt, spring_old,
                                  spring, dt)
    out[p, 5] = stored_energy(normal_id, tangential_id, law, delta, spring)
    out[p, 6] = delta / (max_overlap_fraction * min(ri, rj))
    out[p, 7] = 1.0


@nb.njit(cache=True, inline="always")
def pair_forces(p, pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_gap, f_spring,
                pos, vel, omg, inv_mass, g_disp, shape_of, gvoff, wv, s_off, s_cnt, s_rad,
                s_convex, e_inv2, walls, law_gg, law_gw, normal_id, tangential_id, consts, out):
    """Sum the contact forces of pair ``p`` into ``out[p]``.

    ``out[p]`` = (F_x on i, F_y on i, torque on i, torque on j, energy dissipated this step,
    stored energy, worst δ / allowed δ, number of active contacts) [force, force,
    force·length, force·length, energy, energy, -, -]. Body j receives −F.
    ``e_inv2``: 1/|E|² of each packed core edge [1/length²] (saves a division per feature).
    ``walls``: float64 ``[W, 5]`` rows (x_a, y_a, x_b, y_b, radius) [length]: one array, not
    three, because CPython passes a call of more than 30 arguments as ``*args``, which numba
    cannot inline (and a tuple of arrays costs reference counting on every pair); for the same
    reason ``consts`` = (Δt of the laws [time], max_overlap_fraction [-], slack added to the
    displacement budget below [length]: 0, or ∞ to skip nothing).
    ``f_gap``: each feature's gap at the last list build [length]; ``g_disp``: the largest
    displacement of any point of each grain since that build [length]. The distance from a
    vertex to a segment changes by at most the two bodies' displacements, so a feature whose
    gap exceeds them is still apart: it is skipped without touching its geometry (its spring
    was zeroed at the build). In a settled pile that is most features.
    """
    i = pair_i[p]
    j = pair_j[p]
    kind = pair_kind[p]
    dt = consts[0]
    max_overlap_fraction = consts[1]
    if kind == KIND_GRAIN and s_cnt[shape_of[i]] == 1 and s_cnt[shape_of[j]] == 1:
        _disk_pair(p, i, j, f_start[p], f_spring, pos, vel, omg, inv_mass, s_rad[shape_of[i]],
                   s_rad[shape_of[j]], law_gg, normal_id, tangential_id, dt,
                   max_overlap_fraction, out)
        return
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
        return
    xi = pos[i, 0]
    yi = pos[i, 1]
    vxi = vel[i, 0]
    vyi = vel[i, 1]
    wi = omg[i]
    si = shape_of[i]
    ni = s_cnt[si]
    ri = s_rad[si]
    offi = gvoff[i]
    if kind == KIND_GRAIN:
        xj = pos[j, 0]
        yj = pos[j, 1]
        vxj = vel[j, 0]
        vyj = vel[j, 1]
        wj = omg[j]
        sj = shape_of[j]
        nj = s_cnt[sj]
        rj = s_rad[sj]
        offj = gvoff[j]
        eoffj = s_off[sj]
        inv_m = inv_mass[i] + inv_mass[j]
        law = law_gg
    else:
        xj = 0.0
        yj = 0.0
        vxj = 0.0
        vyj = 0.0
        wj = 0.0
        nj = 2
        rj = walls[j, 4]
        offj = 0
        eoffj = 0
        inv_m = inv_mass[i]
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
    gamma = -1.0
    # two polygons (or pills): every feature is a vertex against a core edge, so the
    # distance test can run first, branch-free (selects, a clamp); only the few features
    # within reach go on to the exact closest point and the counting rule below
    lean = kind == KIND_GRAIN and ni >= 2 and nj >= 2
    eoffi = s_off[si]
    reach2 = (ri + rj) * (ri + rj)
    for f in range(f_first, f_end):
        if f_gap[f] > budget:  # still apart: no geometry needed
            continue
        side = f_side[f]
        v = f_v[f]
        e = f_e[f]
        # owner point P (a vertex) and closest point Q on the other body's feature
        if lean:
            own = offi if side == 0 else offj
            oth = offj if side == 0 else offi
            n_o = nj if side == 0 else ni
            px = wv[own + v, 0]
            py = wv[own + v, 1]
            ax, ay, bx, by, ex, ey, t = _edge_projection(
                wv, oth, n_o, e, e_inv2[(eoffj if side == 0 else eoffi) + e], px, py)
            tc = min(1.0, max(0.0, t))
            dx = px - ax - tc * ex
            dy = py - ay - tc * ey
            if dx * dx + dy * dy >= reach2:
                f_spring[f] = 0.0
                continue
        elif side == 0:
            px = wv[offi + v, 0]
            py = wv[offi + v, 1]
        elif kind == KIND_GRAIN:
            px = wv[offj + v, 0]
            py = wv[offj + v, 1]
        else:
            px = walls[j, 0] if v == 0 else walls[j, 2]
            py = walls[j, 1] if v == 0 else walls[j, 3]
        n_other = nj if side == 0 else ni
        if e < 0:  # the other body is a disk: its centre
            qx = xj if side == 0 else xi
            qy = yj if side == 0 else yi
            endpoint = True
            end_x = qx
            end_y = qy
            if (px - qx) * (px - qx) + (py - qy) * (py - qy) >= reach2:
                f_spring[f] = 0.0
                continue
        else:
            if lean:
                pass  # edge A→B, E and the unclamped t are those of the pre-test
            elif side == 0 and kind == KIND_WALL:
                ax = walls[j, 0]
                ay = walls[j, 1]
                bx = walls[j, 2]
                by = walls[j, 3]
                ex = bx - ax
                ey = by - ay
                t = ((px - ax) * ex + (py - ay) * ey) * (1.0 / (ex * ex + ey * ey))
            else:
                ax, ay, bx, by, ex, ey, t = _edge_projection(
                    wv, offj if side == 0 else offi, n_other, e,
                    e_inv2[(eoffj if side == 0 else eoffi) + e], px, py)
            endpoint = t <= 0.0 or t >= 1.0
            if t <= 0.0:
                end_x = ax
                end_y = ay
            else:
                end_x = bx
                end_y = by
            if endpoint:
                qx = end_x
                qy = end_y
            else:
                qx = ax + t * ex
                qy = ay + t * ey
            if (px - qx) * (px - qx) + (py - qy) * (py - qy) >= reach2:
                f_spring[f] = 0.0  # apart (for two polygons the pre-test took most of these)
                continue
            if endpoint:
                # a polygon's edge end counts only from the edge that starts there (t ≤ 0),
                # and only if P is in that corner's vertex region (beyond the previous edge)
                if n_other >= 3:
                    if t >= 1.0:
                        endpoint = False
                        f_spring[f] = 0.0
                        continue
                    off_other = offj if side == 0 else offi
                    ip = off_other + (e - 1 + n_other) % n_other
                    if (px - ax) * (ax - wv[ip, 0]) + (py - ay) * (ay - wv[ip, 1]) < 0.0:
                        f_spring[f] = 0.0
                        continue
        if endpoint:
            # vertex–vertex: once per vertex pair, from side 0, mutual vertex regions
            if side == 1:
                f_spring[f] = 0.0
                continue
            if not _in_vertex_region(wv, offi, ni, v, px, py, end_x, end_y):
                f_spring[f] = 0.0
                continue
        if gamma < 0.0:  # the pair's damping, once, at its first contact
            gamma = damping_coefficient(law, 1.0 / inv_m if inv_m > 0.0 else 0.0)
        # the owner's and the other's state by selects: one inlined copy of the contact law,
        # not one per side (less code, fewer registers spilled in this long loop)
        s0 = side == 0
        fx, fy, rx, ry, spring, pw, en, delta = _contact(
            px, py, qx, qy, ri if s0 else rj, rj if s0 else ri,
            xi if s0 else xj, yi if s0 else yj, vxi if s0 else vxj, vyi if s0 else vyj,
            wi if s0 else wj, xj if s0 else xi, yj if s0 else yi, vxj if s0 else vxi,
            vyj if s0 else vyi, wj if s0 else wi, gamma, f_spring[f], normal_id, tangential_id,
            law, dt)
        if not s0:
            fx = -fx  # force on i
            fy = -fy
        f_spring[f] = spring
        if delta <= 0.0:
            continue
        active += 1
        fxi += fx
        fyi += fy
        ti += (rx - xi) * fy - (ry - yi) * fx
        tj -= (rx - xj) * fy - (ry - yj) * fx
        lost += pw
        energy += en
        if delta > worst:
            worst = delta
        if side == 0 and not endpoint and ni >= 2 and (ni == 2 or s_convex[eoffi + v]):
            # Crossing corners: P (vertex v of i) inside an edge of j next to a corner W of j,
            # and W inside an edge of i next to P. Both interior contacts count; their shared
            # corner overlap is taken out once: a central term −½k⟨r_i + r_j − |P − W|⟩²
            # between P and W. At either boundary of this state it cancels the contact that
            # turns into the (uncounted) vertex–vertex one exactly, so energy and force stay
            # continuous (see docs/contact-model.md).
            for end in range(2):
                wx = ax if end == 0 else bx
                wy = ay if end == 0 else by
                dvx = px - wx
                dvy = py - wy
                dvv2 = dvx * dvx + dvy * dvy
                if dvv2 >= reach2 or dvv2 == 0.0:  # the usual case: the corners are apart
                    continue
                if kind == KIND_GRAIN and nj >= 3:
                    w_index = e if end == 0 else (e + 1 if e + 1 < nj else 0)
                    if s_convex[eoffj + w_index] == 0:
                        continue
                dvv = math.sqrt(dvv2)
                delta_vv = ri + rj - dvv
                if delta_vv <= 0.0:
                    continue
                if not _inside_an_edge_at(wv, offi, ni, v, px, py, wx, wy):
                    continue
                fx, fy, rx, ry, pw, en = _normal_pair(
                    px, py, wx, wy, dvv, delta_vv, rj, xi, yi, vxi, vyi, wi, xj, yj, vxj, vyj,
                    wj, gamma, normal_id, law, dt)
                fxi -= fx
                fyi -= fy
                ti -= (rx - xi) * fy - (ry - yi) * fx
                tj += (rx - xj) * fy - (ry - yj) * fx
                lost -= pw
                energy -= en
    out[p, 0] = fxi
    out[p, 1] = fyi
    out[p, 2] = ti
    out[p, 3] = tj
    out[p, 4] = lost
    out[p, 5] = energy
    if active > 0:  # the deepest overlap over the allowed one (one division per pair)
        worst = worst / allowed if allowed > 0.0 else math.inf
    out[p, 6] = worst
    out[p, 7] = active
