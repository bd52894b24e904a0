"""Outline files in every format, the geometry pipeline, and its bad-input errors."""

import json
import math

import numpy as np
import pytest
import shapely

import spheropoly.shapes as sh
from spheropoly.errors import OutlineFileError, ShapeError
from spheropoly.shapes.outline import read_outline

SQUARE = [(0, 0), (2, 0), (2, 2), (0, 2)]


def write_square(tmp_path, fmt):
    """The 2×2 square in one file format; returns the path."""
    p = tmp_path / f"square.{fmt}"
    if fmt == "csv":
        p.write_text("# x,y\n" + "\n".join(f"{x},{y}" for x, y in SQUARE) + "\n")
    elif fmt == "txt":
        p.write_text("\n".join(f"{x} {y}" for x, y in SQUARE) + "\n")
    elif fmt == "json":
        p.write_text(json.dumps(SQUARE))
    elif fmt == "wkt":
        p.write_text(shapely.Polygon(SQUARE).wkt)
    elif fmt == "geojson":
        p.write_text(shapely.to_geojson(shapely.Polygon(SQUARE)))
    elif fmt == "svg":
        p.write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 4 4">'
                     '<path d="M 0 0 L 2 0 L 2 2 L 0 2 Z"/></svg>')
    elif fmt == "dxf":
        import trimesh

        trimesh.load_path(shapely.Polygon(SQUARE)).export(str(p))
    elif fmt in ("stl", "obj"):
        import trimesh

        trimesh.creation.box((2.0, 2.0, 5.0)).export(str(p))
    return p


@pytest.mark.parametrize("fmt", ["csv", "txt", "json", "wkt", "geojson", "svg", "dxf", "stl",
                                 "obj"])
def test_every_format_reads_the_square(tmp_path, fmt):
    target = sh.read_outline(write_square(tmp_path, fmt))
    assert target.area == pytest.approx(4.0, rel=1e-9)
    assert np.ptp(np.asarray(target.exterior.coords), axis=0) == pytest.approx([2, 2], rel=1e-9)


def test_mesh_section_and_silhouette(tmp_path):
    import trimesh

    p = tmp_path / "cone.stl"
    trimesh.creation.cone(radius=1.0, height=2.0, sections=64).export(str(p))
    sil = sh.read_outline(p, mesh_mode="silhouette", mesh_normal=(0, 1, 0))  # side view
    assert sil.area == pytest.approx(2.0, rel=1e-6)  # a triangle, base 2, height 2
    cut = sh.read_outline(p, mesh_mode="section", mesh_normal=(0, 0, 1))
    # the cut through the centroid (z = h/4) is a 64-gon of radius 3/4
    assert cut.area == pytest.approx(0.5 * 64 * 0.75**2 * math.sin(2 * math.pi / 64), rel=1e-6)


def test_size_is_area_equivalent_diameter():
    cow = sh.load("cow", size=2.0, radius=0.04)
    target_diameter = math.sqrt(4 * cow.target.area / math.pi)
    assert target_diameter == pytest.approx(2.0, rel=1e-12)
    assert cow.equivalent_diameter == pytest.approx(2.0, rel=0.01)


def test_fidelity_report_is_consistent():
    cow = sh.load("cow")
    f = cow.fidelity
    assert f.n_vertices == cow.n_vertices
    assert 0 < f.symmetric_difference < 0.02
    assert abs(f.area_error) <= f.symmetric_difference
    # S ⊂ T ⊕ tolerance and T ⊂ S ⊕ (features the radius cannot follow): Hausdorff is small
    assert 0 < f.hausdorff < 0.06
    assert cow.area == pytest.approx(cow.target.area * (1 + f.area_error), rel=1e-12)


def test_tighter_tolerance_gives_more_vertices_and_better_fidelity():
    loose = sh.load("cow", tolerance=0.02)
    tight = sh.load("cow", tolerance=0.001)
    assert tight.n_vertices > loose.n_vertices
    assert tight.fidelity.symmetric_difference < loose.fidelity.symmetric_difference


def test_max_vertices_is_respected():
    s = sh.load("cow", max_vertices=20)
    assert 3 <= s.n_vertices <= 20
    assert s.fidelity.tolerance > 0.005


def test_library_loads_every_shape():
    names = sh.library_names()
    for required in ["cow", "pill", "triangle", "square", "pentagon", "hexagon", "L", "cross",
                     "star", "disk"]:
        assert required in names
        s = sh.load(required)
        assert s.area > 0 and s.equivalent_diameter == pytest.approx(1.0, rel=0.03)
    assert sh.load("pill").n_vertices == 2
    assert sh.load("disk").n_vertices == 1
    assert 30 <= sh.load("cow").n_vertices <= 80
    for nonconvex in ["cow", "L", "cross", "star"]:
        core = shapely.Polygon(sh.load(nonconvex).vertices)
        assert core.convex_hull.area > core.area * 1.05


def test_pill_file_matches_constructor():
    a = sh.load("pill")  # library shapes come at area-equivalent diameter 1
    b = sh.pill(1.0, 0.25)
    b = b.scaled(1.0 / b.equivalent_diameter)
    assert a.area == pytest.approx(b.area, rel=1e-14)
    assert a.second_moment == pytest.approx(b.second_moment, rel=1e-14)


def test_cw_input_is_reoriented():
    s = sh.from_vertices(SQUARE[::-1], 0.1)
    assert shapely.LinearRing(s.vertices).is_ccw
    assert (s.edge_normals @ np.array([1.0, 0.0])).max() == pytest.approx(1.0)


# ---- bad input: one clear error each ---------------------------------------------------


def test_self_intersecting_outline():
    with pytest.raises(ShapeError, match="crosses itself.*reorder"):
        sh.from_vertices([(0, 0), (1, 1), (1, 0), (0, 1)], 0.1)


def test_self_intersecting_outline_file(tmp_path):
    p = tmp_path / "bowtie.csv"
    p.write_text("0,0\n1,1\n1,0\n0,1\n")
    with pytest.raises(ShapeError, match="bowtie.csv.*crosses itself"):
        sh.from_outline(p, 0.05)


def test_too_few_points(tmp_path):
    p = tmp_path / "two.txt"
    p.write_text("0 0\n1 0\n")
    with pytest.raises(OutlineFileError, match="two.txt.*at least 3 distinct points"):
        sh.from_outline(p, 0.05)


@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_non_finite_coordinates(tmp_path, bad):
    p = tmp_path / "bad.csv"
    p.write_text(f"0,0\n1,0\n{bad},1\n0,1\n")
    with pytest.raises(ShapeError, match=r"bad.csv \[vertices\]: point 2 .*finite"):
        sh.from_outline(p, 0.05)
    with pytest.raises(ShapeError, match="finite"):
        sh.from_vertices([(0, 0), (1, 0), (float(bad), 1)], 0.1)


def test_duplicate_consecutive_points():
    with pytest.raises(ShapeError, match="points 1 and 2 are the same.*remove the repeated"):
        sh.from_vertices([(0, 0), (1, 0), (1, 0), (1, 1)], 0.1)


def test_zero_area():
    with pytest.raises(ShapeError, match="zero area"):
        sh.from_vertices([(0, 0), (1, 0), (2, 0)], 0.1)


def test_negative_or_zero_radius():
    with pytest.raises(ShapeError, match=r"radius.*≥ 0"):
        sh.from_vertices(SQUARE, -0.1)
    with pytest.raises(ShapeError, match="disk needs a sweep radius > 0"):
        sh.disk(0.0)
    with pytest.raises(ShapeError, match="pill needs a sweep radius > 0"):
        sh.pill(1.0, 0.0)
    with pytest.raises(ShapeError, match=r"\[radius\]: must be a length ≥ 0"):
        sh.from_outline(SQUARE, -0.2)


def test_radius_too_large_names_the_largest_that_works():
    with pytest.raises(ShapeError, match="too large.*vanishes.*largest radius.*is 1(\\.0+)?"
                       r"\b") as info:
        sh.from_outline(SQUARE, 1.2)  # the 2×2 square's inradius is 1
    largest = float(str(info.value).split("is ")[-1].split()[0])
    assert largest == pytest.approx(1.0, rel=1e-3)
    sh.from_outline(SQUARE, 0.99 * largest)  # and it does work


def test_radius_that_splits_the_core():
    dumbbell = shapely.Polygon([(0, 0), (1, 0), (1, 0.45), (2, 0.45), (2, 0), (3, 0), (3, 1),
                                (2, 1), (2, 0.55), (1, 0.55), (1, 1), (0, 1)])
    with pytest.raises(ShapeError, match="splits into 2 pieces.*largest radius.*0.05"):
        sh.from_outline(dumbbell, 0.1)


def test_missing_file():
    with pytest.raises(OutlineFileError, match="no-such.csv: no such file"):
        sh.from_outline("no-such.csv", 0.1)
    with pytest.raises(OutlineFileError, match="no such library shape.*cow"):
        sh.load("giraffe")


def test_unknown_format(tmp_path):
    p = tmp_path / "cow.xyz"
    p.write_text("0 0\n")
    with pytest.raises(OutlineFileError, match=r"cow.xyz: unknown outline format '.xyz'.*\.svg"):
        sh.from_outline(p, 0.1)


def test_svg_without_closed_path(tmp_path):
    p = tmp_path / "open.svg"
    p.write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 4 4">'
                 '<path d="M 0 0 L 2 0 L 2 2"/></svg>')
    with pytest.raises(OutlineFileError, match="open.svg: no closed path found"):
        sh.from_outline(p, 0.1)


def test_outline_with_hole():
    ring = shapely.Polygon(SQUARE, holes=[[(0.5, 0.5), (1.5, 0.5), (1.5, 1.5), (0.5, 1.5)]])
    with pytest.raises(OutlineFileError, match="1 hole"):
        sh.from_outline(ring, 0.1)


def test_shape_is_immutable():
    s = sh.load("cow")
    with pytest.raises(ValueError):
        s.vertices[0, 0] = 1.0
    with pytest.raises(AttributeError):
        s.radius = 3.0


@pytest.mark.parametrize("header", ["x,y", '"X","Y"', "x_mm, y_mm"])
def test_csv_with_a_header_line_reads_like_without(tmp_path, header):
    plain, headed = tmp_path / "plain.csv", tmp_path / "headed.csv"
    plain.write_text("0,0\n2,0\n2,1\n0,1\n")
    headed.write_text(header + "\n0,0\n2,0\n2,1\n0,1\n")
    assert read_outline(headed).equals(read_outline(plain))
    assert read_outline(headed).area == pytest.approx(2.0)


def test_a_file_with_two_grains_is_refused_but_a_speck_is_dropped(tmp_path):
    import json

    square = [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]
    speck = [[5, 5], [5.05, 5], [5.05, 5.05], [5, 5.05], [5, 5]]  # 0.25 % of the area
    other = [[3, 0], [3.5, 0], [3.5, 0.5], [3, 0.5], [3, 0]]  # 25 %
    p = tmp_path / "g.geojson"
    p.write_text(json.dumps({"type": "MultiPolygon", "coordinates": [[square], [speck]]}))
    assert read_outline(p).area == pytest.approx(1.0)
    p.write_text(json.dumps({"type": "MultiPolygon", "coordinates": [[square], [other]]}))
    with pytest.raises(OutlineFileError, match=r"holds 2 separate outlines \(areas 1, 0.25\)"):
        read_outline(p)
