"""Trajectory files: what is written is what is read back, contact forces included."""

import numpy as np
import pytest

import spheropoly as sp
from spheropoly.io.trajectory import Trajectory, TrajectoryWriter


def _settled_box(n=12, seed=0):
    """Disks settled in a frictional box: at rest, the walls carry their weight."""
    rng = np.random.default_rng(seed)
    model = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e5,
                            restitution=0.3, mu=0.5)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
    shapes = [sp.shapes.disk(r) for r in rng.uniform(0.4, 0.5, n)]
    pos = [(0.6 + 1.05 * (k % 4), 0.6 + 1.05 * (k // 4)) for k in range(n)]
    sim.add_grains(shapes, pos, angles=rng.uniform(0, 6.3, n))
    for a, b in (((0, 0), (4.4, 0)), ((0, 0), (0, 6)), ((4.4, 0), (4.4, 6))):
        sim.add_wall(a, b)
    sim.run(until=3.0)
    return sim


def test_frames_read_back_as_written(tmp_path):
    sim = _settled_box()
    w = TrajectoryWriter(tmp_path / "t.h5", sim, ["disk"] * sim.n_grains, attrs={"note": "x"})
    w.save(sim)
    sim.run(steps=50)
    w.save(sim)
    w.close()
    with Trajectory(tmp_path / "t.h5") as t:
        assert len(t) == 2 and t.attrs["note"] == "x"
        f = t.frame(-1)
        assert f["time"] == sim.time
        for name, value in (("positions", sim.positions), ("angles", sim.angles),
                            ("velocities", sim.velocities), ("omegas", sim.omegas)):
            assert np.array_equal(f[name], value), name
        assert [s.radius for s in t.shapes] == [s.radius for s in sim.shapes]
        assert t.walls.shape == (3, 5)


def test_saved_contact_forces_balance_the_weight(tmp_path):
    sim = _settled_box()
    w = TrajectoryWriter(tmp_path / "t.h5", sim, ["disk"] * sim.n_grains)
    w.save(sim)
    w.close()
    with Trajectory(tmp_path / "t.h5") as t:
        f = t.frame(0)
    weight = float(sim.masses.sum()) * 9.81
    on_walls = f["contact_force"][f["contact_wall"]].sum(axis=0)
    # at rest the walls push the grains up by exactly their weight, and grain pairs cancel
    assert on_walls[1] == pytest.approx(weight, rel=2e-3)
    assert abs(on_walls[0]) < 2e-3 * weight
    assert (~f["contact_wall"]).sum() >= 8  # the pile's inner contacts are there too
    per_grain = np.zeros((sim.n_grains, 2))
    for (i, j), force, wall in zip(f["contact_pair"], f["contact_force"], f["contact_wall"]):
        per_grain[i] += force
        if not wall:
            per_grain[j] -= force
    # each grain: contact forces + gravity ≈ 0 (at rest to 1 % of its weight)
    resid = per_grain + np.outer(sim.masses, [0.0, -9.81])
    assert np.abs(resid).max() < 0.01 * float(sim.masses.max()) * 9.81


def test_a_grain_at_rest_puts_its_weight_on_the_floor():
    model = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e5,
                            restitution=0.3, mu=0.5)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
    cow = sp.shapes.load("cow")
    sim.add_grain(cow, (1.0, 0.6), angle=0.1)
    sim.add_wall((-5.0, 0.0), (5.0, 0.0))
    sim.run(until=4.0)
    force, torque = sim.wall_loads()
    weight = float(sim.masses[0]) * 9.81
    assert force[0, 1] == pytest.approx(-weight, rel=1e-9)  # pushed down by the cow's weight
    assert abs(force[0, 0]) < 1e-9 * weight
    # the resultant acts below the centre of mass (at rest: no net torque on the grain), so
    # about the floor's midpoint (0, 0) the torque is x_c · (−W)
    assert torque[0] == pytest.approx(-weight * sim.positions[0, 0], rel=1e-9)


def test_a_box_at_rest_puts_its_whole_weight_on_the_bottom():
    """Frictionless side walls carry no vertical load: the bottom carries all of it."""
    rng = np.random.default_rng(2)
    # frictionless everywhere (walls take the grains' law names): the side walls can carry
    # no vertical load
    smooth = sp.ContactModel(normal="spring-dashpot", tangential="none", kn=1e5,
                             restitution=0.3, mu=0.0)
    sim = sp.Simulation(model=smooth, gravity=(0.0, -9.81))
    shapes = [sp.shapes.disk(r) for r in rng.uniform(0.35, 0.5, 30)]
    pos = [(0.6 + 1.05 * (k % 5) + rng.uniform(-0.05, 0.05), 0.6 + 1.05 * (k // 5))
           for k in range(30)]
    sim.add_grains(shapes, pos)
    for a, b in (((0, 0), (5.4, 0)), ((0, 0), (0, 9)), ((5.4, 0), (5.4, 9))):
        sim.add_wall(a, b)
    sim.run(until=12.0)
    force, _ = sim.wall_loads()
    weight = float(sim.masses.sum()) * 9.81
    assert force[0, 1] == pytest.approx(-weight, rel=2e-4)  # measured 5e-5 (still ringing)
    assert abs(force[1, 1]) < 1e-9 * weight and abs(force[2, 1]) < 1e-9 * weight
    assert force[1, 0] == pytest.approx(-force[2, 0], rel=1e-3)  # side pushes balance
