"""ParaView files of a trajectory: the grains' true outlines, the contact network, the walls.

``spheropoly export DIR --format vtk --out FOLDER`` writes, through meshio (VTK XML,
``.vtu``):

* ``grains_NNNNN.vtu`` per frame: every active grain as one polygon, its swept outline
  core ⊕ disk(r) with the arcs cut into chords whose sagitta is at most ``tolerance``
  [length] (default 1 % of the smallest sweep radius), so a polygon's area falls short of the
  grain's by at most perimeter × tolerance. Cell fields: ``grain`` (index in the run),
  ``shape`` (index into the run's shapes), ``velocity`` [length/time], ``omega``
  [rad/time], ``force`` (the sum of the contact forces on the grain [force]) and ``speed``.
* ``contacts_NNNNN.vtu`` per frame: the contact network as lines — grain centre to grain
  centre, or grain centre to the nearest point of the wall — with ``force`` (on the first
  grain [force]), ``magnitude`` and ``wall`` (1 for a grain–wall contact).
* ``walls.vtu``: the walls as lines with ``wall`` (index) and ``radius``.
* with ``stress=spacing`` [length]: ``fields_NNNNN.vtu`` per frame, the coarse-grained density,
  momentum and stress (spheropoly.analysis.stress, Gaussian kernel of width ``spacing``) on a
  grid of that spacing over the walls' box, as quads with point fields ``density``,
  ``momentum``, ``stress`` (σxx, σyy, σxy, the full tensor in ``stress_tensor``) and
  ``pressure`` = (σxx + σyy)/2, compression positive as in the stress module (ParaView:
  part 3).
* ``run.pvd``: the time series (ParaView: File → Open → run.pvd), parts 0 grains,
  1 contacts, 2 walls, each frame at its simulation time.

Coordinates are the run's (z = 0); units the grains' own.
"""

import math
import os
import shutil
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import shapely

from ..errors import ConfigError
from ..io.export import check_out

__all__ = ["export_vtk", "outline", "DEFAULT_TOLERANCE_FRACTION"]

#: Default chord tolerance as a fraction of the smallest sweep radius of the run.
DEFAULT_TOLERANCE_FRACTION = 0.01


def outline(shape, tolerance):
    """The swept outline of ``shape`` in its own frame, counter-clockwise, without the closing
    point: ``(K, 2)`` [length]. Arcs of radius r are cut into chords of sagitta ≤
    ``tolerance``: quarter circles in ⌈(π/2) / (2 arccos(1 − tol/r))⌉ segments."""
    r = float(shape.radius)
    quad = 1
    if r > 0:
        half = math.acos(max(-1.0, 1.0 - min(tolerance, r) / r))
        quad = max(1, math.ceil((math.pi / 2) / (2 * half)))
    poly = shape.geometry(quad_segs=quad)
    ring = shapely.geometry.polygon.orient(poly, sign=1.0).exterior
    return np.asarray(ring.coords)[:-1]


def _grain_forces(frame, n):
    force = np.zeros((n, 2))
    pair, wall, f = frame["contact_pair"], frame["contact_wall"], frame["contact_force"]
    if len(pair):
        np.add.at(force, pair[:, 0], f)
        grains = ~wall
        np.add.at(force, pair[grains, 1], -f[grains])  # the reaction on the other grain
    return force


def _grains_mesh(frame, templates, shape_of, meshio):
    pos, ang, active = frame["positions"], frame["angles"], frame["active"]
    n = len(ang)
    force = _grain_forces(frame, n)
    points, blocks = [], []
    fields = {"grain": [], "shape": [], "velocity": [], "omega": [], "force": [], "speed": []}
    start = 0
    for s, tpl in enumerate(templates):
        ids = np.flatnonzero(active & (shape_of == s))
        if len(ids) == 0:
            continue
        c, si = np.cos(ang[ids]), np.sin(ang[ids])
        x = pos[ids, 0, None] + c[:, None] * tpl[None, :, 0] - si[:, None] * tpl[None, :, 1]
        y = pos[ids, 1, None] + si[:, None] * tpl[None, :, 0] + c[:, None] * tpl[None, :, 1]
        k = len(tpl)
        points.append(np.column_stack([x.reshape(-1), y.reshape(-1), np.zeros(x.size)]))
        blocks.append(meshio.CellBlock("polygon", start + np.arange(len(ids) * k).reshape(-1, k)))
        start += len(ids) * k
        vel = frame["velocities"][ids]
        fields["grain"].append(ids.astype(np.int64))
        fields["shape"].append(np.full(len(ids), s, np.int64))
        fields["velocity"].append(np.column_stack([vel, np.zeros(len(ids))]))
        fields["omega"].append(frame["omegas"][ids])
        fields["force"].append(np.column_stack([force[ids], np.zeros(len(ids))]))
        fields["speed"].append(np.hypot(vel[:, 0], vel[:, 1]))
    pts = np.concatenate(points) if points else np.zeros((0, 3))
    return meshio.Mesh(pts, blocks, cell_data=fields if blocks else {})


def _nearest_on_walls(walls, j, p):
    a, b = walls[j, :2], walls[j, 2:4]
    e = b - a
    t = np.clip(((p - a) * e).sum(axis=1) / np.maximum((e * e).sum(axis=1), 1e-300), 0.0, 1.0)
    return a + t[:, None] * e


def _contacts_mesh(frame, walls, meshio):
    pair, wall, f = frame["contact_pair"], frame["contact_wall"], frame["contact_force"]
    pos = frame["positions"]
    m = len(pair)
    if m == 0:
        return meshio.Mesh(np.zeros((0, 3)), [])
    start = pos[pair[:, 0]]
    end = np.empty_like(start)
    grains = ~wall
    end[grains] = pos[pair[grains, 1]]
    if wall.any():
        end[wall] = _nearest_on_walls(walls, pair[wall, 1], start[wall])
    pts = np.zeros((2 * m, 3))
    pts[0::2, :2], pts[1::2, :2] = start, end
    cells = [meshio.CellBlock("line", np.arange(2 * m).reshape(-1, 2))]
    data = {"force": [np.column_stack([f, np.zeros(m)])],
            "magnitude": [np.hypot(f[:, 0], f[:, 1])], "wall": [wall.astype(np.int64)]}
    return meshio.Mesh(pts, cells, cell_data=data)


def _walls_mesh(walls, meshio):
    w = len(walls)
    pts = np.zeros((2 * w, 3))
    pts[0::2, :2], pts[1::2, :2] = walls[:, :2], walls[:, 2:4]
    cells = [meshio.CellBlock("line", np.arange(2 * w).reshape(-1, 2))] if w else []
    data = {"wall": [np.arange(w, dtype=np.int64)], "radius": [walls[:, 4]]} if w else {}
    return meshio.Mesh(pts, cells, cell_data=data)


def _fields_mesh(frame, traj, walls, spacing, meshio):
    from ..analysis.stress import coarse_grained

    lo, hi = walls[:, [0, 2]].min(), walls[:, [0, 2]].max()
    blo, bhi = walls[:, [1, 3]].min(), walls[:, [1, 3]].max()
    xs = np.arange(lo, hi + 0.5 * spacing, spacing)
    ys = np.arange(blo, bhi + 0.5 * spacing, spacing)
    gx, gy = np.meshgrid(xs, ys)
    points = np.column_stack([gx.reshape(-1), gy.reshape(-1)])
    cg = coarse_grained(frame, np.asarray(traj.masses, float), walls, points, spacing)
    nx, ny = len(xs), len(ys)
    k = np.arange(nx * ny).reshape(ny, nx)
    quads = np.column_stack([k[:-1, :-1].reshape(-1), k[:-1, 1:].reshape(-1),
                             k[1:, 1:].reshape(-1), k[1:, :-1].reshape(-1)])
    sig = cg["stress"]
    tensor = np.zeros((len(points), 9))
    tensor[:, [0, 1, 3, 4]] = sig.reshape(-1, 4)
    data = {"density": cg["density"],
            "momentum": np.column_stack([cg["momentum"], np.zeros(len(points))]),
            "stress": np.column_stack([sig[:, 0, 0], sig[:, 1, 1], sig[:, 0, 1]]),
            "stress_tensor": tensor, "pressure": 0.5 * (sig[:, 0, 0] + sig[:, 1, 1])}
    return meshio.Mesh(np.column_stack([points, np.zeros(len(points))]),
                       [meshio.CellBlock("quad", quads)], point_data=data)


def export_vtk(traj, out, *, every=1, tolerance=None, overwrite=False, stress=None):
    """Write ``traj`` (a :class:`~spheropoly.io.trajectory.Trajectory`) as a ParaView folder
    ``out`` (module docstring); returns (path of run.pvd, frames written). The folder is
    written beside and renamed into place: a failed export leaves nothing half-written."""
    try:
        import meshio
    except ImportError:
        raise ConfigError("--format vtk: needs meshio; install it with "
                          "`pip install 'spheropoly[vtk]'` (or `pip install meshio`)") from None
    out = Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder; --format vtk writes a "
                          "folder — pick another name")
    if (out / "trajectory.h5").exists() or (out / "checkpoint.npz").exists():
        raise ConfigError(f"--out {out}: is a run directory; give a new folder for the "
                          f"ParaView files (e.g. {out}/paraview)")
    check_out(out, overwrite, traj)
    radii = [s.radius for s in traj.unique_shapes if s.radius > 0]
    if tolerance is None:
        tolerance = DEFAULT_TOLERANCE_FRACTION * (min(radii) if radii else 1.0)
    if stress is not None and not (stress > 0 and math.isfinite(stress)):
        raise ConfigError(f"--stress {stress}: give the grid spacing of the coarse-grained "
                          "fields, a length > 0 (e.g. 1 grain diameter)")
    if stress is not None and (traj.masses is None or len(traj.walls) == 0):
        raise ConfigError(f"{traj.path}: --stress needs the grains' masses and the walls, "
                          "which this trajectory (an older version) does not hold")
    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ConfigError(f"--tolerance {tolerance}: give a length > 0 (the largest distance "
                          "between an arc and its chords)")
    templates = [outline(s, tolerance) for s in traj.unique_shapes]
    shape_of = np.asarray(traj.grain_shape)
    walls = np.asarray(traj.walls, float).reshape(-1, 5)
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    picks = list(range(0, len(traj), every))
    meshio.write(tmp / "walls.vtu", _walls_mesh(walls, meshio))
    entries = []
    for k in picks:
        frame = traj.frame(k)
        name = f"{k:05d}.vtu"
        meshio.write(tmp / f"grains_{name}", _grains_mesh(frame, templates, shape_of, meshio))
        meshio.write(tmp / f"contacts_{name}", _contacts_mesh(frame, walls, meshio))
        t = repr(float(frame["time"]))
        entries += [f'    <DataSet timestep="{t}" part="0" file={quoteattr("grains_" + name)}/>',
                    f'    <DataSet timestep="{t}" part="1" '
                    f'file={quoteattr("contacts_" + name)}/>',
                    f'    <DataSet timestep="{t}" part="2" file="walls.vtu"/>']
        if stress is not None:
            meshio.write(tmp / f"fields_{name}", _fields_mesh(frame, traj, walls, stress, meshio))
            entries.append(f'    <DataSet timestep="{t}" part="3" '
                           f'file={quoteattr("fields_" + name)}/>')
    (tmp / "run.pvd").write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
        + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return out / "run.pvd", len(picks)
