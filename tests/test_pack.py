import numpy as np

import spheropoly.shapes as sh


def test_pack_layout():
    shapes = [sh.disk(0.5), sh.pill(1.0, 0.2), sh.load("cow"), sh.regular_polygon(6, 1.0, 0.1)]
    p = sh.pack_shapes(shapes)
    assert p.n_shapes == 4
    assert p.counts.tolist() == [1, 2, shapes[2].n_vertices, 6]
    assert p.edge_counts.tolist() == [0, 1, shapes[2].n_vertices, 6]
    assert p.offsets.tolist() == [0, 1, 3, 3 + shapes[2].n_vertices]
    assert len(p.vertices) == p.counts.sum()
    for s, start, n in zip(shapes, p.offsets, p.counts):
        assert np.array_equal(p.vertices[start:start + n], s.vertices)
    assert p.radii.tolist() == [s.radius for s in shapes]
    assert np.allclose(p.bounding_radii, [s.bounding_radius for s in shapes])
    for arr in (p.vertices, p.offsets, p.radii):
        assert arr.flags.c_contiguous and not arr.flags.writeable
    # normals: unit length where a vertex starts an edge
    norms = np.hypot(*p.edge_normals.T)
    assert norms[0] == 0 and np.allclose(norms[1:2], 1) and norms[2] == 0
    assert np.allclose(norms[3:], 1)
