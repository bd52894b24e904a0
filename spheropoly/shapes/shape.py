"""The immutable :class:`Shape` (a spheropolygon) and its direct constructors.

A shape is a core polygon swept by a disk of radius r: S = core ⊕ disk(r). One vertex is a disk,
two vertices a pill (a segment swept by the disk), three or more a simple polygon, convex or not.
Vertices are stored counter-clockwise in the *body frame*, whose origin is the centroid of the
swept shape S (not of the core: for a nonconvex core they differ).

A shape is valid by construction: the constructors reject what would break the mass properties
or the contact kernels (NaN, repeated points, self-intersections, zero area, a missing radius)
with a one-line message that names the problem and the fix.
"""

import math

import numpy as np
import shapely

from ..errors import ShapeError, where
from .mass import swept_moments

__all__ = ["Shape", "from_vertices", "disk", "pill", "regular_polygon", "rectangle"]


def _frozen(array):
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


class Shape:
    """A spheropolygon: core vertices plus a sweep radius, with exact mass properties.

    Attributes (all read-only):
      vertices: ndarray of shape ``[n, 2]``, core vertices, CCW, body frame [length].
      radius: sweep radius r [length].
      area: area of the swept shape [length²].
      second_moment: J = ∫|x|² dA about the centroid [length⁴] (polar second moment of area).
      bounding_radius: max |v| + r, radius of the smallest centred disk holding S [length].
      edge_normals: ndarray of shape ``[m, 2]``, outward unit normals of the core edges
        (m = n for polygons, 1 for a pill, 0 for a disk).
      offset: where the body-frame origin (the swept centroid) lay in the input's frame
        [length]; ``input_point = offset + body_point``.
      name: a label for reports ("disk", "cow", a file name).
      fidelity: for shapes from an outline, the report of :func:`from_outline`; else None.
      target: for shapes from an outline, the target outline (shapely Polygon, body frame).
    """

    __slots__ = ("_vertices", "_radius", "_area", "_second_moment", "_offset", "_name",
                 "_fidelity", "_target")

    def __init__(self, vertices, radius, *, name="shape", fidelity=None, target=None,
                 _checked=False):
        if not _checked:
            raise TypeError("build shapes with spheropoly.shapes constructors "
                            "(from_vertices, disk, pill, ...), not Shape(...) directly")
        v = np.asarray(vertices, dtype=float)
        # Work about the vertex mean to keep round-off small, then move to the swept centroid.
        mean = v.mean(axis=0)
        area, first, j_origin = swept_moments(v - mean, radius)
        centroid_local = first / area
        j_centroid = j_origin - area * float(centroid_local @ centroid_local)
        offset = mean + centroid_local
        self._vertices = _frozen(v - offset)
        self._radius = float(radius)
        self._area = float(area)
        self._second_moment = float(j_centroid)
        self._offset = _frozen(offset)
        self._name = str(name)
        self._fidelity = fidelity
        self._target = target

    vertices = property(lambda self: self._vertices)
    radius = property(lambda self: self._radius)
    area = property(lambda self: self._area)
    second_moment = property(lambda self: self._second_moment)
    offset = property(lambda self: self._offset)
    name = property(lambda self: self._name)
    fidelity = property(lambda self: self._fidelity)
    target = property(lambda self: self._target)

    @property
    def n_vertices(self):
        """Number of core vertices (1 disk, 2 pill, ≥ 3 polygon)."""
        return len(self._vertices)

    @property
    def is_disk(self):
        return len(self._vertices) == 1

    @property
    def centroid(self):
        """Centroid of the swept shape in the body frame: (0, 0) by construction [length]."""
        return np.zeros(2)

    @property
    def bounding_radius(self):
        return float(np.hypot(*self._vertices.T).max()) + self._radius

    @property
    def edge_normals(self):
        v = self._vertices
        if len(v) == 1:
            return np.zeros((0, 2))
        d = (v[1:2] - v[:1]) if len(v) == 2 else (np.roll(v, -1, axis=0) - v)
        d = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        return np.column_stack([d[:, 1], -d[:, 0]])

    @property
    def contact_lever_arm(self):
        """Largest lever arm b = |x × n| of a contact force about the centroid, over every
        point x of the swept boundary with its outward normal n [length]; 0 for a disk.

        Exact: on an edge (normal fixed) |x × n| is linear along it, so its ends count; on a
        convex vertex's cap (normals sweeping the exterior angle) it is |V|·|sin(φ_n − φ_V)|,
        whose largest value on an arc is |V| if the arc holds φ_V ± π/2, else at an end.
        Reflex vertices have no cap. A pill is a 2-gon with opposite edge normals.
        """
        v = self._vertices
        if len(v) == 1:
            return 0.0
        normals = self.edge_normals
        if len(v) == 2:
            normals = np.vstack([normals, -normals])
        nxt = np.roll(v, -1, axis=0)
        cross = lambda a, b: a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]  # noqa: E731
        best = float(max(np.abs(cross(v, normals)).max(), np.abs(cross(nxt, normals)).max()))
        prev_normals = np.roll(normals, 1, axis=0)
        for vertex, n_in, n_out in zip(v, prev_normals, normals):
            turn = math.atan2(float(cross(n_in, n_out)), float(n_in @ n_out))
            size = math.hypot(*vertex)
            if turn <= 0.0 or size == 0.0:
                continue
            # does the arc [φ_in, φ_in + turn] hold a direction perpendicular to V?
            start = math.atan2(n_in[1], n_in[0]) - math.atan2(vertex[1], vertex[0])
            for target in (0.5 * math.pi, 1.5 * math.pi):
                if (target - start) % (2 * math.pi) <= turn:
                    best = max(best, size)
        return best

    @property
    def effective_mass_factor(self):
        """m_eff / m = 1 / (1 + m b²/I) = 1 / (1 + A b²/J) with b the
        :attr:`contact_lever_arm`: the smallest mass a contact force at the surface meets
        (translation plus rotation), relative to the mass [-]. 1 for a disk."""
        b = self.contact_lever_arm
        return 1.0 / (1.0 + self._area * b * b / self._second_moment)

    @property
    def equivalent_diameter(self):
        """Diameter of the disk with the same area, √(4A/π) [length]."""
        return math.sqrt(4.0 * self._area / math.pi)

    def mass(self, density):
        """Mass [mass] for an areal density [mass/length²]."""
        return float(density) * self._area

    def moment_of_inertia(self, density):
        """Moment of inertia about the centroid [mass·length²] for a density [mass/length²]."""
        return float(density) * self._second_moment

    def geometry(self, quad_segs=32):
        """The swept shape as a shapely Polygon (arcs as chords, for drawing and fidelity)."""
        v = self._vertices
        core = (shapely.Point(v[0]) if len(v) == 1 else
                shapely.LineString(v) if len(v) == 2 else shapely.Polygon(v))
        if self._radius == 0.0:
            return core
        return core.buffer(self._radius, quad_segs=quad_segs)

    def with_report(self, *, fidelity=None, target=None, name=None):
        """The same shape carrying an outline report (used by :func:`from_outline`)."""
        twin = object.__new__(Shape)
        for slot in Shape.__slots__:
            setattr(twin, slot, getattr(self, slot))
        twin._fidelity, twin._target = fidelity, target
        twin._name = self._name if name is None else str(name)
        return twin

    def scaled(self, factor):
        """A copy scaled by ``factor`` about the centroid (vertices and radius)."""
        return from_vertices(self._vertices * factor, self._radius * factor,
                             name=self._name, source=None)

    def __repr__(self):
        return (f"Shape({self._name!r}, n_vertices={self.n_vertices}, radius={self._radius:.6g}, "
                f"area={self._area:.6g})")


def _check_radius(radius, n, source):
    if radius is None or not np.isfinite(radius):
        raise ShapeError(f"{where(source, 'radius')}radius must be a finite number, "
                         f"got {radius!r}")
    if radius < 0:
        raise ShapeError(f"{where(source, 'radius')}radius must be ≥ 0, got {radius}; "
                         "give the sweep radius as a positive length")
    if radius == 0 and n < 3:
        kind = "disk" if n == 1 else "pill"
        raise ShapeError(f"{where(source, 'radius')}a {kind} needs a sweep radius > 0, got 0; "
                         "give radius=… (the disk radius / pill half-width)")


def _clean_vertices(vertices, source):
    """Validate an ``[n, 2]`` vertex array; return it CCW (a polygon given CW is reversed)."""
    try:
        v = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{where(source, 'vertices')}vertices must be numbers "
                         "in an (n, 2) array of x, y pairs") from None
    if v.ndim != 2 or v.shape[1] != 2 or len(v) == 0:
        raise ShapeError(f"{where(source, 'vertices')}vertices must be an (n, 2) array of "
                         f"x, y pairs with n ≥ 1, got shape {v.shape}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ShapeError(f"{where(source, 'vertices')}point {i} is {v[i].tolist()}: "
                         "coordinates must be finite (no NaN or inf); fix or remove that point")
    if len(v) >= 3 and np.array_equal(v[0], v[-1]):
        v = v[:-1]  # an explicitly closed ring: drop the closing repeat
    if len(v) >= 2:
        same = (v == np.roll(v, -1, axis=0)).all(axis=1)
        if len(v) == 2:
            same = same[:1]
        if same.any():
            i = int(np.flatnonzero(same)[0])
            raise ShapeError(f"{where(source, 'vertices')}points {i} and {(i + 1) % len(v)} are "
                             f"the same {v[i].tolist()}: remove the repeated point")
    if len(v) >= 3:
        ring = shapely.LinearRing(v)
        scale = float(np.ptp(v, axis=0).max())
        spread = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
        if spread[-1] <= 1e-12 * scale:  # all points on one line
            raise ShapeError(f"{where(source, 'vertices')}the polygon has zero area "
                             "(all points on a line); use pill() for a segment or add width")
        if not ring.is_simple:
            raise ShapeError(f"{where(source, 'vertices')}the outline crosses itself "
                             f"({shapely.is_valid_reason(shapely.Polygon(v))}); "
                             "reorder the points so that the boundary does not intersect")
        if not ring.is_ccw:
            v = v[::-1].copy()
    return v


def from_vertices(vertices, radius, *, name="polygon", source=None):
    """A spheropolygon from its core vertices and sweep radius.

    Args:
      vertices: array-like of shape ``[n, 2]`` [length]: one point (disk), two (pill) or a
        simple polygon of n ≥ 3 points in either orientation (stored CCW). A closing point equal
        to the first is dropped.
      radius: sweep radius r [length]; > 0 for disks and pills, ≥ 0 for polygons.
      name: label for reports. source: file or argument name used in error messages.

    Returns:
      :class:`Shape` in its body frame (swept centroid at the origin); ``shape.offset`` is where
      that centroid lay in the frame of ``vertices``.

    >>> s = from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]], 0.0)
    >>> round(s.area, 12), round(s.second_moment, 12)
    (1.0, 0.166666666667)
    """
    v = _clean_vertices(vertices, source)
    _check_radius(radius, len(v), source)
    return Shape(v, float(radius), name=name, _checked=True)


def disk(radius):
    """A disk of the given radius [length]: A = πr², J = πr⁴/2."""
    return from_vertices([[0.0, 0.0]], radius, name="disk", source="disk")


def pill(length, radius):
    """A pill: a segment of ``length`` [length] swept by ``radius`` (total length L + 2r)."""
    if not (np.isfinite(length) and length > 0):
        raise ShapeError(f"pill [length]: the segment length must be > 0, got {length}; "
                         "use disk() for length 0")
    h = 0.5 * float(length)
    return from_vertices([[-h, 0.0], [h, 0.0]], radius, name="pill", source="pill")


def regular_polygon(n, circumradius, radius=0.0):
    """A regular n-gon with core vertices on a circle of ``circumradius``, swept by ``radius``.

    The first vertex points along +y (a triangle stands on an edge). Lengths in [length].
    """
    if int(n) != n or n < 3:
        raise ShapeError(f"regular_polygon [n]: need an integer n ≥ 3, got {n}")
    if not (np.isfinite(circumradius) and circumradius > 0):
        raise ShapeError(f"regular_polygon [circumradius]: must be > 0, got {circumradius}")
    phi = np.pi / 2 + 2 * np.pi * np.arange(int(n)) / int(n)
    v = float(circumradius) * np.column_stack([np.cos(phi), np.sin(phi)])
    return from_vertices(v, radius, name=f"{int(n)}-gon", source="regular_polygon")


def rectangle(width, height, radius=0.0):
    """A rectangle core ``width`` × ``height`` [length] swept by ``radius`` (rounded corners).

    The swept shape measures (width + 2r) × (height + 2r).
    """
    for label, value in (("width", width), ("height", height)):
        if not (np.isfinite(value) and value > 0):
            raise ShapeError(f"rectangle [{label}]: must be > 0, got {value}")
    w, h = 0.5 * float(width), 0.5 * float(height)
    return from_vertices([[-w, -h], [w, -h], [w, h], [-w, h]], radius, name="rectangle",
                         source="rectangle")
