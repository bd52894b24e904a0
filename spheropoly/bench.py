"""Benchmark: grains dropped from a loose lattice into a box and settled under gravity.

The scene of issue 3: N polydisperse grains (area-equivalent diameters uniform in 0.9–1.1)
on a loose square lattice above the floor of a box ~38 diameters wide, linear spring–dashpot
(k_n = 1e6, e = 0.5) with Cundall–Strack friction (μ = 0.5), velocity Verlet at Δt = auto.
Hexagons are rounded by 5.5 % of their size, cows by 5 % (the library cow with a larger
radius: a 2000-grain lattice falls from ~160 diameters, and the impacts must stay inside the
sweep radius).

Reported per shape: particle-steps per second of the kernel loop only (compilation is done by a
warm-up run first and never counted), contacts per grain at the end, and the error figure:
the energy-ledger residual |ΔE_total| / E_potential dropped, where E_total = kinetic +
rotational + elastic + potential + dissipated should stay constant.
"""

import math
import time

import numba
import numpy as np

from .model import ContactModel
from .shapes import Shape, disk, load, regular_polygon
from .simulation import Simulation

__all__ = ["SHAPES", "run_benchmark", "settle_scene"]

SHAPES = ("disk", "hexagon", "cow")


def _shape_family(kind):
    if isinstance(kind, Shape):  # any shape, rescaled to each diameter
        return lambda d: kind.scaled(d / kind.equivalent_diameter)
    if kind == "disk":
        return lambda d: disk(d / 2)
    if kind == "hexagon":
        base = regular_polygon(6, 1.0, 0.1)
        return lambda d: base.scaled(d / base.equivalent_diameter)
    if kind == "cow":
        base = load("cow", radius=0.05)  # 5 % of the size: impacts from the lattice fall stay
        # well inside the sweep radius at k_n = 1e6
        return lambda d: base.scaled(d / base.equivalent_diameter)
    raise ValueError(f"unknown benchmark shape {kind!r}; use one of {SHAPES}")


def settle_scene(kind, n=2000, width=38.0, seed=0, sizes=7, skin=None, threads="auto",
                 dt="auto"):
    """The benchmark scene (a Simulation, not yet run). Lengths in grain diameters.

    ``kind``: "disk", "hexagon", "cow", or any Shape (rescaled to the diameters).
    ``threads``: the Simulation's thread rule ("auto" tunes it; a number fixes it).
    ``dt``: the time step [time], or "auto" (the shape's own).
    """
    rng = np.random.default_rng(seed)
    family = _shape_family(kind)
    # a few discrete sizes spread over 0.9–1.1 keep the shape list short
    diameters = np.linspace(0.9, 1.1, sizes)
    shapes = [family(d) for d in diameters]
    pick = rng.integers(0, sizes, n)
    model = ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e6,
                         restitution=0.5, mu=0.5)
    spacing = 2.2 * max(s.bounding_radius for s in shapes)  # loose: no two grains touch
    per_row = int((width - spacing) // spacing)
    top = spacing * (n // per_row + 2)
    sim = Simulation(model=model, gravity=(0.0, -9.81), dt=dt, skin=skin, threads=threads,
                     domain=((-1.0, -1.0), (width + 1.0, top + 2.0)))
    for k in range(n):
        row, col = divmod(k, per_row)
        x = spacing * (col + 1) + rng.uniform(-0.05, 0.05)
        y = spacing * (row + 1)
        sim.add_grain(shapes[pick[k]], (x, y), angle=rng.uniform(0, 2 * math.pi))
    sim.add_wall((0.0, 0.0), (width, 0.0))
    sim.add_wall((0.0, 0.0), (0.0, top))
    sim.add_wall((width, 0.0), (width, top))
    return sim


def mixed_pile(seed=5):
    """1000 disks, pills, hexagons and cows dropped in rows into a box 160 d wide (spring–
    dashpot e = 0.3, k_n = 3e5, Cundall–Strack μ = 0.5): the scene of the creep test
    (tests/test_hard_cases.py) and of ``benchmarks/long_runs.py creep``; a Simulation, not
    yet run (it settles in about 4 time units)."""
    kinds = [disk(0.5), load("pill"), load("hexagon"), load("cow")]
    # (k_n: the last rows land at ~19 length/time; δ ≈ v√(m*/k_n) stays below 0.2 r)
    model = ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=3e5,
                         restitution=0.3, mu=0.5)
    sim = Simulation(model=model, gravity=(0.0, -9.81))
    rng = np.random.default_rng(seed)
    width = 160
    for w in (((0, 0), (width, 0)), ((0, 0), (0, 30)), ((width, 0), (width, 30))):
        sim.add_wall(*w)
    for k in range(1000):
        sim.add_grain(kinds[k % 4], (1.0 + 1.7 * (k % 93), 1.0 + 1.7 * (k // 93)),
                      angle=rng.uniform(0, 2 * np.pi))
    return sim


def run_benchmark(kind, n=2000, duration=3.0, threads=None, warmup_steps=20, skin=None):
    """Run one benchmark; returns a dict of figures (see module docstring)."""
    if threads is not None:
        numba.set_num_threads(threads)
    warm = settle_scene(kind, n=min(n, 200))
    warm.run(steps=warmup_steps)  # compiles (or loads the cache); not timed
    sim = settle_scene(kind, n=n, skin=skin, threads="auto" if threads is None else threads)
    sim.ensure_built()
    e0 = sim.energy()
    steps = math.ceil(duration / sim.dt)
    wall = time.perf_counter()
    early = steps - steps // 4
    sim.run(steps=early)
    # the last quarter on its own: the pile is densest there (settled, if the run is long)
    k0, p0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
    sim.run(steps=steps - early)
    late_rate = (sim.timings["particle_steps"] - p0) / (sim.timings["kernel_seconds"] - k0)
    wall = time.perf_counter() - wall
    e1 = sim.energy()
    dropped = e0["potential"] - e1["potential"]
    return {
        "shape": kind,
        "grains": n,
        "vertices_per_grain": float(np.mean([s.n_vertices for s in sim.shapes])),
        "threads": sim.threads_in_use(),
        "dt": sim.dt,
        "steps": steps,
        "simulated_time": steps * sim.dt,
        "kernel_seconds": sim.timings["kernel_seconds"],
        "wall_seconds": wall,
        "particle_steps_per_second": sim.timings["particle_steps"] / sim.timings["kernel_seconds"],
        "last_quarter_particle_steps_per_second": late_rate,
        # pair gap [length]: one fixed value, or the per-grain rule's smallest–largest
        "skin": (f"{sim.skin_range[0]:.3g}" if sim.skin_range[0] == sim.skin_range[1]
                 else f"{sim.skin_range[0]:.3g}–{sim.skin_range[1]:.3g}"),
        "list_rebuilds": sim.list_rebuilds,
        "contacts_per_grain": 2.0 * sim.contact_count() / n,
        "kinetic_over_dropped": (e1["kinetic"] + e1["rotational"]) / dropped,
        "energy_residual": abs(e1["total"] - e0["total"]) / dropped,
    }


def summarize_runs(runs):
    """The median run of repeated identical runs (by particle-steps/s), with the range of the
    rates over all of them: ``runs``, ``rate_min``, ``rate_max``, ``last_quarter_min/max``."""
    order = sorted(runs, key=lambda r: r["particle_steps_per_second"])
    r = dict(order[len(order) // 2])
    rates = [x["particle_steps_per_second"] for x in runs]
    late = [x["last_quarter_particle_steps_per_second"] for x in runs]
    r.update(runs=len(runs), rate_min=min(rates), rate_max=max(rates),
             last_quarter_min=min(late), last_quarter_max=max(late))
    return r


LATE = "last_quarter_particle_steps_per_second"


def _rate(r, key, lo, hi):
    if r.get("runs", 1) == 1:
        return f"{r[key]:.3g}"
    return f"{r[key]:.3g} ({r[lo]:.3g}–{r[hi]:.3g})"


def format_table(rows):
    head = ("| shape | grains | vertices | threads | Δt | steps | runs | particle-steps/s | "
            "last quarter | skin | rebuilds | contacts/grain | KE/ΔE_pot | energy residual |")
    lines = [head, "|" + "---|" * 14]
    for r in rows:
        lines.append(
            f"| {r['shape']} | {r['grains']} | {r['vertices_per_grain']:.0f} | {r['threads']} | "
            f"{r['dt']:.3g} | {r['steps']} | {r.get('runs', 1)} | "
            f"{_rate(r, 'particle_steps_per_second', 'rate_min', 'rate_max')} | "
            f"{_rate(r, LATE, 'last_quarter_min', 'last_quarter_max')} | "
            f"{r['skin']} | "
            f"{r['list_rebuilds']} | {r['contacts_per_grain']:.2f} | "
            f"{r['kinetic_over_dropped']:.2g} | {r['energy_residual']:.2g} |")
    return "\n".join(lines)
