"""One grain's part of a step: the integrators' updates before and after the forces.

Integrators (2D: x, y and one angle per grain):
  VERLET  velocity Verlet (kick–drift–kick), 2nd order, symplectic for conservative forces;
          velocity-dependent forces see v(t+Δt) ≈ v(t) + a(t)Δt, so they stay 2nd order.
  GEAR5   Gear predictor–corrector with 6 values (r … d⁵r/dt⁵), corrector coefficients for
          2nd-order equations (Allen & Tildesley, Computer Simulation of Liquids, App. E):
          3/16 (3/20 with velocity-dependent forces), 251/360, 1, 11/18, 1/6, 1/60.
  EULER   semi-implicit (symplectic) Euler: v ← v + aΔt, x ← x + vΔt; 1st order.

:func:`grain_chunk` runs a range of grains through the post-force update of the step whose
forces were just computed and the pre-force update of the next (kernels/integrate.py runs
the chunks on its team of threads, kernels/team.py). Every grain writes only its own state:
the result does not depend on which thread ran which range.
"""

import math

import numba as nb
import numpy as np

from .frames import REFRESH, rotation
from .options import INNER

VERLET = 0
GEAR5 = 1
EULER = 2

# a grain's flags (the step's stop codes of kernels.integrate)
NONFINITE = 1
OVERLAP = 2

GEAR_COEF = np.array([3.0 / 16.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])
GEAR_COEF_DAMPED = np.array([3.0 / 20.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])

# a chunk's partial results (a row of the team's ``part`` array, kernels/integrate.py)
P_MOVED = 0     # grains beyond their half-skin
P_BEYOND = 1    # grains beyond their whole skin (the gap to a wall)
P_LOW = 2       # the smallest slack h_i − displacement_i [length]
P_CROSSINGS = 3  # grains that crossed the exit line
P_FLAGGED = 4   # grains flagged (NONFINITE, OVERLAP)
P_DEEPEST = 5   # the pair chunk's largest overlap ratio [-]


@nb.njit(cache=True, inline="always")
def sum_pairs(g, g_pstart, g_plist, pair_out):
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
        lost += pair_out[p, 4]  # the grain's share (kernels.contact.pair_forces)
        if w > worst:
            worst = w
    return fx, fy, tq, worst, lost


@nb.njit(cache=True, inline="always")
def finish_step(g, compute_only, integrator, rotate, dt, gx, gy, gear_coef, pos, ang, vel,
                 omg, acc, alp, inv_mass, inv_inertia, gear, g_pstart, g_plist, pair_out,
                 g_energy):
    """Grain g's post-force update: its pairs' rows summed (:func:`sum_pairs`), its share of
    their dissipated energy into the ledger, the acceleration [length/time²], and the
    integrator's second half (Verlet: half kick; Gear: correct); with ``compute_only`` the
    accelerations only. Returns the grain's flag: 0, NONFINITE or OVERLAP."""
    half = 0.5 * dt
    fx, fy, tq, worst, lost = sum_pairs(g, g_pstart, g_plist, pair_out)
    if not compute_only:
        g_energy[g, 0] += lost
    ax = fx * inv_mass[g] + gx
    ay = fy * inv_mass[g] + gy
    al = tq * inv_inertia[g] if rotate else 0.0
    if compute_only:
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
        return NONFINITE
    if worst > 1.0:
        return OVERLAP
    return 0


@nb.njit(cache=True, inline="always")
def start_step(g, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear,
                shape_of, s_cnt, s_rad, s_bound, pos_ref, ang_ref, g_disp, g_skin,
                exit_enabled, exit_y, exited, g_cross):
    """Grain g's pre-force update (Verlet: half kick + drift; Euler: kick + drift; Gear:
    predict), its stored frame once it has turned far enough (kernels.frames), its largest
    displacement since the last list build, and the crossing of the exit line (the fraction
    of the step at which it crossed, into ``g_cross[g]``). Returns its slack
    h_g − displacement [length] and whether it crossed."""
    half = 0.5 * dt
    y_old = pos[g, 1]
    if integrator == VERLET:
        vel[g, 0] += half * acc[g, 0]
        vel[g, 1] += half * acc[g, 1]
        pos[g, 0] += dt * vel[g, 0]
        pos[g, 1] += dt * vel[g, 1]
        # forces see v(t+Δt) predicted to O(Δt²), not the half-step velocity: keeps
        # velocity-dependent laws (dashpot, friction) second order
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
    # no world vertices, and a new stored frame only once the grain has turned REFRESH from
    # the stored one: the force kernel and the list build turn the stored frame to the angle
    # now where they need it (kernels.frames.frame_now), the force kernel only the few
    # vertices its features touch (kernels.frames.world). A disk has no frame to keep
    if s_cnt[s] > 1 and abs(ang[g] - g_rot[g, 2]) >= REFRESH:
        rotation(g, ang, g_rot, False)
    # the largest displacement of any point of the grain since the last build (kept as a
    # running maximum: the force kernel's skip of far features needs a bound that never
    # shrinks between builds)
    disp = (math.sqrt((pos[g, 0] - pos_ref[g, 0]) ** 2 + (pos[g, 1] - pos_ref[g, 1]) ** 2)
            + abs(ang[g] - ang_ref[g]) * (s_bound[s] - s_rad[s]))
    g_disp[g] = max(g_disp[g], disp)
    crossed = exit_enabled and exited[g] == 0 and y_old >= exit_y and pos[g, 1] < exit_y
    if crossed:
        g_cross[g] = (y_old - exit_y) / (y_old - pos[g, 1])
    return g_skin[g] - g_disp[g], crossed


@nb.njit(cache=True)
def elastic_shares(active, g_pstart, g_plist, pair_out, g_energy):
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
                elastic += pair_out[p, 5]
        g_energy[g, 1] = elastic



@nb.njit(cache=True)
def init_gear(gear, pos, ang, vel, omg, acc, alp, dt):
    """Scaled derivatives r_k = Δt^k/k! dᵏr/dtᵏ from the current state (higher ones zero)."""
    n = pos.shape[0]
    for g in range(n):
        for k in range(6):
            for c in range(3):
                gear[g, k, c] = 0.0
        gear[g, 0, 0] = pos[g, 0]
        gear[g, 0, 1] = pos[g, 1]
        gear[g, 0, 2] = ang[g]
        gear[g, 1, 0] = vel[g, 0] * dt
        gear[g, 1, 1] = vel[g, 1] * dt
        gear[g, 1, 2] = omg[g] * dt
        gear[g, 2, 0] = acc[g, 0] * dt * dt / 2
        gear[g, 2, 1] = acc[g, 1] * dt * dt / 2
        gear[g, 2, 2] = alp[g] * dt * dt / 2



@nb.njit(inline="always", **INNER)
def _finish_range(lo, hi, compute_only, integrator, rotate, dt, gx, gy, gear_coef, pos, ang,
                  vel, omg, acc, alp, inv_mass, inv_inertia, active, gear, g_pstart, g_plist,
                  pair_out, g_energy, g_flag):
    """:func:`finish_step` of the active grains ``lo`` … ``hi`` − 1; returns how many were
    flagged (their codes into ``g_flag``)."""
    flagged = 0
    for g in range(lo, hi):
        if active[g]:
            flag = finish_step(g, compute_only, integrator, rotate, dt, gx, gy, gear_coef, pos,
                               ang, vel, omg, acc, alp, inv_mass, inv_inertia, gear, g_pstart,
                               g_plist, pair_out, g_energy)
            if flag != 0:
                g_flag[g] = flag
                flagged += 1
    return flagged


@nb.njit(inline="always", **INNER)
def _start_range(lo, hi, c, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear,
                 active, shape_of, s_cnt, s_rad, s_bound, pos_ref, ang_ref, g_disp, g_skin,
                 exit_enabled, exit_y, exited, g_cross, part):
    """:func:`start_step` of the grains ``lo`` … ``hi`` − 1 (an inactive grain's
    displacement set to 0); the range's P_MOVED … P_CROSSINGS into row ``c`` of ``part``."""
    moved = 0
    beyond = 0
    low = math.inf
    crossings = 0
    for g in range(lo, hi):
        if not active[g]:
            g_disp[g] = 0.0
            continue
        slack, crossed = start_step(
            g, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear, shape_of,
            s_cnt, s_rad, s_bound, pos_ref, ang_ref, g_disp, g_skin, exit_enabled, exit_y,
            exited, g_cross)
        if slack < 0.0:
            moved += 1
            if slack < -g_skin[g]:
                beyond += 1
        low = min(low, slack)
        if crossed:
            crossings += 1
    part[c, P_MOVED] = moved
    part[c, P_BEYOND] = beyond
    part[c, P_LOW] = low
    part[c, P_CROSSINGS] = crossings


@nb.njit(inline="always", **INNER)
def grain_chunk(lo, hi, c, post, pre, compute_only, run, grains, shapes, lists, work, exits,
                tally, part):
    """Grains ``lo`` … ``hi`` − 1: the post-force update of the step whose forces were just
    computed (``post``, :func:`finish_step`), then the pre-force update of the next
    (``pre``, :func:`start_step`), as two loops over the range, each a function handed only
    its arrays (one fused loop's larger body ran 10–15 % slower on one thread). The chunk's
    partial results go to row ``c`` of ``part`` (P_MOVED … P_FLAGGED); a flagged grain's
    code to ``work.g_flag``. A grain flagged as non-finite is started too: the caller stops
    before any force sees the new state. The records are kernels/records.py's."""
    integrator, rotate, dt = run.integrator, run.rotate, run.dt
    flagged = 0
    if post:
        flagged = _finish_range(lo, hi, compute_only, integrator, rotate, dt, run.gravity[0],
                                run.gravity[1], run.gear_coef, grains.pos, grains.ang,
                                grains.vel, grains.omg, grains.acc, grains.alp,
                                grains.inv_mass, grains.inv_inertia, grains.active, grains.gear,
                                lists.g_pstart, lists.g_plist, work.pair_out, tally.g_energy,
                                work.g_flag)
    if pre:
        _start_range(lo, hi, c, integrator, rotate, dt, grains.pos, grains.ang, grains.rot,
                     grains.vel, grains.omg, grains.acc, grains.alp, grains.gear, grains.active,
                     grains.shape_of, shapes.counts, shapes.radii, shapes.bounds, lists.pos_ref,
                     lists.ang_ref, lists.disp, lists.skin, exits.enabled, exits.y,
                     exits.exited, work.g_cross, part)
    else:
        part[c, P_MOVED] = 0
        part[c, P_BEYOND] = 0
        part[c, P_LOW] = math.inf
        part[c, P_CROSSINGS] = 0
    part[c, P_FLAGGED] = flagged
