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


def _mixed_box(threads, count=96, seed=7):
    """Disks, pills, hexagons and cows dropped in rows into a walled box 20 d wide (the
    model of bench.mixed_pile); a Simulation on ``threads``, not yet run."""
    from spheropoly.shapes import load

    kinds = [sp.shapes.disk(0.5), load("pill"), load("hexagon"), load("cow")]
    model = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=3e5,
                            restitution=0.3, mu=0.5)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81), threads=threads)
    rng = np.random.default_rng(seed)
    for w in (((0, 0), (20, 0)), ((0, 0), (0, 30)), ((20, 0), (20, 30))):
        sim.add_wall(*w)
    for k in range(count):
        sim.add_grain(kinds[k % 4], (1.0 + 1.7 * (k % 11), 1.0 + 1.7 * (k // 11)),
                      angle=rng.uniform(0, 2 * np.pi))
    return sim


@pytest.mark.parametrize("threads", [1, 2])
def test_the_serial_twins_give_the_parallel_kernels_trajectory(threads, monkeypatch):
    """One-thread calls run the serial twins of the parallel kernels (kernels/serial.py):
    against the parallel kernels on one and on two threads, on a mixed pile with walls and
    friction."""
    from spheropoly.kernels import integrate, serial as twins

    calls = {"serial": 0, "parallel": 0}

    def counted(name, kernel):
        def call(*args):
            calls[name] += 1
            return kernel(*args)
        return call

    # which kernel each run really stepped on (the simulation looks them up at every call)
    monkeypatch.setattr(twins, "advance", counted("serial", twins.advance))
    monkeypatch.setattr(integrate, "advance", counted("parallel", integrate.advance))
    runs = []
    for serial in (True, False):
        sim = _mixed_box(1 if serial else threads)  # the twins, or the parallel kernels
        sim.serial_twins = serial  # on `threads` threads
        assert sim.serial_kernels() is serial
        before = dict(calls)
        sim.run(until=2.5)  # the drop, the impacts and a pile
        assert sim.step_count >= STEPS
        took = "serial" if serial else "parallel"
        assert calls[took] > before[took]
        assert calls["parallel" if serial else "serial"] == before["parallel" if serial
                                                                   else "serial"]
        runs.append(_state(sim))
        contacts = sim.contact_count()
    assert contacts > 60  # a pile that touches, itself and the walls
    assert runs[0][4][2] > 0  # and lost energy in its contacts
    _assert_same(*runs)


def test_one_thread_calls_and_small_tuned_scenes_take_the_serial_twins():
    import numba

    from spheropoly.simulation.reading import SERIAL_BELOW

    cores = numba.config.NUMBA_NUM_THREADS
    one = settle_scene("disk", n=SERIAL_BELOW + 200, threads=1)
    assert one.serial_kernels() and one.kernel_choice()["kernels"] == "serial (one thread)"
    small = settle_scene("disk", n=100, threads="auto")
    assert small.serial_kernels() and small.kernel_choice()["threads"] == "1 (serial kernels)"
    big = settle_scene("disk", n=SERIAL_BELOW, threads="auto")
    assert big.serial_kernels() is (cores == 1)  # a tuned count over [1, 2]: parallel
    two = settle_scene("disk", n=100, threads=2)
    assert two.serial_kernels() is (cores == 1)  # two threads asked for: parallel
    small.serial_twins = False
    assert not small.serial_kernels()
    assert small.kernel_choice()["kernels"] == "parallel (numba threads)"
