"""Statics, conservation laws, convergence orders and friction, on analytic cases."""

import math

import numpy as np
import pytest

import spheropoly as sp
from kernel_state import kernel, world_vertices


def gas(model, n_side=4, integrator="verlet", dt=None, speed=1.0, seed=3, spin=2.0,
        threads="auto"):
    """A free gas of mixed shapes (cows, pills, hexagons, disks, stars) without gravity."""
    rng = np.random.default_rng(seed)
    kinds = [sp.shapes.load("cow"), sp.shapes.load("pill"),
             sp.shapes.regular_polygon(6, 0.4, 0.08), sp.shapes.disk(0.45),
             sp.shapes.load("star")]
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), integrator=integrator,
                        dt="auto" if dt is None else dt, domain=((-20, -20), (26, 26)),
                        threads=threads)
    for a in range(n_side):
        for b in range(n_side):
            sim.add_grain(kinds[(a * n_side + b) % len(kinds)], (1.9 * a, 1.9 * b),
                          angle=rng.uniform(0, 2 * np.pi), velocity=rng.normal(0, speed, 2),
                          omega=rng.normal(0, spin))
    return sim


def momenta(sim):
    m = sim.masses
    p = (m[:, None] * sim.velocities).sum(0)
    x, v = sim.positions, sim.velocities
    orbital = (m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])).sum()
    lz = float(orbital + (sim.inertias * sim.omegas).sum())
    return p, lz


def test_square_resting_flat_is_in_static_equilibrium():
    r, half = 0.05, 0.45
    square = sp.shapes.rectangle(2 * half, 2 * half, r)
    m = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e5,
                        restitution=0.3, mu=0.5)
    sim = sp.Simulation(model=m, gravity=(0.0, -9.81))
    mass = square.mass(1.0)
    delta_eq = mass * 9.81 / (2 * 1e5)  # two corner contacts share the weight
    sim.add_grain(square, (0.0, half + r - delta_eq))
    sim.add_wall((-3.0, 0.0), (3.0, 0.0))
    sim.run(until=1.0)
    assert abs(sim.positions[0, 0]) < 1e-12
    assert abs(sim.angles[0]) < 1e-12 and abs(sim.omegas[0]) < 1e-12
    assert sim.positions[0, 1] == pytest.approx(half + r - delta_eq, abs=1e-9)
    assert np.abs(sim.velocities[0]).max() < 1e-9
    assert sim.contact_count() == 1  # one grain–wall pair, two vertex–edge contacts


def test_momentum_conserved_in_a_frictional_gas():
    m = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=2e4,
                        restitution=0.7, mu=0.4)
    sim = gas(m)
    p0, l0 = momenta(sim)
    scale_p = float((sim.masses * np.hypot(*sim.velocities.T)).sum())
    sim.run(until=1.5)
    p1, l1 = momenta(sim)
    assert sim.energy()["dissipated"] > 0.05 * (sim.energy()["kinetic"] + 1e-12)  # collisions
    assert np.abs(p1 - p0).max() < 1e-12 * scale_p
    assert abs(l1 - l0) < 1e-10 * (abs(l0) + scale_p * 5)


def _mixed_shapes():
    return [sp.shapes.load("cow"), sp.shapes.load("pill"), sp.shapes.regular_polygon(6, 0.4, 0.08),
            sp.shapes.disk(0.45), sp.shapes.load("star")]


def _energy_error(dt, seed, duration=0.3):
    """Largest |E(t) − E(0)| / E(0) over a short elastic (N.2, frictionless) gas run."""
    kinds = _mixed_shapes()
    rng = np.random.default_rng(seed)
    m = sp.ContactModel(normal="spring", tangential="none", kn=1e5)
    sim = sp.Simulation(model=m, gravity=(0.0, 0.0), dt=dt, domain=((-20, -20), (26, 26)))
    for a in range(4):
        for b in range(4):
            sim.add_grain(kinds[(a * 4 + b) % len(kinds)], (1.9 * a, 1.9 * b),
                          angle=rng.uniform(0, 2 * np.pi), velocity=rng.normal(0, 3, 2),
                          omega=rng.normal(0, 2))
    e0 = sim.energy()["total"]
    worst = 0.0
    steps = int(round(duration / dt))
    for _ in range(30):
        sim.advance(steps // 30)
        worst = max(worst, abs(sim.energy()["total"] - e0))
    return worst / e0, sim


def test_elastic_gas_with_cows_conserves_energy_with_dt_squared_drift():
    # 16 grains (cows, pills, hexagons, disks, stars), ~50 collisions each run; the error of
    # single runs is noisy (which collision happens at which phase), so we add four seeds
    dts = np.array([2e-4, 1e-4, 5e-5])
    total = np.zeros(3)
    for seed in (4, 5, 6, 7):
        errors = [_energy_error(dt, seed)[0] for dt in dts]
        total += errors
    slope = np.polyfit(np.log(dts), np.log(total), 1)[0]
    assert total[0] / 4 < 1e-3
    assert 1.6 < slope < 3.0  # Δt²


def test_crossing_corners_conserve_energy():
    # Seed 3 holds two cow corners that cross tip to tip: the once-only vertex–vertex rule
    # alone switched between one and two contacts there at a finite overlap (a jump of
    # ½k_nδ², 3.5 % of the energy, whatever Δt). With the shared-corner term (contact.py)
    # the error shrinks as Δt² like everywhere else.
    dts = np.array([2e-4, 1e-4, 5e-5])
    errors = [_energy_error(dt, seed=3)[0] for dt in dts]
    assert errors[0] < 3e-3 and errors[-1] < 2e-4
    assert np.polyfit(np.log(dts), np.log(errors), 1)[0] > 1.5


def _oscillator_error(integrator, dt, t_end=0.2):
    """A disk pressed into the floor by gravity oscillates harmonically (N.2, δ > 0 always):
    y(t) = y_eq + A cos(ωt), ω = √(k/m)."""
    disk = sp.shapes.disk(0.5)
    kn = 1e4
    m = sp.ContactModel(normal="spring", kn=kn)
    mass = disk.mass(1.0)
    omega = math.sqrt(kn / mass)
    y_eq = 0.5 - mass * 9.81 / kn
    amplitude = 0.5 * mass * 9.81 / kn
    sim = sp.Simulation(model=m, gravity=(0.0, -9.81), integrator=integrator, dt=dt)
    sim.add_grain(disk, (0.0, y_eq + amplitude))
    sim.add_wall((-2.0, 0.0), (2.0, 0.0))
    steps = int(round(t_end / dt))
    sim.run(steps=steps)
    exact = y_eq + amplitude * math.cos(omega * steps * dt)
    return abs(sim.positions[0, 1] - exact) / amplitude


@pytest.mark.parametrize("integrator, order", [("euler", 1), ("verlet", 2), ("gear5", 5)])
def test_integrator_convergence_order(integrator, order):
    dts = [4e-4, 2e-4, 1e-4] if order < 5 else [1.6e-3, 8e-4, 4e-4]
    errs = [_oscillator_error(integrator, dt) for dt in dts]
    measured = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert measured == pytest.approx(order, abs=0.35)


def _block_on_incline(theta_deg, mu=0.5, until=1.0):
    """A rounded block on a plane tilted by θ (gravity tilted instead of the wall)."""
    theta = math.radians(theta_deg)
    g = 9.81
    block = sp.shapes.rectangle(1.0, 0.5, 0.05)
    m = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e6,
                        restitution=0.3, mu=mu)
    sim = sp.Simulation(model=m, gravity=(g * math.sin(theta), -g * math.cos(theta)),
                        domain=((-5, -2), (60, 5)))
    mass = block.mass(1.0)
    delta = mass * g * math.cos(theta) / (2 * 1e6)
    sim.add_grain(block, (0.0, 0.25 + 0.05 - delta))
    sim.add_wall((-3.0, 0.0), (60.0, 0.0))
    sim.run(until=0.1)  # let the contact settle into its sticking or sliding state
    x0, t0, v0 = sim.positions[0, 0], sim.time, sim.velocities[0, 0]
    sim.run(until=until)
    return sim, x0, t0, v0, g * (math.sin(theta) - mu * math.cos(theta))


def test_cundall_strack_holds_a_block_below_the_friction_angle():
    sim, x0, _, _, _ = _block_on_incline(20.0)  # tan 20° = 0.36 < μ = 0.5
    assert abs(sim.positions[0, 0] - x0) < 1e-6  # the spring holds: no creep
    assert abs(sim.velocities[0, 0]) < 1e-5
    assert abs(sim.angles[0]) < 1e-4


def test_cundall_strack_block_slides_with_coulomb_acceleration():
    sim, x0, t0, v0, a_theory = _block_on_incline(40.0)  # tan 40° = 0.84 > μ
    t = sim.time - t0
    a_measured = 2 * (sim.positions[0, 0] - x0 - v0 * t) / t**2
    assert a_measured == pytest.approx(a_theory, rel=1e-2)
    assert abs(sim.angles[0]) < 1e-3  # slides without tipping


def test_same_input_same_trajectory_bitwise_for_any_thread_count(monkeypatch):
    # thread counts fixed by the simulation (a numba.set_num_threads call would be undone by
    # the tuner at the next kernel call), and at least two of them: with one thread only
    # the test would compare a run with itself
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two numba threads to compare one with two")
    m = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=2e4,
                        restitution=0.7, mu=0.4)
    from spheropoly.simulation.stepping import Stepping

    original, used = Stepping._kernel, []

    def counted(self, *args):  # the thread count each kernel call really ran on
        used.append(numba.get_num_threads())
        return original(self, *args)

    monkeypatch.setattr(Stepping, "_kernel", counted)
    runs = []
    for threads in (2, 1, 2):
        used.clear()
        sim = gas(m, threads=threads)
        sim.run(until=0.5)
        assert sim.kernel_choice()["threads"] == f"{threads} (fixed)"
        assert used and set(used) == {threads}, (threads, sorted(set(used)))
        runs.append((sim.positions.copy(), sim.angles.copy(), sim.velocities.copy()))
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("omega", [3.0, -250.0, 500.0])
def test_turned_frame_follows_the_angle(omega):
    """The force kernel's vertices are made from a stored frame turned to the angle now
    (kernels/frames.py: no sincos per step; Taylor cos/sin of θ − θ_f; the stored frame
    turned the same way plus renormalisation once the grain has turned REFRESH = 0.02 rad —
    every 67th step at ω = 3, every step at ω = −250 —; turns of 0.03 rad or more exact: the
    last case). After 20 000 steps of free spin its vertices must match the shape at the
    integrated angle to ~1e-13 of its size — the rounding of θ itself — and the stored frame
    must stay of unit length."""
    sim = sp.Simulation(model=sp.ContactModel(normal="spring", tangential="none", kn=1e4),
                        gravity=(0.0, 0.0), dt=1e-4)
    shape = sp.shapes.regular_polygon(5, 0.2, 0.5)  # round: 0.05 rad per step is allowed
    sim.add_grain(shape, (0.0, 0.0), angle=0.3, omega=omega)
    sim.run(steps=20_000)
    theta = sim.angles[0]
    assert theta == pytest.approx(0.3 + omega * 2.0, rel=1e-12)
    c, s = math.cos(theta), math.sin(theta)
    body = kernel(sim).packed.vertices[:shape.n_vertices]
    expected = sim.positions[0] + body @ np.array([[c, s], [-s, c]])
    assert np.abs(world_vertices(sim)[:shape.n_vertices] - expected).max() < 1e-12
    assert abs(math.hypot(*kernel(sim).g_rot[0, :2]) - 1.0) < 1e-14


def _dropped_pile(model, threads):
    """Mixed grains dropped into a walled box: grain–grain and grain–wall contacts that
    dissipate (dashpots, friction)."""
    rng = np.random.default_rng(9)
    kinds = [sp.shapes.load("cow"), sp.shapes.load("pill"), sp.shapes.disk(0.5),
             sp.shapes.regular_polygon(5, 0.5, 0.05)]
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81), dt="auto", threads=threads,
                        domain=((-1, -1), (9, 20)))
    for wall in (((0, 0), (8, 0)), ((0, 0), (0, 18)), ((8, 0), (8, 18))):
        sim.add_wall(*wall)
    for k in range(40):
        sim.add_grain(kinds[k % 4], (0.8 + 1.6 * (k % 5), 1.0 + 1.9 * (k // 5)),
                      angle=rng.uniform(0, 2 * np.pi), velocity=rng.normal(0, 0.5, 2))
    return sim


def test_energy_ledger_is_bitwise_for_any_thread_count():
    """The ledger (dissipated and elastic energy) is summed per grain in list order and then
    exactly (math.fsum), so one and two threads give the same numbers to the last bit — as the
    trajectory does. Thread counts are fixed (threads=…), not left to the tuner."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two numba threads to compare one with two")
    m = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=5e5,
                        restitution=0.5, mu=0.5)
    runs = []
    for threads in (2, 1):
        sim = _dropped_pile(m, threads)
        sim.run(until=0.4)
        assert sim.kernel_choice()["threads"] == f"{threads} (fixed)"
        runs.append((sim.energy(), sim.positions.copy(), sim.omegas.copy()))
    (e2, x2, w2), (e1, x1, w1) = runs
    assert np.array_equal(x1, x2) and np.array_equal(w1, w2)
    assert e1 == e2  # every entry, bitwise
    assert e1["dissipated"] > 0 and e1["elastic"] > 0  # the pile touched and lost energy
