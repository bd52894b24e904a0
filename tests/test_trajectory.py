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
