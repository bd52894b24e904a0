"""Kernel paths specialised to a scene give the trajectories of the general path.

A simulation picks its kernel paths from what the scene holds (``kernel_choice()`` names
them): every grain a disk → the pair loop's disk path without shape lookups; nothing that can
spin (frictionless disks) → no rotation update; a mixed scene takes neither. Each specialised
path is run here against the general path (``specialised_paths = False``; rotation forced on)
on the same scene for 10⁴ steps or more of a pile with walls, contacts and friction:
positions, angles, velocities and the energy ledger must agree to 1e-12 — in practice
bitwise, since the arithmetic is the same.
"""

import numpy as np
import pytest

import spheropoly as sp
from spheropoly.bench import mixed_pile, settle_scene

STEPS = 10_000


def _state(sim):
    e = sim.energy()
    return (sim.positions.copy(), sim.angles.copy(), sim.velocities.copy(),
            sim.omegas.copy(), np.array([e["kinetic"], e["elastic"], e["dissipated"]]))


def _assert_same(a, b):
    for x, y in zip(a, b):
        assert np.all(np.isfinite(x))
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_disks_only_path_gives_the_general_trajectory(threads):
    runs = []
    for specialised in (True, False):
        sim = settle_scene("disk", n=150, width=30.0, seed=2, threads=threads)
        sim.specialised_paths = specialised
        assert sim.disks_only_path() is specialised
        sim.run(steps=2 * STEPS)  # the drop, the impacts and a pile at rest
        runs.append(_state(sim))
        contacts = sim.contact_count()
    assert contacts > 100  # a pile that touches, itself and the walls
    assert runs[0][4][2] > 0  # and lost energy in contacts (friction, damping)
    _assert_same(*runs)


def test_a_mixed_scene_never_takes_the_disks_only_path():
    # a polygon sent to the disk routine would be a disk of its sweep radius: the choice is
    # what guards mixed scenes (their disk pairs keep the general dispatch's disk routine,
    # whose numbers the first test holds the disks-only path to)
    for specialised in (True, False):
        sim = mixed_pile()
        sim.specialised_paths = specialised
        assert not sim.disks_only_path()
        assert sim.kernel_choice()["contact_path"] == "vertex–edge spheropolygon"


def test_frictionless_disks_skip_the_rotation_update_and_lose_nothing():
    model = sp.ContactModel(normal="spring-dashpot", tangential="none", kn=1e5,
                            restitution=0.5)
    runs = []
    for rotate in (False, True):
        sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
        rng = np.random.default_rng(4)
        for k in range(80):
            sim.add_grain(sp.shapes.disk(rng.uniform(0.45, 0.55)),
                          (1.0 + 1.1 * (k % 8), 1.0 + 1.1 * (k // 8)))
        sim.add_wall((0.0, 0.0), (10.0, 0.0))
        sim.add_wall((0.0, 0.0), (0.0, 20.0))
        sim.add_wall((10.0, 0.0), (10.0, 20.0))
        sim.ensure_built()
        assert sim.kernel_choice()["rotation"] is False
        sim._rotate = rotate  # forced on: the general update, with zero torques
        sim.run(steps=STEPS)
        runs.append(_state(sim))
        contacts = sim.contact_count()
    assert contacts > 50
    _assert_same(*runs)
