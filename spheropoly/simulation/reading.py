"""Reading the state: positions and friends, the energy ledger, exits, contact forces, wall
loads, the kernel choice (part of :class:`Simulation`)."""

import math

import numpy as np

from ..kernels.contact import KIND_WALL
from ..kernels.integrate import elastic_shares
from .building import SKIN_HORIZON_STEPS

#: Grains below which a simulation whose thread count is tuned runs the serial kernels
#: (kernels.serial) instead: on a quiet machine two threads beat one only from about this
#: size up (benchmarks/serial_threshold.py measures it), and a small scene then compiles only
#: the serial kernels.
SERIAL_BELOW = 500


def _view(a):
    """A read-only view of a kernel array (the array itself stays writeable)."""
    v = a.view()
    v.flags.writeable = False
    return v


class StateReading:
    """Read-only views and diagnostics of the current state."""

    # every view is read-only: the kernels own these arrays (change the scene with add_grain,
    # place, deactivate, set_wall_active); a write through a view raises instead of
    # silently bypassing the lists and the guards
    positions = property(lambda self: _view(self.ensure_built()._pos),
                         doc="centroids [length], shape [N, 2]")

    angles = property(lambda self: _view(self.ensure_built()._ang), doc="[rad], shape [N]")

    velocities = property(lambda self: _view(self.ensure_built()._vel),
                          doc="of the centroids [length/time], shape [N, 2]")

    omegas = property(lambda self: _view(self.ensure_built()._omg),
                      doc="angular velocities [rad/time], shape [N]")

    masses = property(lambda self: _view(self.ensure_built()._mass), doc="[mass], shape [N]")

    inertias = property(lambda self: _view(self.ensure_built()._inertia),
                        doc="moments of inertia about the centroids [mass·length²], shape [N]")

    active = property(lambda self: _view(self.ensure_built()._active),
                      doc="1 where a grain is in play, 0 where it was deactivated (int8, [N])")

    exited = property(lambda self: _view(self.ensure_built()._exited),
                      doc="1 where a grain has crossed the exit line (int8, [N])")

    shape_of = property(lambda self: _view(self.ensure_built()._shape_of),
                        doc="index into ``unique_shapes`` of each grain ([N])")

    walls = property(lambda self: _view(self.ensure_built()._wall_rows),
                     doc="wall segments (x_a, y_a, x_b, y_b, radius) [length], shape [W, 5]")

    wall_on = property(lambda self: _view(self.ensure_built()._wall_on),
                       doc="1 where a wall is switched on (int8, [W])")

    @property
    def exit_count(self):
        """Exit events so far (grains that crossed the exit line, in order)."""
        return int(self._ev_count[0]) if hasattr(self, "_ev_count") else 0

    @property
    def list_rebuilds(self):
        """Neighbour-list builds since the simulation was built."""
        return int(self.ensure_built()._counts[2])

    @property
    def domain_box(self):
        """((x_min, y_min), (x_max, y_max)) of the domain [length]; a grain leaving it stops
        the run."""
        d = self.ensure_built()._domain
        return (float(d[0]), float(d[1])), (float(d[2]), float(d[3]))

    @property
    def skin_range(self):
        """(smallest, largest) Verlet skin a grain can get [length]; equal for a fixed skin."""
        rule = self.ensure_built()._skin_rule
        return float(rule[0]), float(rule[1])

    @property
    def n_grains(self):
        return len(self._grain_shape)

    @property
    def unique_shapes(self):
        """The distinct shapes, in the order ``shape_of`` indexes them."""
        return list(self._shapes)

    @property
    def shapes(self):
        """The grains' shapes, one per grain."""
        return [self._shapes[k] for k in self._grain_shape]

    def energy(self):
        """Energy ledger [energy]: kinetic, rotational, elastic (in contact springs),
        potential (gravity, zero at the origin), dissipated so far (by dashpots, clipping
        and friction, summed per contact and step), and their total, which the dynamics
        conserves up to the integration error."""
        self.ensure_built()
        a = self._active.astype(bool)
        kin = 0.5 * float((self._mass[a] * (self._vel[a] ** 2).sum(1)).sum())
        rot = 0.5 * float((self._inertia[a] * self._omg[a] ** 2).sum())
        pot = -float((self._mass[a] * (self._pos[a] @ self.gravity)).sum())
        # each grain's share of its pairs' elastic energy (from the last force computation's
        # rows, in list order), then summed exactly rounded: any order, one result
        elastic_shares(self._active, self._g_pstart, self._g_plist, self._pair_out,
                       self._g_energy)
        elastic = math.fsum(self._g_energy[:, 1])
        dissipated = self._dissipated()
        return {"kinetic": kin, "rotational": rot, "elastic": elastic, "potential": pot,
                "dissipated": dissipated,
                "total": kin + rot + elastic + pot + dissipated}

    def _dissipated(self):
        """Energy dissipated by contacts since the start [energy]: earlier arrays' total plus
        the per-grain sums of the current ones (math.fsum: independent of order and threads).
        """
        per_grain = getattr(self, "_g_energy", None)
        return float(self._ledger[0]) + (math.fsum(per_grain[:, 0]) if per_grain is not None
                                        else 0.0)

    def exit_events(self):
        """Exit events so far: dict of arrays time [time], grain, velocity ``[k, 2]``."""
        k = int(self._ev_count[0]) if hasattr(self, "_ev_count") else 0
        return {"time": self._ev_time[:k].copy(), "grain": self._ev_grain[:k].copy(),
                "velocity": self._ev_vel[:k].copy()}

    def disks_only_path(self):
        """True when every grain is a disk and the specialised paths are on: the pair loop
        takes the disk path without looking up shapes (kernels.contact.pair_forces)."""
        self.ensure_built()
        return bool(getattr(self, "specialised_paths", True) and self._packed.max_vertices == 1)

    def serial_kernels(self):
        """True when this simulation's kernel calls run on one thread — its thread count
        fixed at 1 (a sweep's worker, ``threads=1``, one usable core), or tuned but the scene
        smaller than SERIAL_BELOW grains — and ``serial_twins`` is on: the steps then take the
        serial twins of the parallel kernels (kernels.serial; the same numbers), and only
        those are compiled."""
        self.ensure_built()
        if not getattr(self, "serial_twins", True):
            return False
        if self.tuner.fixed:
            return self.tuner.candidates[0] == 1
        return len(self._pos) < SERIAL_BELOW

    def threads_in_use(self):
        """The numba thread count of the latest kernel calls: 1 on the serial kernels, else the
        tuner's current count."""
        return 1 if self.serial_kernels() else self.tuner.current

    def kernel_choice(self):
        """What the simulation picked for this scene, for reports."""
        self.ensure_built()
        disks = self._packed.max_vertices == 1
        return {
            "contact_path": ("disks only (no shape lookups)" if self.disks_only_path() else
                             "disk–disk fast path" if disks else "vertex–edge spheropolygon"),
            "rotation": bool(self._rotate),
            "tangential_history": self.model.tangential == "cundall-strack",
            "normal_law": self.model.normal,
            "kn": self.model.kn,
            "tangential_law": self.model.tangential,
            "integrator": self.integrator,
            "dt": self.dt,
            "dt_rule": (f"{0.1 * self.dt_factor:g}·√(m_eff,min/k_n), m_eff = m/(1 + m·b²/I)"
                        if self._dt_request == "auto" else "given"),
            "effective_mass_min": self.m_eff_min,
            "skin": self.skin,  # the largest pair gap
            "skin_rule": "fixed" if self._skin_rule[2] == 0.0 else (
                f"per grain: {SKIN_HORIZON_STEPS} steps of travel, "
                f"{self._skin_rule[0]:.3g}–{self._skin_rule[1]:.3g}"),
            "kernels": ("serial (one thread)" if self.serial_kernels() else
                        "parallel (numba threads)"),
            "threads": ("1 (serial kernels)" if self.serial_kernels() and not self.tuner.fixed
                        else self.tuner.describe()),
            # what bounds the thread count: affinity, CPU quota, SLURM, NUMBA_NUM_THREADS
            "cores": dict(self.tuner.cores_seen),
        }

    def contact_forces(self):
        """Pairs in contact after the last force step: ``i`` (grain), ``j`` (grain, or wall
        index where ``wall`` is True), ``force`` [k, 2] — the total force on i from j over the
        pair's contact points [force]."""
        self.ensure_built()
        n = int(self._counts[0])
        on = self._pair_out[:n, 7] > 0
        return {"i": self._pair_i[:n][on].astype(np.int64),
                "j": self._pair_j[:n][on].astype(np.int64),
                "wall": self._pair_kind[:n][on] == KIND_WALL,
                "force": self._pair_out[:n][on, :2].copy()}

    def wall_loads(self, contacts=None):
        """What the grains exert on each wall now: force [W, 2] in the box frame [force] and
        torque about the wall's midpoint [W] (force·length). The lever of a contact is the
        point of the wall segment nearest the grain's centre (exact for disks; for other
        shapes the torque is that of the resultant at that point). ``contacts``: the
        ``contact_forces()`` of this instant, if already at hand."""
        c = self.contact_forces() if contacts is None else contacts
        w = len(self._wall_r)
        force, torque = np.zeros((w, 2)), np.zeros(w)
        if not c["wall"].any():
            return force, torque
        i, j = c["i"][c["wall"]], c["j"][c["wall"]]
        on_wall = -c["force"][c["wall"]]  # the grains push the wall back
        np.add.at(force, j, on_wall)
        a, b = self._wall_a[j], self._wall_b[j]
        ab = b - a
        t = np.clip(((self._pos[i] - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300),
                    0.0, 1.0)
        lever = a + t[:, None] * ab - 0.5 * (a + b)
        np.add.at(torque, j, lever[:, 0] * on_wall[:, 1] - lever[:, 1] * on_wall[:, 0])
        return force, torque

    def contact_count(self):
        """Number of pairs with at least one active contact after the last force step."""
        return int((self._pair_out[:self._counts[0], 7] > 0).sum())
