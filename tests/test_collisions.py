"""Binary collisions against the exact linear spring–dashpot theory.

The law never pulls (F_n = max(0, k_nδ + γδ̇)), so the grains part when the force reaches zero,
before δ = 0. Its exact restitution and duration (Schwager & Pöschel 2007) are in
``spheropoly.model.repulsive_collision``; the textbook e = exp(−πη/√(4m*k − η²)) with
t_c = π/ω is the ζ → 0 limit of it (tested below).
"""

import math

import numpy as np
import pytest
from collide import along_x, head_on, measure_collision

import spheropoly as sp
from spheropoly import model as theory

DISK = sp.shapes.disk(0.5)


def model(e=None, gamma_n=None, kn=1e5, **kw):
    return sp.ContactModel(normal="spring-dashpot", restitution=e, gamma_n=gamma_n, kn=kn, **kw)


@pytest.mark.parametrize("e", [0.6, 0.75, 0.9, 0.97])
def test_disk_disk_restitution_and_duration(e):
    m = model(e)
    sim, reduced = head_on(DISK, DISK, m, dt_per_contact=50)
    e_measured, duration = measure_collision(sim, lambda s: along_x(s, 0, 1), reduced, m)
    assert e_measured == pytest.approx(e, rel=1e-3)
    assert duration == pytest.approx(m.contact_time(reduced), rel=1e-2)


def test_restitution_error_is_second_order_in_dt():
    m = model(0.3)  # strong damping: the hardest case
    errors = []
    for per_contact in (50, 100):
        sim, reduced = head_on(DISK, DISK, m, dt_per_contact=per_contact)
        e_measured, _ = measure_collision(sim, lambda s: along_x(s, 0, 1), reduced, m)
        errors.append(abs(e_measured - 0.3))
    assert errors[1] < 2e-4 and 3.0 < errors[0] / errors[1] < 5.0


def test_gamma_given_directly_matches_theory():
    reduced = DISK.mass(1.0) / 2
    gamma = 2 * 0.1 * math.sqrt(reduced * 1e5)  # ζ = 0.1
    m = model(gamma_n=gamma)
    sim, reduced = head_on(DISK, DISK, m, dt_per_contact=50)
    e_measured, duration = measure_collision(sim, lambda s: along_x(s, 0, 1), reduced, m)
    e_theory, tc_omega = theory.repulsive_collision(0.1)
    assert e_measured == pytest.approx(e_theory, rel=1e-3)
    assert duration == pytest.approx(tc_omega / math.sqrt(1e5 / reduced), rel=1e-2)


def test_textbook_formula_is_the_weak_damping_limit():
    for zeta in (1e-2, 1e-3):
        exact, tc = theory.repulsive_collision(zeta)
        assert exact == pytest.approx(theory.textbook_restitution(zeta), rel=3 * zeta * zeta)
        assert tc == pytest.approx(math.pi / math.sqrt(1 - zeta * zeta), rel=1.5 * zeta)
    assert theory.repulsive_collision(theory.damping_ratio_for_restitution(0.8))[0] == \
        pytest.approx(0.8, rel=1e-12)


@pytest.mark.parametrize("wall_radius", [0.0, 0.1])
def test_disk_on_wall(wall_radius):
    m = model(0.8)
    mass = DISK.mass(1.0)
    sim = sp.Simulation(model=m, gravity=(0.0, 0.0), dt=m.contact_time(mass) / 50)
    sim.add_grain(DISK, (-0.5 - wall_radius - 0.01, 0.0), velocity=(1.0, 0.0))
    sim.add_wall((0.0, -2.0), (0.0, 2.0), radius=wall_radius)
    e_measured, duration = measure_collision(
        sim, lambda s: along_x(s, 0, wall_x=0.0, wall_radius=wall_radius), mass, m)
    assert e_measured == pytest.approx(0.8, rel=1e-3)
    assert duration == pytest.approx(m.contact_time(mass), rel=1e-2)


def test_rounded_corner_on_corner_acts_like_disk_on_disk():
    # two rounded squares, corners pointing at each other along x: one vertex–vertex
    # contact, counted once, so the stiffness, duration and restitution are the disk's
    r = 0.1
    square = sp.shapes.regular_polygon(4, 0.5, r)
    m = model(0.8)
    reach = 0.5  # core circumradius: the corner tip sits 0.5 from the centre along x
    reduced = square.mass(1.0) / 2
    sim = sp.Simulation(model=m, gravity=(0, 0), dt=m.contact_time(reduced) / 50)
    # regular_polygon points its first vertex along +y: turn by ∓π/2 to face ±x
    gap = 2 * r + 2 * reach + 0.01
    sim.add_grain(square, (-gap / 2, 0.0), angle=-math.pi / 2, velocity=(1.0, 0.0))
    sim.add_grain(square, (gap / 2, 0.0), angle=math.pi / 2, velocity=(-1.0, 0.0))
    e_measured, duration = measure_collision(
        sim, lambda s: along_x(s, 0, 1, reach_i=reach, reach_j=reach), reduced, m)
    assert e_measured == pytest.approx(0.8, rel=1e-3)
    assert duration == pytest.approx(m.contact_time(reduced), rel=1e-2)
    assert np.abs(sim.omegas).max() < 1e-9  # a central collision: no spin


@pytest.mark.parametrize("where", ["flat wall", "wall end"])
def test_rounded_corner_on_wall_acts_like_disk_on_wall(where):
    r, reach = 0.1, 0.5
    square = sp.shapes.regular_polygon(4, 0.5, r)
    m = model(0.8)
    mass = square.mass(1.0)
    sim = sp.Simulation(model=m, gravity=(0.0, 0.0), dt=m.contact_time(mass) / 50)
    sim.add_grain(square, (-reach - r - 0.01, 0.0), angle=-math.pi / 2, velocity=(1.0, 0.0))
    if where == "flat wall":
        sim.add_wall((0.0, -2.0), (0.0, 2.0))
    else:  # the end point of a wall lying along +x: the outlet corner of a silo
        sim.add_wall((0.0, 0.0), (3.0, 0.0))
    e_measured, duration = measure_collision(
        sim, lambda s: along_x(s, 0, reach_i=reach, wall_x=0.0), mass, m)
    assert e_measured == pytest.approx(0.8, rel=1e-3)
    assert duration == pytest.approx(m.contact_time(mass), rel=1e-2)


def _segment_distance(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


@pytest.mark.parametrize("partner", ["square", "wall"])
def test_a_disk_sliding_into_a_flat_face_feels_its_centre_every_step(partner):
    """A disk's one world vertex, its centre, is kept in the kernel's vertex array only at list
    builds; between builds every contact with a polygon or a wall must use where the centre is
    now. A disk sliding into a square's face (or a wall) at a slant, frictionless and
    undamped, within one list build until the spring has pushed it off (100 steps or more):
    after every step the force on it must be k_n δ, δ from the positions of that step (a
    stale vertex would hold δ at its value at the build)."""
    kn = 1e4
    m = sp.ContactModel(normal="spring", tangential="none", kn=kn)
    sim = sp.Simulation(model=m, gravity=(0.0, 0.0), dt=1e-4, threads=1,
                        domain=((-20.0, -20.0), (20.0, 20.0)))
    square = sp.shapes.rectangle(4.0, 2.0, 0.1)
    r = 0.5
    if partner == "square":
        sim.add_grain(square, (0.0, 0.0), density=1e6)  # heavy: it hardly moves
        top = 1.0 + 0.1
    else:
        sim.add_wall((-10.0, 0.0), (10.0, 0.0))
        top = 0.0
    d = sim.add_grain(sp.shapes.disk(r), (-1.0, top + r - 0.01), velocity=(2.0, -0.05))
    rebuilds = sim.list_rebuilds
    worst, checked = 0.0, 0
    for _ in range(300):
        sim.run(steps=1)
        c = sim.contact_forces()
        on = np.flatnonzero(c["i"] == d) if partner == "wall" else np.flatnonzero(
            (c["i"] == d) | (c["j"] == d))
        if len(on) == 0:  # pushed off the face
            break
        checked += 1
        f = c["force"][on[0]] * (1.0 if c["i"][on[0]] == d else -1.0)  # on the disk
        centre = sim.positions[d]
        if partner == "square":
            x0, y0 = sim.positions[0]
            theta = sim.angles[0]
            rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
            core = sim.positions[0] + square.vertices @ rot.T
            gap = min(_segment_distance(centre, core[k], core[(k + 1) % 4]) for k in range(4))
            delta = r + 0.1 - gap
        else:
            delta = r - _segment_distance(centre, np.array([-10.0, 0.0]), np.array([10.0, 0.0]))
        assert delta > 0
        worst = max(worst, abs(np.linalg.norm(f) - kn * delta) / (kn * delta))
    assert sim.list_rebuilds == rebuilds, "the test must stay within one list build"
    assert checked >= 100 and worst < 1e-9
