"""Stepping: kernel calls, the thread tuner, stop codes turned into diagnoses, and the scene
changed between chunks (part of :class:`Simulation`)."""

import math
import time as _time

import numba
import numpy as np

from ..errors import ConfigError, SimulationError
from ..kernels import first_call_lock
from ..kernels import integrate as K
from ..kernels import records as R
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
        run = R.Run(
            n_steps=steps, integrator=INTEGRATORS[self.integrator], dt=self.dt,
            gravity=self.gravity, rotate=self._rotate,
            mode=1 if compute_only else (2 if resume else 0), t0=self.time,
            max_overlap_fraction=self.max_overlap_fraction, skip_far=self.skip_far_features,
            threads=1 if serial else numba.get_num_threads(),
            disks_only=self.disks_only_path(),
            gear_coef=K.GEAR_COEF_DAMPED if self.model.velocity_dependent else K.GEAR_COEF)
        return (KS.advance if serial else K.advance)(run, *self._records())

    def _records(self):
        """The kernels' named arguments (kernels/records.py) over this simulation's arrays —
        built at each call, since a list overflow or a load replaces arrays."""
        m, w, packed = self.model, self.wall_model, self._packed
        grains = R.Grains(
            pos=self._pos, ang=self._ang, rot=self._g_rot, vel=self._vel, omg=self._omg,
            acc=self._acc, alp=self._alp, inv_mass=self._inv_mass,
            inv_inertia=self._inv_inertia, active=self._active, shape_of=self._shape_of,
            gvoff=self._gvoff, rad=self._g_rad, wv=self._wv, gear=self._gear)
        shapes = R.Shapes(packed.vertices, packed.offsets, packed.counts, packed.radii,
                          packed.bounding_radii, self._edge_inv_len2, *self._edge_grid)
        walls = R.Walls(a=self._wall_a, b=self._wall_b, r=self._wall_r, rows=self._wall_rows,
                        on=self._wall_on)
        laws = R.Laws(grain=m.params(), wall=w.params(), normal=m.normal_id,
                      tangential=m.tangential_id)
        lists = R.Lists(
            domain=self._domain, skin_rule=self._skin_rule, skin=self._g_skin,
            disp=self._g_disp, pos_ref=self._pos_ref, ang_ref=self._ang_ref,
            cell_head=self._cell_head, cell_next=self._cell_next, pair_i=self._pair_i,
            pair_j=self._pair_j, pair_kind=self._pair_kind, pair_gamma=self._pair_gamma,
            f_start=self._f_start, f_side=self._f_side, f_v=self._f_v, f_e=self._f_e,
            f_key=self._f_key, f_gap=self._f_gap, f_spring=self._f_spring,
            old_key=self._old_key, old_spring=self._old_spring, counts=self._counts,
            g_pstart=self._g_pstart, g_plist=self._g_plist, scratch=self._scratch,
            g_count=self._g_count)
        # the team's arrays for the most threads numba may run (a few hundred bytes a call)
        sync, ctl, part = K.team_arrays(numba.config.NUMBA_NUM_THREADS)
        work = R.Work(pair_out=self._pair_out, g_flag=self._g_flag, g_cross=self._g_cross,
                      consts=np.empty(5), sync=sync, ctl=ctl, part=part)
        exits = R.Exits(y=self._exit if self._exit is not None else -np.inf,
                        enabled=self._exit is not None, exited=self._exited,
                        time=self._ev_time, grain=self._ev_grain, vel=self._ev_vel,
                        count=self._ev_count)
        tally = R.Tally(ledger=self._ledger, g_energy=self._g_energy, diag=self._diag)
        return grains, shapes, walls, laws, lists, self._staging, work, exits, tally

    def _compute_forces(self):
        """Lists and forces of the current state without a step (a compute-only kernel call):
        lists too small for the scene are grown and the call made again, as in a step; a grain
        outside the domain raises. Returns the kernel's code (an overlap too deep is left to
        the caller: the build's checks name it)."""
        while True:
            _, code = self._call(0, compute_only=True)
            if code not in (K.LIST_OVERFLOW, K.OUT_OF_DOMAIN):
                return code
            self._handle_stop(code)  # grows the lists, or raises

    def refresh(self):
        """Rebuild lists and forces for the current state (after the scene changed)."""
        self.ensure_built()
        self._compute_forces()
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
