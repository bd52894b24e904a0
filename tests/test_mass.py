"""Mass properties against closed forms and an independent reference (tests/reference.py)."""

import math

import numpy as np
import pytest
from reference import reference_moments

import spheropoly.shapes as sh
from spheropoly.shapes.mass import swept_moments

L_SHAPE = np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3.0]])
U_SHAPE = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3.0]])


def test_disk_closed_form():
    r = 0.37
    d = sh.disk(r)
    assert d.area == pytest.approx(math.pi * r * r, rel=1e-14)
    assert d.second_moment == pytest.approx(math.pi * r**4 / 2, rel=1e-13)
    assert d.bounding_radius == pytest.approx(r, rel=1e-15)
    assert d.mass(2.5) == pytest.approx(2.5 * math.pi * r * r, rel=1e-14)
    assert d.moment_of_inertia(2.5) == pytest.approx(2.5 * math.pi * r**4 / 2, rel=1e-13)


def test_pill_is_rectangle_plus_two_half_disks():
    length, r = 1.7, 0.3
    p = sh.pill(length, r)
    area = 2 * r * length + math.pi * r * r
    # rectangle L×2r about its centre + two half-disks shifted by L/2 (parallel axes)
    j = (2 * r * length * (length**2 + 4 * r * r) / 12
         + math.pi * r**4 / 2 + 4 * length * r**3 / 3 + math.pi * r * r * length**2 / 4)
    assert p.area == pytest.approx(area, rel=1e-14)
    assert p.second_moment == pytest.approx(j, rel=1e-13)
    assert p.bounding_radius == pytest.approx(length / 2 + r)


def test_rounded_rectangle_closed_form():
    w, h, r = 2.0, 0.8, 0.25
    s = sh.rectangle(w, h, r)
    area = w * h + 2 * (w + h) * r + math.pi * r * r
    j = (w * h * (w * w + h * h) / 12
         + 2 * (r * h * (r * r + h * h) / 12 + r * h * (w / 2 + r / 2) ** 2)
         + 2 * (w * r * (w * w + r * r) / 12 + w * r * (h / 2 + r / 2) ** 2)
         + math.pi * r**4 / 2 + 4 * (w + h) * r**3 / 3 + math.pi * r * r * (w * w + h * h) / 4)
    assert s.area == pytest.approx(area, rel=1e-14)
    assert s.second_moment == pytest.approx(j, rel=1e-13)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 9])
def test_regular_polygon_bare(n):
    big_r = 1.3
    s = sh.regular_polygon(n, big_r, 0.0)
    area = n / 2 * big_r**2 * math.sin(2 * math.pi / n)
    assert s.area == pytest.approx(area, rel=1e-14)
    assert s.second_moment == pytest.approx(area * big_r**2 * (2 + math.cos(2 * math.pi / n)) / 6,
                                            rel=1e-13)


@pytest.mark.parametrize("n", [3, 4, 6, 9])
def test_regular_polygon_swept_closed_form(n):
    big_r, r = 1.0, 0.2
    s = sh.regular_polygon(n, big_r, r)
    alpha = 2 * math.pi / n  # exterior angle at every vertex
    side = 2 * big_r * math.sin(math.pi / n)
    apothem = big_r * math.cos(math.pi / n)
    area0 = n / 2 * big_r**2 * math.sin(alpha)
    j0 = area0 * big_r**2 * (2 + math.cos(alpha)) / 6
    edge = side * r * (side**2 + r * r) / 12 + side * r * (apothem + r / 2) ** 2
    sector = (alpha * r**4 / 4 + 2 * big_r * (2 / 3) * r**3 * math.sin(alpha / 2)
              + big_r**2 * alpha * r * r / 2)
    assert s.area == pytest.approx(area0 + n * side * r + math.pi * r * r, rel=1e-14)
    assert s.second_moment == pytest.approx(j0 + n * (edge + sector), rel=1e-13)


def test_small_radius_tends_to_bare_polygon():
    bare = sh.from_vertices(L_SHAPE, 0.0)
    # dJ/dr at r = 0 is ∮|x − c|² ds over the core boundary (the r-thick strip; the centroid
    # shift only enters at O(r²)); per edge a→b: |b − a|(|a|² + a·b + |b|²)/3
    a, b = bare.vertices, np.roll(bare.vertices, -1, axis=0)
    slope = (np.hypot(*(b - a).T) * ((a * a).sum(1) + (a * b).sum(1) + (b * b).sum(1)) / 3).sum()
    for r in (1e-3, 1e-5, 1e-7):
        s = sh.from_vertices(L_SHAPE, r)
        # first-order Steiner term P·r is exact to O(r²)
        assert abs(s.area - bare.area - 12 * r) < 5 * r * r
        # and J converges to first order with the right slope: relative error ~ r
        assert abs((s.second_moment - bare.second_moment) / r - slope) < 2 * r * slope
    assert sh.from_vertices(L_SHAPE, 1e-9).second_moment == pytest.approx(bare.second_moment,
                                                                          rel=1e-7)


@pytest.mark.parametrize("r", [0.1, 0.3, 0.45])
def test_L_area_closed_form_with_reflex_overlap(r):
    # A = A_core + P r + (r²/2)Σ_convex α − r² Σ_reflex tan(β/2); 5 convex right angles, one
    # reflex vertex turning by −π/2 whose two outer rectangles overlap in an r×r square.
    area = 5 + 12 * r + r * r / 2 * 5 * (math.pi / 2) - r * r * math.tan(math.pi / 4)
    assert sh.from_vertices(L_SHAPE, r).area == pytest.approx(area, rel=1e-13)


@pytest.mark.parametrize("core, r", [
    (L_SHAPE, 0.1), (L_SHAPE, 0.3), (L_SHAPE, 0.8),  # 0.8: arms overlap beyond the corner
    (U_SHAPE, 0.3), (U_SHAPE, 0.55),  # 0.55 closes the slot into a hole
])
def test_nonconvex_matches_independent_reference(core, r):
    area, first, j = swept_moments(core, r)
    ref = reference_moments(core, r)
    assert area == pytest.approx(ref[0], rel=1e-9)
    assert first == pytest.approx(ref[1:3], rel=1e-9)
    assert j == pytest.approx(ref[3], rel=1e-9)


@pytest.mark.parametrize("name", ["cow", "star", "L", "cross"])
def test_library_nonconvex_matches_reference(name):
    s = sh.load(name)
    area, first, j = swept_moments(s.vertices, s.radius)
    ref = reference_moments(s.vertices, s.radius)
    assert area == pytest.approx(ref[0], rel=1e-9)
    assert j == pytest.approx(ref[3], rel=1e-9)
    # body frame: the swept centroid is at the origin
    assert np.abs(first).max() < 1e-12 * area * s.bounding_radius
    assert s.area == pytest.approx(area, rel=1e-12)
    assert s.second_moment == pytest.approx(j, rel=1e-12)


def test_cow_with_large_radius_still_exact():
    cow = sh.load("cow")
    r = 0.06  # merges the legs' gaps: overlaps far from any single vertex
    area, _, j = swept_moments(cow.vertices, r)
    ref = reference_moments(cow.vertices, r)
    assert area == pytest.approx(ref[0], rel=1e-9)
    assert j == pytest.approx(ref[3], rel=1e-9)


def test_invariant_under_translation_and_rotation():
    cow = sh.load("cow")
    angle = 0.7
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = cow.vertices @ rot.T + np.array([123.4, -56.7])
    twin = sh.from_vertices(moved, cow.radius)
    assert twin.area == pytest.approx(cow.area, rel=1e-12)
    assert twin.second_moment == pytest.approx(cow.second_moment, rel=1e-11)
    assert twin.offset == pytest.approx([123.4, -56.7], abs=1e-9)
    assert twin.vertices == pytest.approx(cow.vertices @ rot.T, abs=1e-9)


def test_outline_pipeline_invariant_under_rotation():
    import shapely.affinity

    target = sh.read_outline(sh.library_dir() / "cow.json")
    turned = shapely.affinity.translate(shapely.affinity.rotate(target, 33.0), 40, -7)
    a = sh.from_outline(target, 0.2, tolerance=0.01)
    b = sh.from_outline(turned, 0.2, tolerance=0.01)
    # erosion and simplification are not exactly rotation-equivariant; their error is bounded
    # by the tolerance times the perimeter (~ 0.01 × 60 / 77 ≈ 1 %); we see far less
    assert b.area == pytest.approx(a.area, rel=2e-3)
    assert b.second_moment == pytest.approx(a.second_moment, rel=5e-3)
