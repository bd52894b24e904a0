"""Section 5, scaling: cost per particle-step against N, cows against squares."""

import math

import numpy as np

from ..io.run_dir import write_csv_atomic
from ..model import ContactModel
from ..shapes import disk, load, regular_polygon
from ..simulation import Simulation
from .common import G, _mark, _rate
from .draw import _fig, _log_x, _plt, _table


# ---- 5. scaling -----------------------------------------------------------------------
def _family(shape):
    """Seven sizes of ``shape`` with area-equivalent diameters 0.9–1.1 [d]."""
    return [shape.scaled(d / shape.equivalent_diameter) for d in np.linspace(0.9, 1.1, 7)]


def dense_pile(shape, n, kn=1e5, rows=16, angle=0.0, seed=0, dt="auto"):
    """``n`` grains of ``shape`` (sizes 0.9–1.1 d) built dense in a wide box with a floor:
    disks on a triangular lattice of the largest diameter, other shapes (all at ``angle``) on
    the lattice of the largest one's bounding box; ``rows`` deep whatever n, so that every N
    sees the same pile. Spring–dashpot e = 0.5, Cundall–Strack μ = 0.5, time step ``dt``
    [time] (or the shape's own "auto"); not yet run."""
    import shapely.affinity

    rng = np.random.default_rng(seed)
    family = _family(shape)
    pick = rng.integers(0, len(family), n)
    cols = -(-n // rows)
    r, c = np.divmod(np.arange(n), cols)
    if shape.is_disk:
        a = 1.001 * 2 * family[-1].radius
        dx, dy, centre = a, a * math.sqrt(3) / 2, np.zeros(2)
        x = dx * (c + 0.5 + 0.5 * (r % 2))
        width = dx * (cols + 1)
    else:
        box = shapely.affinity.rotate(family[-1].geometry(), angle, origin=(0, 0),
                                      use_radians=True).bounds
        dx, dy = 1.01 * (box[2] - box[0]), 1.01 * (box[3] - box[1])
        centre = np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
        x = dx * (c + 0.5 + 0.5 * (r % 2))  # bricks: each grain rests on two below
        width = dx * (cols + 0.5)
    y = dy * (r + 0.5) + 0.005
    pos = np.column_stack([x + rng.uniform(-0.005, 0.005, n), y]) - centre
    top = float(y.max()) + 3.0
    model = ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=kn,
                         restitution=0.5, mu=0.5)
    sim = Simulation(model=model, gravity=(0.0, -G), dt=dt,
                     domain=((-1.0, -1.0), (width + 1, top + 2)))
    sim.add_grains([family[k] for k in pick], pos, angles=np.full(n, angle))
    for a_, b_ in (((0, 0), (width, 0)), ((0, 0), (0, top)), ((width, 0), (width, top))):
        sim.add_wall(a_, b_)
    return sim


def _kinetic_ratio(sim):
    """Kinetic (with rotation) energy per grain over m̄ g d [-]."""
    e = sim.energy()
    return (e["kinetic"] + e["rotational"]) / (sim.n_grains * float(sim.masses.mean()) * G)


def relaxed_pile(shape, n, relax_time, kn=1e5, angle=0.0, dt="auto"):
    """:func:`dense_pile` relaxed until KE/(m g d) < 1e-3 per grain or ``relax_time`` [time]."""
    sim = dense_pile(shape, n, kn=kn, angle=angle, dt=dt)
    sim.ensure_built()
    while sim.time < relax_time:
        sim.run(until=sim.time + 0.1)
        if _kinetic_ratio(sim) < 1e-3:
            break
    return sim


def time_pile(shape, n, sizes, kn=1e5, angle=0.0):
    """Relax a dense pile (:func:`relaxed_pile`, up to ``sizes.relax_time``), then time
    ``sizes.repeats`` blocks of ``sizes.timed_steps`` steps: ns per particle-step (median,
    min, max), contacts per grain, KE ratio, relaxation time [time]."""
    sim = relaxed_pile(shape, n, sizes.relax_time, kn=kn, angle=angle)
    settle = sim.time
    blocks = []
    for _ in range(sizes.repeats):
        mark = _mark(sim)
        sim.run(steps=sizes.timed_steps)
        blocks.append(1e9 * _rate(sim, mark))
    return {"ns_per_particle_step": float(np.median(blocks)), "ns_min": min(blocks),
            "ns_max": max(blocks), "contacts_per_grain": 2.0 * sim.contact_count() / n,
            "kinetic_ratio": _kinetic_ratio(sim), "relax_time": settle, "dt": sim.dt,
            "grains": n, "vertices": shape.n_vertices, "threads": sim.threads_in_use()}


def cow_and_square():
    """The pair the cow / square target is measured on: (name, shape, angle on the lattice) of
    the square rounded by 0.1 of its size and the library cow (56 vertices, r = 0.05)."""
    return (("square", regular_polygon(4, 1.0, 0.1), math.pi / 4),
            ("cow", load("cow", radius=0.05), 0.0))


def measure_scaling(sizes, tick=lambda label: None):
    """Section 5: settled disks at each N; cows (56 vertices) against rounded squares at the
    same N. Targets: flat within 25 % over N, cow/square ≤ 2."""
    disks = []
    for n in sizes.scaling_n:
        disks.append({"n": n, **time_pile(disk(0.5), n, sizes)})
        tick(f"scaling disks {n}")
    shapes = {}
    for name, shape, angle in cow_and_square():
        shapes[name] = {"n": sizes.shape_n, **time_pile(shape, sizes.shape_n, sizes,
                                                        angle=angle)}
        tick(f"scaling {name}")
    costs = [d["ns_per_particle_step"] for d in disks]
    spread = max(costs) / min(costs)
    ratio = shapes["cow"]["ns_per_particle_step"] / shapes["square"]["ns_per_particle_step"]
    return {"kn": 1e5, "rows_deep": 16, "disks": disks,
            "shapes": shapes, "spread": spread, "flat": spread <= 1.25,
            "cow_over_square": ratio, "cow_target_met": ratio <= 2.0}


def _figure_scaling(r, stage):
    from ..viz.figure import save_figure

    plt = _plt()
    d = r["disks"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.0))
    n = [x["n"] for x in d]
    med = np.array([x["ns_per_particle_step"] for x in d])
    axes[0].errorbar(n, med, yerr=[med - [x["ns_min"] for x in d],
                                   [x["ns_max"] for x in d] - med], fmt="o-", capsize=3,
                     label="settled disks (median, min–max of blocks)")
    lo = min(med)
    axes[0].fill_between([min(n) / 1.5, max(n) * 1.5], lo, 1.25 * lo, color="green", alpha=0.12,
                         label="flat within 25 % (target)")
    _log_x(axes[0], n, "{:,}")
    axes[0].set_ylim(0, 1.15 * max(max(x["ns_max"] for x in d), 1.25 * lo))
    axes[0].set_xlabel("grains N [-]")
    axes[0].set_ylabel("kernel time per particle-step [ns]")
    axes[0].set_title(f"16 rows deep, k_n = {r['kn']:g}, threads tuned per call", fontsize=9)
    axes[0].legend(fontsize=8)
    s = r["shapes"]
    names = list(s)
    axes[1].bar(names, [s[k]["ns_per_particle_step"] for k in names],
                yerr=[[s[k]["ns_per_particle_step"] - s[k]["ns_min"] for k in names],
                      [s[k]["ns_max"] - s[k]["ns_per_particle_step"] for k in names]],
                capsize=4, color=["#888888", "#8c564b"])
    axes[1].axhline(2 * s["square"]["ns_per_particle_step"], color="red", ls=":",
                    label="2 × square (target for the cow)")
    axes[1].set_ylabel("kernel time per particle-step [ns]")
    axes[1].set_title(f"settled piles of {s['square']['n']}: cow / square = "
                      f"{r['cow_over_square']:.2f}", fontsize=9)
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save_figure(fig, stage / "bench_scaling.png")
    rows = [{"kind": "disk", **x} for x in d] + [{"kind": k, **v} for k, v in s.items()]
    fields = ["kind", "n", "vertices", "ns_per_particle_step", "ns_min", "ns_max",
              "contacts_per_grain", "kinetic_ratio", "relax_time", "dt"]
    write_csv_atomic(stage / "bench_scaling.csv", [{k: x.get(k) for k in fields} for x in rows],
                     fields)


def _md_scaling(r):
    def line(kind, x):
        return [kind, f"{x['n']:,}", x["vertices"],
                f"{x['ns_per_particle_step']:.3g} ({x['ns_min']:.3g}–{x['ns_max']:.3g})",
                f"{1e9 / x['ns_per_particle_step']:.3g}", f"{x['contacts_per_grain']:.2f}",
                f"{x['kinetic_ratio']:.1e}", f"{x['relax_time']:.2g}", x.get("threads", "—")]

    rows = [line("disk", x) for x in r["disks"]] + [line(k, x) for k, x in r["shapes"].items()]
    n = [x["n"] for x in r["disks"]]
    text = [f"Over N = {min(n):,}–{max(n):,} the cost per particle-step of settled disks "
            f"varies by {r['spread']:.2f}× (max/min): "
            + ("**flat within 25 %** (target met)." if r["flat"] else
               "**not flat within 25 %** (target missed)."),
            f"A settled cow ({r['shapes']['cow'].get('vertices', '?')} vertices) costs "
            f"{r['cow_over_square']:.2f}× a rounded square at "
            f"N = {r['shapes']['square']['n']}: "
            + ("**within the target of 2×**." if r["cow_target_met"] else
               "**above the target of 2×**."),
            ("Timings scatter by the min–max shown (section 8 names the machine); compare "
            "figures of one run only.")]
    return "\n\n".join([
        ("Piles built dense (disks on a triangular lattice of the largest diameter, squares "
        "and cows on the lattice of their bounding boxes, sizes 0.9–1.1 d, 16 rows deep in a "
        f"box as wide as N needs, k_n = {r['kn']:g}, e = 0.5, μ = 0.5), relaxed until the "
        "kinetic energy per grain is below 1e-3 m g d (or the relaxation time shown ran out), "
        "then timed in blocks; KE is the ratio at the end of the timing. numba threads are "
        "tuned call by call (spheropoly.thread_tuner, the default); the count in use at the end "
        "is shown."),
        _table(["grains", "N", "vertices", "ns/particle-step (min–max)", "particle-steps/s",
                "contacts/grain", "KE / (m g d)", "relaxed [time]", "threads"], rows),
        _fig("bench_scaling.png", "cost per particle-step against N, and cow against square"),
        " ".join(text)])
