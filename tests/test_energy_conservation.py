"""Elastic collisions of nonconvex grains conserve energy to the integrator's O(Δt²).

With the continuous counting rule (docs/contact-model.md) the only energy error left is
velocity Verlet's: it oscillates with an amplitude ∝ Δt² and does not drift. These tests
run the cases that showed jumps before (a two-cow contact, a box of thirty cows) and a
seeded property test over hundreds of binary collisions of the library shapes.
"""

import numpy as np
from collide import largest_energy_error
from contact_probe import LIBRARY, library_shape

import spheropoly as sp


def _two_cows(dt):
    cow = sp.shapes.load("cow", size=0.7)
    model = sp.ContactModel(normal="spring", tangential="none", kn=1e5)
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), dt=dt, domain=((-10, -10), (20, 20)))
    sim.add_grain(cow, (4.843787604136629, 0.8432810302100314), 1.8665203225628266,
                  (0.6172283495412576, 0.07519117265827718), 5.353626402394321)
    sim.add_grain(cow, (4.757141964027922, -0.03843316002088088), 2.031304081833596,
                  (1.0192878831580559, -0.6631440602512952), 3.0306473656347834)
    return sim


def test_two_cow_contact_keeps_its_energy():
    # The reported state (a deep contact: a third of the energy is elastic): one step used to
    # lose 11 % of the energy (a contact term vanished at a finite overlap). What a step changes
    # now is velocity Verlet's local error, smooth and ∝ Δt³: at the reported Δt = 4.9e-5 the
    # first step changes it by 8.4e-6 and the next ones by 1.4–1.9e-5; at Δt/2 by 2.8e-7 and
    # 1.6–2.3e-6. So: below 2e-5 at Δt (a lost term, ≥ 1e-2, cannot pass), below 1e-6 at
    # Δt/2, and over 200 steps of the collision the error falls at least 3× per halving (Δt²).
    for dt, bound in ((4.9e-5, 2e-5), (2.45e-5, 1e-6)):
        sim = _two_cows(dt)
        e0 = sim.energy()["total"]
        sim.advance(1)
        assert abs(sim.energy()["total"] - e0) / e0 < bound
    errors = []
    for dt in (4.9e-5, 2.45e-5):
        sim = _two_cows(dt)
        e0 = sim.energy()["total"]
        worst = 0.0
        for _ in range(40):
            sim.advance(round(5 * 4.9e-5 / dt))
            worst = max(worst, abs(sim.energy()["total"] - e0) / e0)
        errors.append(worst)
    assert errors[0] < 5e-4
    assert errors[0] / errors[1] > 3.0


def _cow_box(dt_factor, seed):
    cow = sp.shapes.load("cow", size=0.7)
    model = sp.ContactModel(normal="spring", tangential="none", kn=1e5)
    rng = np.random.default_rng(seed)
    probe = sp.Simulation(model=model, gravity=(0.0, 0.0))
    probe.add_grain(cow, (0.0, 0.0))
    dt = probe.ensure_built().dt * dt_factor
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), dt=dt, domain=((-2, -2), (12, 11)))
    for w in (((0, 0), (10, 0)), ((10, 0), (10, 9)), ((10, 9), (0, 9)), ((0, 9), (0, 0))):
        sim.add_wall(*w)
    for a in range(6):
        for b in range(5):
            sim.add_grain(cow, (1.0 + 1.6 * a, 1.0 + 1.75 * b), angle=rng.uniform(0, 2 * np.pi),
                          velocity=rng.normal(0, 1, 2), omega=rng.normal(0, 2))
    return sim


def _box_error(dt_factor, seed, duration=20.0):
    return largest_energy_error(_cow_box(dt_factor, seed), duration, every=500)[0]


def test_thirty_cows_in_an_elastic_box_conserve_energy():
    # Reported: 3 % at Δt = auto, 4 % at Δt/2, 1.1 % at Δt/4 (single-step jumps, no Δt
    # dependence). Now the error is Verlet's: each collision leaves ∝ (Δt/t_c)² of its energy,
    # with a random sign, so the box's error is a random walk over ~10² collisions and one
    # seed's value scatters by a factor 3 (seeds 1–5 at Δt = auto: 0.51–1.83e-3, mean
    # 1.06e-3; at Δt/2 3.7× less). The same box of disks of equal area at the same steps per
    # collision (the disk rule): 0.94–2.85e-3, mean 1.6e-3 over seeds 1–3 — the cow is no
    # longer worse than the disk. Asserted: mean below 1.3e-3, every seed below 2.5e-3, and
    # the sum over seeds at least 3× smaller at Δt/2 (Δt²: 4×).
    coarse = np.array([_box_error(1.0, seed) for seed in range(1, 6)])
    fine = np.array([_box_error(0.5, seed) for seed in range(1, 6)])
    assert coarse.mean() < 1.3e-3
    assert coarse.max() < 2.5e-3
    assert coarse.sum() / fine.sum() > 3.0


def _binary_collisions(dt_factor, pairs=160, seed=2026):
    """Pairs of random library shapes, far apart from each other, each pair flying at each
    other with random orientations, spins and impact parameters (elastic law, no gravity).
    Returns per-pair relative energy errors after the collisions and the largest one-step
    change of the total energy relative to the total."""
    rng = np.random.default_rng(seed)
    shapes = {name: library_shape(name) for name in LIBRARY}
    model = sp.ContactModel(normal="spring", tangential="none", kn=1e4)
    probe = sp.Simulation(model=model, gravity=(0.0, 0.0))
    for s in shapes.values():
        probe.add_grain(s, (0.0, 3.0 * len(probe.shapes)))
    dt = probe.ensure_built().dt * dt_factor
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), dt=dt,
                        domain=((-10, -10), (10 * 16 + 10, 10 * (pairs // 16) + 10)))
    for k in range(pairs):
        a, b = (shapes[n] for n in rng.choice(LIBRARY, 2))
        centre = np.array([10.0 * (k % 16), 10.0 * (k // 16)])
        u = rng.normal(size=2)
        u /= np.linalg.norm(u)
        side = np.array([-u[1], u[0]]) * rng.uniform(-0.4, 0.4)  # impact parameter
        gap = a.bounding_radius + b.bounding_radius + 0.1
        sim.add_grain(a, centre - 0.5 * gap * u + side, angle=rng.uniform(0, 2 * np.pi),
                      velocity=0.5 * u, omega=rng.normal(0, 2))
        sim.add_grain(b, centre + 0.5 * gap * u - side, angle=rng.uniform(0, 2 * np.pi),
                      velocity=-0.5 * u, omega=rng.normal(0, 2))

    def pair_energy():
        m, inertia = sim.masses, sim.inertias
        e = 0.5 * (m * (sim.velocities ** 2).sum(1) + inertia * sim.omegas ** 2)
        return e.reshape(pairs, 2).sum(1)

    before = pair_energy()
    total = sim.energy()["total"]
    worst_step = 0.0
    while sim.time < 1.5:
        sim.advance(1)
        now = sim.energy()["total"]
        worst_step = max(worst_step, abs(now - total))
        total = now
    assert sim.energy()["elastic"] == 0.0  # every collision is over
    return np.abs(pair_energy() - before) / before, worst_step / total


def test_binary_collisions_of_library_shapes_conserve_energy():
    # 160 collisions of every pairing of cow, star, cross, L, pill, triangle, hexagon and disk
    # (seeded: a failure names a reproducible state). Velocity Verlet's energy error over a
    # smooth collision is ∝ (Δt/t_c)² with t_c ≥ 22Δt at Δt = auto: a few 1e-3 at worst for
    # one collision (measured: 1.3e-3 for the worst of 160, median 1.6e-4, sum 3.4× smaller
    # at Δt/2, largest one-step change 3.2e-5 of the total). A contact term
    # switching at a finite overlap costs ½k_nδ², 1e-2–1e-1 of a collision's energy, at any
    # Δt. So: every collision within 5e-3, the sum of errors at least 3× smaller at Δt/2
    # (4× expected), and no single step moves the total by more than 1e-4 of it.
    coarse, step_coarse = _binary_collisions(1.0)
    fine, step_fine = _binary_collisions(0.5)
    assert coarse.max() < 5e-3, int(np.argmax(coarse))
    assert coarse.sum() / fine.sum() > 3.0
    assert max(step_coarse, step_fine) < 1e-4
