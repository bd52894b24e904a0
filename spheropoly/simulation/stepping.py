"""Stepping: kernel calls, the thread tuner, stop codes turned into diagnoses, and the scene
changed between chunks (part of :class:`Simulation`)."""

import math
import time as _time

import numba
import numpy as np

from ..errors import ConfigError, SimulationError
from ..kernels import first_call_lock
from ..kernels import integrate as K
from ..kernels import serial as KS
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
        # (the serial kernels run on one thread: the tuner has nothing to pick)
        serial = self.serial_kernels()
        if serial:
            before = numba.get_num_threads()
            numba.set_num_threads(1)
        else:
            before = self.tuner.use()
        try:
            if _CALLED:
                return self._kernel(steps, compute_only, resume, serial)
            # this process's first kernel call compiles the kernels or loads them from the
            # cache: processes starting together take turns, so one compiles and the others
            # load its result (kernels/__init__.py)
            with first_call_lock():
                result = self._kernel(steps, compute_only, resume, serial)
            _CALLED.append(True)
            return result
        finally:
            if numba.get_num_threads() != before:
                numba.set_num_threads(before)

    def _kernel(self, steps, compute_only, resume, serial):
        m, w = self.model, self.wall_model
        exit_y = self._exit if self._exit is not None else -np.inf
        coef = K.GEAR_COEF_DAMPED if m.velocity_dependent else K.GEAR_COEF
        return (KS.advance if serial else K.advance)(
            steps, INTEGRATORS[self.integrator], self.dt, self.gravity, self._rotate,
            1 if compute_only else (2 if resume else 0), self.time, self._pos, self._ang, self._g_rot,
            self._vel, self._omg, self._acc,
            self._alp, self._inv_mass, self._inv_inertia, self._active, self._shape_of, self._gvoff,
            self._wv, self._packed.vertices, self._packed.offsets, self._packed.counts,
            self._packed.radii, self._packed.bounding_radii, self._g_rad,
            self._edge_inv_len2, self._wall_a,
            self._wall_b, self._wall_r, self._wall_rows, self._wall_on, m.params(), w.params(), m.normal_id,
            m.tangential_id,
            self.max_overlap_fraction, self.skip_far_features,
            1 if serial else numba.get_num_threads(),
            self.disks_only_path(),
            self._gear, coef, self._domain,
            self._skin_rule, self._g_skin, self._cell_head,
            self._cell_next, self._pair_i, self._pair_j, self._pair_kind, self._pair_gamma,
            self._f_start, self._f_side,
            self._f_v, self._f_e, self._f_key, self._f_gap, self._f_spring, self._old_key,
            self._old_spring,
            self._counts, self._g_pstart, self._g_plist, self._pos_ref, self._ang_ref, self._scratch,
            self._g_count, self._staging, *self._edge_grid,
            self._pair_out, self._g_flag, self._g_disp, self._g_cross, exit_y,
            self._exit is not None, self._exited, self._ev_time, self._ev_grain, self._ev_vel,
            self._ev_count, self._ledger, self._g_energy, self._diag)

    def refresh(self):
        """Rebuild lists and forces for the current state (after the scene changed)."""
        self.ensure_built()
        self._call(0, compute_only=True)
        if self.integrator == "gear5":
            K.init_gear(self._gear, self._pos, self._ang, self._vel, self._omg, self._acc, self._alp,
                        self.dt)
        return self

    def set_wall_active(self, index, active):
        """Switch a wall on or off (a silo gate); contacts of other pairs keep their history."""
        self.ensure_built()
        self._wall_on[int(index)] = 1 if active else 0
        return self.refresh()

    def deactivate(self, ids):
        """Take grains out of the simulation (they keep their index, their last state and
        their exit record)."""
        self.ensure_built()
        self._active[np.asarray(ids, dtype=np.int64)] = 0
        return self.refresh()

    def place(self, ids, positions, angles=None):
        """Move grains to new positions at rest (reinjection); they may exit again."""
        self.ensure_built()
        ids = np.asarray(ids, dtype=np.int64)
        self._pos[ids] = np.asarray(positions, float).reshape(-1, 2)
        if angles is not None:
            self._ang[ids] = angles
        self._vel[ids] = 0.0
        self._omg[ids] = 0.0
        self._exited[ids] = 0
        self._active[ids] = 1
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
            active = int(self._active.sum())
            if not self.serial_kernels():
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
        g, other, extra, at = (int(x) for x in self._diag)
        step = self.step_count + 1
        t = self.time
        if code == K.LIST_OVERFLOW:
            n = len(self._pos)
            pairs = max(int(other) * 2, len(self._pair_i) * 2)
            features = max(int(extra) * 2, len(self._f_side) * 2)
            kept = int(self._counts[1])
            keys, springs = self._old_key[:kept].copy(), self._old_spring[:kept].copy()
            self._alloc_lists(n, pairs, features)
            self._f_key[:kept], self._f_spring[:kept], self._counts[1] = keys, springs, kept
            return True  # the interrupted step still needs its forces and second half
        if code == K.EVENT_OVERFLOW:
            self._alloc_events(2 * len(self._ev_time) + len(self._pos))
            return True
        if code == K.OUT_OF_DOMAIN:
            raise SimulationError(
                f"step {step} (t = {t:.6g}): grain {g} left the domain at "
                f"({self._pos[g, 0]:.4g}, {self._pos[g, 1]:.4g}); the domain is "
                f"{self._domain[:2].tolist()}–{self._domain[2:4].tolist()}: add walls, give a "
                "larger domain=, or check for an unstable run (Δt too large)")
        if code == K.NONFINITE:
            raise SimulationError(
                f"step {step} (t = {t:.6g}): grain {g} has a non-finite position or velocity; "
                f"likely cause: Δt = {self.dt:.3g} too large for k_n = {self.model.kn:.3g} "
                "(try dt='auto' or half the step) or an explosive initial overlap")
        if code == K.OVERLAP and self._ledger[2] >= CORE_CROSSING:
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
                f"{self._ledger[2]:.2f}× the allowed depth ({self.max_overlap_fraction:g} × the "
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
