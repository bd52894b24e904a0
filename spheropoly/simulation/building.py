"""Building a scene: grains, walls and an exit line added, then the arrays the kernels run on
(``_build``): masses, the time step, skins, lists, edge grids (part of :class:`Simulation`)."""

import math

import numpy as np

from ..errors import ConfigError
from ..kernels import integrate as K
from ..kernels.broadphase import build_edge_grids
from ..shapes import Shape, pack_shapes
from .arrays import KernelArrays, _vec2
from .checks import StartChecks


def _edge_inverse_squared_lengths(packed):
    """1/|E_k|² of core edge k (vertex k → k+1 of its shape) [1/length²]; 0 where there is
    no edge (a disk) or it has zero length. Rigid bodies: computed once, not per contact."""
    out = np.zeros(len(packed.vertices))
    for off, n in zip(packed.offsets, packed.counts):
        if n < 2:
            continue
        v = packed.vertices[off:off + n]
        ll = np.sum((np.roll(v, -1, axis=0) - v) ** 2, axis=1)
        out[off:off + n] = np.divide(1.0, ll, out=np.zeros(n), where=ll > 0)
    return out


def _per_grain(name, values, n, tail):
    """``values`` as an array of shape (n, *tail) — one entry per grain — or a one-line
    ConfigError saying what was given (n None: any count)."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"add_grains [{name}]: expected numbers, got {values!r:.60}") from None
    if tail and arr.ndim == 1 and arr.shape == tail:
        arr = arr[None]  # a single position or velocity
    if arr.shape[1:] != tail or (n is not None and len(arr) != n):
        want = f"{n if n is not None else 'N'}" + "".join(f" × {t}" for t in tail)
        raise ConfigError(f"add_grains [{name}]: expected {want} values (one per grain), got "
                          f"shape {arr.shape}")
    return arr


# the per-grain skin rule (see kernels.broadphase): a grain's half-skin covers its travel over
# this many steps at its speed at the build, between the base skin and this factor times it.
# Cows dropped from the benchmark lattice (2000, 8 time units): docs/benchmarks-history.md
SKIN_HORIZON_STEPS = 40
SKIN_MAX_FACTOR = 4.0


class SceneBuilding(StartChecks, KernelArrays):
    """Adding grains and walls, and building the kernels' arrays from them."""

    def _shape_index(self, shape):
        if not isinstance(shape, Shape):
            raise ConfigError(f"add_grain [shape]: expected a spheropoly Shape, got {shape!r}")
        if shape.radius <= 0:
            raise ConfigError(f"add_grain [shape]: {shape.name} has sweep radius 0; grains need "
                              "r > 0 for the vertex–edge contact (walls may have r = 0)")
        if shape.n_vertices >= 1024:
            raise ConfigError(f"add_grain [shape]: {shape.name} has {shape.n_vertices} vertices; "
                              "the kernels take at most 1023 — simplify with max_vertices=")
        for k, s in enumerate(self._shapes):
            if s is shape:
                return k
        self._shapes.append(shape)
        return len(self._shapes) - 1

    def _sync_from_arrays(self):
        """Adding grains after a run: take the current state back into the build lists."""
        if self._built:
            n = len(self._grain_shape)
            self._init = {"pos": list(self._pos[:n]), "ang": list(self._ang[:n]),
                          "vel": list(self._vel[:n]), "omg": list(self._omg[:n])}
            self._built = False

    def add_grain(self, shape, position, angle=0.0, velocity=(0.0, 0.0), omega=0.0,
                  density=1.0):
        """Add one grain; returns its index. Units: [length], [rad], [length/time],
        [rad/time], density [mass/length²]."""
        return int(self.add_grains([shape], [position], angles=[angle], velocities=[velocity],
                                   omegas=[omega], density=density)[0])

    def add_grains(self, shapes, positions, angles=None, velocities=None, omegas=None,
                   density=1.0):
        """Add many grains (one shape for all, or one per grain); returns their indices."""
        positions = _per_grain("positions", positions, None, (2,))
        n = len(positions)
        shapes = [shapes] * n if isinstance(shapes, Shape) else list(shapes)
        if len(shapes) != n:
            raise ConfigError(f"add_grains [shapes]: {len(shapes)} shapes for {n} positions")
        angles = np.zeros(n) if angles is None else _per_grain("angles", angles, n, ())
        velocities = (np.zeros((n, 2)) if velocities is None
                      else _per_grain("velocities", velocities, n, (2,)))
        omegas = np.zeros(n) if omegas is None else _per_grain("omegas", omegas, n, ())
        density = (np.full(n, float(density)) if np.ndim(density) == 0
                   else _per_grain("density", density, n, ()))
        for name, arr in (("positions", positions), ("angles", angles),
                          ("velocities", velocities), ("omegas", omegas), ("density", density)):
            if not np.isfinite(arr).all():
                raise ConfigError(f"add_grains [{name}]: values must be finite")
        if (density <= 0).any():
            raise ConfigError("add_grains [density]: must be > 0 [mass/length²]")
        self._sync_from_arrays()
        start = len(self._grain_shape)
        for k in range(n):
            self._grain_shape.append(self._shape_index(shapes[k]))
            self._grain_density.append(float(density[k]))
        self._init["pos"] += list(positions)
        self._init["ang"] += list(angles)
        self._init["vel"] += list(velocities)
        self._init["omg"] += list(omegas)
        return np.arange(start, start + n)

    def add_wall(self, start, end, radius=0.0):
        """A fixed wall: the segment start → end [length] swept by ``radius`` [length]."""
        a, b = _vec2("add_wall [start]", start), _vec2("add_wall [end]", end)
        if np.array_equal(a, b):
            raise ConfigError("add_wall: start and end are the same point; give a segment")
        if not (np.isfinite(radius) and radius >= 0):
            raise ConfigError(f"add_wall [radius]: must be ≥ 0, got {radius}")
        self._sync_from_arrays()
        self._walls.append((a, b, float(radius)))
        return len(self._walls) - 1

    def set_exit_line(self, y):
        """Record an exit event (time at full Δt precision, grain, velocity) when a grain's
        centre first crosses the line y [length] downwards."""
        self._exit = float(y)

    def _build(self):
        n = len(self._grain_shape)
        if n == 0:
            raise ConfigError("Simulation: no grains; add some with add_grain(s)")
        if n >= 1 << 20 or len(self._walls) >= 1 << 20:
            raise ConfigError(f"Simulation: {n} grains / {len(self._walls)} walls; the contact "
                              "keys hold fewer than 1048576 of each")
        self._packed = pack_shapes(self._shapes)
        shape_of = np.array(self._grain_shape, dtype=np.int64)
        dens = np.array(self._grain_density)
        self._mass = dens * self._packed.areas[shape_of]
        self._inertia = dens * self._packed.second_moments[shape_of]
        self._shape_of = shape_of
        self._pos = np.array(self._init["pos"], dtype=float).reshape(n, 2)
        self._ang = np.array(self._init["ang"], dtype=float)
        self._vel = np.array(self._init["vel"], dtype=float).reshape(n, 2)
        self._omg = np.array(self._init["omg"], dtype=float)
        self._acc = np.zeros((n, 2))
        # each grain's frame (cos θ, sin θ, θ), turned step by step (kernels.integrate)
        self._g_rot = np.column_stack([np.cos(self._ang), np.sin(self._ang), self._ang])
        self._alp = np.zeros(n)
        self._inv_mass = 1.0 / self._mass
        self._inv_inertia = 1.0 / self._inertia
        self._g_rad = self._packed.radii[shape_of]  # each grain's sweep radius
        old_n = len(getattr(self, "_active", ()))
        if old_n != n:  # new grains are active and have not exited; old ones keep their state
            self._active = np.concatenate([getattr(self, "_active", np.zeros(0, np.int8)),
                                          np.ones(n - old_n, dtype=np.int8)])
            self._exited = np.concatenate([getattr(self, "_exited", np.zeros(0, np.int8)),
                                          np.zeros(n - old_n, dtype=np.int8)])
        counts = self._packed.counts[shape_of]
        self._gvoff = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        # world-frame core vertices, current at list builds and refreshes only: between
        # builds the force kernel works out the vertices it needs (kernels/frames.py)
        self._wv = np.zeros((int(counts.sum()), 2))
        self._edge_inv_len2 = _edge_inverse_squared_lengths(self._packed)
        w = self._walls
        self._wall_a = np.array([x[0] for x in w]).reshape(-1, 2)
        self._wall_b = np.array([x[1] for x in w]).reshape(-1, 2)
        self._wall_r = np.array([x[2] for x in w], dtype=float)
        # the same, one row per wall (x_a, y_a, x_b, y_b, r), for the force kernel
        self._wall_rows = np.hstack([self._wall_a, self._wall_b, self._wall_r[:, None]]).reshape(-1, 5)
        if not hasattr(self, "_wall_on") or len(self._wall_on) != len(w):
            self._wall_on = np.ones(len(w), dtype=np.int8)

        # the smallest effective contact mass m/(1 + m b²/I) of the grains (b: a shape's
        # largest lever arm of a surface contact, Shape.contact_lever_arm): a corner of an
        # elongated or nonconvex grain meets less inertia than a disk of its mass, so its
        # collision is shorter; the disk rule applied to it gives every shape at least the
        # steps per collision a disk gets (docs/contact-model.md, "Time step")
        factors = np.array([sh.effective_mass_factor for sh in self._shapes])
        m_eff = self._mass * factors[shape_of]
        self.m_eff_min = float(m_eff.min())
        self._m_eff_grain = int(np.argmin(m_eff))
        auto = 0.1 * self.dt_factor * math.sqrt(self.m_eff_min / max(self.model.kn,
                                                                      self.wall_model.kn))
        self.dt = auto if self._dt_request == "auto" else float(self._dt_request)
        self._check_dt(self.m_eff_min)
        diam = math.sqrt(4 * float(np.mean(self._packed.areas[shape_of])) / math.pi)
        if self._skin_request is not None:
            base = float(self._skin_request)
        elif self._packed.max_vertices <= 8:
            base = 0.1 * diam  # few candidates per pair: rebuilds are what costs
        else:
            # many vertices: candidates grow with the vertex–edge cut-off r_i + r_j + skin, so
            # keep the skin a fraction of the sweep radius (rebuilds are cheap with the edge
            # grids). Settled pile of 2000 cows, r = 0.05 d: skin 0.05/0.035/0.025/0.018 d
            # gave 1.6/2.1/2.5/2.8e6 particle-steps/s (docs/benchmarks-history.md)
            mean_r = float(np.mean(self._packed.radii[shape_of]))
            base = max(0.01 * diam, min(0.1 * diam, 0.4 * mean_r))
        if self._skin_request is not None:  # one gap for all: (smallest, largest, horizon)
            self._skin_rule = np.array([base, base, 0.0])
        else:
            self._skin_rule = np.array([base, SKIN_MAX_FACTOR * base,
                                       SKIN_HORIZON_STEPS * self.dt])
        self.skin = float(self._skin_rule[1])  # the largest pair gap: cells and edge grids
        self._g_skin = np.full(n, 0.5 * base)
        self._build_domain()
        self._rotate = not (self._packed.max_vertices == 1 and self.model.tangential == "none"
                           and self.wall_model.tangential == "none")
        # tangential springs survive adding grains: keys do not depend on N
        kept = int(self._counts[1]) if hasattr(self, "_counts") else 0
        keys = self._f_key[:kept].copy() if kept else None
        springs = self._f_spring[:kept].copy() if kept else None
        self._alloc_lists(n)
        # edge grids for the vertex–edge candidates: one with the cut-off of two grains at
        # the base skin (a pile at rest: fewer edges per cell), one with the largest
        r_max = float(self._packed.radii.max())
        wall_max = float(self._wall_r.max()) if len(self._wall_r) else 0.0
        reach = r_max + max(r_max, wall_max)
        self._edge_grid = build_edge_grids(self._packed.vertices, self._packed.offsets,
                                          self._packed.counts,
                                          (reach + self._skin_rule[0], reach + self.skin))
        if kept and kept <= len(self._f_key):
            self._f_key[:kept], self._f_spring[:kept], self._counts[1] = keys, springs, kept
        # the energy dissipated so far is kept through a rebuild of the arrays: what earlier
        # arrays held goes to ledger[0]; g_energy counts per grain from here
        before = self._dissipated() if hasattr(self, "_ledger") else 0.0
        self._ledger = np.zeros(3)
        self._ledger[0] = before
        self._g_energy = np.zeros((n, 2))
        self._diag = np.zeros(4, dtype=np.int64)
        self._g_flag = np.zeros(n, dtype=np.int8)
        self._g_disp = np.zeros(n)
        self._g_cross = np.zeros(n)
        if not hasattr(self, "_ev_time"):
            self._alloc_events(max(64, n))
        self._gear = np.zeros((n, 6, 3))
        self._built = True
        self._compute_forces()
        self._check_cores_across_walls()  # first: it names the wall and where the grain is
        self._check_initial_overlaps()
        if self.integrator == "gear5":
            K.init_gear(self._gear, self._pos, self._ang, self._vel, self._omg, self._acc, self._alp,
                        self.dt)

    def ensure_built(self):
        if not self._built:
            self._build()
        return self
