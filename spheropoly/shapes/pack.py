"""Pack shapes into flat ragged arrays: the form the numba kernels read.

One vertex array holds the core vertices of every shape back to back; shape ``s`` owns rows
``offsets[s] : offsets[s] + counts[s]``. Edge ``k`` of a shape runs from its vertex ``k`` to
vertex ``(k + 1) % counts[s]``; a pill has one edge, a disk none (``edge_counts``).
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["PackedShapes", "pack_shapes"]


@dataclass(frozen=True)
class PackedShapes:
    """Structure-of-arrays view of a list of shapes (all arrays contiguous, read-only).

    Attributes:
      vertices: float64 ``[total_vertices, 2]``, body-frame core vertices [length].
      edge_normals: float64 ``[total_vertices, 2]``, outward unit normal of the edge that
        starts at each vertex (zeros where a vertex starts no edge).
      convex: int8 ``[total_vertices]``, 1 where the core turns left (a convex corner), 0 at
        reflex vertices; disk and pill vertices are convex.
      offsets: int64 ``[n_shapes]``, first row of each shape in ``vertices``.
      counts: int64 ``[n_shapes]``, number of core vertices.
      edge_counts: int64 ``[n_shapes]``, number of core edges (counts, 1 for a pill, 0 disk).
      radii: float64 ``[n_shapes]``, sweep radii [length].
      bounding_radii: float64 ``[n_shapes]`` [length].
      areas: float64 ``[n_shapes]`` [length²].
      second_moments: float64 ``[n_shapes]``, ∫|x|² dA about the centroid [length⁴].
    """

    vertices: np.ndarray
    edge_normals: np.ndarray
    convex: np.ndarray
    offsets: np.ndarray
    counts: np.ndarray
    edge_counts: np.ndarray
    radii: np.ndarray
    bounding_radii: np.ndarray
    areas: np.ndarray
    second_moments: np.ndarray

    def __setstate__(self, state):
        # arrays come back writable from a pickle (a checkpoint): keep them read-only, as
        # built. numba compiles a kernel per argument type, and a writable array is another
        # type, so a resumed run would compile every kernel a second time.
        for value in state.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        self.__dict__.update(state)

    @property
    def n_shapes(self):
        return len(self.counts)

    @property
    def max_vertices(self):
        return int(self.counts.max()) if len(self.counts) else 0


def _readonly(array, dtype):
    out = np.ascontiguousarray(array, dtype=dtype)
    out.setflags(write=False)
    return out


def pack_shapes(shapes):
    """Pack a sequence of :class:`~spheropoly.shapes.Shape` into :class:`PackedShapes`.

    Args:
      shapes: sequence of shapes (one row per entry; repeat nothing you do not need).
    """
    shapes = list(shapes)
    counts = np.array([s.n_vertices for s in shapes], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    vertices = (np.concatenate([s.vertices for s in shapes]) if shapes
                else np.zeros((0, 2)))
    normals = np.zeros_like(vertices)
    for s, start in zip(shapes, offsets):
        edge_normals = s.edge_normals
        normals[start:start + len(edge_normals)] = edge_normals
    convex = np.ones(len(vertices), dtype=np.int8)
    for s, start in zip(shapes, offsets):
        v = s.vertices
        if len(v) >= 3:
            before = v - np.roll(v, 1, axis=0)
            after = np.roll(v, -1, axis=0) - v
            turn = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
            convex[start:start + len(v)] = turn > 0
    edge_counts = np.where(counts >= 3, counts, counts - 1)
    return PackedShapes(
        vertices=_readonly(vertices, np.float64),
        edge_normals=_readonly(normals, np.float64),
        convex=_readonly(convex, np.int8),
        offsets=_readonly(offsets, np.int64),
        counts=_readonly(counts, np.int64),
        edge_counts=_readonly(edge_counts, np.int64),
        radii=_readonly([s.radius for s in shapes], np.float64),
        bounding_radii=_readonly([s.bounding_radius for s in shapes], np.float64),
        areas=_readonly([s.area for s in shapes], np.float64),
        second_moments=_readonly([s.second_moment for s in shapes], np.float64),
    )
