"""Pictures of clogging campaigns: the clogged arch of each run, discharge with its clogs.

* :func:`save_clog_snapshots` — one panel per run (rows: shapes, columns: outlets), zoomed on
  the outlet at the first permanent clog: the grains of the arch region (those a local restart
  lifts) in the shape's colour, the others grey, the walls and the outlet corners;
* :func:`save_campaign_discharge` — one panel per outlet: grains out N(t) against discharge
  time for each shape, a tick at each permanent clog (the flat steps are the clogs, ended by
  the local restart).

Lengths in grain diameters, times in the scene's unit.
"""


import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figure import save_figure  # noqa: E402
from .silo_plots import COLORS, draw_grains  # noqa: E402

__all__ = ["save_clog_snapshots", "save_campaign_discharge"]


def save_clog_snapshots(panels, path):
    """``panels``: dicts with shape, outlet, color, title and a snapshot (geometry, shapes,
    positions, angles, active, arch = the arch region's grain ids); None for a run without
    a clog. Writes one figure, rows = shapes, columns = outlets."""
    shapes = list(dict.fromkeys(p["shape"] for p in panels))
    outlets = sorted({p["outlet"] for p in panels})
    fig, axes = plt.subplots(len(shapes), len(outlets), squeeze=False,
                             figsize=(3.3 * len(outlets), 2.9 * len(shapes)))
    for p in panels:
        ax = axes[shapes.index(p["shape"])][outlets.index(p["outlet"])]
        snap = p["snapshot"]
        if snap is None:
            ax.text(0.5, 0.5, "no permanent clog", ha="center", va="center",
                    transform=ax.transAxes)
            ax.set_axis_off()
            continue
        g = snap["geometry"]
        lo, hi = g.outlet_corners
        x0, x1 = lo - 4.0, hi + 4.0
        walls, _ = g.segments()
        for (a0, b0), (a1, b1) in walls:
            ax.plot([a0, a1], [b0, b1], color="black", lw=2.0, solid_capstyle="round")
        ax.plot([lo, hi], [0, 0], "o", color="black", ms=3)
        pos = snap["positions"]
        active = snap["active"].astype(bool)
        near = active & (pos[:, 0] > x0 - 2) & (pos[:, 0] < x1 + 2) & (pos[:, 1] < 9)
        arch = np.zeros(len(pos), bool)
        arch[snap["arch"]] = True
        draw_grains(ax, snap["shapes"], pos, snap["angles"], np.flatnonzero(near & ~arch),
                    color="#c8c8c8")
        draw_grains(ax, snap["shapes"], pos, snap["angles"], np.flatnonzero(near & arch),
                    color=p["color"])
        ax.set_xlim(x0, x1)
        ax.set_ylim(-1.5, 6.5)
        ax.set_aspect("equal")
        ax.set_title(p["title"], fontsize=8.5)
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("x [grain diameters]", fontsize=8)
    for row in axes:
        row[0].set_ylabel("y [grain diameters]", fontsize=8)
    fig.suptitle("First permanent clog of each campaign (coloured: the arch region, lifted by "
                 "the local restart)", fontsize=9.5)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def save_campaign_discharge(curves, path):
    """``curves``: dicts with shape, outlet, color, exit times [time], clog times (the last
    exit before each permanent clog) [time] and the end of the campaign [time]. One panel per
    outlet, N(t) per shape."""
    outlets = sorted({c["outlet"] for c in curves})
    fig, axes = plt.subplots(1, len(outlets), squeeze=False, figsize=(4.6 * len(outlets), 3.8))
    for c in curves:
        ax = axes[0][outlets.index(c["outlet"])]
        t = np.sort(np.asarray(c["times"], float))
        n = np.arange(1, len(t) + 1)
        ax.step(np.concatenate([[0.0], t, [max(c["end"], t[-1] if len(t) else 0.0)]]),
                np.concatenate([[0], n, [len(t)]]), where="post",
                color=c["color"], lw=1.4,
                label=f"{c['shape']}: {len(c['clogs'])} clogs, {len(t)} grains out")
        clog_t = np.asarray(c["clogs"], float)
        ax.plot(clog_t, np.searchsorted(t, clog_t, side="right"), "|", color=c["color"],
                ms=9, mew=1.5)
    for ax, d in zip(axes[0], outlets):
        ax.set_title(f"outlet D = {d:g} (ticks: permanent clogs)", fontsize=9)
        ax.set_xlabel("discharge time [time]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper left")
    axes[0][0].set_ylabel("grains out, N(t)")
    fig.tight_layout()
    save_figure(fig, path)
    return path


def shape_color(k):
    """The colour of the k-th shape of a comparison (the same in every picture)."""
    return COLORS[k % len(COLORS)]
