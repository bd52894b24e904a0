"""Silo pictures: snapshots with grains drawn as their true swept shapes, discharge curves."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from .figure import save_figure  # noqa: E402

__all__ = ["draw_silo", "draw_grains", "save_snapshots", "save_discharge_curves"]

COLORS = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860"]


def _outline(shape, cache):
    key = id(shape)
    if key not in cache:
        cache[key] = np.asarray(shape.geometry(quad_segs=8).exterior.coords)
    return cache[key]


def draw_silo(ax, snapshot, title=None, color="#4c72b0", top=None):
    """Draw the walls and every active grain (true swept outline, rotated and placed)."""
    g = snapshot["geometry"]
    walls, _ = g.segments()
    for (x0, y0), (x1, y1) in walls:
        ax.plot([x0, x1], [y0, y1], color="black", lw=2.0, solid_capstyle="round")
    draw_grains(ax, snapshot["shapes"], snapshot["positions"], snapshot["angles"],
                np.flatnonzero(snapshot["active"]), color)
    ax.set_xlim(-1, g.width + 1)
    if top is None:
        top = _pile_top(snapshot)
    ax.set_ylim(-6, top)
    ax.set_aspect("equal")
    ax.set_xlabel("x [grain diameters]")
    ax.set_ylabel("y [grain diameters]")
    if title:
        ax.set_title(title, fontsize=10)


def draw_grains(ax, shapes, positions, angles, ids, color):
    """Draw grains ``ids`` as their true swept outlines, rotated and placed."""
    cache = {}
    polys = []
    for k in ids:
        c, s = np.cos(angles[k]), np.sin(angles[k])
        polys.append(_outline(shapes[k], cache) @ np.array([[c, s], [-s, c]]) + positions[k])
    ax.add_collection(PolyCollection(polys, facecolors=color, edgecolors="#1a1a1a",
                                     linewidths=0.3, alpha=0.9))


def _pile_top(snapshot):
    y = snapshot["positions"][snapshot["active"] > 0, 1]
    return max(float(np.max(y, initial=0.0)) + 2.0, 0.5 * snapshot["geometry"].height)


def save_snapshots(results, path):
    """Side-by-side snapshots of several silos (one result dict each, see
    spheropoly.studies.scene_run), on the same scale."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 6.5), squeeze=False)
    top = max(_pile_top(r["snapshot"]) for r in results)
    for k, (ax, r) in enumerate(zip(axes[0], results)):
        snap = r["snapshot"]
        s = r["summary"]
        draw_silo(ax, snap, title=f"{s['label']}, t = {snap['time']:.2f} after opening\n"
                  f"(whole run: {s['exits']} exits, {s['ended_by']})",
                  color=COLORS[k % len(COLORS)], top=top)
    fig.tight_layout()
    return save_figure(fig, path, dpi=150)


def save_discharge_curves(results, path):
    """Discharge curves N(t) of several runs in one plot, with their steady flow rates."""
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for k, r in enumerate(results):
        t = np.sort(r["times"])
        s = r["summary"]
        q = s["flow_rate"]
        color = COLORS[k % len(COLORS)]
        label = s["label"]
        if np.isfinite(q["rate"]):
            label += f"  Q = {q['rate']:.3g} ± {q['error']:.2g} grains/time"
        else:
            label += f"  ({len(t)} exits: no steady regime)"
        ax.step(np.concatenate([[0], t]), np.arange(len(t) + 1), where="post", color=color,
                lw=1.8, label=label)
        if np.isfinite(q["rate"]):
            t0, t1 = q["window"]
            n0 = np.searchsorted(t, t0) + 1
            ax.plot([t0, t1], [n0, n0 + q["rate"] * (t1 - t0)], color=color, ls="--", lw=1)
        for c in s["clogs"]:
            if c["permanent"]:
                ax.axvline(c["start"], color=color, ls=":", lw=1)
    ax.set_xlabel("time since the gate opened [time]")
    ax.set_ylabel("grains out, N(t)")
    ax.set_title("Silo discharge (dashed: steady flow-rate fit; dotted: permanent clog)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, path, dpi=150)
