"""The geometry pipeline: target outline T → core = simplify(T ⊖ r) → shape S = core ⊕ disk(r).

Eroding by r first and sweeping back means S never sticks out of T by more than the
simplification tolerance, and S is T with its convex corners rounded to radius r (the
morphological opening of T). Features thinner than 2r (a thin tail) disappear; a neck thinner
than 2r would split the core, which we refuse because a grain must be one rigid piece.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity

from ..errors import ShapeError
from .outline import read_outline
from .shape import from_vertices

__all__ = ["Fidelity", "from_outline", "DEFAULT_TOLERANCE_FRACTION"]

#: Default simplification tolerance, as a fraction of the target's area-equivalent diameter.
DEFAULT_TOLERANCE_FRACTION = 0.005


@dataclass(frozen=True)
class Fidelity:
    """How well the swept shape S reproduces the target outline T.

    Attributes:
      hausdorff: Hausdorff distance between the boundaries of S and T [length].
      hausdorff_relative: ``hausdorff`` / equivalent diameter of T [-].
      area_error: (A_S − A_T) / A_T, signed [-].
      symmetric_difference: area(S △ T) / A_T [-].
      n_vertices: core vertices kept.
      tolerance: simplification tolerance used [length].
      scale: factor applied to the file's coordinates (from ``size``) [-].
    """

    hausdorff: float
    hausdorff_relative: float
    area_error: float
    symmetric_difference: float
    n_vertices: int
    tolerance: float
    scale: float

    def lines(self):
        return [
            f"Hausdorff distance to target: {self.hausdorff:.4g} "
            f"({100 * self.hausdorff_relative:.2f} % of size)",
            f"area error: {100 * self.area_error:+.3f} %, "
            f"symmetric difference {100 * self.symmetric_difference:.3f} %",
            f"core vertices: {self.n_vertices} (simplification tolerance {self.tolerance:.3g})",
        ]


def _erode(target, radius):
    return target.buffer(-radius, quad_segs=16) if radius > 0 else target


def _is_one_piece(geom):
    return (not geom.is_empty) and isinstance(geom, shapely.Polygon)


def _largest_radius(target):
    """Largest sweep radius whose erosion leaves the target in one piece (bisection) [length]."""
    low, high = 0.0, float(shapely.maximum_inscribed_circle(target).length)
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if _is_one_piece(_erode(target, mid)) else (low, mid)
    return low


def _simplify(core, tolerance, max_vertices):
    simple = core.simplify(tolerance, preserve_topology=True)
    if max_vertices is None or len(simple.exterior.coords) - 1 <= max_vertices:
        return simple, tolerance
    low, high = tolerance, tolerance
    while len(core.simplify(high, preserve_topology=True).exterior.coords) - 1 > max_vertices:
        high *= 2.0
    for _ in range(40):  # smallest tolerance meeting the vertex budget
        mid = 0.5 * (low + high)
        n = len(core.simplify(mid, preserve_topology=True).exterior.coords) - 1
        low, high = (mid, high) if n > max_vertices else (low, mid)
    return core.simplify(high, preserve_topology=True), high


def from_outline(source, radius, size=None, tolerance=None, max_vertices=None, *, name=None,
                 mesh_mode="silhouette", mesh_normal=(0.0, 0.0, 1.0)):
    """A spheropolygon that reproduces a target outline.

    Args:
      source: outline file path, shapely geometry or ``[n, 2]`` points (see
        :func:`spheropoly.shapes.outline.read_outline` for the formats).
      radius: sweep radius r [length, after scaling]; rounds the convex corners.
      size: if given, the target is first scaled about its centroid so that its
        *area-equivalent diameter* √(4A_T/π) equals ``size`` [length]. None keeps file units.
      tolerance: simplification tolerance of the core [length]; default
        ``0.005 × size`` (0.5 % of the area-equivalent diameter).
      max_vertices: optional cap on the core vertex count (≥ 3); the tolerance is raised just
        enough to meet it.
      name: label; default the file stem.
      mesh_mode, mesh_normal: for mesh files, see ``read_outline``.

    Returns:
      :class:`Shape` whose ``fidelity`` (:class:`Fidelity`) and ``target`` (T in the body
      frame) describe how close it is.

    Raises:
      ShapeError: radius too large (the core vanishes or splits; the message gives the largest
        radius that works), bad size/tolerance/max_vertices, or any outline problem.
    """
    src = str(source) if isinstance(source, (str, Path)) else "outline"
    label = f"{src}: "
    target = read_outline(source, mesh_mode=mesh_mode, mesh_normal=mesh_normal)
    scale = 1.0
    if size is not None:
        if not (np.isfinite(size) and size > 0):
            raise ShapeError(f"{label}size must be a positive length (area-equivalent diameter), "
                             f"got {size}")
        scale = float(size) / math.sqrt(4.0 * target.area / math.pi)
        target = shapely.affinity.scale(target, scale, scale, origin="centroid")
    equivalent = math.sqrt(4.0 * target.area / math.pi)
    if radius is None or not np.isfinite(radius) or radius < 0:
        raise ShapeError(f"{src} [radius]: must be a "
                         f"length ≥ 0, got {radius}; e.g. radius={0.05 * equivalent:.3g} "
                         "(5 % of the size)")
    if tolerance is None:
        tolerance = DEFAULT_TOLERANCE_FRACTION * equivalent
    elif not (np.isfinite(tolerance) and tolerance >= 0):
        raise ShapeError(f"{label}tolerance must be a length ≥ 0, got {tolerance}")
    if max_vertices is not None and (int(max_vertices) != max_vertices or max_vertices < 3):
        raise ShapeError(f"{label}max_vertices must be an integer ≥ 3, got {max_vertices}")

    core = _erode(target, float(radius))
    if not _is_one_piece(core):
        why = ("vanishes" if core.is_empty else
               f"splits into {len(getattr(core, 'geoms', []))} pieces")
        raise ShapeError(f"{label}radius {radius:.4g} is too large for this outline: the core "
                         f"{why}; the largest radius that keeps one core is "
                         f"{_largest_radius(target):.4g} (in the units after scaling)")
    core, used_tolerance = _simplify(core, float(tolerance), max_vertices)
    points = np.asarray(core.exterior.coords)[:-1]
    stem = Path(source).stem if isinstance(source, (str, Path)) else "outline"
    shape = from_vertices(points, float(radius), name=name or stem, source=src)

    swept = shapely.affinity.translate(shape.geometry(quad_segs=64), *shape.offset)
    hausdorff = float(shapely.hausdorff_distance(swept.boundary, target.boundary, densify=0.02))
    fidelity = Fidelity(
        hausdorff=hausdorff,
        hausdorff_relative=hausdorff / equivalent,
        area_error=(shape.area - target.area) / target.area,
        symmetric_difference=float(swept.symmetric_difference(target).area) / target.area,
        n_vertices=shape.n_vertices,
        tolerance=used_tolerance,
        scale=scale,
    )
    body_target = shapely.affinity.translate(target, *(-shape.offset))
    return shape.with_report(fidelity=fidelity, target=body_target)
