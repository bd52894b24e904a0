"""Draw docs/img/contact-cases.png: the cases of the counting rule (docs/contact-model.md).

    python docs/figures/contact_cases.py

Each panel shows two cores (thick), their swept outlines (thin), the vertex P of the moving
body and what the rule counts there: interior vertex–edge contacts (green) and vertex pairs
with their weight [m₀ = 0] + m₀ − m (orange; m = edges at P or W that face the other vertex).
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import shapely  # noqa: E402

R = 0.12


def _body(ax, core, colour):
    core = np.asarray(core, float)
    poly = shapely.Polygon(core) if len(core) >= 3 else shapely.LineString(core)
    swept = poly.buffer(R, quad_segs=24)
    x, y = swept.exterior.xy
    ax.fill(x, y, color=colour, alpha=0.18, lw=0)
    ax.plot(x, y, color=colour, lw=0.8)
    closed = np.vstack([core, core[:1]]) if len(core) >= 3 else core
    ax.plot(closed[:, 0], closed[:, 1], color=colour, lw=2.2)


def _foot(p, body, q):
    """The closest point of ``body``'s core boundary to P, on the edge nearest to the hint q."""
    core = np.asarray(body, float)
    edges = list(zip(core, np.roll(core, -1, axis=0)))
    hint = shapely.Point(q)
    a, b = min(edges, key=lambda e: shapely.LineString(e).distance(hint))
    line = shapely.LineString([a, b])
    foot = line.interpolate(line.project(shapely.Point(p)))
    return foot.x, foot.y


def _term(ax, p, q, colour, label):
    ax.plot([p[0], q[0]], [p[1], q[1]], color=colour, lw=2.0, ls="--")
    ax.annotate(label, xy=((p[0] + q[0]) / 2, (p[1] + q[1]) / 2), xytext=(6, 6),
                textcoords="offset points", color=colour, fontsize=8)


CASES = [
    ("tip to tip (m = 0)\none vertex pair, weight 1:\nlike two disks",
     [(-1.2, -0.5), (0.0, 0.0), (-1.2, 0.5)], [(1.23, -0.5), (0.23, 0.0), (1.23, 0.5)][::-1],
     [], [((0.0, 0.0), (0.23, 0.0), "P–W  ×1")]),
    ("vertex in an edge's slab\nnear a corner (m = 1):\nthe edge contact only",
     [(-0.4, 0.2), (0.3, 0.2), (0.0, 0.9)], [(-1.0, -0.7), (0.6, -0.7), (0.6, 0.0), (-1.0, 0.0)],
     [((-0.4, 0.2), (-0.4, 0.0), "P–E  ×1"), ((0.3, 0.2), (0.3, 0.0), "×1")], []),
    ("crossing corners (m = 2):\nboth edge contacts,\nshared overlap out once",
     [(-1.0, 0.1), (0.1, 0.05), (-1.0, 0.8)], [(-0.05, -0.02), (1.1, 0.05), (1.1, -0.7)],
     [((0.1, 0.05), (0.1, -0.013), "×1"), ((-0.05, -0.02), (-0.05, 0.07), "×1")],
     [((0.1, 0.05), (-0.05, -0.02), "P–W  ×(−1)")]),
    ("vertex in a notch:\ntwo edge contacts",
     [(-0.25, 0.55), (0.0, 0.12), (0.25, 0.55)],
     [(-1.0, -0.8), (1.0, -0.8), (1.0, 0.6), (0.0, -0.1), (-1.0, 0.6)],
     [((0.0, 0.12), (-0.17, -0.0), "×1"), ((0.0, 0.12), (0.17, 0.0), "×1")], []),
    ("vertex sliding past a\nreflex vertex W (slight notch):\n2 edges − 1 vertex pair",
     [(-0.3, 0.55), (0.05, 0.16), (0.4, 0.55)],
     [(-1.0, -0.6), (1.0, -0.6), (1.0, 0.15), (0.0, 0.0), (-1.0, 0.15)],
     [((0.05, 0.16), (0.04, 0.006), "×1"), ((0.05, 0.16), (0.07, 0.01), "×1")],
     [((0.05, 0.16), (0.0, 0.0), "P–W ×(−1)")]),
    ("flat on flat, sliding:\na contact at each end\nof the overlap",
     [(-0.2, 0.2), (1.0, 0.2), (1.0, 0.9), (-0.2, 0.9)],
     [(-1.0, -0.6), (0.6, -0.6), (0.6, -0.01), (-1.0, -0.01)],
     [((-0.2, 0.2), (-0.2, -0.01), "×1"), ((0.6, -0.01), (0.6, 0.2), "×1")], []),
]


def main(out=Path(__file__).resolve().parents[1] / "img" / "contact-cases.png"):
    fig, axes = plt.subplots(2, 3, figsize=(11, 7.2))
    zoom = [1.3, 1.3, 0.45, 0.6, 0.45, 1.3]  # half-width of each panel [length]
    for ax, half, (title, moving, fixed, interior, pairs) in zip(axes.flat, zoom, CASES):
        _body(ax, fixed, "tab:blue")
        _body(ax, moving, "tab:red")
        for p, q, label in interior:  # q: a point near the edge; the foot is computed
            moving_has_p = min(np.hypot(*(np.asarray(moving) - p).T)) < 1e-9
            _term(ax, p, _foot(p, fixed if moving_has_p else moving, q), "tab:green", label)
        for p, q, label in pairs:
            _term(ax, p, q, "tab:orange", label)
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        centre = np.mean([p for p, _, _ in interior + pairs], axis=0)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - 0.8 * half, centre[1] + 0.8 * half)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Counting rule: interior vertex–edge contacts (green) and vertex pairs with "
                 "their weight (orange); red grain moving, blue fixed", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return out


if __name__ == "__main__":
    print(main())
