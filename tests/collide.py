"""Helper for binary-collision tests: restitution and contact duration along a line."""

import numpy as np


def measure_collision(sim, gap_and_rate, reduced_mass, model, max_steps=200_000):
    """Step through one collision; returns (restitution, contact duration [time]).

    ``gap_and_rate(sim)`` returns the overlap δ [length] and its rate δ̇ [length/time] along
    the line of the collision, from the geometry of the scene. Start: δ crosses 0; end: the
    unclipped law k δ + γ δ̇ crosses 0 (the grains part there); both linearly interpolated
    between steps. Restitution: −δ̇ after / δ̇ before.
    """
    gamma = model.damping(reduced_mass)
    delta, rate = gap_and_rate(sim)
    assert delta < 0 and rate > 0, "start apart and approaching"
    rate_in = rate
    t_start = t_end = None
    prev_t, prev_delta, prev_f = sim.time, delta, model.kn * delta + gamma * rate
    for _ in range(max_steps):
        sim.advance(1)
        delta, rate = gap_and_rate(sim)
        f = model.kn * delta + gamma * rate
        if t_start is None and delta > 0:
            t_start = prev_t + sim.dt * (-prev_delta) / (delta - prev_delta)
        elif t_start is not None and prev_f > 0 >= f:
            t_end = prev_t + sim.dt * prev_f / (prev_f - f)
        if t_end is not None and delta < -0.01:
            break
        prev_t, prev_delta, prev_f = sim.time, delta, f
    assert t_end is not None, "the collision did not end"
    return -rate / rate_in, t_end - t_start


def along_x(sim, i, j=None, reach_i=0.0, reach_j=0.0, wall_x=None, wall_radius=0.0):
    """gap_and_rate for bodies meeting along x: grain i on the left of grain j (or of a wall
    at x = wall_x when j is None, i moving +x). ``reach`` = core tip distance from the centre
    along x (0 for disks); sweep radii come from the shapes."""
    ri = sim.shapes[i].radius
    if j is None:
        gap = wall_x - (sim.positions[i, 0] + reach_i)
        return ri + wall_radius - gap, float(sim.velocities[i, 0])
    rj = sim.shapes[j].radius
    gap = (sim.positions[j, 0] - reach_j) - (sim.positions[i, 0] + reach_i)
    return ri + rj - gap, float(sim.velocities[i, 0] - sim.velocities[j, 0])


def head_on(shape_i, shape_j, model, dt_per_contact=50, speed=1.0, density=1.0, reach=0.0,
            angle=0.0, **sim_kw):
    """Two grains head-on along x, 0.02 apart; returns (sim, reduced mass)."""
    import spheropoly as sp

    mi, mj = shape_i.mass(density), shape_j.mass(density)
    reduced = mi * mj / (mi + mj)
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0),
                        dt=model.contact_time(reduced) / dt_per_contact, **sim_kw)
    gap = shape_i.radius + shape_j.radius + 2 * reach + 0.02
    sim.add_grain(shape_i, (-gap / 2, 0.0), angle=angle, velocity=(speed, 0.0), density=density)
    sim.add_grain(shape_j, (gap / 2, 0.0), angle=angle + np.pi, velocity=(-speed, 0.0),
                  density=density)
    return sim, reduced


def largest_energy_error(sim, until, every=20):
    """(largest |E(t) − E(0)| / E(0) of the total energy, ledger included, and the most
    grain pairs seen in contact at once), sampled every ``every`` steps up to ``until``
    [time]. The second tells a test that the bodies did meet: an energy bound on a run
    without a collision proves nothing."""
    e0 = sim.energy()["total"]
    worst = 0.0
    touching = 0
    while sim.time < until:
        sim.run(steps=every)
        worst = max(worst, abs(sim.energy()["total"] - e0) / e0)
        touching = max(touching, sim.contact_count())
    return worst, touching
