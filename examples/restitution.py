"""Two disks collide head-on: the restitution asked for comes back.

    python examples/restitution.py
"""

import spheropoly as sp

for e in (0.3, 0.6, 0.9):
    model = sp.ContactModel(normal="spring-dashpot", restitution=e, kn=1e5)
    disk = sp.shapes.disk(0.5)
    reduced = disk.mass(1.0) / 2
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), dt=model.contact_time(reduced) / 50)
    sim.add_grain(disk, (-0.51, 0.0), velocity=(1.0, 0.0))
    sim.add_grain(disk, (0.51, 0.0), velocity=(-1.0, 0.0))
    sim.run(until=0.05)
    v = sim.velocities
    measured = (v[1, 0] - v[0, 0]) / 2.0
    print(f"asked e = {e:.2f}, measured {measured:.5f}, contact time "
          f"{model.contact_time(reduced):.4g}, energy lost {sim.energy()['dissipated']:.4f}")
