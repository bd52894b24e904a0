"""Coarse-grained stress against its exact properties: it integrates to the contact virial,
and a horizontal cut through a packing at rest carries the weight above it."""

import math

import numpy as np
import pytest

import spheropoly as sp
from spheropoly.analysis.stress import coarse_grained, contact_branches
from spheropoly.io.trajectory import Trajectory, TrajectoryWriter


@pytest.fixture(scope="module")
def packing(tmp_path_factory):
    """Polydisperse disks and pills at rest in a frictionless box."""
    rng = np.random.default_rng(4)
    # frictionless everywhere (walls take the grains' law names): the side walls can carry
    # no vertical load
    smooth = sp.ContactModel(normal="spring-dashpot", tangential="none", kn=1e5,
                             restitution=0.3, mu=0.0)
    sim = sp.Simulation(model=smooth, gravity=(0.0, -9.81))
    shapes = [sp.shapes.disk(r) if k % 3 else sp.shapes.pill(0.5, 0.3)
              for k, r in enumerate(rng.uniform(0.35, 0.5, 48))]
    pos = [(0.7 + 1.1 * (k % 6) + rng.uniform(-0.05, 0.05), 0.7 + 1.1 * (k // 6))
           for k in range(48)]
    sim.add_grains(shapes, pos, angles=rng.uniform(0, 6.3, 48))
    width = 6.8
    for a, b in (((0, 0), (width, 0)), ((0, 0), (0, 12)), ((width, 0), (width, 12))):
        sim.add_wall(a, b)
    sim.run(until=12.0)
    path = tmp_path_factory.mktemp("stress") / "t.h5"
    w = TrajectoryWriter(path, sim, ["g"] * sim.n_grains)
    w.save(sim)
    w.close()
    with Trajectory(path) as t:
        return t.frame(0), t.masses, t.walls, width


def test_the_stress_field_integrates_to_the_contact_virial(packing):
    frame, masses, walls, width = packing
    start, branch, f = contact_branches(frame, walls)
    virial = (f[:, :, None] * branch[:, None, :]).sum(0)
    assert virial[0, 0] > 0 and virial[1, 1] > 0  # compression positive
    h = 0.1
    xs = np.arange(-3.0, width + 3.0, h)
    ys = np.arange(-3.0, 12.0, h)
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    for kernel in ("gaussian", "lucy"):
        cg = coarse_grained(frame, masses, walls, grid, width=0.6, kernel=kernel)
        total = cg["contact_stress"].sum(0) * h * h
        # measured: 9e-9 (Gaussian), 3e-7 (Lucy) of the largest component on this grid
        assert np.allclose(total, virial, rtol=1e-5, atol=1e-5 * np.abs(virial).max()), kernel
        assert cg["density"].sum() * h * h == pytest.approx(masses.sum(), rel=1e-3)


def test_a_horizontal_cut_carries_the_weight_above_it(packing):
    frame, masses, walls, width = packing
    w = 0.4
    for y0 in (2.0, 3.5, 5.0):
        xs = np.linspace(-2.5, width + 2.5, 1200)
        line = np.column_stack([xs, np.full_like(xs, y0)])
        cg = coarse_grained(frame, masses, walls, line, width=w)
        carried = np.trapezoid(cg["stress"][:, 1, 1], xs)
        # the coarse-grained mass above the cut: Σ m_i P(y_i + wξ > y0), ξ a unit normal
        above = sum(m * 0.5 * math.erfc((y0 - y) / (w * math.sqrt(2)))
                    for m, y in zip(masses, frame["positions"][:, 1]))
        assert carried == pytest.approx(9.81 * above, rel=1e-3), y0  # measured 6–8e-5
