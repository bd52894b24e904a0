"""The step loop: a chunk of steps in numba, run by a team of threads that stays together.

One step, in order:
  1. per grain (parallel): integrator's pre-force update (kernels/grain_step.py: Verlet:
     half kick + drift; Euler: kick + drift; Gear: predict), a polygon's or pill's stored
     frame once it has turned kernels.frames.REFRESH from it, displacement since the last
     list build, crossing of the exit line, domain check;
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

Steps 4 and 1 of consecutive steps are one phase over grains (kernels.grain_step.grain_chunk),
3 the other. The phases run on a team of threads that stays together for the whole call
(kernels/team.py): one parallel region per call, not two per step — a region's thread
wake-up and join cost several µs on this host's two cores
(benchmarks/sittings/2026-12-22-amd-6/barrier_1.md, written by benchmarks/barrier.py).
The serial parts 2 and 5 are run by the thread that finishes a phase's last chunk, while
the others wait; a list build ends the region (the build has parallel loops of
its own, kernels.broadphase.rebuild) and the next opens after it, once per build. The next
step is not started when the pair phase saw an overlap beyond its allowed depth (a grain
will be flagged: the call stops with the state of the flagged step).

The serial twin (kernels/serial.py) is this same function compiled without ``parallel``: its
"team" is one thread, which runs every chunk and every serial part in order.

Nothing here raises: problems are returned as a code with the grain, pair and step.
"""

import math

import numba as nb
import numpy as np

from . import team
from .broadphase import OK as REBUILD_OK
from .broadphase import rebuild
from .contact import pair_forces
from .frames import world_vertices
from .grain_step import (EULER, GEAR5, GEAR_COEF, GEAR_COEF_DAMPED, NONFINITE, OVERLAP,
                         P_BEYOND, P_CROSSINGS, P_DEEPEST, P_FLAGGED, P_LOW, P_MOVED, VERLET,
                         elastic_shares, grain_chunk, init_gear, sum_pairs)
from .options import INNER
from .pair_loop import PAIR_BLOCK, pair_damping

__all__ = ["advance", "elastic_shares", "init_gear", "team_arrays", "VERLET", "GEAR5", "EULER",
           "GEAR_COEF", "GEAR_COEF_DAMPED", "RUNNING", "NONFINITE", "OVERLAP",
           "LIST_OVERFLOW", "OUT_OF_DOMAIN", "EVENT_OVERFLOW"]

# stop codes returned by advance() (NONFINITE and OVERLAP are a grain's flags, grain_step.py)
RUNNING = 0
LIST_OVERFLOW = 3
OUT_OF_DOMAIN = 4
EVENT_OVERFLOW = 5

# the fewest grains per chunk of the per-grain phase (a chunk costs a claim, one atomic)
GRAIN_BLOCK = 64

# the control block ``work.ctl`` (int64): the phase the team runs and the call's progress
C_PHASE = 0   # PH_GRAINS or PH_FORCES
C_CHUNKS = 1  # the phase's chunks
C_DONE = 2    # steps completed in this call
C_POST = 3    # the grain phase finishes the step whose forces were computed
C_PRE = 4     # the grain phase starts the next step
C_FIRST = 5   # no step completed yet in this call
C_ACTION = 6  # what the region's end asks of advance: REBUILD or RETURN
C_CODE = 7    # the stop code advance returns
CTL_SIZE = 8
PH_GRAINS = 0
PH_FORCES = 1
# what the serial part between phases decides
GO = 0       # the team runs the next phase
REBUILD = 1  # the region ends for a list build, then forces
RETURN = 2   # the call ends with ctl[C_DONE], ctl[C_CODE]


def team_arrays(threads):
    """The team's arrays for a call on ``threads`` threads: (sync, ctl, part) — counters
    (kernels/team.py), the control block and the chunks' partial results (kernels.grain_step,
    P_MOVED …), allocated per call, not per step."""
    chunks = team.CHUNKS_PER_WORKER * max(1, threads)
    return (np.zeros(team.sync_size(threads), dtype=np.int64),
            np.zeros(CTL_SIZE, dtype=np.int64), np.zeros((chunks, 8)))


@nb.njit(inline="always", **INNER)
def _chunks(items, block, threads):
    """Chunks of a phase over ``items``: ≥ 1, each ≥ ``block`` items where there are enough,
    at most CHUNKS_PER_WORKER per thread."""
    return max(1, min(team.CHUNKS_PER_WORKER * threads, -(-items // block)))


@nb.njit(inline="always", **INNER)
def _chunk_range(c, chunks, items):
    size = -(-items // chunks)
    lo = min(items, c * size)
    return lo, min(items, lo + size)


@nb.njit(inline="always", **INNER)
def _set_forces(first, compute_only, run, lists, work):
    """The pair phase next. Forces of the current state without a step get Δt = 0 for the
    laws, so that tangential springs are not advanced (ξ += v_t Δt) by a mere recomputation
    (refresh, first build)."""
    work.consts[0] = 0.0 if (first and compute_only) else run.dt
    work.ctl[C_PHASE] = PH_FORCES
    work.ctl[C_CHUNKS] = _chunks(lists.counts[0], PAIR_BLOCK, run.threads)


@nb.njit(inline="always", **INNER)
def _set_grains(n, threads, ctl):
    ctl[C_PHASE] = PH_GRAINS
    ctl[C_CHUNKS] = _chunks(n, GRAIN_BLOCK, threads)


@nb.njit(inline="always", **INNER)
def _after_forces(chunks, steps, run, grains, work):
    """Serial part after the pair phase: the next grain phase finishes this step and, if
    another follows in this call, starts it — unless a pair overlaps beyond its allowed depth:
    then a grain will be flagged, and the call must stop with the state of this step, not a
    start of the next (a non-finite state is flagged too, but may come with finite overlaps:
    that stop leaves the other grains started on the next step; the state is lost anyway)."""
    ctl, part = work.ctl, work.part
    deepest = 0.0
    for c in range(chunks):
        deepest = max(deepest, part[c, P_DEEPEST])
    ctl[C_POST] = 1
    ctl[C_PRE] = 1 if (ctl[C_DONE] + 1 < steps and deepest <= 1.0) else 0
    _set_grains(grains.pos.shape[0], run.threads, ctl)


@nb.njit(**INNER)
def _record_exits(crossings, done, t0, dt, vel, exits, g_cross, diag):
    """The step's exit crossings as events, sorted by their sub-step time; False if the
    event arrays are full (nothing recorded: Python grows them and resumes)."""
    ev_time, ev_grain, ev_vel, ev_count = exits.time, exits.grain, exits.vel, exits.count
    if ev_count[0] + crossings > ev_time.shape[0]:
        diag[3] = done
        return False
    for g in range(g_cross.shape[0]):
        if g_cross[g] >= 0.0:
            k = ev_count[0]
            ev_time[k] = t0 + (done + g_cross[g]) * dt
            ev_grain[k] = g
            ev_vel[k, 0] = vel[g, 0]
            ev_vel[k, 1] = vel[g, 1]
            ev_count[0] = k + 1
            exits.exited[g] = 1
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
    return True


@nb.njit(**INNER)
def _stop_on_flag(done, lists, work, tally):
    """The first flagged grain's stop: its code, with (grain, other, pair kind, step) in
    ``tally.diag`` and, for an overlap, its worst overlap ratio in ``tally.ledger[2]``."""
    g_flag, pair_out, diag = work.g_flag, work.pair_out, tally.diag
    g_pstart, g_plist = lists.g_pstart, lists.g_plist
    for g in range(g_flag.shape[0]):
        if g_flag[g] != 0:
            diag[0] = g
            diag[3] = done
            code = g_flag[g]
            if code == OVERLAP:
                tally.ledger[2] = sum_pairs(g, g_pstart, g_plist, pair_out)[3]
                # the partner with the deepest overlap, for the message
                best = 0.0
                for k in range(g_pstart[g], g_pstart[g + 1]):
                    e = g_plist[k]
                    p = e if e >= 0 else -e - 1
                    if pair_out[p, 6] > best:
                        best = pair_out[p, 6]
                        diag[1] = lists.pair_j[p] if e >= 0 else lists.pair_i[p]
                        diag[2] = lists.pair_kind[p]
            return code
    return RUNNING


@nb.njit(inline="always", **INNER)
def _after_grains(chunks, steps, compute_only, resume, run, grains, shapes, lists, work,
                  exits, tally):
    """Serial part after the grain phase (its ``chunks`` partial results in ``work.part``):
    stop on a flagged grain, count the step, record the exits, decide on a list build, or
    set the pair phase up. Returns GO, REBUILD or RETURN."""
    ctl, part = work.ctl, work.part
    moved = 0  # grains beyond their half-skin
    beyond = 0  # grains beyond their whole skin (the gap to a wall)
    low = math.inf  # the smallest slack h_i − displacement_i
    crossings = 0
    flagged = 0
    for c in range(chunks):
        moved += int(part[c, P_MOVED])
        beyond += int(part[c, P_BEYOND])
        low = min(low, part[c, P_LOW])
        crossings += int(part[c, P_CROSSINGS])
        flagged += int(part[c, P_FLAGGED])
    done = ctl[C_DONE]
    first = ctl[C_FIRST] != 0
    # ---- 5. stop on trouble found by the post-force checks of step `done` ---------------
    if flagged > 0:
        ctl[C_CODE] = _stop_on_flag(done, lists, work, tally)
        return RETURN
    if ctl[C_POST] != 0:
        if compute_only:
            ctl[C_DONE] = 0
            ctl[C_CODE] = RUNNING
            return RETURN
        done += 1
        first = False
        ctl[C_DONE] = done
        ctl[C_FIRST] = 0
    if done >= steps and not (first and (compute_only or resume)):
        ctl[C_CODE] = RUNNING
        return RETURN
    active, g_skin, g_disp, g_cross = grains.active, lists.skin, lists.disp, work.g_cross
    n = active.shape[0]
    if first and compute_only:
        for g in range(n):
            if active[g]:  # the scene changed: frames straight from the angles
                world_vertices(g, grains.pos, grains.ang, grains.rot, True, grains.shape_of,
                               grains.gvoff, shapes.vertices, shapes.offsets, shapes.counts,
                               grains.wv)
        return REBUILD
    # ---- 2. events, rebuild decision (also when resuming an interrupted step) -----------
    if first and resume:  # an event overflow interrupted the step: its crossings wait
        for g in range(n):
            if g_cross[g] >= 0.0:
                crossings += 1
    if crossings > 0 and not _record_exits(crossings, done, run.t0, run.dt, grains.vel,
                                           exits, g_cross, tally.diag):
        ctl[C_CODE] = EVENT_OVERFLOW
        return RETURN
    # Pair (i, j)'s features stay valid while the two displacements sum to at most its gap
    # h_i + h_j, i.e. while the slacks sum to ≥ 0: rebuild when the two smallest do not, not
    # when any one grain passes its half-skin — a single rattler or falling grain no longer
    # halves the interval. With one grain past its half-skin, a second pass finds the
    # second smallest slack (a second reduction folded into the grain phase was no faster,
    # measured).
    if moved >= 2 or beyond > 0 or (first and resume):
        return REBUILD
    if moved == 1:
        second = math.inf
        for g in range(n):
            if active[g]:
                slack = g_skin[g] - g_disp[g]
                if slack > low:
                    second = min(second, slack)
        if low + second < 0.0:
            return REBUILD
    _set_forces(first, compute_only, run, lists, work)
    return GO


@nb.njit(**INNER)
def _solo(w, steps, compute_only, resume, run, grains, shapes, walls, laws, lists, work,
          exits, tally):
    """A team of one (the serial twin's, kernels/serial.py; ``w`` is unused, the signature is
    :func:`_member`'s): the phases and the serial parts as plain code in their order, each
    phase one chunk, without claims (the team's loop over phases, run by one thread, was
    1.08× the step: benchmarks/sittings/2026-12-22-amd-7/compare_team_gas_1thread.txt)."""
    ctl = work.ctl
    grains_next = ctl[C_PHASE] == PH_GRAINS
    while True:
        if grains_next:
            grain_chunk(0, grains.pos.shape[0], 0, ctl[C_POST] != 0, ctl[C_PRE] != 0,
                        compute_only, run, grains, shapes, lists, work, exits, tally,
                        work.part)
            action = _after_grains(1, steps, compute_only, resume, run, grains, shapes, lists,
                                   work, exits, tally)
            if action != GO:
                ctl[C_ACTION] = action
                return
        work.part[0, P_DEEPEST] = pair_forces(0, lists.counts[0], lists, grains, shapes, walls,
                                              laws, work.consts, work.pair_out)
        _after_forces(1, steps, run, grains, work)
        grains_next = True


@nb.njit(**INNER)
def _member(w, steps, compute_only, resume, run, grains, shapes, walls, laws, lists, work,
            exits, tally):
    """Team member ``w``: runs chunks of each phase — its own first, then any still
    unclaimed (kernels.team.nth_chunk) — until the team is dismissed (kernels/team.py); the
    finisher of a phase runs the serial part after it."""
    sync, ctl = work.sync, work.ctl
    threads = run.threads
    seen = 0
    while True:
        word = team.wait(sync, seen)
        if word < 0:
            return
        seen = word
        phase = team.number_of(word)
        chunks = team.chunks_of(word)
        if team.kind_of(word) == PH_GRAINS:
            for i in range(chunks):
                c = team.nth_chunk(w, i, threads, chunks)
                if not team.claim(sync, c, phase):
                    continue
                # (read after the claim: the phase's set-up stays until its last chunk ends)
                g0, g1 = _chunk_range(c, chunks, grains.pos.shape[0])
                grain_chunk(g0, g1, c, ctl[C_POST] != 0, ctl[C_PRE] != 0, compute_only, run,
                            grains, shapes, lists, work, exits, tally, work.part)
                if team.chunk_done(sync):
                    action = _after_grains(chunks, steps, compute_only, resume, run, grains,
                                           shapes, lists, work, exits, tally)
                    if action == GO:
                        team.publish(sync, phase, PH_FORCES, ctl[C_CHUNKS])
                    else:
                        ctl[C_ACTION] = action
                        team.dismiss(sync)
                    break
        else:
            for i in range(chunks):
                c = team.nth_chunk(w, i, threads, chunks)
                if not team.claim(sync, c, phase):
                    continue
                p0, p1 = _chunk_range(c, chunks, lists.counts[0])
                work.part[c, P_DEEPEST] = pair_forces(p0, p1, lists, grains, shapes, walls,
                                                      laws, work.consts, work.pair_out)
                if team.chunk_done(sync):
                    _after_forces(chunks, steps, run, grains, work)
                    team.publish(sync, phase, PH_GRAINS, ctl[C_CHUNKS])
                    break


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
    same numbers: a check). ``run.threads``: the numba thread count of this call, the team's
    size (asked for in Python: numba's own query makes a kernel uncacheable).
    ``run.skip_far``: let the force kernel skip features still apart by their gap (the
    default; False is for checking that skipping changes nothing).
    ``lists.skin_rule``, ``lists.skin``: the half-skin rule and each grain's half-skin of the
    current lists (see kernels.broadphase.rebuild). ``work.sync``, ``work.ctl``,
    ``work.part``: the team's arrays (:func:`team_arrays`).
    """
    threads = run.threads
    compute_only = run.mode == 1
    resume = run.mode == 2
    steps = 0 if compute_only else run.n_steps
    n = grains.pos.shape[0]
    counts, ctl, sync = lists.counts, work.ctl, work.sync
    diag = tally.diag
    # for the force kernel: Δt of the laws (set per phase), max_overlap_fraction, and a slack
    # added to every pair's displacement budget — infinite turns the skip of far features
    # off (a check) —, the thread count, and whether every grain is a disk
    consts = work.consts
    consts[1] = run.max_overlap_fraction
    consts[2] = 0.0 if run.skip_far else math.inf
    consts[3] = threads
    consts[4] = 1.0 if run.disks_only else 0.0
    # no flags, and no crossings but those an interrupted step left for its resumption: set
    # once per call, not per grain and step (a flag set stops the call in its step; a crossing
    # is cleared when its event is written)
    for g in range(n):
        work.g_flag[g] = 0
        if not resume:
            work.g_cross[g] = -1.0
    ctl[C_DONE] = 0
    ctl[C_FIRST] = 1
    ctl[C_POST] = 0
    ctl[C_ACTION] = RETURN
    ctl[C_CODE] = RUNNING
    # the first grain phase of a call only starts a step; compute-only and resumed calls
    # start mid-step, after the pre-force update: the serial part runs at once
    if steps > 0 and not (compute_only or resume):
        ctl[C_PRE] = 1
        _set_grains(n, threads, ctl)
        action = GO
    else:
        ctl[C_PRE] = 0
        action = _after_grains(0, steps, compute_only, resume, run, grains, shapes, lists,
                               work, exits, tally)
    while True:
        if action == GO:
            team.start(sync, ctl[C_PHASE], ctl[C_CHUNKS])
            for w in nb.prange(threads):
                _member(w, steps, compute_only, resume, run, grains, shapes, walls, laws,
                        lists, work, exits, tally)
            action = ctl[C_ACTION]
        if action == RETURN:
            return ctl[C_DONE], ctl[C_CODE]
        # ---- a list build, then the pair phase ----------------------------------------
        nf_old = counts[1]
        for f in range(nf_old):
            lists.old_key[f] = lists.f_key[f]
            lists.old_spring[f, 0] = lists.f_spring[f, 0]
            lists.old_spring[f, 1] = lists.f_spring[f, 1]
        code, np_, nf, culprit = rebuild(grains, shapes, walls, lists, staging, nf_old)
        if code != REBUILD_OK:
            diag[0] = culprit
            diag[1] = np_
            diag[2] = nf
            diag[3] = ctl[C_DONE]
            # old_key/old_spring still hold the springs: Python carries them into the
            # bigger lists and resumes this step
            return ctl[C_DONE], (OUT_OF_DOMAIN if culprit >= 0 else LIST_OVERFLOW)
        counts[0] = np_
        counts[1] = nf
        counts[2] += 1
        pair_damping(np_, lists.pair_i, lists.pair_j, lists.pair_kind, grains.inv_mass,
                     laws.grain, laws.wall, lists.pair_gamma)
        _set_forces(ctl[C_FIRST] != 0, compute_only, run, lists, work)
        action = GO
