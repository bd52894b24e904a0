"""Movies of a run: every grain as its true swept shape, the walls and the outlet, a time stamp,
a scale bar, optionally the force chains.

``render(trajectory, out)`` writes ``out``: an ``.mp4`` (H.264 through the ffmpeg that
imageio-ffmpeg bundles), a ``.gif`` (pillow), or a folder of PNG frames (a path ending in
``/`` or an existing folder). Colours (``color_by``):

* ``shape`` — one colour per grain label (disk, cow, …);
* ``speed`` — |v| [length/time], viridis, colour bar;
* ``rotation`` — the spin ω [rad/time], a diverging map centred on 0;
* ``force`` — the sum of the magnitudes of the contact forces on the grain [force], magma.

``chains=True`` draws the force chains: a line between the centres of every pair of grains in
contact, its width proportional to the pair's force (4 px at the frame's 95th percentile).

Frames are drawn by matplotlib's Agg canvas and handed to the writer one at a time, so memory
stays flat; a progress bar counts frames. The file appears only when it is complete (written
under a temporary name, then renamed).
"""

import math
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402

from ..errors import ConfigError  # noqa: E402
from .silo_plots import COLORS  # noqa: E402

__all__ = ["render", "COLOR_BY", "MOVIE_SUFFIXES"]

COLOR_BY = ("shape", "speed", "rotation", "force")
MOVIE_SUFFIXES = (".mp4", ".gif")


def _outlines(shapes):
    """Outline points of each distinct shape object, in its body frame."""
    cache = {}
    for s in shapes:
        if id(s) not in cache:
            cache[id(s)] = np.asarray(s.geometry(quad_segs=6).exterior.coords)
    return cache


def _polygons(shapes, outlines, pos, ang, ids):
    """Placed outlines of grains ``ids``."""
    polys = []
    for k in ids:
        c, s = math.cos(ang[k]), math.sin(ang[k])
        polys.append(outlines[id(shapes[k])] @ np.array([[c, s], [-s, c]]) + pos[k])
    return polys


def _view(traj, first):
    """Axes limits: the walls, and below the outlet room for falling grains [length]."""
    w = traj.walls
    pts = np.vstack([w[:, 0:2], w[:, 2:4]]) if len(w) else first["positions"]
    d = float(traj.attrs.get("grain_diameter", 1.0))
    x0, x1 = pts[:, 0].min() - d, pts[:, 0].max() + d
    y0 = pts[:, 1].min() - 4 * d
    top = first["positions"][first["active"], 1]
    y1 = min(pts[:, 1].max(), (top.max() if len(top) else pts[:, 1].max()) + 3 * d) + d
    return x0, x1, y0, y1


def _scale_length(span):
    """A round length near a fifth of the view width."""
    raw = span / 5
    base = 10 ** math.floor(math.log10(raw))
    return min((m * base for m in (1, 2, 5, 10)), key=lambda v: abs(v - raw))


def _values(color_by, frame, n):
    if color_by == "speed":
        return np.hypot(*frame["velocities"].T)
    if color_by == "rotation":
        return frame["omegas"]
    if color_by == "force":
        f = np.zeros(n)
        mag = np.hypot(*frame["contact_force"].T)
        pair = frame["contact_pair"]
        np.add.at(f, pair[:, 0], mag)
        grains = ~frame["contact_wall"]
        np.add.at(f, pair[grains, 1], mag[grains])
        return f
    return None


def _check_out(out, overwrite):
    out = Path(out)
    folder = str(out).endswith(os.sep) or out.is_dir() or out.suffix == ""
    if not folder and out.suffix.lower() not in MOVIE_SUFFIXES:
        raise ConfigError(f"--out {out}: unknown movie format {out.suffix!r}; use .mp4, .gif or "
                          "a folder (frames/) for PNG frames")
    if not out.parent.exists():
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist; create it first")
    if out.exists() and not overwrite and (not folder or any(out.iterdir())):
        raise ConfigError(f"--out {out}: exists; nothing was written — pick another name or "
                          "pass --overwrite")
    return out, folder


def render(traj, out, *, color_by="shape", chains=False, every=1, fps=20, width_px=720,
           overwrite=False, progress=True):
    """Render the frames ``0, every, 2·every, …`` of ``traj`` (a
    :class:`~spheropoly.io.trajectory.Trajectory`) to ``out``; returns (path, frames)."""
    if color_by not in COLOR_BY:
        raise ConfigError(f"--color-by {color_by}: unknown; use one of " + ", ".join(COLOR_BY))
    if not (isinstance(every, int) and every >= 1):
        raise ConfigError(f"--every {every}: give a whole number ≥ 1")
    if not (fps > 0 and math.isfinite(fps)):
        raise ConfigError(f"--fps {fps}: give a frame rate > 0")
    out, folder = _check_out(out, overwrite)
    if len(traj) == 0:
        raise ConfigError(f"{traj.path}: holds no complete frame; nothing to render")
    picks = list(range(0, len(traj), every))
    first = traj.frame(0)
    x0, x1, y0, y1 = _view(traj, first)
    # an even number of pixels each way (H.264 wants it), about width_px wide
    dpi = 100
    w_in = width_px / dpi
    h_in = w_in * (y1 - y0) / (x1 - x0)
    w_in, h_in = 2 * round(w_in * dpi / 2) / dpi, 2 * round(h_in * dpi / 2) / dpi
    fig = plt.figure(figsize=(w_in, h_in), dpi=dpi)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_axis_off()
    shapes, labels = traj.shapes, np.array(traj.labels)
    outlines = _outlines(shapes)
    kinds = list(dict.fromkeys(labels))
    shape_colours = np.array([COLORS[kinds.index(lab) % len(COLORS)] for lab in labels])
    grains = PolyCollection([], edgecolors="#1a1a1a", linewidths=0.3)
    ax.add_collection(grains)
    walls = LineCollection([], colors="black", linewidths=2.5, capstyle="round")
    ax.add_collection(walls)
    lines = LineCollection([], colors="#c0392b", alpha=0.8)
    ax.add_collection(lines)
    cmap = {"speed": "viridis", "rotation": "coolwarm", "force": "magma"}.get(color_by)
    if cmap:
        grains.set_cmap(cmap)
        values = [_values(color_by, traj.frame(k), len(shapes)) for k in
                  picks[:: max(1, len(picks) // 20)]]
        top = max(float(np.percentile(np.abs(v), 99)) for v in values) or 1.0
        grains.set_clim(-top if color_by == "rotation" else 0.0, top)
        units = {"speed": "|v| [length/time]", "rotation": "ω [rad/time]",
                 "force": "Σ|F| on the grain [force]"}[color_by]
        cax = fig.add_axes([0.80, 0.08, 0.025, 0.35])
        fig.colorbar(grains, cax=cax).set_label(units, fontsize=8)
        cax.tick_params(labelsize=7)
    else:
        for k, lab in enumerate(kinds):
            ax.plot([], [], "s", color=COLORS[k % len(COLORS)], label=lab)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    stamp = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=10,
                    family="monospace", bbox={"facecolor": "white", "edgecolor": "none",
                                              "alpha": 0.8})
    bar = _scale_length(x1 - x0)
    bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.04 * (y1 - y0)
    ax.plot([bx, bx + bar], [by, by], color="black", lw=3)
    ax.text(bx + bar / 2, by + 0.015 * (y1 - y0), f"{bar:g} length units", ha="center",
            va="bottom", fontsize=8)
    t_open = float(traj.attrs.get("t_open", 0.0))

    def draw(k):
        f = traj.frame(k)
        ids = np.flatnonzero(f["active"])
        grains.set_verts(_polygons(shapes, outlines, f["positions"], f["angles"], ids))
        if cmap:
            grains.set_array(_values(color_by, f, len(shapes))[ids])
        else:
            grains.set_facecolor(shape_colours[ids])
        on = traj.walls[f["wall_on"]] if len(traj.walls) else np.zeros((0, 5))
        walls.set_segments([[(w[0], w[1]), (w[2], w[3])] for w in on])
        if chains:
            keep = ~f["contact_wall"]
            pair = f["contact_pair"][keep]
            mag = np.hypot(*f["contact_force"][keep].T)
            p = f["positions"]
            lines.set_segments([[p[i], p[j]] for i, j in pair])
            scale = float(np.percentile(mag, 95)) if len(mag) else 1.0
            lines.set_linewidths(np.clip(4.0 * mag / (scale or 1.0), 0.3, 6.0))
        stamp.set_text(f"t = {f['time'] - t_open:.3f} time units")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    bar_ = None
    if progress:
        from tqdm import tqdm

        bar_ = tqdm(total=len(picks), desc=f"render {out.name}", unit="frame",
                    dynamic_ncols=True)
    tmp_dir = tempfile.mkdtemp(prefix=".render-", dir=out.parent)
    try:
        if folder:
            for n, k in enumerate(picks):
                plt.imsave(os.path.join(tmp_dir, f"frame{n:05d}.png"), draw(k))
                if bar_:
                    bar_.update(1)
            if out.exists():
                shutil.rmtree(out)
            os.replace(tmp_dir, out)
        else:
            import imageio.v2 as imageio

            tmp = os.path.join(tmp_dir, "movie" + out.suffix.lower())
            options = ({"fps": fps, "codec": "libx264", "quality": 7, "macro_block_size": 2,
                        "pixelformat": "yuv420p"} if out.suffix.lower() == ".mp4"
                       else {"duration": 1000.0 / fps, "loop": 0})
            with imageio.get_writer(tmp, **options) as writer:
                for k in picks:
                    writer.append_data(draw(k))
                    if bar_:
                        bar_.update(1)
            os.replace(tmp, out)
    finally:
        if bar_:
            bar_.close()
        plt.close(fig)
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return out, len(picks)
