"""Scene 2 — a gas of rounded hexagons in a square box: spheropoly against LAMMPS (BODY).

1024 rounded regular hexagons (``regular_polygon(6, R, 0.1 R)`` scaled to an area-equivalent
diameter d = 1, so R = 0.493 d, rounding r = 0.0493 d), areal density 1, on a 32 × 32
lattice at random angles in a square box of side L = √(N A / φ) with φ = 0.6 (L = 36.6 d),
walls on all four sides (spheropoly has no periodic boundaries), no gravity, random
velocities (each component normal with σ = 1 d per time unit, zero mean), no spin.

Contact law (the same numbers in both engines): k_n = 1e6, a linear dashpot with one
coefficient γ_n = c_n = 2ζ√(m* k_n), m* = m/2, ζ = ζ(e = 0.9) of spheropoly's repulsive-only
law (README.md), no friction and no tangential force (spheropoly tangential "none"; LAMMPS
μ = 0, c_t = 0), no cohesion (LAMMPS k_na = 0, cutoff 0), delta_ua = 1 (≥ half an edge: the
contact-length scaling j_a of LAMMPS stays 1). Walls: the same k_n and c_n.
Δt = spheropoly's auto step for the hexagons, used by both.

LAMMPS's neighbour cut-off for these bodies is the sum of the core enclosing radii (2R),
without the rounding: contacts out to 2(R + r) are found only through the skin, and a skin of
0.1 d missed head-on vertex–face contacts (energy gains of ~100×). Skins of 0.3 and 0.4 d are
tried (README.md, "LAMMPS skin").
"""

import math

import numpy as np
from common import WORK, run_lammps, timed_spheropoly

KN = 1e6
E_REF = 0.9
PHI = 0.6
SIDE = 32  # lattice side: N = SIDE²
SIGMA_V = 1.0  # velocity spread [d/time]
ROUNDING = 0.1  # rounding radius / circumradius
HAVE_MPI = True  # run.py sets False when mpirun is missing: the 2-rank run is skipped


def _package(package):
    """spheropoly itself, or the copy given (benchmarks/compare.py imports versions side by
    side under names of their own)."""
    if package is None:
        import spheropoly as package
    return package


def hexagon(package=None):
    base = _package(package).shapes.regular_polygon(6, 1.0, ROUNDING)
    return base.scaled(1.0 / base.equivalent_diameter)


def damping(shape, package=None):
    """γ_n = c_n [force·time/length] for two equal hexagons (m* = m/2, density 1)."""
    zeta = _package(package).model.damping_ratio_for_restitution(E_REF)
    return 2 * zeta * math.sqrt(0.5 * shape.area * KN)


def build(side=SIDE, seed=0, package=None):
    """The spheropoly Simulation of the gas (built, not run) and the box side L [d];
    ``package``: a copy of spheropoly to build it with (default: spheropoly)."""
    sp = _package(package)
    shape = hexagon(sp)
    n = side * side
    box = math.sqrt(n * shape.area / PHI)
    spacing = box / side
    if spacing <= 2 * shape.bounding_radius:
        raise AssertionError("lattice too tight for the hexagons")
    rng = np.random.default_rng(seed)
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    pos = (ij + 0.5) * spacing
    vel = rng.normal(0.0, SIGMA_V, (n, 2))
    vel -= vel.mean(0)
    model = sp.ContactModel(normal="spring-dashpot", tangential="none", kn=KN,
                            gamma_n=damping(shape, sp))
    sim = sp.Simulation(model=model, gravity=(0.0, 0.0), dt="auto",
                        domain=((-1.0, -1.0), (box + 1.0, box + 1.0)))
    sim.add_grains(shape, pos, angles=rng.uniform(0, 2 * math.pi, n), velocities=vel)
    for a, b in (((0, 0), (box, 0)), ((box, 0), (box, box)), ((box, box), (0, box)),
                 ((0, box), (0, 0))):
        sim.add_wall(a, b)
    sim.ensure_built()
    return sim, box


def kinetic(sim):
    e = sim.energy()
    return e["kinetic"], e["rotational"]


def run_spheropoly(steps, side=SIDE, threads=2):
    """Time ``steps`` steps of the gas in spheropoly (kernel loop only); also returns the
    simulation and its start state (for the LAMMPS data file)."""
    start = {}

    def make():
        sim, box = build(side)
        start.update(pos=sim.positions.copy(), ang=sim.angles.copy(),
                     vel=sim.velocities.copy(), omg=sim.omegas.copy(), ke=kinetic(sim), box=box)
        return sim

    sim, out = timed_spheropoly(make, steps, threads)
    out.update(box=start["box"], ke0=start["ke"], ke1=kinetic(sim))
    return out, sim, start


def write_data(sim, start, box, path):
    """LAMMPS data file, atom_style body rounded/polygon 6 6: mass and centroid per grain,
    core vertices in the box frame relative to the centroid, the in-plane inertia tensor,
    the rounding diameter 2r; velocities with angular momenta (units: d, density 1)."""
    from spheropoly.io.export import inertia_tensor

    shape = sim.unique_shapes[0]
    verts0 = np.asarray(shape.vertices, float).reshape(-1, 2)
    n = len(start["pos"])
    lines = ["LAMMPS data file: rounded hexagon gas from spheropoly (units: d)", "",
             f"{n} atoms", f"{n} bodies", "1 atom types", "",
             f"-1.0 {box + 1.0:.12g} xlo xhi", f"-1.0 {box + 1.0:.12g} ylo yhi",
             "-0.5 0.5 zlo zhi", "", "Atoms # body", ""]
    mass, inertia = sim.masses, sim.inertias
    for k in range(n):
        x, y = start["pos"][k]
        lines.append(f"{k + 1} 1 1 {mass[k]:.12g} {x:.12g} {y:.12g} 0")
    lines += ["", "Bodies", ""]
    for k in range(n):
        th = float(start["ang"][k])
        c, s = math.cos(th), math.sin(th)
        v = verts0 @ np.array([[c, s], [-s, c]])
        ixx, iyy, izz, ixy = inertia_tensor(shape, inertia[k], th)
        lines += [f"{k + 1} 1 {6 + 3 * len(v) + 1}", str(len(v)),
                  f"{ixx:.12g} {iyy:.12g} {izz:.12g} {ixy:.12g} 0 0"]
        lines += [f"{a:.12g} {b:.12g} 0" for a, b in v]
        lines.append(f"{2 * shape.radius:.12g}")
    lines += ["", "Velocities", ""]
    for k in range(n):
        vx, vy = start["vel"][k]
        lines.append(f"{k + 1} {vx:.12g} {vy:.12g} 0 0 0 {inertia[k] * start['omg'][k]:.12g}")
    path.write_text("\n".join(lines) + "\n")


def lammps_script(data_name, dt, steps, box, c_n, skin, procs=(1, 1)):
    return f"""# scene 2: rounded hexagon gas (spheropoly benchmarks/peers)
units lj
dimension 2
boundary f f p
atom_style body rounded/polygon 6 6
processors {procs[0]} {procs[1]} 1
comm_modify vel yes
read_data {data_name}
# c_n c_t mu delta_ua cutoff; pair_coeff k_n k_na
pair_style body/rounded/polygon {c_n:.10g} 0.0 0.0 1.0 0.0
pair_coeff * * {KN} 0.0
fix wx all wall/body/polygon {KN} {c_n:.10g} 0.0 xplane 0.0 {box:.12g}
fix wy all wall/body/polygon {KN} {c_n:.10g} 0.0 yplane 0.0 {box:.12g}
fix move all nve/body
fix flat all enforce2d
neighbor {skin} bin
neigh_modify delay 0 every 1 check yes
timestep {dt!r}
compute tb all temp/body
compute_modify tb extra/dof 0
variable etr atom 0.5*mass*(vx*vx+vy*vy)
compute tra all reduce sum v_etr
variable ekin equal c_tb*3*count(all)/2
thermo_style custom step atoms c_tra v_ekin
thermo_modify norm no
thermo {steps}
run {steps}
"""


def run_scene(steps, side=SIDE, threads=2, log=print, lammps=True, skins=(0.3, 0.4)):
    """Scene 2 in both engines. Returns (rows, notes, details)."""
    n = side * side
    log(f"scene 2: {n} rounded hexagons, gas at φ = {PHI}, {steps} steps")
    sph, sim, start = run_spheropoly(steps, side, threads)
    log(f"  spheropoly ({sph['threads']} threads): {sph['particle_steps_per_second']:.3g} "
        f"particle-steps/s (kernel {sph['kernel_seconds']:.1f} s)")
    rows = [{"scene": "hexagons", "engine": "spheropoly",
             "settings": f"{n} hexagons, Δt = {sph['dt']:.3g}, {steps} steps, "
                         f"{sph['threads']} numba threads, skin {sph['skin']}",
             "particle_steps_per_second": sph["particle_steps_per_second"],
             "others_load": sph["others_load"]}]
    details = {"spheropoly": sph, "c_n": damping(sim.unique_shapes[0])}
    if threads > 1:  # the same gas on one thread: how far two threads help, beside LAMMPS's ranks
        one, _, _ = run_spheropoly(steps, side, 1)
        log(f"  spheropoly (1 thread): {one['particle_steps_per_second']:.3g} particle-steps/s")
        gain = sph["particle_steps_per_second"] / one["particle_steps_per_second"]
        rows.append({"scene": "hexagons", "engine": "spheropoly",
                     "settings": f"the same, 1 numba thread (two threads: {gain:.2f}× this)",
                     "particle_steps_per_second": one["particle_steps_per_second"],
                     "others_load": one["others_load"]})
        details["spheropoly_1_thread"] = one
    if not lammps:
        return rows, [], details
    WORK.mkdir(parents=True, exist_ok=True)
    data = WORK / f"hexagons_{n}.data"
    write_data(sim, start, sph["box"], data)
    c_n = details["c_n"]
    runs = []
    tune = max(200, steps // 4)
    tuning = []
    for skin in skins:
        r = run_lammps(lammps_script(data.name, sph["dt"], tune, sph["box"], c_n, skin),
                       f"hex_skin{skin}")
        r.update(skin=skin)
        tuning.append(r)
        log(f"  LAMMPS skin {skin}: {r['particle_steps_per_second']:.3g} particle-steps/s")
    skin = max(tuning, key=lambda r: r["particle_steps_per_second"])["skin"]
    for label, ranks, procs in (("1 rank", 1, (1, 1)), ("2 MPI ranks (processors 2 1 1)", 2,
                                                        (2, 1))):
        if ranks > 1 and not HAVE_MPI:
            continue
        r = run_lammps(lammps_script(data.name, sph["dt"], steps, sph["box"], c_n, skin, procs),
                       f"hex_r{ranks}", ranks=ranks)
        r.update(settings=f"{label}, skin {skin} d")
        runs.append(r)
        log(f"  LAMMPS {label}: {r['particle_steps_per_second']:.3g} particle-steps/s "
            f"(loop {r['loop_seconds']:.1f} s)")
    best = max(runs, key=lambda r: r["particle_steps_per_second"])
    for r in runs:
        rows.append({"scene": "hexagons", "engine": "LAMMPS", "settings": r["settings"],
                     "particle_steps_per_second": r["particle_steps_per_second"],
                     "best": r is best, "command": r["command"],
                     "others_load": r["others_load"]})
    rows[0]["ratio"] = sph["particle_steps_per_second"] / best["particle_steps_per_second"]
    if len(runs) == 2:  # how far the second rank helps, beside spheropoly's second thread
        gain = runs[1]["particle_steps_per_second"] / runs[0]["particle_steps_per_second"]
        rows[-1]["settings"] += f" (2 ranks: {gain:.2f}× 1 rank)"
    th = runs[0]["thermo"]
    l0, l1 = th[0], th[-1]
    s0, s1 = sum(sph["ke0"]), sum(sph["ke1"])
    notes = [
        (f"hexagons, kinetic energy after {steps} steps / at the start (translation + rotation): "
        f"spheropoly {s1 / s0:.4f} (rotation {sph['ke1'][1] / s0:.3f} of the start), LAMMPS "
        f"{l1['v_ekin'] / l0['v_ekin']:.4f} (rotation {(l1['v_ekin'] - l1['c_tra']) / l0['v_ekin']:.3f});"
        f" start KE {s0:.6g} / {l0['v_ekin']:.6g}"),
        "hexagons, LAMMPS skin tuning (1 rank, " + f"{tune} steps): " + ", ".join(
            f"{t['skin']} d → {t['particle_steps_per_second']:.3g}" for t in tuning)
        + " particle-steps/s",
    ]
    details.update(lammps_runs=runs, lammps_tuning=tuning, ratio=rows[0]["ratio"])
    return rows, notes, details
