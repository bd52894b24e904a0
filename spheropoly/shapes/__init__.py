"""Shapes: spheropolygons (polygon ⊕ disk) with exact mass properties, outline files, packing.

>>> import spheropoly.shapes as shapes
>>> d = shapes.disk(0.5)   # area π r², polar second moment π r⁴/2 about the centroid
>>> round(d.area, 6), round(d.second_moment, 6)
(0.785398, 0.098175)
"""

from .library import library_dir, library_names, load
from .outline import read_outline
from .pack import PackedShapes, pack_shapes
from .pipeline import Fidelity, from_outline
from .shape import Shape, disk, from_vertices, pill, rectangle, regular_polygon

__all__ = [
    "Shape", "disk", "pill", "regular_polygon", "rectangle", "from_vertices", "from_outline",
    "Fidelity", "read_outline", "load", "library_dir", "library_names", "PackedShapes",
    "pack_shapes",
]
