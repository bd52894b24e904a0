"""Independent references for tests (not used by the package itself).

The swept shape is polygonised by GEOS (shapely ``buffer`` with ``quad_segs`` chords per
quarter circle), its moments taken with the polygon formulas, and the O(h²) chord error removed
by Richardson extrapolation from N and 2N chords. This shares no code with
``spheropoly.shapes.mass`` (which integrates exactly over arcs).
"""

import numpy as np
import shapely
from shapely.geometry.polygon import orient


def polygon_fan_moments(points):
    """Area, first moments and J about the origin of a closed ring (triangle-fan formulas)."""
    x0, y0 = points[:, 0], points[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    c = x0 * y1 - x1 * y0
    area = c.sum() / 2
    sx = ((x0 + x1) * c).sum() / 6
    sy = ((y0 + y1) * c).sum() / 6
    j = ((x0**2 + x0 * x1 + x1**2 + y0**2 + y0 * y1 + y1**2) * c).sum() / 12
    return np.array([area, sx, sy, j])


def buffered_moments(vertices, radius, quad_segs):
    v = np.asarray(vertices, float)
    core = (shapely.Point(v[0]) if len(v) == 1 else
            shapely.LineString(v) if len(v) == 2 else shapely.Polygon(v))
    poly = orient(core.buffer(radius, quad_segs=quad_segs), 1.0)
    total = polygon_fan_moments(np.asarray(poly.exterior.coords)[:-1])
    for hole in poly.interiors:  # holes come clockwise after orient(): negative terms
        total += polygon_fan_moments(np.asarray(hole.coords)[:-1])
    return total


def reference_moments(vertices, radius, quad_segs=512):
    """(area, Sx, Sy, J about the origin), Richardson-extrapolated from N and 2N chords."""
    coarse = buffered_moments(vertices, radius, quad_segs)
    fine = buffered_moments(vertices, radius, 2 * quad_segs)
    return (4 * fine - coarse) / 3
