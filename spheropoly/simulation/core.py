"""The :class:`Simulation` class, put together from its parts (one module per concern):

* ``building`` — grains, walls, the arrays of a build; ``checks`` — the refusals of a start;
  ``arrays`` — lists and events;
* ``stepping`` — kernel calls, stop codes, the scene changed between chunks;
* ``reading`` — the state, energy, exits, contacts, wall loads, the kernel choice.
"""

import numpy as np

from ..errors import ConfigError
from ..kernels.pair_loop import pair_damping
from ..model import ContactModel
from ..thread_tuner import ThreadTuner
from .arrays import PRIVATE, _vec2
from .building import SceneBuilding
from .loaded import LoadedStateCheck
from .reading import StateReading
from .stepping import INTEGRATORS, Stepping


class Simulation(SceneBuilding, Stepping, StateReading, LoadedStateCheck):
    """A 2D DEM simulation of spheropolygon grains and fixed walls.

    Args:
      model: :class:`ContactModel` for grain–grain contacts.
      wall_model: :class:`ContactModel` for grain–wall contacts (same law names, own
        parameters); default ``model``.
      gravity: (g_x, g_y) [length/time²].
      dt: time step [time] or ``"auto"`` = 0.1·√(m_eff,min/k_n), m_eff = m/(1 + m b²/I) the
        smallest effective contact mass (b: ``Shape.contact_lever_arm``; m_eff = m for disks).
      integrator: ``"verlet"`` (default), ``"gear5"`` or ``"euler"`` (semi-implicit).
      domain: ((x_min, y_min), (x_max, y_max)) [length]; a grain leaving it stops the run.
        Default: the box around grains and walls, padded by its own size.
      skin: Verlet skin [length], one fixed gap for every pair. Default (``None``): each
        grain's own, set at each list build from its speed — enough for
        ``SKIN_HORIZON_STEPS`` steps of travel, at least the base skin and at most
        ``SKIN_MAX_FACTOR`` times it (base: 0.1 × the mean equivalent diameter for shapes of up
        to 8 vertices, and 0.4 × the mean sweep radius, between 0.01 and 0.1 diameters, for
        shapes with more (cows), whose candidate features grow with the cut-off). The skin
        changes how often lists are rebuilt, never the trajectory.
      max_overlap_fraction: stop when an overlap exceeds this fraction of the smaller sweep
        radius of the pair (beyond it the cores nearly touch and contacts can be lost).
      chunk: steps per kernel call (the Python loop checks and reports between chunks).
      dt_factor: multiplies the automatic Δt (``dt="auto"``); above 1 it trades accuracy for
        speed (docs/benchmarks.md measures what it costs), at most 2.2 (10 steps per collision).
      threads: numba threads per kernel call: ``"auto"`` (default) times the chunks and keeps
        the fastest count from 1 to numba's thread count, re-tuning as the load of the machine
        changes (spheropoly.thread_tuner; the trajectory does not depend on it); a whole
        number fixes the count.
    """

    def __init__(self, model, *, wall_model=None, gravity=(0.0, -9.81), dt="auto",
                 integrator="verlet", domain=None, skin=None, max_overlap_fraction=1.0,
                 chunk=200, threads="auto", dt_factor=1.0):
        if not isinstance(model, ContactModel):
            raise ConfigError("Simulation [model]: expected a spheropoly.ContactModel")
        wall_model = model if wall_model is None else wall_model
        if (wall_model.normal, wall_model.tangential) != (model.normal, model.tangential):
            raise ConfigError("Simulation [wall_model]: walls must use the same law names as "
                              f"grains ({model.normal}/{model.tangential}); change parameters "
                              "only")
        if integrator not in INTEGRATORS:
            raise ConfigError(f"Simulation [integrator]: unknown {integrator!r}; use one of "
                              + ", ".join(INTEGRATORS))
        if not (dt == "auto" or (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0)):
            raise ConfigError(f"Simulation [dt]: must be 'auto' or a time step > 0, got {dt!r}")
        if skin is not None and not (isinstance(skin, (int, float)) and np.isfinite(skin)
                                     and skin > 0):
            raise ConfigError(f"Simulation [skin]: must be None (per-grain skins) or a length "
                              f"> 0, got {skin!r}")
        self.model = model
        self.wall_model = wall_model
        self.gravity = _vec2("Simulation [gravity]", gravity)
        self.integrator = integrator
        self._dt_request = dt
        if not (isinstance(dt_factor, (int, float)) and not isinstance(dt_factor, bool)
                and 0 < dt_factor <= 2.2):
            raise ConfigError(f"Simulation [dt_factor]: must be a number in (0, 2.2], got "
                              f"{dt_factor!r} (above 2.2 a collision gets fewer than 10 steps)")
        self.dt_factor = float(dt_factor)
        self._domain_request = domain
        self._skin_request = skin
        self.max_overlap_fraction = float(max_overlap_fraction)
        self.chunk = int(chunk)
        if not (threads == "auto" or (isinstance(threads, int) and not isinstance(threads, bool)
                                      and threads >= 1)):
            raise ConfigError(f"Simulation [threads]: must be 'auto' or a whole number ≥ 1, got "
                              f"{threads!r}")
        self.tuner = ThreadTuner(threads)
        # the force kernel skips features still apart by their gap at the last build; False
        # evaluates every listed feature (same trajectory, bitwise: a check, not an option)
        self.skip_far_features = True
        # kernel paths specialised to the scene (kernel_choice() names them); False takes the
        # general dispatch everywhere (same trajectory, bitwise: a check, not an option)
        self.specialised_paths = True
        # one-thread calls on the serial twins of the parallel kernels (kernels/serial.py;
        # the same numbers, bitwise); False keeps the parallel kernels: a check
        self.serial_twins = True
        self.time = 0.0
        self.step_count = 0
        self._shapes = []  # unique shapes, by identity
        self._grain_shape = []
        self._grain_density = []
        self._init = {"pos": [], "ang": [], "vel": [], "omg": []}
        self._walls = []  # (a, b, radius)
        self._built = False
        self._exit = None  # (y, enabled)
        self.timings = {"kernel_seconds": 0.0, "steps": 0, "particle_steps": 0}
        # the layout of the pair rows' energy columns (kernels.contact.pair_forces): 2 = each
        # grain's share; states saved before hold a grain–grain pair's whole energies
        self._pair_rows = 2

    def __setstate__(self, state):
        # states saved before the kernel arrays were private (a leading underscore)
        state = {PRIVATE.get(k, k): v for k, v in state.items()}
        # checkpoints written before the thread tuner and dt_factor existed
        self.__dict__.update(state)
        if "tuner" not in state:
            self.tuner = ThreadTuner("auto")
        if "dt_factor" not in state:
            self.dt_factor = 1.0
        if "_g_energy" not in state and "_ledger" in state:
            # before the per-grain ledger: the old totals, carried as they were
            self._g_energy = np.zeros((len(self._pos), 2))
            self._g_energy[:1, 1] = self._ledger[1]
        old_damping = state.get("_built") and "_pair_gamma" not in state
        if old_damping:  # before the damping was kept per pair (kernels.pair_loop.pair_damping)
            self._pair_gamma = np.zeros(len(self._pair_i))
        # a state from a file: sizes and index ranges checked before a kernel indexes them
        self._check_loaded_state()
        if old_damping:
            pair_damping(int(self._counts[0]), self._pair_i, self._pair_j, self._pair_kind,
                         self._inv_mass, self.model.params(), self.wall_model.params(),
                         self._pair_gamma)
        if "_pair_rows" not in state:
            # before the rows held each grain's share: halve a grain–grain pair's energies
            # (read by energy() until the next force computation rewrites them)
            if state.get("_built"):
                n_pairs = int(self._counts[0])
                grain = self._pair_kind[:n_pairs] == 0
                self._pair_out[:n_pairs, 4:6][grain] *= 0.5
            self._pair_rows = 2


# checkpoints (and pickles) name the class where users import it, whichever module holds its code
Simulation.__module__ = "spheropoly.simulation"
