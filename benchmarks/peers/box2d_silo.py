"""Scene 3 — a clogging silo (Goldberg, Carlevaro & Pugnaloni, J. Stat. Mech. 2018, 113201):
wall seconds per permanent clog, spheropoly against Box2D.

Silo 20 d wide with a flat bottom and a centred outlet of 3 d, N monodisperse disks (d = 1,
density 1), friction μ = 0.5 grain–grain and grain–wall, restitution e = 0.3, gravity
g = 9.81 (time unit √(d/9.81)·√9.81, so √(d/g) = 1/√9.81 time units). Constant head: every
grain that falls 3 d below the outlet is put back at rest at a random free spot in the top
10 d of the silo (bounding circles 0.05 d apart, 60 tries per grain, else it waits).

Clog rules (spheropoly.studies.campaign), checked every 0.05 time units: a clog is permanent
when no grain has left for 157 √(d/g), or when the grains in the silo (centre above the
outlet plane) have been at rest — kinetic energy (translation + rotation) per grain below
1e-4 m g d — for 5 √(d/g) with no exit meanwhile. Then a local restart: the grains in the silo
whose centres lie within (outlet + 2 d) of the outlet centre are taken out and put back at
rest at the top (they are not exits). An avalanche s = the exits between two permanent clogs.

Wall time per clog: from the opening of the outlet (the filling is excluded for both) to the
last clog, divided by the number of clogs.

Engines:
  spheropoly: ``run_campaign`` with the scene of ``silo_scene`` (linear spring–dashpot,
    k_n = --kn, Cundall–Strack with k_t = k_n, Δt = auto), numba threads = 2.
  Box2D (pybox2d 2.3.10): dynamic circle bodies, static edges for the walls, a static edge
    as the gate, Δt = 0.025 √(d/g), 8 velocity and 3 position iterations, density 1,
    friction 0.5, restitution 0.3, sleeping enabled (Box2D's default); the bodies are woken
    when the gate opens and after each restart.
"""

import csv
import math
import time
from contextlib import contextmanager

import numpy as np
from common import WORK, foreign_load

from spheropoly.analysis.clogging import mean_avalanche
from spheropoly.studies import checkpoint
from spheropoly.scenes.silo import free_spots

G = 9.81
UNIT = 1.0 / math.sqrt(G)  # √(d/g) in time units
WIDTH = 20.0
OUTLET = 3.0
MU = 0.5
RESTITUTION = 0.3
NO_EXIT = 157 * UNIT
REST_TIME = 5 * UNIT
REST_ENERGY = 1e-4
CHECK = 0.05
REMOVE_DEPTH = 3.0
HEADROOM = 15.0  # silo height above the expected pile [d]


def silo_height(n):
    """Wall height that holds ``n`` disks (packing ~0.8) plus HEADROOM [d]."""
    return math.ceil(n * math.pi / 4 / (WIDTH * 0.8) + HEADROOM)


#: spheropoly's speed levers for this silo (docs/benchmarks.md, benchmarks/silo_levers.py):
#: k_n from the silo's load (largest static overlap 0.5 % of d), a silo at rest for 0.3 time
#: units sleeps, twice the automatic time step
LEVERS = {"kn": "auto", "overlap": 0.005, "sleep_after": 0.3, "dt_factor": 2.0}


def silo_scene(n, kn, seed, overlap=None, dt_factor=1.0):
    """The spheropoly scene dict (spheropoly/io/scene_file.py schema)."""
    scene = {
        "silo": {"width": WIDTH, "height": float(silo_height(n)), "outlet": OUTLET},
        "grains": {"count": n, "diameter": 1.0, "dispersion": 0.0, "shape": "disk"},
        "model": {"normal": "spring-dashpot", "tangential": "cundall-strack", "kn": kn,
                  "restitution": RESTITUTION, "mu": MU},
        "run": {"dt": "auto", "seed": seed},
    }
    if overlap is not None:
        scene["model"]["overlap"] = overlap
    if dt_factor != 1.0:
        scene["run"]["dt_factor"] = dt_factor
    return scene


def summarize(sizes, seconds, clogs):
    """⟨s⟩ ± standard error (spheropoly.analysis.clogging.mean_avalanche) and wall time."""
    mean, err, _ = mean_avalanche(sizes)
    return {"clogs": int(clogs), "mean_avalanche": mean,
            "mean_avalanche_error": err, "avalanches": [int(x) for x in sizes],
            "wall_seconds": seconds,
            "wall_seconds_per_clog": seconds / clogs if clogs else float("nan")}


# ---- spheropoly ------------------------------------------------------------------------------
@contextmanager
def _opening_clock(stamps):
    """Record the wall time at which each silo's outlet opens (Silo.open, wrapped in this
    process only)."""
    from spheropoly.scenes import silo as silo_mod

    original = silo_mod.Silo.open

    def timed_open(self):
        stamps.append(time.perf_counter())
        return original(self)

    silo_mod.Silo.open = timed_open
    try:
        yield
    finally:
        silo_mod.Silo.open = original


def run_spheropoly(n, clogs, kn, seed, threads=2, log=print, max_time=None, levers=False):
    import numba

    from spheropoly.studies.campaign import ClogRules, run_campaign

    numba.set_num_threads(threads)
    rules = ClogRules(clogs=clogs, max_time=max_time or 400.0 * clogs, restart="local",
                      no_exit_time=NO_EXIT, rest_time=REST_TIME, rest_energy=REST_ENERGY,
                      check_every=CHECK, sleep_after=LEVERS["sleep_after"] if levers else 0.0)
    out = WORK / f"campaign_{n}_{seed}{'_levers' if levers else ''}"
    scene = (silo_scene(n, LEVERS["kn"], seed, LEVERS["overlap"], LEVERS["dt_factor"])
             if levers else silo_scene(n, kn, seed))
    stamps = []
    with _opening_clock(stamps), foreign_load() as load:
        summary = run_campaign(scene, out, rules, overwrite=True)
    end = time.perf_counter()
    seconds = end - stamps[0]
    got = summary["clogs"]
    with open(out / "avalanches.csv") as f:
        sizes = [int(r["avalanche"]) for r in csv.DictReader(f)]
    res = summarize(sizes, seconds, got)
    # written by this campaign just now
    blob = checkpoint.load(out / "checkpoint.npz", "campaign")
    res["kn_resolved"] = float(blob["silo"].sim.model.kn)
    res.update(ended_by=summary["ended_by"], dt=summary["dt"],
               discharge_time=summary["discharge_time"], exits=summary["exits"],
               kernel_seconds=summary["timings"]["kernel_seconds"],
               particle_steps=summary["timings"]["particle_steps"],
               campaign_wall_seconds_with_fill=summary["timings"]["wall_seconds"],
               threads=numba.get_num_threads(), out=str(out.relative_to(WORK.parent)),
               others_load=load["cores"])
    log(f"  spheropoly{' (levers)' if levers else ''}: {got} clogs, ⟨s⟩ = {res['mean_avalanche']:.1f} ± "
        f"{res['mean_avalanche_error']:.1f}, {res['wall_seconds_per_clog']:.2f} wall s per clog "
        f"(discharge {res['discharge_time']:.0f} time units)")
    return res


# ---- Box2D -----------------------------------------------------------------------------------
class Box2DSilo:
    """The silo in Box2D; lengths in d, times in spheropoly's time unit (g = 9.81)."""

    def __init__(self, n, seed, dt=0.025 * UNIT, vel_iters=8, pos_iters=3):
        import Box2D as b2

        self.b2 = b2
        self.n = n
        self.height = float(silo_height(n))
        self.rng = np.random.default_rng(seed)
        self.dt, self.vel_iters, self.pos_iters = dt, vel_iters, pos_iters
        self.world = b2.b2World(gravity=(0.0, -G), doSleep=True)
        self.time = 0.0
        lo, hi = WIDTH / 2 - OUTLET / 2, WIDTH / 2 + OUTLET / 2
        walls = self.world.CreateStaticBody()
        for a, b in (((0, 0), (0, self.height)), ((WIDTH, 0), (WIDTH, self.height)),
                     ((0, 0), (lo, 0)), ((hi, 0), (WIDTH, 0))):
            walls.CreateFixture(b2.b2FixtureDef(shape=b2.b2EdgeShape(vertices=[a, b]),
                                                friction=MU, restitution=RESTITUTION))
        self.gate = self.world.CreateStaticBody()
        self.gate.CreateFixture(b2.b2FixtureDef(shape=b2.b2EdgeShape(vertices=[(lo, 0), (hi, 0)]),
                                                friction=MU, restitution=RESTITUTION))
        self.bodies = []
        self.exited = np.zeros(n, bool)
        self.waiting = []  # exited grains waiting for room at the top
        self.lift_waiting = []  # grains lifted by a restart, waiting for room
        self.mass = math.pi / 4  # density 1, d = 1
        self.inertia = self.mass / 8  # m r² / 2

    # geometry helpers
    def _state(self):
        pos = np.array([b.position for b in self.bodies]).reshape(-1, 2)
        active = np.array([b.active for b in self.bodies], bool)
        return pos, active

    def _free_spots(self, count, y_low, y_high, occupied, gap=0.05):
        # spheropoly's own placement rule (spheropoly.scenes.silo.free_spots), unit disks
        return free_spots(self.rng, WIDTH, [0.5 + gap] * count, y_low, y_high, occupied)

    def _add(self, x, y):
        b2 = self.b2
        body = self.world.CreateDynamicBody(position=(x, y),
                                            angle=float(self.rng.uniform(0, 2 * math.pi)))
        body.CreateFixture(b2.b2FixtureDef(shape=b2.b2CircleShape(radius=0.5), density=1.0,
                                           friction=MU, restitution=RESTITUTION))
        self.bodies.append(body)

    def step(self, t):
        k = max(1, round(t / self.dt))
        for _ in range(k):
            self.world.Step(self.dt, self.vel_iters, self.pos_iters)
        self.time += k * self.dt

    def kinetic_per_grain(self, inside_only=True):
        """Kinetic energy (translation + rotation) per grain / (m g d) of the active grains
        (with ``inside_only``: those above the outlet plane); ∞ if none."""
        e, count = 0.0, 0
        for b in self.bodies:
            if not b.active or (inside_only and b.position[1] < 0.0):
                continue
            v = b.linearVelocity
            e += 0.5 * self.mass * (v[0] * v[0] + v[1] * v[1]) + 0.5 * self.inertia * \
                b.angularVelocity ** 2
            count += 1
        return e / (self.mass * G * count) if count else math.inf

    def wake(self):
        for b in self.bodies:
            if b.active:
                b.awake = True

    # procedure
    def fill(self, max_time=60.0, max_settle=3.0, settle_energy=1e-3):
        """Batches at random free spots in a band 5 d deep just above the pile; each falls
        0.3 time units before the next; then settle until KE per grain < 1e-3 m g d."""
        start = self.time
        band = 4.0 + 2 * 0.5
        while len(self.bodies) < self.n:
            pos, _ = self._state()
            slow = [b.position[1] for b in self.bodies
                    if math.hypot(*b.linearVelocity) < 0.3 * math.sqrt(G)]
            y_low = max(slow) + 0.5 if slow else 0.0
            if y_low + 1.25 > self.height:
                raise RuntimeError("Box2D silo: the grains do not fit; make it taller")
            occupied = [(x, y, 0.55) for x, y in pos if y > y_low - 1.0]
            spots = self._free_spots(self.n - len(self.bodies), y_low,
                                     min(y_low + band, self.height), occupied)
            for x, y in spots:
                self._add(x, y)
            if self.time - start > max_time:
                raise RuntimeError("Box2D silo: filling did not finish")
            if len(self.bodies) < self.n:
                self.step(0.3)
        t0 = self.time
        while self.time - t0 < max_settle:
            self.step(0.2)
            if self.kinetic_per_grain(inside_only=False) < settle_energy:
                break

    def open(self):
        self.world.DestroyBody(self.gate)
        self.gate = None
        self.wake()

    def recycle(self):
        """Deactivate grains 3 d below the outlet; put waiting grains back at the top."""
        for k, b in enumerate(self.bodies):
            if b.active and b.position[1] < -REMOVE_DEPTH:
                b.active = False
                self.waiting.append(k)
        if not self.waiting and not self.lift_waiting:
            return
        band = self.height - 2 * 5.0
        occupied = [(b.position[0], b.position[1], 0.55) for b in self.bodies
                    if b.active and b.position[1] > band - 0.5]
        queue = self.waiting + self.lift_waiting
        spots = self._free_spots(len(queue), band, self.height, occupied)
        for k, (x, y) in zip(queue, spots):
            b = self.bodies[k]
            b.position = (x, y)
            b.angle = float(self.rng.uniform(0, 2 * math.pi))
            b.linearVelocity = (0.0, 0.0)
            b.angularVelocity = 0.0
            b.active = True
            b.awake = True
            self.exited[k] = False
        placed = len(spots)
        n_wait = min(placed, len(self.waiting))
        self.waiting = self.waiting[n_wait:]
        self.lift_waiting = self.lift_waiting[placed - n_wait:]

    def new_exits(self):
        """Grains whose centre is below the outlet plane for the first time."""
        count = 0
        for k, b in enumerate(self.bodies):
            if b.active and not self.exited[k] and b.position[1] < 0.0:
                self.exited[k] = True
                count += 1
        return count

    def arch_grains(self):
        c = WIDTH / 2
        return [k for k, b in enumerate(self.bodies)
                if b.active and b.position[1] >= 0.0
                and math.hypot(b.position[0] - c, b.position[1]) < OUTLET + 2.0]

    def lift(self, ids):
        for k in ids:
            self.bodies[k].active = False
            self.exited[k] = False
        self.lift_waiting.extend(ids)
        self.wake()
        self.recycle()

    def campaign(self, clogs, max_time):
        """Discharge with the clog rules until ``clogs`` permanent clogs (or ``max_time`` of
        discharge). Returns (avalanche sizes, wall seconds from the opening, details)."""
        self.open()
        wall0 = time.perf_counter()
        t_open = self.time
        sizes, by = [], []
        avalanche, last_exit, rest_clock = 0, self.time, 0.0
        while len(sizes) < clogs and self.time - t_open < max_time:
            self.step(CHECK)
            new = self.new_exits()
            self.recycle()
            if new:
                avalanche += new
                last_exit = self.time
                rest_clock = 0.0
            else:
                rest_clock = rest_clock + CHECK if self.kinetic_per_grain() < REST_ENERGY else 0.0
            silent = self.time - last_exit
            if silent < NO_EXIT and rest_clock < REST_TIME:
                continue
            sizes.append(avalanche)
            by.append("no exit" if silent >= NO_EXIT else "at rest")
            self.lift(self.arch_grains())
            avalanche, last_exit, rest_clock = 0, self.time, 0.0
        wall = time.perf_counter() - wall0
        return sizes, wall, {"discharge_time": self.time - t_open, "by": by,
                             "steps": round((self.time - t_open) / self.dt)}


def run_box2d(n, clogs, seed, log=print, max_time=None):
    silo = Box2DSilo(n, seed)
    t0 = time.perf_counter()
    silo.fill()
    fill_wall = time.perf_counter() - t0
    with foreign_load() as load:
        sizes, wall, det = silo.campaign(clogs, max_time or 400.0 * clogs)
    res = summarize(sizes, wall, len(sizes))
    res.update(det, fill_wall_seconds=fill_wall, dt=silo.dt, others_load=load["cores"],
               particle_steps_per_second=n * det["steps"] / wall)
    log(f"  Box2D: {len(sizes)} clogs, ⟨s⟩ = {res['mean_avalanche']:.1f} ± "
        f"{res['mean_avalanche_error']:.1f}, {res['wall_seconds_per_clog']:.2f} wall s per clog "
        f"(discharge {det['discharge_time']:.0f} time units)")
    return res


def run_scene(n, clogs, kn, seed=1, threads=2, log=print, box2d=True):
    """Scene 3 in both engines. Returns (rows, notes, details)."""
    log(f"scene 3: clogging silo, {n} disks, outlet {OUTLET:g} d, {clogs} clogs per engine")
    sph = run_spheropoly(n, clogs, kn, seed, threads, log)
    fast = run_spheropoly(n, clogs, kn, seed, threads, log, levers=True)
    rows = [{"scene": "silo", "engine": "spheropoly",
             "settings": f"{n} disks, k_n = {kn}"
                         + (f" (= {sph['kn_resolved']:.3g})" if kn == "auto" else "")
                         + f", Δt = {sph['dt']:.3g}, {sph['clogs']} clogs, "
                         f"{sph['threads']} numba threads",
             "wall_seconds_per_clog": sph["wall_seconds_per_clog"],
             "others_load": sph["others_load"]},
            {"scene": "silo", "engine": "spheropoly (levers)",
             "settings": f"{n} disks, k_n = auto (= {fast['kn_resolved']:.3g}, overlap 0.5 % "
                         f"of d), Δt = {fast['dt']:.3g} (2 × auto), sleep_after = 0.3, "
                         f"{fast['clogs']} clogs, {fast['threads']} numba threads",
             "wall_seconds_per_clog": fast["wall_seconds_per_clog"],
             "others_load": fast["others_load"]}]
    details = {"spheropoly": sph, "spheropoly_levers": fast}
    notes = []
    if not box2d:
        return rows, notes, details
    bx = run_box2d(n, clogs, seed, log)
    rows.append({"scene": "silo", "engine": "Box2D",
                 "settings": f"{n} disks, Δt = 0.025 √(d/g), 8/3 iterations, sleeping on, "
                             f"{bx['clogs']} clogs",
                 "wall_seconds_per_clog": bx["wall_seconds_per_clog"], "best": True,
                 "others_load": bx["others_load"]})
    for row, r in zip(rows, (sph, fast)):
        row["ratio"] = bx["wall_seconds_per_clog"] / r["wall_seconds_per_clog"]
    notes.append(
        f"silo, avalanche size ⟨s⟩ ± standard error: spheropoly {sph['mean_avalanche']:.1f} ± "
        f"{sph['mean_avalanche_error']:.1f}, with the levers {fast['mean_avalanche']:.1f} ± "
        f"{fast['mean_avalanche_error']:.1f} ({sph['clogs']} clogs, "
        f"{sph['discharge_time']:.0f} time units of discharge), Box2D "
        f"{bx['mean_avalanche']:.1f} ± {bx['mean_avalanche_error']:.1f} ({bx['clogs']} clogs, "
        f"{bx['discharge_time']:.0f} time units)")
    details["box2d"] = bx
    return rows, notes, details
