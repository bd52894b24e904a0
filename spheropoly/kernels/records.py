"""The kernels' arguments, grouped by meaning: what each kernel reads and writes, by name.

``kernels.integrate.advance`` used to take 90 positional arrays and scalars,
``kernels.broadphase.rebuild`` 46 and the pair loop 30; no reader could see which kernel
touched what. They now take these named tuples (numba types a namedtuple field by field and
reads ``grains.pos`` like a local; the compiled code is the one the separate arguments gave).
The simulation builds them before each kernel call (``Simulation._records``,
spheropoly/simulation/stepping.py): the arrays are its own, not copies, so a kernel's writes
are the simulation's state. Units are the simulation's (length, time, mass; angles in
radians). N grains, V world vertices, P listed pairs, F listed features, W walls.
"""

from collections import namedtuple

# per grain: the state the step integrates and what it needs to know about each grain
Grains = namedtuple("Grains", [
    "pos",          # float [N, 2] centre of mass [length]
    "ang",          # float [N] angle [rad]
    "rot",          # float [N, 3] the frame (cos θ, sin θ, θ) of the world vertices
    "vel",          # float [N, 2] velocity [length/time]
    "omg",          # float [N] angular velocity [rad/time]
    "acc",          # float [N, 2] acceleration of the last force evaluation [length/time²]
    "alp",          # float [N] angular acceleration [rad/time²]
    "inv_mass",     # float [N] 1/m [1/mass]
    "inv_inertia",  # float [N] 1/I [1/(mass·length²)]
    "active",       # int8 [N] 0 = taken out (a silo's fallen grain), 1 = simulated
    "shape_of",     # int [N] index into Shapes
    "gvoff",        # int64 [N] each grain's first row in ``wv``
    "rad",          # float [N] sweep radius [length]
    "wv",           # float [V, 2] world vertices of the cores, as of the last list build [length]
    "gear",         # float [N, 6, 3] Gear predictor's scaled derivatives (x, y, θ)
])

# per shape (the packed shape library): cores, sweep radii, and the edge grids of large cores
Shapes = namedtuple("Shapes", [
    "vertices",       # float [Σ vertices, 2] core vertices in the body frame [length]
    "offsets",        # int64 [S] each shape's first vertex
    "counts",         # int64 [S] vertices per shape (1 = disk)
    "radii",          # float [S] sweep radius [length]
    "bounds",         # float [S] bounding radius (farthest swept point) [length]
    "edge_inv_len2",  # float [Σ vertices] 1/|edge|² of each core edge [1/length²]
    "grid_meta",      # the edge grids of kernels.broadphase.build_edge_grids
    "grid_start",
    "grid_cells",
    "grid_edges",
])

# the wall segments (swept by their radius, like a grain)
Walls = namedtuple("Walls", [
    "a",     # float [W, 2] first end [length]
    "b",     # float [W, 2] second end [length]
    "r",     # float [W] sweep radius [length]
    "rows",  # float [W, 5] (x_a, y_a, x_b, y_b, r): the force kernel's one array
    "on",    # int8 [W] 0 = switched off (an opened gate)
])

# the contact laws (kernels.laws): parameter rows and the law ids
Laws = namedtuple("Laws", [
    "grain",       # float parameter row of grain–grain contacts
    "wall",        # float parameter row of grain–wall contacts
    "normal",      # int normal law id
    "tangential",  # int tangential law id
])

# the neighbour lists: cells, pairs, their features and springs, and when they expire
Lists = namedtuple("Lists", [
    "domain",      # float (xmin, ymin, xmax, ymax, cell size) [length]
    "skin_rule",   # float (smallest pair skin, largest [length], horizon [time])
    "skin",        # float [N] each grain's half-skin at the last build [length]
    "disp",        # float [N] largest displacement of any point since the build [length]
    "pos_ref",     # float [N, 2] centres at the last build [length]
    "ang_ref",     # float [N] angles at the last build [rad]
    "cell_head",   # int64 [cells x, cells y] first grain of each cell, −1 = empty
    "cell_next",   # int64 [N] next grain in the same cell
    "pair_i",      # int32 [P] the pair's grain
    "pair_j",      # int32 [P] the other grain, or the wall
    "pair_kind",   # int8 [P] kernels.contact KIND_GRAIN / KIND_WALL
    "pair_gamma",  # float [P] damping coefficient [force·time/length]
    "f_start",     # int64 [P + 1] each pair's first feature
    "f_side",      # int8 [F] which body owns the feature's vertex
    "f_v",         # int16 [F] the vertex
    "f_e",         # int16 [F] the edge
    "f_key",       # int64 [F] sort key (kernels.broadphase.feature_key)
    "f_gap",       # float [F] gap at the build [length]
    "f_spring",    # float [F, 2] tangential spring [length], entry codes
    "old_key",     # int64 [F] the previous build's keys, for carrying springs over
    "old_spring",  # float [F, 2] and their springs
    "counts",      # int64 (pairs, features, rebuilds so far)
    "g_pstart",    # int64 [N + 1] per grain, first entry in ``g_plist``
    "g_plist",     # int64 [2P] per grain its pairs (p ≥ 0: grain is i; −p−1: grain is j)
    "scratch",     # int64 [threads, ·] per-thread buffers of the build
    "g_count",     # int64 [7, N + 1] offsets and counts of the build (kernels.broadphase)
])
# (the build's per-grain slots, ``staging``, are a tuple of their own: a tuple inside a
# tuple handed to a parallel loop is refused by numba's loop wrapper)

# what a step writes besides the state: each pair's forces, flags, and the exit line
Work = namedtuple("Work", [
    "pair_out",  # float [P, 8] each pair's forces, torques, energies, overlap, contacts
    "g_flag",    # int8 [N] a grain's stop code in this step
    "g_cross",   # float [N] the fraction of the step at which a grain crossed the exit line
    "consts",    # float [5] the force kernel's constants, written by advance at each call
                 # (given, not allocated there: the serial twins run without numba's runtime)
    "sync",      # int64 the team's counters (kernels/team.py, kernels.integrate.team_arrays)
    "ctl",       # int64 [8] the step loop's control block (kernels/integrate.py, C_PHASE …)
    "part",      # float [chunks, 8] each chunk's partial results (kernels.grain_step, P_MOVED …)
])

Exits = namedtuple("Exits", [
    "y",        # the exit line's height [length] (−∞: none)
    "enabled",  # bool: exits are recorded
    "exited",   # int8 [N] 1 once a grain has crossed (until placed again)
    "time",     # float [E] event times [time]
    "grain",    # int64 [E] which grain
    "vel",      # float [E, 2] its velocity at the crossing [length/time]
    "count",    # int64 [1] events so far
])

# what the caller reads back: the energy ledger and a stop's diagnosis
Tally = namedtuple("Tally", [
    "ledger",    # float [3] (-, -, stop value: overlap ratio or needed list size)
    "g_energy",  # float [N, 2] per grain, dissipated energy and elastic share [energy]
    "diag",      # int64 [4] (grain, other, pair or size, step) of a stop
])

# one call of advance: what to do, and the options the scene picked
Run = namedtuple("Run", [
    "n_steps",      # steps to take
    "integrator",   # kernels.integrate VERLET / GEAR5 / EULER
    "dt",           # time step [time]
    "gravity",      # float [2] [length/time²]
    "rotate",       # bool: update angles (False: nothing can spin)
    "mode",         # 0 step, 1 compute forces only, 2 finish an interrupted step
    "t0",           # time at the call [time]
    "max_overlap_fraction",  # allowed overlap depth / smaller sweep radius [-]
    "skip_far",     # bool: the force kernel may skip features apart by their gap
    "threads",      # the numba thread count of this call
    "disks_only",   # bool: every grain a disk (the pair loop's disk path)
    "gear_coef",    # float [6] Gear corrector coefficients
])
