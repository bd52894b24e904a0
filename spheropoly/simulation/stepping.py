"""Stepping: kernel calls, the thread tuner, stop codes turned into diagnoses, and the scene
changed between chunks (part of :class:`Simulation`)."""

import math
import time as _time

import numba
import numpy as np

from ..errors import ConfigError, SimulationError
from ..kernels import first_call_lock
from ..kernels import integrate as K
from ..kernels.contact import CORE_CROSSING


# set once this process has made a kernel call (see Stepping._call)
_CALLED = []
INTEGRATORS = {"verlet": K.VERLET, "gear5": K.GEAR5, "euler": K.EULER}


class Stepping:
    """Advancing the state, and changing the scene between chunks of steps."""

    def _call(self, steps, compute_only=False, resume=False):
        # every kernel call — steps, and the force recomputations of refresh() after grains
        # are placed or walls switched — runs on the tuner's thread count: on a busy machine
        # one recomputation on two threads costs ~17 ms, more than a thousand steps
        before = self.tuner.use()
        try:
            if _CALLED:
                return self._kernel(steps, compute_only, resume)
            # this process's first kernel call compiles the kernels or loads them from the
            # cache: processes starting together take turns, so one compiles and the others
            # load its result (kernels/__init__.py)
            with first_call_lock():
                result = self._kernel(steps, compute_only, resume)
            _CALLED.append(True)
            return result
        finally:
            if numba.get_num_threads() != before:
                numba.set_num_threads(before)

    def _kernel(self, steps, compute_only, resume):
        m, w = self.model, self.wall_model
        exit_y = self._exit if self._exit is not None else -np.inf
        coef = K.GEAR_COEF_DAMPED if m.velocity_dependent else K.GEAR_COEF
        return K.advance(
            steps, INTEGRATORS[self.integrator], self.dt, self.gravity, self.rotate,
            1 if compute_only else (2 if resume else 0), self.time, self.pos, self.ang, self.g_rot,
            self.vel, self.omg, self.acc,
            self.alp, self.inv_mass, self.inv_inertia, self.active, self.shape_of, self.gvoff,
            self.wv, self.packed.vertices, self.packed.offsets, self.packed.counts,
            self.packed.radii, self.packed.bounding_radii,
            self.edge_inv_len2, self.wall_a,
            self.wall_b, self.wall_r, self.walls, self.wall_on, m.params(), w.params(), m.normal_id,
            m.tangential_id,
            self.max_overlap_fraction, self.skip_far_features, self.gear, coef, self.domain,
            self.skin_rule, self.g_skin, self.cell_head,
            self.cell_next, self.pair_i, self.pair_j, self.pair_kind, self.pair_gamma,
            self.f_start, self.f_side,
            self.f_v, self.f_e, self.f_key, self.f_gap, self.f_spring, self.old_key,
            self.old_spring,
            self.counts, self.g_pstart, self.g_plist, self.pos_ref, self.ang_ref, self.scratch,
            self.g_count, self.staging, *self.edge_grid,
            self.pair_out, self.g_flag, self.g_disp, self.g_cross, exit_y,
            self._exit is not None, self.exited, self.ev_time, self.ev_grain, self.ev_vel,
            self.ev_count, self.ledger, self.g_energy, self.diag)

    def refresh(self):
        """Rebuild lists and forces for the current state (after the scene changed)."""
        self.ensure_built()
        self._call(0, compute_only=True)
        if self.integrator == "gear5":
            K.init_gear(self.gear, self.pos, self.ang, self.vel, self.omg, self.acc, self.alp,
                        self.dt)
        return self

    def set_wall_active(self, index, active):
        """Switch a wall on or off (a silo gate); contacts of other pairs keep their history."""
        self.ensure_built()
        self.wall_on[int(index)] = 1 if active else 0
        return self.refresh()

    def deactivate(self, ids):
        """Take grains out of the simulation (they keep their index, their last state and
        their exit record)."""
        self.ensure_built()
        self.active[np.asarray(ids, dtype=np.int64)] = 0
        return self.refresh()

    def place(self, ids, positions, angles=None):
        """Move grains to new positions at rest (reinjection); they may exit again."""
        self.ensure_built()
        ids = np.asarray(ids, dtype=np.int64)
        self.pos[ids] = np.asarray(positions, float).reshape(-1, 2)
        if angles is not None:
            self.ang[ids] = angles
        self.vel[ids] = 0.0
        self.omg[ids] = 0.0
        self.exited[ids] = 0
        self.active[ids] = 1
        return self.refresh()

    def advance(self, steps):
        """Advance exactly ``steps`` steps (growing lists as needed); raises on trouble."""
        self.ensure_built()
        left = int(steps)
        resume = False
        while left > 0:
            t_start = _time.perf_counter()
            done, code = self._call(left, resume=resume)
            seconds = _time.perf_counter() - t_start
            active = int(self.active.sum())
            self.tuner.record(seconds, int(done) * active)
            resume = False
            self.timings["kernel_seconds"] += seconds
            self.timings["steps"] += int(done)
            self.timings["particle_steps"] += int(done) * active
            self.time += done * self.dt
            self.step_count += int(done)
            left -= int(done)
            if code == K.RUNNING:
                continue
            resume = self._handle_stop(code)
        return self

    def _handle_stop(self, code):
        g, other, extra, at = (int(x) for x in self.diag)
        step = self.step_count + 1
        t = self.time
        if code == K.LIST_OVERFLOW:
            n = len(self.pos)
            pairs = max(int(other) * 2, len(self.pair_i) * 2)
            features = max(int(extra) * 2, len(self.f_side) * 2)
            kept = int(self.counts[1])
            keys, springs = self.old_key[:kept].copy(), self.old_spring[:kept].copy()
            self._alloc_lists(n, pairs, features)
            self.f_key[:kept], self.f_spring[:kept], self.counts[1] = keys, springs, kept
            return True  # the interrupted step still needs its forces and second half
        if code == K.EVENT_OVERFLOW:
            self._alloc_events(2 * len(self.ev_time) + len(self.pos))
            return True
        if code == K.OUT_OF_DOMAIN:
            raise SimulationError(
                f"step {step} (t = {t:.6g}): grain {g} left the domain at "
                f"({self.pos[g, 0]:.4g}, {self.pos[g, 1]:.4g}); the domain is "
                f"{self.domain[:2].tolist()}–{self.domain[2:4].tolist()}: add walls, give a "
                "larger domain=, or check for an unstable run (Δt too large)")
        if code == K.NONFINITE:
            raise SimulationError(
                f"step {step} (t = {t:.6g}): grain {g} has a non-finite position or velocity; "
                f"likely cause: Δt = {self.dt:.3g} too large for k_n = {self.model.kn:.3g} "
                "(try dt='auto' or half the step) or an explosive initial overlap")
        if code == K.OVERLAP and self.ledger[2] >= CORE_CROSSING:
            what = f"wall {other}" if extra == 1 else f"grain {other}"
            raise SimulationError(
                f"step {step} (t = {t:.6g}): the core of grain {g} crossed {what} (a vertex "
                "passed through a core edge: the contact there is lost); likely cause: "
                f"k_n = {self.model.kn:.3g} too soft for the load or impact speed, or Δt = "
                f"{self.dt:.3g} too large for the sweep radius — raise kn, lower dt or enlarge "
                "the sweep radius")
        if code == K.OVERLAP:
            what = f"wall {other}" if extra == 1 else f"grain {other}"
            raise SimulationError(
                f"step {step} (t = {t:.6g}): grain {g} overlaps {what} by "
                f"{self.ledger[2]:.2f}× the allowed depth ({self.max_overlap_fraction:g} × the "
                f"smaller sweep radius); likely cause: k_n = {self.model.kn:.3g} too soft for "
                f"the load or impact speed, or Δt = {self.dt:.3g} too large — raise kn or lower dt")
        raise SimulationError(f"step {step}: kernel stopped with code {code}")

    def run(self, steps=None, until=None, progress=False):
        """Advance by ``steps`` steps or until ``time >= until`` [time]; returns self.

        With ``progress=True`` a tqdm bar shows simulated time.
        """
        self.ensure_built()
        if (steps is None) == (until is None):
            raise ConfigError("run: give exactly one of steps= or until=")
        total = int(steps) if steps is not None else max(
            0, math.ceil((float(until) - self.time) / self.dt - 1e-9))
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="step", dynamic_ncols=True, leave=False)
        left = total
        while left > 0:
            chunk = min(self.chunk, left)
            self.advance(chunk)
            left -= chunk
            if bar is not None:
                bar.update(chunk)
        if bar is not None:
            bar.close()
        return self
