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
