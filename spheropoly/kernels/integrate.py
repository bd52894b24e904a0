"""The step loop: a chunk of steps in numba, from the integrators' passes to the stop codes.

One step, in order:
  1. per grain (parallel): integrator's pre-force update (Verlet: half kick + drift; Euler:
     kick + drift; Gear: predict), world vertices, displacement since the last list build,
     crossing of the exit line, domain check;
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

The per-grain passes (steps 1 and 4) and the integrators are in kernels.grain_pass; the pair
loop in kernels.contact; the list build in kernels.broadphase. This loop is compiled by
numba's plain pipeline: its three parallel regions are small functions of their own.

Nothing here raises: problems are returned as a code with the grain, pair and step.
"""

import math

import numba as nb
import numpy as np

from .broadphase import OK as REBUILD_OK
from .contact import KIND_WALL, all_pair_forces, pair_damping
# the integrator ids and Gear coefficients are named here too, for the layer above
from .grain_pass import (EULER, GEAR5, GEAR_COEF, GEAR_COEF_DAMPED, NONFINITE,  # noqa: F401
                         OVERLAP, VERLET, _sum_pairs, _world_vertices, elastic_shares,
                         post_force, pre_force)
from .list_build import rebuild

# stop codes returned by advance() (NONFINITE = 1 and OVERLAP = 2 are the per-grain flags of
# kernels.grain_pass)
RUNNING = 0
LIST_OVERFLOW = 3
OUT_OF_DOMAIN = 4
EVENT_OVERFLOW = 5


@nb.njit(cache=True)
def advance(n_steps, integrator, dt, gravity, rotate, mode, t0,
            pos, ang, g_rot, vel, omg, acc, alp, inv_mass, inv_inertia, active, shape_of, gvoff,
            wv,
            sv, s_off, s_cnt, s_rad, s_bound, e_inv2, wall_a, wall_b, wall_r, walls,
            wall_on,
            law_gg, law_gw, normal_id, tangential_id, max_overlap_fraction, skip_far, threads,
            gear, gear_coef,
            domain, skin_rule, g_skin, cell_head, cell_next,
            pair_i, pair_j, pair_kind, pair_gamma, f_start, f_side, f_v, f_e, f_key, f_gap,
            f_spring, old_key, old_spring, counts, g_pstart, g_plist, pos_ref, ang_ref, scratch,
            g_count,
            staging,
            grid_meta, grid_start, grid_cells, grid_edges,
            pair_out, g_flag, g_disp, g_cross,
            exit_y, exit_enabled, exited, ev_time, ev_grain, ev_vel, ev_count,
            ledger, g_energy, diag):
    """Advance ``n_steps`` steps of ``dt`` [time]; returns (steps done, stop code).

    ``mode``: 0 = step; 1 = do no step, rebuild lists and compute forces/accelerations for
    the current state (before the first step, after the grains change); 2 = finish a step
    that a list overflow interrupted after its pre-force update (rebuild, forces, post-force
    update), then go on.
    ``counts`` = [n_pairs, n_features, rebuilds]; ``ledger`` = [-, -, stop value];
    ``g_energy`` ``[N, 2]`` = per grain, the energy its contacts dissipated since the arrays
    were built [energy] — half of each grain–grain pair's, all of a grain–wall pair's, summed
    in the grain's list order, so that the totals (summed in Python) do not depend on the
    thread count — and (written by :func:`elastic_shares`, not here) the elastic energy of
    its contacts; ``diag`` receives
    (grain, other, pair, step) of a stop and ``ledger[2]`` its value (overlap ratio or needed
    list size).
    ``g_rot``: each grain's frame (cos θ, sin θ, θ), see :func:`_rotation`.
    ``threads``: the numba thread count of this call (the pair loop's blocks are cut for it;
    asked for in Python: numba's own query makes a kernel uncacheable).
    ``skip_far``: let the force kernel skip features still apart by their gap (the default;
    False is for checking that skipping changes nothing).
    ``skin_rule``, ``g_skin``: the half-skin rule and each grain's half-skin of the current
    lists (see kernels.list_build.rebuild) [length, length, time], [length].
    """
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
    # and the thread count
    consts = np.empty(4)
    consts[1] = max_overlap_fraction
    consts[2] = 0.0 if skip_far else math.inf
    consts[3] = threads
    # the per-grain passes: one block of grains per thread, each block's totals in a row
    blocks = max(1, threads)
    red = np.zeros((blocks, 4))
    while (first and compute_only) or done < steps:
        # ---- 1. pre-force update -------------------------------------------------------
        # the rebuild decision and the exit count are totals of this same pass: every
        # parallel region costs a thread wake-up (~2.5 µs), a sizeable share of a disk step
        moved = 0  # grains beyond their half-skin
        beyond = 0  # grains beyond their whole skin (the gap to a wall)
        low = math.inf  # the smallest slack h_i − displacement_i
        crossings = 0
        if not (first and (compute_only or resume)):
            pre_force(blocks, integrator, dt, rotate, pos, ang, g_rot, vel, omg, acc, alp, active,
                      shape_of, gvoff, wv, sv, s_off, s_cnt, s_rad, s_bound, gear, pos_ref,
                      ang_ref, g_disp, g_skin, exit_y, exit_enabled, exited, g_cross, red)
            for b in range(blocks):
                moved += int(red[b, 0])
                beyond += int(red[b, 1])
                low = min(low, red[b, 2])
                crossings += int(red[b, 3])
        elif first and resume:  # an event overflow interrupted the step: its crossings wait
            for g in range(n):
                if g_cross[g] >= 0.0:
                    crossings += 1
        if not (first and compute_only):
            # ---- 2. events, rebuild decision (also when resuming an interrupted step) -----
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
                    _world_vertices(g, pos, ang, g_rot, True, shape_of, gvoff, sv, s_off, s_cnt,
                                    wv)
            need_rebuild = True
        if need_rebuild:
            nf_old = counts[1]
            for f in range(nf_old):
                old_key[f] = f_key[f]
                old_spring[f, 0] = f_spring[f, 0]
                old_spring[f, 1] = f_spring[f, 1]
            code, np_, nf, culprit = rebuild(
                pos, ang, g_rot, vel, omg, active, shape_of, gvoff, wv, s_cnt, s_rad, s_bound,
                wall_a, wall_b, wall_r, wall_on, domain, skin_rule, g_skin, cell_head, cell_next,
                pair_i, pair_j, pair_kind, f_start, f_side, f_v, f_e, f_key, f_gap, f_spring,
                old_key, old_spring, nf_old, g_pstart, g_plist, pos_ref, ang_ref, g_disp, scratch,
                g_count, staging, grid_meta, grid_start, grid_cells, grid_edges)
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
            pair_damping(np_, pair_i, pair_j, pair_kind, inv_mass, law_gg, law_gw, pair_gamma)
        # ---- 3. contact forces ----------------------------------------------------------
        n_pairs = counts[0]
        # forces of the current state without a step: Δt = 0 for the laws, so that tangential
        # springs are not advanced (ξ += v_t Δt) by a mere recomputation (refresh, first build)
        consts[0] = 0.0 if (first and compute_only) else dt
        all_pair_forces(n_pairs, pair_i, pair_j, pair_kind, pair_gamma, f_start, f_side, f_v,
                        f_e, f_gap, f_spring, pos, vel, omg, g_disp, shape_of, gvoff, wv, s_off,
                        s_cnt, s_rad, e_inv2, walls, law_gg, law_gw, normal_id,
                        tangential_id, consts, pair_out)
        # ---- 4. accelerations and post-force update -------------------------------------
        post_force(blocks, integrator, dt, rotate, first and compute_only, gx, gy, pos, ang, vel,
                   omg, acc, alp, inv_mass, inv_inertia, active, gear, gear_coef, g_pstart,
                   g_plist, pair_kind, pair_out, g_flag, g_energy, red)
        flagged = 0
        for b in range(blocks):
            flagged += int(red[b, 0])
        # ---- 5. stop on trouble; energy ledger ------------------------------------------
        for g in range(n if flagged > 0 else 0):
            if g_flag[g] != 0:
                diag[0] = g
                diag[3] = done
                code = g_flag[g]
                if code == OVERLAP:
                    ledger[2] = _sum_pairs(g, g_pstart, g_plist, pair_kind, pair_out)[3]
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
        if first and compute_only:
            return 0, RUNNING
        first = False
        done += 1
    return done, RUNNING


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
