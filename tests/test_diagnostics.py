"""Refusals and stop diagnoses: one clear message naming grains, step and cause."""

import numpy as np
import pytest

import spheropoly as sp
from spheropoly.errors import ConfigError, SimulationError
from kernel_state import kernel

DISK = sp.shapes.disk(0.5)
MODEL = sp.ContactModel(normal="spring-dashpot", restitution=0.5, kn=1e5)


def test_auto_dt_is_a_tenth_of_sqrt_m_over_k():
    sim = sp.Simulation(model=MODEL)
    sim.add_grain(DISK, (0, 0), density=2.0)
    sim.ensure_built()
    assert sim.dt == pytest.approx(0.1 * np.sqrt(DISK.mass(2.0) / 1e5), rel=1e-12)
    assert sim.kernel_choice()["dt"] == sim.dt


def test_too_large_dt_is_refused_with_the_bound():
    sim = sp.Simulation(model=MODEL, dt=0.01)
    sim.add_grain(DISK, (0, 0))
    with pytest.raises(ConfigError, match=r"Δt = 0.01 is too large .* use Δt < 0.000\d+"):
        sim.ensure_built()


def test_too_fast_grain_is_refused():
    sim = sp.Simulation(model=MODEL, dt=1e-4)
    sim.add_grain(DISK, (0, 0), velocity=(2000.0, 0.0))
    with pytest.raises(ConfigError, match="grain 0 moves 0.2 per step"):
        sim.ensure_built()


def test_deep_overlap_stops_with_grains_step_and_cause():
    soft = sp.ContactModel(normal="spring", kn=50.0)
    sim = sp.Simulation(model=soft, gravity=(0.0, 0.0), dt=1e-3)
    sim.add_grain(DISK, (-0.6, 0.0), velocity=(5.0, 0.0))
    sim.add_grain(DISK, (0.6, 0.0), velocity=(-5.0, 0.0))
    with pytest.raises(SimulationError, match=r"step \d+ .*grain 0 overlaps grain 1 by .*raise kn"):
        sim.run(until=1.0)


def test_non_finite_state_stops_with_a_diagnosis():
    sim = sp.Simulation(model=MODEL, gravity=(0.0, -9.81))
    sim.add_grain(DISK, (0.0, 0.5))
    sim.ensure_built()
    kernel(sim).vel[0, 0] = np.nan  # what an exploding run looks like to the kernel
    with pytest.raises(SimulationError, match=r"step 1 .*grain 0 has a non-finite .*Δt"):
        sim.run(steps=5)


def test_leaving_the_domain_stops_with_a_diagnosis():
    sim = sp.Simulation(model=MODEL, gravity=(0.0, -9.81), domain=((-2, -2), (2, 2)))
    sim.add_grain(DISK, (0.0, 0.0))
    with pytest.raises(SimulationError, match=r"grain 0 left the domain .*add walls"):
        sim.run(until=2.0)


def _rows_on_a_floor(model, spacing, floor, shrink):
    """30 disks in rows of 6, ``spacing`` apart [length], over a wall at height ``floor``;
    built, and with ``shrink`` its lists cut to 4 pairs and 4 features (far too few)."""
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
    for k in range(30):
        sim.add_grain(DISK, (spacing * (k % 6), spacing * (k // 6) + 0.5))
    sim.add_wall((-1, floor), (7, floor))
    sim.ensure_built()
    if shrink:
        sim._alloc_lists(len(kernel(sim).pos), pairs=4, features=4)
    return sim


def test_list_overflow_grows_lists_and_keeps_the_result():
    friction = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e5,
                               restitution=0.5, mu=0.5)

    def run(capacity):
        sim = _rows_on_a_floor(friction, 1.01, 0.0, capacity)
        if capacity:
            sim._call(0, compute_only=True)  # (the kernel call alone: its overflow left)
        sim.run(until=0.3)
        return np.column_stack([sim.positions, sim.velocities, sim.omegas]), \
            len(kernel(sim).pair_i)

    grown, capacity = run(True)
    plain, _ = run(False)
    assert capacity > 4
    assert np.array_equal(grown, plain)


def test_a_force_recomputation_grows_lists_too_small_for_the_scene():
    # refresh() (after place(), a wall switched, grains taken out) and the build compute the
    # lists and forces without a step: lists too small for the scene must grow there as in a
    # step, not leave the forces of the pairs that fitted
    def pile(shrink):
        sim = _rows_on_a_floor(MODEL, 0.99, 0.005, shrink)  # in contact: rows and floor
        if shrink:
            sim.refresh()
        return sim

    small, plain = pile(True), pile(False)
    assert plain.contact_count() > 40
    assert small.contact_count() == plain.contact_count()
    assert len(kernel(small).pair_i) > 4
    np.testing.assert_array_equal(kernel(small).acc, kernel(plain).acc)


def test_bad_model_and_arguments():
    with pytest.raises(ConfigError, match=r"\[normal\]: unknown law 'hertz'"):
        sp.ContactModel(normal="hertz", kn=1.0)
    with pytest.raises(ConfigError, match="exactly one of restitution"):
        sp.ContactModel(normal="spring-dashpot", kn=1.0)
    with pytest.raises(ConfigError, match=r"\[mu\]: the 'cundall-strack' law needs mu > 0"):
        sp.ContactModel(normal="spring", tangential="cundall-strack", kn=1.0)
    with pytest.raises(ConfigError, match=r"\[restitution\]: must lie in \(0.20"):
        sp.ContactModel(restitution=0.1, kn=1.0)
    # a scene file's kn = "auto" is not a Python value: one line saying what to do instead
    with pytest.raises(ConfigError, match=r"\[kn\]: 'auto' is a scene-file value .*auto_stiffness"):
        sp.ContactModel(restitution=0.5, kn="auto")
    with pytest.raises(ConfigError, match=r"\[kn\]: must be a finite number > 0, got '5e5'"):
        sp.ContactModel(restitution=0.5, kn="5e5")
    with pytest.raises(ConfigError, match=r"\[integrator\]: unknown 'rk4'"):
        sp.Simulation(model=MODEL, integrator="rk4")
    with pytest.raises(ConfigError, match=r"\[skin\]: must be None .* got -0.1"):
        sp.Simulation(model=MODEL, skin=-0.1)  # a negative gap would lose contacts
    sim = sp.Simulation(model=MODEL)
    with pytest.raises(ConfigError, match="sweep radius 0"):
        sim.add_grain(sp.shapes.regular_polygon(4, 1.0, 0.0), (0, 0))


def test_kernel_choice_reports_the_cheapest_exact_path():
    frictionless = sp.Simulation(model=MODEL)
    frictionless.add_grain(DISK, (0, 0))
    choice = frictionless.kernel_choice()
    assert choice["contact_path"] == "disks only (no shape lookups)"
    frictionless.specialised_paths = False  # the check: general dispatch, disk pairs fast
    assert frictionless.kernel_choice()["contact_path"] == "disk–disk fast path"
    assert choice["rotation"] is False and choice["tangential_history"] is False
    friction = sp.ContactModel(normal="spring-dashpot", tangential="cundall-strack", kn=1e5,
                               restitution=0.5, mu=0.5)
    cows = sp.Simulation(model=friction)
    cows.add_grain(sp.shapes.load("cow"), (0, 0))
    choice = cows.kernel_choice()
    assert choice["contact_path"] == "vertex–edge spheropolygon"
    assert choice["rotation"] is True and choice["tangential_history"] is True


def test_per_grain_arrays_of_the_wrong_length_are_named():
    sim = sp.Simulation(model=MODEL)
    pos = [(0.0, 0.0), (2.0, 0.0), (4.0, 0.0)]
    with pytest.raises(ConfigError, match=r"add_grains \[angles\]: expected 3 values \(one per "
                                          r"grain\), got shape \(2,\)"):
        sim.add_grains(DISK, pos, angles=[0.0, 1.0])
    with pytest.raises(ConfigError, match=r"\[velocities\]: expected 3 × 2 values"):
        sim.add_grains(DISK, pos, velocities=[(0.0, 0.0)] * 4)
    with pytest.raises(ConfigError, match=r"\[positions\]: expected N × 2 values"):
        sim.add_grains(DISK, [0.0, 1.0, 2.0])
    with pytest.raises(ConfigError, match=r"\[omegas\]: expected numbers"):
        sim.add_grains(DISK, pos, omegas=["fast"] * 3)
    assert sim.n_grains == 0  # nothing half-added
    assert list(sim.add_grains(DISK, pos, angles=[0.0, 1.0, 2.0], density=[1, 2, 3])) == [0, 1, 2]
    assert sim.add_grain(DISK, (6.0, 0.0)) == 3
