"""The step loop: integrators for translation and rotation, run for a chunk of steps in numba.

One step, in order:
  1. per grain (parallel): integrator's pre-force update (Verlet: half kick + drift; Euler:
     kick + drift; Gear: predict), a polygon's or pill's stored frame once it has turned
     kernels.frames.REFRESH from it, displacement since the last list build, crossing of
     the exit line, domain check;
  2. serial: record exit events in grain order, rebuild lists if some pair may have closed
     its gap (the two smallest slacks h_i − displacement_i sum below zero, or a grain moved
     more than the 2 h_i of its wall pairs; see kernels.broadphase), stop on a flagged grain;
  3. per pair (parallel): contact forces into the pair's own row (no atomics);
  4. per grain (parallel): sum its pairs' rows in list order (deterministic for any thread
     count), acceleration, integrator's post-force update (Verlet: half kick; Gear: correct),
     finiteness and overlap checks;
  5. serial: stop on a flagged grain (each grain's share of the energy its contacts
     dissipated is added in step 4, per grain, for an energy ledger that does not depend on
     the thread count; the elastic share is summed the same way when asked for,
     :func:`elastic_shares`).

Steps 4 and 1 of consecutive steps are one loop over grains (:func:`_finish_step`, then
:func:`_start_step`): in the parallel kernel one parallel region instead of two, so a step
has two (the pair loop and this one), each a thread wake-up and join. The next step is not
started when the pair loop saw an overlap beyond its allowed depth (a grain will be flagged:
the call stops with the state of the flagged step). The serial twin (kernels/serial.py) runs
the two as plain loops, one after the other (``FUSED_PASS = False``): on one thread there
is no region to save, and the larger fused body was slower.

Integrators (2D: x, y and one angle per grain):
  VERLET  velocity Verlet (kick–drift–kick), 2nd order, symplectic for conservative forces;
          velocity-dependent forces see v(t+Δt) ≈ v(t) + a(t)Δt, so they stay 2nd order.
  GEAR5   Gear predictor–corrector with 6 values (r … d⁵r/dt⁵), corrector coefficients for
          2nd-order equations (Allen & Tildesley, Computer Simulation of Liquids, App. E):
          3/16 (3/20 with velocity-dependent forces), 251/360, 1, 11/18, 1/6, 1/60.
  EULER   semi-implicit (symplectic) Euler: v ← v + aΔt, x ← x + vΔt; 1st order.

Nothing here raises: problems are returned as a code with the grain, pair and step.
"""

import math

import numba as nb
import numpy as np

from .broadphase import OK as REBUILD_OK
from .broadphase import rebuild
from .contact import pair_forces
from .frames import REFRESH, rotation, world_vertices
from .pair_loop import all_pair_forces, pair_damping

VERLET = 0
GEAR5 = 1
EULER = 2

# stop codes returned by advance()
RUNNING = 0
NONFINITE = 1
OVERLAP = 2
LIST_OVERFLOW = 3
OUT_OF_DOMAIN = 4
EVENT_OVERFLOW = 5

# at most this many listed pairs, the step computes them on its own thread instead of in the
# pair loop's parallel region: a region costs ~2–3 µs of wake-up and join on this host's two
# cores (benchmarks/step_split.py, "two empty regions"), the price of ~150 disk contacts or
# more pairs that do not touch, and with one or two blocks (PAIR_BLOCK) there is little to
# share. Each pair writes its own row: the result is the same either way
SERIAL_PAIRS = 128

# the per-grain passes fused into one parallel region (kernels/serial.py's twin of advance
# compiles with False: two plain loops)
FUSED_PASS = True

GEAR_COEF = np.array([3.0 / 16.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])
GEAR_COEF_DAMPED = np.array([3.0 / 20.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0])


@nb.njit(cache=True, inline="always")
def _sum_pairs(g, g_pstart, g_plist, pair_out):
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
def _finish_step(g, compute_only, integrator, rotate, dt, gx, gy, gear_coef, pos, ang, vel,
                 omg, acc, alp, inv_mass, inv_inertia, gear, g_pstart, g_plist, pair_out,
                 g_energy):
    """Grain g's post-force update: its pairs' rows summed (:func:`_sum_pairs`), its share of
    their dissipated energy into the ledger, the acceleration [length/time²], and the
    integrator's second half (Verlet: half kick; Gear: correct); with ``compute_only`` the
    accelerations only. Returns the grain's flag: 0, NONFINITE or OVERLAP."""
    half = 0.5 * dt
    fx, fy, tq, worst, lost = _sum_pairs(g, g_pstart, g_plist, pair_out)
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
def _start_step(g, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear,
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


@nb.njit(cache=True, parallel=True)
def advance(run, grains, shapes, walls, laws, lists, staging, work, exits, tally):
    """Advance ``run.n_steps`` steps of ``run.dt`` [time]; returns (steps done, stop code).

    The arguments are the named tuples of kernels/records.py (what each field holds, with
    units, is written there) and the list build's ``staging`` slots
    (kernels.broadphase.rebuild). ``run.mode``: 0 = step; 1 = do no step, rebuild lists and
    compute forces/accelerations for the current state (before the first step, after the
    grains change); 2 = finish a step that a list overflow interrupted after its pre-force
    update (rebuild, forces, post-force update), then go on.
    ``tally.g_energy`` ``[N, 2]`` = per grain, the energy its contacts dissipated since the
    arrays were built [energy] — half of each grain–grain pair's, all of a grain–wall pair's,
    summed in the grain's list order, so that the totals (summed in Python) do not depend on
    the thread count — and (written by :func:`elastic_shares`, not here) the elastic energy
    of its contacts; ``tally.diag`` receives (grain, other, pair, step) of a stop and
    ``tally.ledger[2]`` its value (overlap ratio or needed list size).
    ``grains.rot``: each grain's stored frame (cos θ_f, sin θ_f, θ_f), see kernels.frames.
    ``run.disks_only``: every grain is a disk, so the pair loop takes the disk path without
    looking up shapes (kernels.contact.pair_forces; False takes the general dispatch, the
    same numbers: a check). ``run.threads``: the numba thread count of this call (the pair
    loop's blocks are cut for it; asked for in Python: numba's own query makes a kernel
    uncacheable). ``run.skip_far``: let the force kernel skip features still apart by their
    gap (the default; False is for checking that skipping changes nothing).
    ``lists.skin_rule``, ``lists.skin``: the half-skin rule and each grain's half-skin of the
    current lists (see kernels.broadphase.rebuild).
    """
    # the records' fields as locals: the parallel loops below are handed only the arrays
    # they use (each array handed to a parallel region costs compile time)
    n_steps, integrator, dt, gravity = run.n_steps, run.integrator, run.dt, run.gravity
    rotate, mode, t0, threads = run.rotate, run.mode, run.t0, run.threads
    gear_coef = run.gear_coef
    pos, ang, g_rot, vel, omg = grains.pos, grains.ang, grains.rot, grains.vel, grains.omg
    acc, alp, inv_mass, inv_inertia = grains.acc, grains.alp, grains.inv_mass, grains.inv_inertia
    active, shape_of, gvoff, wv, gear = (grains.active, grains.shape_of, grains.gvoff, grains.wv,
                                         grains.gear)
    sv, s_off, s_cnt = shapes.vertices, shapes.offsets, shapes.counts
    s_rad, s_bound = shapes.radii, shapes.bounds
    g_skin, g_disp, pos_ref, ang_ref = lists.skin, lists.disp, lists.pos_ref, lists.ang_ref
    pair_i, pair_j, pair_kind, pair_gamma = (lists.pair_i, lists.pair_j, lists.pair_kind,
                                             lists.pair_gamma)
    f_key, f_spring, old_key, old_spring = (lists.f_key, lists.f_spring, lists.old_key,
                                            lists.old_spring)
    counts, g_pstart, g_plist = lists.counts, lists.g_pstart, lists.g_plist
    pair_out, g_flag, g_cross = work.pair_out, work.g_flag, work.g_cross
    exit_y, exit_enabled, exited = exits.y, exits.enabled, exits.exited
    ev_time, ev_grain, ev_vel, ev_count = exits.time, exits.grain, exits.vel, exits.count
    ledger, g_energy, diag = tally.ledger, tally.g_energy, tally.diag
    n = pos.shape[0]
    gx = gravity[0]
    gy = gravity[1]
    compute_only = mode == 1
    resume = mode == 2
    steps = 0 if compute_only else n_steps
    first = True
    done = 0
    # for the force kernel: Δt of the laws, max_overlap_fraction, and a slack added to every
    # pair's displacement budget — infinite turns the skip of far features off (a check) —,
    # the thread count, and whether every grain is a disk
    consts = work.consts
    consts[1] = run.max_overlap_fraction
    consts[2] = 0.0 if run.skip_far else math.inf
    consts[3] = threads
    consts[4] = 1.0 if run.disks_only else 0.0
    # the per-grain pass finishes the step whose forces were just computed (post) and starts
    # the next (pre) in one parallel region: each region costs a thread wake-up and join
    # (~2 µs on this host's two cores), a sizeable share of a small or free-falling step.
    # The first pass of a call only starts a step; compute-only and resumed calls start
    # mid-step, after the pre-force update.
    post = False
    pre = steps > 0 and not (compute_only or resume)
    # no flags, and no crossings but those an interrupted step left for its resumption: set
    # once per call, not per grain and step (a flag set stops the call in its step; a crossing
    # is cleared when its event is written)
    for g in range(n):
        g_flag[g] = 0
        if not resume:
            g_cross[g] = -1.0
    while True:
        # ---- 4 and 1. post-force update of step `done`, pre-force update of the next ------
        # the rebuild decision and the exit count are reductions of this same loop
        moved = 0  # grains beyond their half-skin
        beyond = 0  # grains beyond their whole skin (the gap to a wall)
        low = math.inf  # the smallest slack h_i − displacement_i
        crossings = 0
        flagged = 0
        if FUSED_PASS and (post or pre):
            # one parallel region: each grain finished, then started
            for g in nb.prange(n):
                if not active[g]:
                    if pre:
                        g_disp[g] = 0.0
                    continue
                if post:
                    flag = _finish_step(g, compute_only, integrator, rotate, dt, gx, gy,
                                        gear_coef, pos, ang, vel, omg, acc, alp, inv_mass,
                                        inv_inertia, gear, g_pstart, g_plist, pair_out,
                                        g_energy)
                    if flag != 0:
                        g_flag[g] = flag
                        flagged += 1
                # (a grain flagged as non-finite is started too: the call stops below,
                # before any force sees the new state)
                if pre:
                    slack, crossed = _start_step(
                        g, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear,
                        shape_of, s_cnt, s_rad, s_bound, pos_ref, ang_ref, g_disp, g_skin,
                        exit_enabled, exit_y, exited, g_cross)
                    if slack < 0.0:
                        moved += 1
                        if slack < -g_skin[g]:
                            beyond += 1
                    low = min(low, slack)
                    if crossed:
                        crossings += 1
        elif not FUSED_PASS:
            # two plain loops (the serial twin: no region to save; the fused loop's larger
            # body ran 10–15 % slower on one thread, and the fused body run twice with a flag
            # per half, instead of these copies, 3–5 % slower)
            if post:
                for g in range(n):
                    if active[g]:
                        flag = _finish_step(g, compute_only, integrator, rotate, dt, gx, gy,
                                            gear_coef, pos, ang, vel, omg, acc, alp, inv_mass,
                                            inv_inertia, gear, g_pstart, g_plist, pair_out,
                                            g_energy)
                        if flag != 0:
                            g_flag[g] = flag
                            flagged += 1
            if pre:
                for g in range(n):
                    if not active[g]:
                        g_disp[g] = 0.0
                        continue
                    slack, crossed = _start_step(
                        g, integrator, rotate, dt, pos, ang, g_rot, vel, omg, acc, alp, gear,
                        shape_of, s_cnt, s_rad, s_bound, pos_ref, ang_ref, g_disp, g_skin,
                        exit_enabled, exit_y, exited, g_cross)
                    if slack < 0.0:
                        moved += 1
                        if slack < -g_skin[g]:
                            beyond += 1
                    low = min(low, slack)
                    if crossed:
                        crossings += 1
        # ---- 5. stop on trouble found by the post-force checks of step `done` -------------
        for g in range(n if flagged > 0 else 0):
            if g_flag[g] != 0:
                diag[0] = g
                diag[3] = done
                code = g_flag[g]
                if code == OVERLAP:
                    ledger[2] = _sum_pairs(g, g_pstart, g_plist, pair_out)[3]
                    # the partner with the deepest overlap, for the message
                    best = 0.0
                    for k in range(g_pstart[g], g_pstart[g + 1]):
                        e = g_plist[k]
                        p = e if e >= 0 else -e - 1
                        if pair_out[p, 6] > best:
                            best = pair_out[p, 6]
                            other = pair_j[p] if e >= 0 else pair_i[p]
                            diag[1] = other
                            diag[2] = pair_kind[p]
                return done, code
        if post:
            if compute_only:
                return 0, RUNNING
            done += 1
            first = False
        if done >= steps and not (first and (compute_only or resume)):
            return done, RUNNING
        if not (first and compute_only):
            # ---- 2. events, rebuild decision (also when resuming an interrupted step) -----
            if first and resume:  # an event overflow interrupted the step: its crossings wait
                for g in range(n):
                    if g_cross[g] >= 0.0:
                        crossings += 1
            if crossings > 0:
                if ev_count[0] + crossings > ev_time.shape[0]:
                    diag[3] = done
                    return done, EVENT_OVERFLOW
                for g in range(n):
                    if g_cross[g] >= 0.0:
                        k = ev_count[0]
                        ev_time[k] = t0 + (done + g_cross[g]) * dt
                        ev_grain[k] = g
                        ev_vel[k, 0] = vel[g, 0]
                        ev_vel[k, 1] = vel[g, 1]
                        ev_count[0] = k + 1
                        exited[g] = 1
                        g_cross[g] = -1.0
                # events of one step come in grain order: sort them by their sub-step time
                for a in range(ev_count[0] - crossings + 1, ev_count[0]):
                    b = a
                    while b > ev_count[0] - crossings and ev_time[b - 1] > ev_time[b]:
                        ev_time[b - 1], ev_time[b] = ev_time[b], ev_time[b - 1]
                        ev_grain[b - 1], ev_grain[b] = ev_grain[b], ev_grain[b - 1]
                        vx = ev_vel[b - 1, 0]
                        vy = ev_vel[b - 1, 1]
                        ev_vel[b - 1, 0] = ev_vel[b, 0]
                        ev_vel[b - 1, 1] = ev_vel[b, 1]
                        ev_vel[b, 0] = vx
                        ev_vel[b, 1] = vy
                        b -= 1
            # Pair (i, j)'s features stay valid while the two displacements sum to at most
            # its gap h_i + h_j, i.e. while the slacks sum to ≥ 0: rebuild when the two
            # smallest do not, not when any one grain passes its half-skin — a single
            # rattler or falling grain no longer halves the interval.
            # With one grain past its half-skin, a second pass finds the second smallest
            # slack (a second reduction folded into the loop above was no faster, measured).
            # This pass and the other rare loops below are serial: each parallel loop costs
            # a thread wake-up per call and several seconds of compiling.
            need_rebuild = moved >= 2 or beyond > 0 or (first and resume)
            if moved == 1 and not need_rebuild:
                second = math.inf
                for g in range(n):
                    if active[g]:
                        slack = g_skin[g] - g_disp[g]
                        if slack > low:
                            second = min(second, slack)
                need_rebuild = low + second < 0.0
        else:
            for g in range(n):
                if active[g]:  # the scene changed: frames straight from the angles
                    world_vertices(g, pos, ang, g_rot, True, shape_of, gvoff, sv, s_off, s_cnt,
                                   wv)
            need_rebuild = True
        if need_rebuild:
            nf_old = counts[1]
            for f in range(nf_old):
                old_key[f] = f_key[f]
                old_spring[f, 0] = f_spring[f, 0]
                old_spring[f, 1] = f_spring[f, 1]
            code, np_, nf, culprit = rebuild(grains, shapes, walls, lists, staging,
                                              nf_old)
            if code != REBUILD_OK:
                diag[0] = culprit
                diag[1] = np_
                diag[2] = nf
                diag[3] = done
                # old_key/old_spring still hold the springs: Python carries them into the
                # bigger lists and resumes this step
                return done, (OUT_OF_DOMAIN if culprit >= 0 else LIST_OVERFLOW)
            counts[0] = np_
            counts[1] = nf
            counts[2] += 1
            pair_damping(np_, pair_i, pair_j, pair_kind, inv_mass, laws.grain, laws.wall,
                         pair_gamma)
        # ---- 3. contact forces ----------------------------------------------------------
        n_pairs = counts[0]
        # forces of the current state without a step: Δt = 0 for the laws, so that tangential
        # springs are not advanced (ξ += v_t Δt) by a mere recomputation (refresh, first build)
        consts[0] = 0.0 if (first and compute_only) else dt
        if n_pairs <= SERIAL_PAIRS:
            # too few pairs to pay for a parallel region (one block, or a few of cheap pairs):
            # the same rows, computed here
            deepest = pair_forces(0, n_pairs, lists, grains, shapes, walls, laws, consts,
                                  pair_out)
        else:
            deepest = all_pair_forces(n_pairs, lists, grains, shapes, walls, laws, consts,
                                      pair_out)
        # the next pass finishes this step and, if another follows in this call, starts it
        # — unless a pair overlaps beyond its allowed depth: then a grain will be flagged,
        # and the call must stop with the state of this step, not a start of the next
        # (a non-finite state is flagged too, but may come with finite overlaps: that stop
        # leaves the other grains started on the next step; the state is lost anyway)
        post = True
        pre = done + 1 < steps and deepest <= 1.0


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
