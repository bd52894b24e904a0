"""Shape preview: target outline, core polygon and swept shape, with the numbers in the figure."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["draw_shape", "shape_summary_lines", "save_shape_preview"]


def shape_summary_lines(shape, density=1.0):
    """Human-readable lines: geometry, mass properties and (if any) fidelity."""
    lines = [
        f"core vertices: {shape.n_vertices}   sweep radius r = {shape.radius:.4g}",
        f"area A = {shape.area:.6g}   equivalent diameter = {shape.equivalent_diameter:.4g}",
        f"centroid (input frame) = ({shape.offset[0]:.4g}, {shape.offset[1]:.4g})",
        f"second moment J = {shape.second_moment:.6g}   (I = ρJ, ρ = {density:g}: "
        f"{shape.moment_of_inertia(density):.4g})",
        f"bounding radius = {shape.bounding_radius:.4g}",
    ]
    if shape.fidelity is not None:
        lines += shape.fidelity.lines()
    return lines


def draw_shape(ax, shape, *, numbers=True):
    """Draw one shape in body frame on a matplotlib Axes."""
    swept = shape.geometry(quad_segs=32)
    if shape.target is not None:
        x, y = shape.target.exterior.xy
        ax.plot(x, y, color="black", lw=1.2, ls="--", label="target outline")
    x, y = swept.exterior.xy
    ax.fill(x, y, color="#7fb3d5", alpha=0.6, lw=0, label="swept shape (core ⊕ disk r)")
    ax.plot(x, y, color="#1f4e79", lw=1.0)
    for hole in swept.interiors:
        hx, hy = hole.xy
        ax.fill(hx, hy, color="white")
    v = shape.vertices
    ring = np.vstack([v, v[:1]]) if len(v) >= 3 else v
    ax.plot(ring[:, 0], ring[:, 1], color="#c0392b", lw=1.0, marker="o", ms=2.5,
            label=f"core polygon ({len(v)} vertices)")
    ax.plot([0], [0], marker="+", color="black", ms=12, mew=2, ls="none", label="centroid")
    circle = plt.Circle((0, 0), shape.bounding_radius, fill=False, color="0.6", ls=":", lw=0.8)
    ax.add_patch(circle)
    ax.set_aspect("equal")
    pad = 1.08 * shape.bounding_radius
    ax.set_xlim(-pad, pad)
    ax.set_ylim(-pad, pad)
    ax.set_xlabel("x [length]")
    ax.set_ylabel("y [length]")
    ax.set_title(shape.name)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    if numbers:
        ax.text(0.99, 0.01, "\n".join(shape_summary_lines(shape)), transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, family="monospace",
                bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))


def save_shape_preview(shape, out_path, dpi=150):
    """Write the preview of ``shape`` to ``out_path`` (PNG, PDF or SVG by suffix)."""
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    draw_shape(ax, shape)
    fig.tight_layout()
    fig.savefig(out_path, dpi=dpi)
    plt.close(fig)
    return out_path
