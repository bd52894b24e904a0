"""The per-grain passes of a step, in blocks of grains: integrators, world vertices, pair sums.

The integrators' pre-force and post-force updates, a grain's world vertices, and the sums of
its pairs' rows.

Each pass is a plain compiled function over grains ``g0 … g1 − 1`` (``*_block``) and a small
parallel loop over blocks that calls it (one block per thread). The step loop itself
(kernels.integrate.advance) is then compiled by numba's plain pipeline: its parallel passes
(array analysis, fusion, gufunc creation) grow with the function they run over, and on the
whole step loop they were a third of a cold compile. A block's totals (grains past their
half-skin, exits, flagged grains, the smallest slack) come back in a row of ``red`` and are
added up in block order: counts and a minimum, the same for any thread count.

Integrators (2D: x, y and one angle per grain):
  VERLET  velocity Verlet (kick–drift–kick), 2nd order, symplectic for conservative forces;
          velocity-dependent forces see v(t+Δt) ≈ v(t) + a(t)Δt, so they stay 2nd order.
  GEAR5   Gear predictor–corrector with 6 values (r … d⁵r/dt⁵), corrector coefficients for
          2nd-order equations (Allen & Tildesley, Computer Simulation of Liquids, App. E):
          3/16 (3/20 with velocity-dependent forces), 251/360, 1, 11/18, 1/6, 1/60.
  EULER   semi-implicit (symplectic) Euler: v ← v + aΔt, x ← x + vΔt; 1st order.
"""

import math

import numba as nb
import numpy as np

from .contact import KIND_WALL
from .options import HOT

VERLET = 0
GEAR5 = 1
EULER = 2

# per-grain flags of the post-force pass (also the step loop's stop codes)
NONFINITE = 1
OVERLAP = 2

GEAR_COEF = np.array([3.0 / 16.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])
GEAR_COEF_DAMPED = np.array([3.0 / 20.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])


# 1/k! for the Taylor series of cos and sin in _rotation
_INV_FACT3 = 1.0 / 6.0
_INV_FACT4 = 1.0 / 24.0
_INV_FACT5 = 1.0 / 120.0
_INV_FACT6 = 1.0 / 720.0
_INV_FACT7 = 1.0 / 5040.0


@nb.njit(cache=True, inline="always")
def _rotation(g, ang, g_rot, exact):
    """(cos θ, sin θ) of grain g, kept in ``g_rot[g]`` = (cos, sin, θ it belongs to).

    Per step the frame is turned by the rotation since, Δθ = θ − θ_last: for |Δθ| < 0.03 rad
    with cos Δθ and sin Δθ from their Taylor series (remainders below 2e-17), then brought
    back to unit length by one Newton step — no libm sincos per grain per step (settled pile
    of 2000 hexagons: 212 → 197 µs per step). Whatever changes θ (an integrator, a user), the
    frame follows it; larger turns and ``exact`` take cos θ and sin θ directly. Rounding moves
    the frame off θ by ~1e-16 rad per step, below the rounding of θ itself (ulp(θ) ≥ 1e-16
    for |θ| ≥ 1).
    """
    d = ang[g] - g_rot[g, 2]
    if exact or abs(d) >= 0.03:
        c = math.cos(ang[g])
        s = math.sin(ang[g])
    elif d != 0.0:
        d2 = d * d
        # Horner with the reciprocal factorials as constants: LLVM keeps a division by 12.0
        # a division (it is not exact), five of them per grain per step
        cd = 1.0 - d2 * (0.5 - d2 * (_INV_FACT4 - d2 * _INV_FACT6))
        sd = d * (1.0 - d2 * (_INV_FACT3 - d2 * (_INV_FACT5 - d2 * _INV_FACT7)))
        c0 = g_rot[g, 0]
        s0 = g_rot[g, 1]
        c = c0 * cd - s0 * sd
        s = s0 * cd + c0 * sd
        k = 1.5 - 0.5 * (c * c + s * s)  # 1/√(c² + s²) to O((c² + s² − 1)²)
        c *= k
        s *= k
    else:
        return g_rot[g, 0], g_rot[g, 1]
    g_rot[g, 0] = c
    g_rot[g, 1] = s
    g_rot[g, 2] = ang[g]
    return c, s


@nb.njit(cache=True, inline="always")
def _world_vertices(g, pos, ang, g_rot, exact, shape_of, gvoff, sv, s_off, s_cnt, wv):
    """Grain g's core vertices in the world frame into ``wv`` [length]. The step calls it for
    polygons and pills only: a disk's one vertex is its centre, which the force kernel reads
    from ``pos`` and the list build copies into ``wv`` (the scene-changed path calls it for
    every grain)."""
    s = shape_of[g]
    if s_cnt[s] == 1:  # a disk: its one vertex is its centre, no trigonometry
        wv[gvoff[g], 0] = pos[g, 0]
        wv[gvoff[g], 1] = pos[g, 1]
        return
    c, sn = _rotation(g, ang, g_rot, exact)
    x = pos[g, 0]
    y = pos[g, 1]
    base = s_off[s]
    out = gvoff[g]
    for k in range(s_cnt[s]):
        bx = sv[base + k, 0]
        by = sv[base + k, 1]
        wv[out + k, 0] = x + c * bx - sn * by
        wv[out + k, 1] = y + sn * bx + c * by


@nb.njit(cache=True, inline="always")
def _share(pair_kind, p):
    """A grain's share of pair p's energies: half of a grain–grain pair's (the other half goes
    to its partner), all of a grain–wall pair's [-]."""
    return 1.0 if pair_kind[p] == KIND_WALL else 0.5


@nb.njit(cache=True, inline="always")
def _sum_pairs(g, g_pstart, g_plist, pair_kind, pair_out):
    """Grain g's force and torque from its listed pairs, their worst overlap ratio, and its
    share of the energy they dissipated this step, summed in the order of the grain's list
    [force, force, force·length, -, energy] (one pass over the pairs' rows: the elastic
    share is wanted only when someone asks, :func:`elastic_shares`)."""
    fx = 0.0
    fy = 0.0
    tq = 0.0
    worst = 0.0
    lost = 0.0
    for k in range(g_pstart[g], g_pstart[g + 1]):
        e = g_plist[k]
        if e >= 0:
            p = e
            fx += pair_out[p, 0]
            fy += pair_out[p, 1]
            tq += pair_out[p, 2]
        else:
            p = -e - 1
            fx -= pair_out[p, 0]
            fy -= pair_out[p, 1]
            tq += pair_out[p, 3]
        w = pair_out[p, 6]
        lost += _share(pair_kind, p) * pair_out[p, 4]
        if w > worst:
            worst = w
    return fx, fy, tq, worst, lost


@nb.njit(cache=True)
def elastic_shares(active, g_pstart, g_plist, pair_kind, pair_out, g_energy):
    """Each grain's share of the elastic energy of its listed pairs now, into
    ``g_energy[:, 1]`` [energy], summed in the order of the grain's list (the same numbers
    for any thread count). The rows must be those of the last force computation (every
    completed kernel call leaves them so)."""
    for g in range(active.shape[0]):
        elastic = 0.0
        if active[g]:
            for k in range(g_pstart[g], g_pstart[g + 1]):
                e = g_plist[k]
                p = e if e >= 0 else -e - 1
                elastic += _share(pair_kind, p) * pair_out[p, 5]
        g_energy[g, 1] = elastic


@nb.njit(**HOT)
def _pre_force_block(g0, g1, integrator, dt, rotate, pos, ang, g_rot, vel, omg, acc, alp,
                     active, shape_of, gvoff, wv, sv, s_off, s_cnt, s_rad, s_bound, gear,
                     pos_ref, ang_ref, g_disp, g_skin, exit_y, exit_enabled, exited, g_cross):
    """Pre-force update of grains ``g0 … g1 − 1``: the integrator's first half (Verlet: half
    kick + drift, and v(t+Δt) predicted; Euler: kick + drift; Gear: predict), world vertices
    of polygons and pills, each grain's largest displacement since the list build [length],
    and crossings of the exit line (``g_cross[g]``: the crossing's fraction of the step, or
    −1). Returns (grains past their half-skin, grains past their whole skin, the smallest
    slack h_i − displacement_i [length], crossings)."""
    half = 0.5 * dt
    moved = 0  # grains beyond their half-skin
    beyond = 0  # grains beyond their whole skin (the gap to a wall)
    low = math.inf  # the smallest slack h_i − displacement_i
    crossings = 0
    for g in range(g0, g1):
        g_cross[g] = -1.0
        if not active[g]:
            g_disp[g] = 0.0
            continue
        y_old = pos[g, 1]
        if integrator == VERLET:
            vel[g, 0] += half * acc[g, 0]
            vel[g, 1] += half * acc[g, 1]
            pos[g, 0] += dt * vel[g, 0]
            pos[g, 1] += dt * vel[g, 1]
            # forces see v(t+Δt) predicted to O(Δt²), not the half-step velocity:
            # keeps velocity-dependent laws (dashpot, friction) second order
            vel[g, 0] += half * acc[g, 0]
            vel[g, 1] += half * acc[g, 1]
            if rotate:
                omg[g] += half * alp[g]
                ang[g] += dt * omg[g]
                omg[g] += half * alp[g]
        elif integrator == EULER:
            vel[g, 0] += dt * acc[g, 0]
            vel[g, 1] += dt * acc[g, 1]
            pos[g, 0] += dt * vel[g, 0]
            pos[g, 1] += dt * vel[g, 1]
            if rotate:
                omg[g] += dt * alp[g]
                ang[g] += dt * omg[g]
        else:  # GEAR5 predictor (Pascal triangle on scaled derivatives)
            for c in range(3):
                for k in range(5):
                    for m in range(4, k - 1, -1):
                        gear[g, m, c] += gear[g, m + 1, c]
            pos[g, 0] = gear[g, 0, 0]
            pos[g, 1] = gear[g, 0, 1]
            vel[g, 0] = gear[g, 1, 0] / dt
            vel[g, 1] = gear[g, 1, 1] / dt
            if rotate:
                ang[g] = gear[g, 0, 2]
                omg[g] = gear[g, 1, 2] / dt
        s = shape_of[g]
        # a disk's one world vertex is its centre: the force kernel reads the centre,
        # and the list build copies it (writing it here cost a third of this loop)
        if s_cnt[s] > 1:
            _world_vertices(g, pos, ang, g_rot, False, shape_of, gvoff, sv, s_off, s_cnt,
                            wv)
        # the largest displacement of any point of the grain since the last build
        # (kept as a running maximum: the force kernel's skip of far features needs a
        # bound that never shrinks between builds)
        disp = (math.sqrt((pos[g, 0] - pos_ref[g, 0]) ** 2
                          + (pos[g, 1] - pos_ref[g, 1]) ** 2)
                + abs(ang[g] - ang_ref[g]) * (s_bound[s] - s_rad[s]))
        g_disp[g] = max(g_disp[g], disp)
        slack = g_skin[g] - g_disp[g]
        if slack < 0.0:
            moved += 1
            if slack < -g_skin[g]:
                beyond += 1
        low = min(low, slack)
        if exit_enabled and exited[g] == 0 and y_old >= exit_y and pos[g, 1] < exit_y:
            g_cross[g] = (y_old - exit_y) / (y_old - pos[g, 1])
            crossings += 1
    return moved, beyond, low, crossings


@nb.njit(**HOT)
def _post_force_block(g0, g1, integrator, dt, rotate, initial, gx, gy, pos, ang, vel, omg, acc,
                      alp, inv_mass, inv_inertia, active, gear, gear_coef, g_pstart, g_plist,
                      pair_kind, pair_out, g_flag, g_energy):
    """Post-force update of grains ``g0 … g1 − 1``: each grain's pairs' rows summed in its
    list order (the same numbers for any thread count), accelerations (gravity ``gx``, ``gy``
    [length/time²]), the integrator's second half (Verlet: half kick; Gear: correct), the
    energy its contacts dissipated [energy], and the finiteness and overlap checks into
    ``g_flag``. ``initial``: forces of the current state only (no step: accelerations set,
    nothing advanced). Returns the number of flagged grains."""
    half = 0.5 * dt
    flagged = 0
    for g in range(g0, g1):
        g_flag[g] = 0
        if not active[g]:
            continue
        fx, fy, tq, worst, lost = _sum_pairs(g, g_pstart, g_plist, pair_kind, pair_out)
        if not initial:
            g_energy[g, 0] += lost
        ax = fx * inv_mass[g] + gx
        ay = fy * inv_mass[g] + gy
        al = tq * inv_inertia[g] if rotate else 0.0
        if initial:
            acc[g, 0] = ax
            acc[g, 1] = ay
            alp[g] = al
        elif integrator == VERLET:
            # undo the prediction's half kick with the old acceleration, kick with the new
            vel[g, 0] += half * (ax - acc[g, 0])
            vel[g, 1] += half * (ay - acc[g, 1])
            omg[g] += half * (al - alp[g])
            acc[g, 0] = ax
            acc[g, 1] = ay
            alp[g] = al
        elif integrator == EULER:
            acc[g, 0] = ax
            acc[g, 1] = ay
            alp[g] = al
        else:  # GEAR5 corrector
            a_now = (ax, ay, al)
            for c in range(3 if rotate else 2):
                corr = a_now[c] * half * dt - gear[g, 2, c]
                for k in range(6):
                    gear[g, k, c] += gear_coef[k] * corr
            acc[g, 0] = ax
            acc[g, 1] = ay
            alp[g] = al
            pos[g, 0] = gear[g, 0, 0]
            pos[g, 1] = gear[g, 0, 1]
            vel[g, 0] = gear[g, 1, 0] / dt
            vel[g, 1] = gear[g, 1, 1] / dt
            if rotate:
                ang[g] = gear[g, 0, 2]
                omg[g] = gear[g, 1, 2] / dt
        ok = (math.isfinite(pos[g, 0]) and math.isfinite(pos[g, 1])
              and math.isfinite(vel[g, 0]) and math.isfinite(vel[g, 1])
              and math.isfinite(ang[g]) and math.isfinite(omg[g]) and math.isfinite(ax)
              and math.isfinite(ay))
        if not ok:
            g_flag[g] = NONFINITE
            flagged += 1
        elif worst > 1.0:
            g_flag[g] = OVERLAP
            flagged += 1
    return flagged


@nb.njit(cache=True, parallel=True)
def pre_force(blocks, integrator, dt, rotate, pos, ang, g_rot, vel, omg, acc, alp, active,
              shape_of, gvoff, wv, sv, s_off, s_cnt, s_rad, s_bound, gear, pos_ref, ang_ref,
              g_disp, g_skin, exit_y, exit_enabled, exited, g_cross, red):
    """:func:`_pre_force_block` over every grain in ``blocks`` parallel blocks; block b's
    four totals into ``red[b, :4]``."""
    n = pos.shape[0]
    size = -(-n // blocks)
    for b in nb.prange(blocks):
        g0 = b * size
        moved, beyond, low, crossings = _pre_force_block(
            g0, min(g0 + size, n), integrator, dt, rotate, pos, ang, g_rot, vel, omg, acc, alp,
            active, shape_of, gvoff, wv, sv, s_off, s_cnt, s_rad, s_bound, gear, pos_ref,
            ang_ref, g_disp, g_skin, exit_y, exit_enabled, exited, g_cross)
        red[b, 0] = moved
        red[b, 1] = beyond
        red[b, 2] = low
        red[b, 3] = crossings


@nb.njit(cache=True, parallel=True)
def post_force(blocks, integrator, dt, rotate, initial, gx, gy, pos, ang, vel, omg, acc, alp,
               inv_mass, inv_inertia, active, gear, gear_coef, g_pstart, g_plist, pair_kind,
               pair_out, g_flag, g_energy, red):
    """:func:`_post_force_block` over every grain in ``blocks`` parallel blocks; block b's
    count of flagged grains into ``red[b, 0]``."""
    n = pos.shape[0]
    size = -(-n // blocks)
    for b in nb.prange(blocks):
        g0 = b * size
        red[b, 0] = _post_force_block(
            g0, min(g0 + size, n), integrator, dt, rotate, initial, gx, gy, pos, ang, vel, omg,
            acc, alp, inv_mass, inv_inertia, active, gear, gear_coef, g_pstart, g_plist,
            pair_kind, pair_out, g_flag, g_energy)
