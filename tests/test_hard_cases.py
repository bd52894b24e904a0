"""Hard cases: each one either runs stable and right, or stops with a message naming the cause.

docs/contact-model.md ("Hard cases") lists every case with what spheropoly does. Cases that
live elsewhere: the two-cow step and the box of thirty cows (test_energy_conservation.py),
rounded corner on corner and on a wall (test_collisions.py), an exploding state and a grain
leaving the domain (test_diagnostics.py).
"""

import math
import re

import numpy as np
import pytest
from collide import largest_energy_error
from contact_probe import PairProbe

import spheropoly as sp
from spheropoly.errors import ConfigError, SimulationError
from kernel_state import kernel, world_vertices

ELASTIC = sp.ContactModel(normal="spring", tangential="none", kn=1e5)


def _free(model=ELASTIC, **kw):
    return sp.Simulation(model=model, gravity=(0.0, 0.0), **kw)


def _kinetic(sim):
    return 0.5 * float((sim.masses * (sim.velocities ** 2).sum(1)).sum()
                       + (sim.inertias * sim.omegas ** 2).sum())


# ---- thin sweep radius against a wall of radius 0 ----------------------------------------

def _square_stack(kn, threads="auto"):
    square = sp.shapes.regular_polygon(4, 0.5, 1e-4)  # turned by 45°: sides horizontal
    side = math.sqrt(0.5)
    model = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=kn,
                            restitution=0.5, mu=0.5)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81), threads=threads)
    sim.add_wall((-3.0, 0.0), (3.0, 0.0))
    for k in range(5):
        sim.add_grain(square, (0.0, 1e-4 + side / 2 + k * (side + 2e-4)), angle=math.pi / 4)
    return sim


def test_stack_of_thin_squares_on_a_sharp_floor_stands():
    # Reported: the bottom square sank through the floor (its aligned corners lost their
    # contact under the previous counting rule). The weight on the floor, 5 m g, shared by
    # two corners gives δ = 5 m g / (2 k_n) = 1.23e-5 < r = 1e-4: the stack must stand there.
    sim = _square_stack(1e6)
    sim.run(until=1.5)
    mass = sim.masses[0]
    delta = 5 * mass * 9.81 / (2 * 1e6)
    bottom = float(world_vertices(sim)[:4, 1].min())  # lowest core vertex of the bottom square
    assert bottom == pytest.approx(1e-4 - delta, abs=2e-7)
    assert _kinetic(sim) < 1e-9


def test_stack_of_thin_squares_too_soft_stops_at_the_crossing():
    # k_n = 1e4: the static overlap 1.2e-3 would be 12 × the sweep radius, so the corners
    # cross the floor. The run must stop at the step of the crossing (the lowest vertex just
    # below y = 0, less than one step's travel) with a message naming the cure.
    sim = _square_stack(1e4)
    with pytest.raises(SimulationError, match=r"step \d+ .*core of grain 0 crossed wall 0.*"
                                              r"raise kn, lower dt or enlarge the sweep radius"):
        sim.run(until=1.0)
    bottom = float(world_vertices(sim)[:4, 1].min())
    assert -abs(sim.velocities[0, 1]) * sim.dt * 1.01 < bottom < 0.0


def test_a_stop_leaves_the_state_of_its_step_on_both_kernels():
    # The parallel kernel finishes a step and starts the next in one pass over the grains
    # (kernels/integrate.py): a step that flags a grain must not be followed by the start of
    # the next. The crossing stop above, on the serial twins and on the parallel kernels
    # (two threads), must come at the same step and leave the same state, to the bit.
    # Each stopped state must be the drift of the flagged step from the state of the steps
    # before it, to the bit — a start of the next step would have drifted the grains again.
    stops = []
    for twins in (True, False):
        sim = _square_stack(1e4, threads=1 if twins else 2)
        sim.serial_twins = twins
        assert sim.serial_kernels() is twins
        with pytest.raises(SimulationError, match=r"core of grain 0 crossed wall 0"):
            sim.run(until=1.0)
        bottom = float(world_vertices(sim)[:4, 1].min())  # just crossed: within a step's travel
        assert -abs(sim.velocities[0, 1]) * sim.dt * 1.01 < bottom < 0.0
        before = _square_stack(1e4, threads=1 if twins else 2)
        before.serial_twins = twins
        before.run(steps=sim.step_count)  # the steps before the flagged one: no stop
        half = 0.5 * sim.dt
        k = kernel(before)
        vel = before.velocities + half * k.acc  # velocity Verlet's first half kick, then drift
        omg = before.omegas + half * k.alp
        np.testing.assert_array_equal(sim.positions, before.positions + sim.dt * vel)
        np.testing.assert_array_equal(sim.angles, before.angles + sim.dt * omg)
        stops.append((sim.step_count, sim.positions.copy(), sim.velocities.copy(),
                      sim.angles.copy(), world_vertices(sim)[:20]))
    assert stops[0][0] == stops[1][0] > 0
    for serial, parallel in zip(stops[0][1:], stops[1][1:]):
        np.testing.assert_array_equal(serial, parallel)


def test_fast_grain_into_a_sharp_wall_stops_instead_of_passing():
    # A thin-radius square flying into a wall of radius 0 at a speed the soft spring cannot
    # stop within r: without the crossing guard it would tunnel through and fly on.
    square = sp.shapes.regular_polygon(4, 0.5, 2e-3)
    sim = sp.Simulation(model=sp.ContactModel(normal="spring", kn=1e3), gravity=(0.0, 0.0),
                        dt=2e-4)
    sim.add_wall((1.0, -3.0), (1.0, 3.0))
    sim.add_grain(square, (0.0, 0.0), velocity=(2.0, 0.0))
    with pytest.raises(SimulationError, match="crossed wall 0"):
        sim.run(until=1.0)
    assert sim.positions[0, 0] < 1.0  # stopped at the wall, not behind it


@pytest.mark.parametrize("fraction, message", [
    (1.0, r"grain 0 overlaps grain 1 by .*raise kn"),  # the overlap guard stops it first
    (3.0, r"the core of grain [01] crossed grain [01] "),  # overlaps allowed: the crossing guard
])
def test_grains_crossing_each_other_stop_with_both_named(fraction, message):
    cow = sp.shapes.load("cow")
    sim = _free(sp.ContactModel(normal="spring", kn=10.0), dt=1e-3,
                max_overlap_fraction=fraction)
    sim.add_grain(cow, (-1.2, 0.0), velocity=(3.0, 0.0))
    sim.add_grain(cow, (1.2, 0.0), angle=0.5, velocity=(-3.0, 0.0))
    with pytest.raises(SimulationError, match=message) as stop:
        sim.run(until=2.0)
    named = re.findall(r"grain (\d+)", str(stop.value))
    assert sorted(named[:2]) == ["0", "1"], stop.value  # both grains, each once


# ---- refusals at the start -----------------------------------------------------------------

def test_deep_overlap_at_start_is_refused():
    sim = _free()
    sim.add_grain(sp.shapes.disk(0.5), (0.0, 0.0))
    sim.add_grain(sp.shapes.disk(0.5), (0.6, 0.0))  # δ = 0.4, 0.8 × the sweep radius
    with pytest.raises(ConfigError, match="initial state: grain 0 overlaps grain 1"):
        sim.ensure_built()


def test_crossed_cores_at_start_are_refused():
    sim = _free()
    sim.add_grain(sp.shapes.load("cross"), (0.0, 0.0))
    sim.add_grain(sp.shapes.load("cross"), (0.3, 0.1), angle=0.4)
    with pytest.raises(ConfigError, match="initial state: the core of grain 0 crosses grain 1;"):
        sim.ensure_built()


@pytest.mark.parametrize("shape, position, angle", [
    ("pill", (0.0, 0.0), math.pi / 2),  # standing through the floor, both ends out of reach
    ("pill", (1.0, 0.3), 1.2),
    ("square", (0.0, 0.05), 0.0),  # its lower edge below the floor's line
    ("cow", (0.0, 0.1), 2.0),
])
def test_a_core_across_a_wall_at_start_is_refused_naming_grain_and_wall(shape, position, angle):
    sim = _free()
    sim.add_wall((5.0, 3.0), (5.0, 6.0))
    sim.add_wall((-4.0, 0.0), (4.0, 0.0))
    sim.add_grain(sp.shapes.disk(0.5), (-3.0, 2.0))
    sim.add_grain(sp.shapes.load(shape), position, angle=angle)
    with pytest.raises(ConfigError, match=r"initial state: the core of grain 1 \(at .*\) crosses "
                                          r"wall 1 \(\(-4, 0\)–\(4, 0\)\); move it clear"):
        sim.ensure_built()


def test_a_core_clear_of_the_wall_with_its_rounding_on_it_is_accepted():
    sim = _free()
    sim.add_wall((-4.0, 0.0), (4.0, 0.0))
    square = sp.shapes.load("square")
    half = float(np.abs(square.vertices[:, 1]).max())
    # the core's lowest edge 0.6 sweep radii above the floor: the rounding overlaps it by
    # 0.4 r, less than the half radius the overlap test allows at the start
    sim.add_grain(square, (0.0, half + 0.6 * square.radius))
    sim.ensure_built()
    assert sim.contact_count() >= 1


def test_fast_grain_near_its_sweep_radius_per_step_is_refused():
    pill = sp.shapes.pill(1.0, 0.02)
    sim = _free(dt=5e-5)
    sim.add_grain(pill, (0.0, 0.0), velocity=(90.0, 0.0))  # 4.5e-3 per step: 22 % of r
    with pytest.raises(ConfigError, match=r"moves .* more than 20 % of its sweep radius"):
        sim.ensure_built()


def test_dt_above_the_shape_bound_is_refused_and_at_the_bound_runs():
    # The bound is 10 steps per corner collision of the lightest effective contact mass
    # m_eff = m/(1 + m b²/I): for the cow b = 0.81, m_eff = 0.22 m.
    cow = sp.shapes.load("cow")
    m_eff = cow.mass(1.0) * cow.effective_mass_factor
    limit = math.pi * math.sqrt(0.5 * m_eff / 1e5) / 10
    sim = _free(dt=1.01 * limit)
    sim.add_grain(cow, (0.0, 0.0))
    with pytest.raises(ConfigError, match=r"grain 0 \(cow, effective contact mass .*use Δt < "):
        sim.ensure_built()
    sim = _free(dt=0.99 * limit)  # 10 steps per collision: stable, energy within a few %
    sim.add_grain(cow, (-0.9, 0.0), velocity=(0.5, 0.0), omega=1.0)
    sim.add_grain(cow, (0.9, 0.05), angle=2.0, velocity=(-0.5, 0.0))
    error, touching = largest_energy_error(sim, 1.0, every=2)  # 10 steps per collision
    assert error < 0.05 and touching > 0


def test_auto_dt_gives_a_corner_the_steps_of_a_disk():
    # A thin horizontal pill falls flat onto the end of a vertical wall under its tip: the
    # contact normal is vertical, its lever arm L/2 the largest a pill has, m_eff = m/4 for a
    # thin pill. A disk on a wall gets π·√(m/k)/(0.1·√(m/k)) = 31.4 steps; so must this
    # corner (the disk rule alone, Δt from m, would give it 16).
    length, r = 2.0, 0.02
    pill = sp.shapes.pill(length, r)
    sim = sp.Simulation(model=sp.ContactModel(normal="spring", kn=1e5), gravity=(0.0, 0.0))
    sim.add_wall((length / 2, -1.0), (length / 2, 0.0))
    sim.add_grain(pill, (0.0, r + 0.01), velocity=(0.0, -0.5))
    sim.ensure_built()
    m_eff = sim.masses[0] * pill.effective_mass_factor
    assert sim.dt == pytest.approx(0.1 * math.sqrt(m_eff / 1e5), rel=1e-12)
    assert sim.kernel_choice()["effective_mass_min"] == pytest.approx(m_eff)
    # the same scene, stepped through its collision (spheropoly verify reports the count)
    from spheropoly.studies.verification import corner_steps

    steps, disk_steps, factor = corner_steps(length, r, kn=1e5)
    assert factor == pill.effective_mass_factor
    assert steps == pytest.approx(disk_steps, abs=1.5)  # π/0.1 = 31.4


# ---- stiffness, mass and radius extremes -------------------------------------------------

def test_very_stiff_contact_keeps_restitution():
    from collide import along_x, head_on, measure_collision

    model = sp.ContactModel(normal="spring-dashpot", kn=1e9, restitution=0.5)
    disk = sp.shapes.disk(0.5)
    sim, reduced = head_on(disk, disk, model)
    e, duration = measure_collision(sim, lambda s: along_x(s, 0, 1), reduced, model)
    assert e == pytest.approx(0.5, rel=5e-3)
    assert duration == pytest.approx(model.contact_time(reduced), rel=5e-3)


def test_mass_ratio_of_a_million():
    # a light disk bouncing off a heavy one: Δt = auto follows the light one; momentum is
    # exact and the light disk comes back with its speed (elastic, heavy one barely moves)
    sim = _free()
    disk = sp.shapes.disk(0.5)
    sim.add_grain(disk, (0.0, 0.0), density=1e6)
    sim.add_grain(disk, (1.05, 0.0), velocity=(-1.0, 0.0))
    p0 = (sim.masses[:, None] * sim.velocities).sum(0)
    sim.run(until=0.3)
    p1 = (sim.masses[:, None] * sim.velocities).sum(0)
    assert np.abs(p1 - p0).max() < 1e-9 * np.abs(sim.masses * 1.0).max()
    ratio = 1e-6
    expected = (1 - ratio) / (1 + ratio)  # the light disk's rebound speed over its impact
    assert sim.velocities[1, 0] == pytest.approx(expected, rel=2e-3)


def test_near_sharp_triangles_collide_elastically():
    # tips 0.01 apart, closing at 0.2: δ_max ≈ v·√(m*/k) = 3e-5 < r = 1e-3
    tri = sp.shapes.regular_polygon(3, 0.5, 1e-3)
    sim = _free(sp.ContactModel(normal="spring", kn=1e6))
    sim.add_grain(tri, (-0.507, 0.0), angle=-math.pi / 2, velocity=(0.1, 0.0), omega=0.05)
    sim.add_grain(tri, (0.507, 0.02), angle=math.pi / 2, velocity=(-0.1, 0.0))
    error, touching = largest_energy_error(sim, 0.3)
    assert error < 5e-3 and touching > 0
    assert sim.velocities[0, 0] < 0.1 - 1e-3


def test_huge_sweep_radius_acts_like_a_disk():
    # A hexagon of core size 1e-3 swept by 0.5 is a disk to within 1e-3; hitting corner on
    # corner it must give the disk's restitution and duration. (Face on face it has the
    # spheropolygon model's flat contact: a contact at each end of the overlap, stiffer —
    # docs/contact-model.md.)
    from collide import along_x, head_on, measure_collision

    model = sp.ContactModel(normal="spring-dashpot", kn=1e5, restitution=0.7)
    round_hexagon = sp.shapes.regular_polygon(6, 1e-3, 0.5)
    sim, reduced = head_on(round_hexagon, round_hexagon, model, reach=1e-3, angle=math.pi / 6)
    e, duration = measure_collision(sim, lambda s: along_x(s, 0, 1, 1e-3, 1e-3), reduced, model)
    assert e == pytest.approx(0.7, rel=2e-3)
    assert duration == pytest.approx(model.contact_time(reduced), rel=2e-3)


# ---- degenerate geometry -----------------------------------------------------------------

def test_collinear_vertex_makes_no_bump():
    # a disk pressed into a flat side that has a vertex in the middle of it: sliding across
    # that vertex, U and the normal force must stay those of one flat contact
    square = sp.shapes.from_vertices([(-0.5, -0.5), (0.0, -0.5), (0.5, -0.5), (0.5, 0.5),
                                      (-0.5, 0.5)], 0.05)
    probe = PairProbe(square, sp.shapes.disk(0.3), kn=1e4)
    bottom = float(square.vertices[:, 1].min())  # the side, in the square's body frame
    y = bottom - 0.05 - 0.3 + 0.01  # δ = 0.01
    energies = []
    for x in np.linspace(-0.2, 0.2, 81):
        energy, _, code = probe.evaluate([0, 0, 0, x, y, 0])
        assert code == 0
        energies.append(energy)
    assert np.ptp(energies) < 1e-9 * max(energies)
    assert energies[0] == pytest.approx(0.5 * 1e4 * 0.01 ** 2, rel=1e-6)


def test_sliver_collides_like_its_mass_properties_say():
    sliver = sp.shapes.from_vertices([(0.0, 0.0), (2.0, 0.0), (1.0, 0.04)], 0.02)
    sim = _free(sp.ContactModel(normal="spring", kn=1e5))
    sim.add_grain(sliver, (0.0, 0.0), omega=3.0)
    sim.add_grain(sp.shapes.disk(0.3), (0.4, 0.6), velocity=(0.0, -0.5))
    p0 = (sim.masses[:, None] * sim.velocities).sum(0)
    error, touching = largest_energy_error(sim, 2.0)
    assert error < 5e-3 and touching > 0
    p1 = (sim.masses[:, None] * sim.velocities).sum(0)
    assert np.abs(p1 - p0).max() < 1e-12
    assert abs(sim.velocities[1, 1] + 0.5) > 1e-3  # they met


def test_long_thin_pills_spinning_into_each_other():
    pill = sp.shapes.pill(10.0, 0.05)
    assert pill.effective_mass_factor == pytest.approx(0.25, rel=0.02)
    sim = _free(sp.ContactModel(normal="spring", kn=1e5))
    sim.add_grain(pill, (0.0, 0.0), omega=2.0)
    sim.add_grain(pill, (5.5, 5.5), angle=1.0, velocity=(-0.3, -0.3), omega=-1.0)
    error, touching = largest_energy_error(sim, 3.0)
    assert error < 5e-3 and touching > 0


def test_vertex_exactly_at_the_reach_and_exactly_on_the_edge():
    probe = PairProbe(sp.shapes.rectangle(1.0, 1.0, 0.05), sp.shapes.disk(0.25))
    energy, forces, code = probe.evaluate([0, 0, 0, 0.0, 0.5 + 0.05 + 0.25, 0])
    assert (energy, code) == (0.0, 0) and np.all(forces == 0.0)  # touching: no force, no NaN
    sim = _free()
    sim.add_grain(sp.shapes.rectangle(1.0, 1.0, 0.05), (0.0, 0.0))
    sim.add_grain(sp.shapes.disk(0.25), (0.2, 0.5))  # its centre on the core edge
    # δ = 0.05 + 0.25 = 0.3 against the allowed 1 × the smaller sweep radius 0.05
    with pytest.raises(ConfigError, match=r"initial state: grain 0 overlaps grain 1 by 6\.00×"):
        sim.ensure_built()


def test_parallel_edges_sliding_past_each_others_ends():
    # Two rounded squares face to face with overlap δ; the upper slides along x past the
    # lower's end. Per step of 1e-4 the force may change by about k·Δx and no more: no jump
    # where a vertex leaves the other's edge.
    probe = PairProbe(sp.shapes.rectangle(1.0, 1.0, 0.05), sp.shapes.rectangle(1.0, 1.0, 0.05),
                      kn=1e4)
    y = 1.0 + 0.1 - 0.005
    forces = []
    for x in np.arange(0.5, 1.2, 1e-4):
        _, f, code = probe.evaluate([0, 0, 0, x, y, 0])
        assert code == 0
        forces.append(f[3:])
    step_change = np.abs(np.diff(np.array(forces), axis=0)).max(axis=0)
    assert step_change[:2].max() < 3 * 1e4 * 1e-4  # force: ≤ a few k·Δx
    assert step_change[2] < 3 * 1e4 * 1e-4 * 1.0  # torque: lever arms ≤ 1


def test_corner_into_a_notch_of_a_cow_conserves_energy():
    cow = sp.shapes.load("cow")
    tri = sp.shapes.regular_polygon(3, 0.3, 0.03)
    sim = _free()
    sim.add_grain(cow, (0.0, 0.0))
    sim.add_grain(tri, (0.0, -1.1), angle=0.0, velocity=(0.0, 0.8), omega=0.5)  # between legs
    error, touching = largest_energy_error(sim, 2.0)
    assert error < 5e-3 and touching > 0


def test_interlocking_crosses_and_stars_conserve_energy():
    cross, star = sp.shapes.load("cross"), sp.shapes.load("star")
    sim = _free()
    sim.add_grain(cross, (0.0, 0.0), omega=4.0)
    sim.add_grain(star, (1.45, 0.1), angle=0.3, velocity=(-0.4, 0.0), omega=-3.0)
    sim.add_grain(cross, (0.2, 1.3), angle=0.7, velocity=(0.0, -0.4), omega=2.0)
    error, touching = largest_energy_error(sim, 4.0)
    assert error < 5e-3 and touching > 0


# ---- piles --------------------------------------------------------------------------------

def test_grain_wedged_between_two_walls_is_in_equilibrium():
    # a square dropped into a 90° V of frictionless walls settles on its two sides; each wall
    # then carries m g/√2 normal to it, i.e. δ = m g /(√2 k_n) on each of its two contacts
    model = sp.ContactModel(normal="spring-dashpot", kn=1e5, restitution=0.3)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
    sim.add_wall((-2.0, 2.0), (0.0, 0.0))
    sim.add_wall((0.0, 0.0), (2.0, 2.0))
    square = sp.shapes.rectangle(0.6, 0.6, 0.05)
    sim.add_grain(square, (0.0, 0.6), angle=math.pi / 4)
    sim.run(until=3.0)
    assert _kinetic(sim) < 1e-14
    depth = sim.masses[0] * 9.81 / (math.sqrt(2) * 2 * 1e5)  # per contact, two per side
    # centre height: the square's half-diagonal direction along the V axis
    expected_y = math.sqrt(2) * (0.3 + 0.05 - depth)
    assert sim.positions[0, 1] == pytest.approx(expected_y, abs=1e-9)
    assert abs(sim.positions[0, 0]) < 1e-12


def test_mixed_pile_of_a_thousand_grains_rests_without_energy_creep():
    # 1000 disks, pills, hexagons and cows settled with friction, then held: once at rest the
    # kinetic energy must stay at round-off and the total energy must not creep (a contact
    # rule that switches terms at finite overlap pumps energy into a static pile)
    from spheropoly.bench import mixed_pile

    sim = mixed_pile()
    sim.run(until=4.0)
    scale = float((sim.masses * 9.81).sum())  # the pile's weight: energy per unit of height
    rest = sim.energy()
    sim.run(until=5.0)
    held = sim.energy()
    # nearly at rest (a few disks still roll on the floor: no rolling resistance), and over
    # the hold the motion only dies down, while the energy ledger (kinetic + elastic +
    # potential + dissipated) stays put: measured 2.3e-6 of the weight scale over the unit,
    # against ½k_nδ² ≈ 1e-3 (an estimate at this load) for every contact term that would
    # switch at a finite overlap, among thousands of contacts

    def motion(e):
        return e["kinetic"] + e["rotational"]

    assert motion(rest) < 1e-3 * scale
    assert motion(held) <= motion(rest)
    assert abs(held["total"] - rest["total"]) < 1e-5 * scale
