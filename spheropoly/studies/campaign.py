"""Clogging campaigns: many clogs in one silo (Goldberg et al., J. Stat. Mech. 2018, 113201).

The silo discharges with reinjection (constant head). A clog is *permanent* once no grain has
left for ``no_exit_time`` or the grains in the silo have been at rest (kinetic energy per grain
below ``rest_energy`` × m g d) for ``rest_time`` with no exit meanwhile; gaps without exits
longer than ``tau`` that end by themselves are *temporary* clogs. With ``sleep_after`` > 0 a
silo at rest that long is taken to stay at rest for the remainder of ``rest_time`` (as bodies
at rest sleep in Box2D): the clog is permanent without simulating it, and its record says
``by = "asleep"``; docs/benchmarks.md measures that ⟨s⟩ does not change. After a permanent
clog:

* ``restart="local"``: the grains of the arch region (centres within the outlet width plus
  two diameters of the outlet centre) are lifted and put back at rest at the top; the
  discharge goes on — exact accounting: lifted grains are not exits;
* ``restart="global"``: a fresh silo (next seed) is filled and opened instead.

Each avalanche (grains out between two permanent clogs) and each clog (its start = the last
exit, its detection time, its duration, the arch's grains) is recorded; the run goes on
until ``clogs`` permanent clogs or ``max_time`` of discharge. Results are written as they
come, each file replaced atomically, so a killed campaign keeps every finished avalanche:

* ``avalanches.csv``: one row per clog;
* ``exits.csv``: every exit (discharge time, silo, the avalanche it belongs to);
* ``campaign.json``: the summary so far;
* ``first_clog.npz``: the state at the first permanent clog (positions, angles, active, the
  arch's grains) for pictures;
* ``trajectory.h5`` (with ``movie_time`` > 0): a frame per check for the first ``movie_time``
  of discharge, for a movie (spheropoly.io.trajectory);
* ``checkpoint.npz``: everything needed to continue — the silo (positions, angles,
  velocities, spins, contact springs and neighbour lists, time, exit events, the random
  state, the reinjection and lift bookkeeping) and the campaign's counters; written after
  each clog, every ``checkpoint_seconds`` of wall time and at the end. Data, not a pickle
  (spheropoly.studies.checkpoint): loading one runs nothing it holds.

``run_campaign(..., resume=True)`` continues from the checkpoint, to more clogs or a longer
``max_time`` if asked; with the same numba thread count the continued campaign is bitwise the
uninterrupted one (same avalanches, same exits).

Times in the scene's unit [time]; sizes in grains.
"""

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..analysis.clogging import JAMMING_N, jamming_probability, mean_avalanche, pooled_flow_rate
from ..analysis.outlet_profile import OutletProfile
from ..errors import ConfigError
from . import checkpoint as checkpoint_file
from ..io.room import ensure_room
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..io.scene_file import resolve_scene
from ..io.trajectory import TrajectoryWriter
from .scene_run import build_silo, geometry_attrs

__all__ = ["CHECKPOINT", "ClogRules", "fixed_rules", "run_campaign"]

#: File name of a campaign's checkpoint inside its folder.
CHECKPOINT = checkpoint_file.NAME
#: Fields of ClogRules a continued campaign may change (how far it goes, not what a clog is).
EXTENSIBLE = ("clogs", "max_time")


@dataclass(frozen=True)
class ClogRules:
    """When a clog is permanent and what happens then (see the module docstring)."""

    clogs: int = 20  # permanent clogs to record
    max_time: float = 600.0  # discharge time budget [time]
    restart: str = "local"  # "local" | "global"
    no_exit_time: float = 5.0  # [time]
    rest_time: float = 1.0  # [time]
    rest_energy: float = 1e-4  # kinetic energy per grain / (m g d) [-]
    tau: float = 0.5  # gaps longer than this are (temporary) clogs [time]
    check_every: float = 0.05  # how often the clog rules are checked [time]
    checkpoint_seconds: float = 60.0  # wall time between checkpoints within an avalanche [s]
    movie_time: float = 0.0  # record trajectory.h5 (a frame per check) for this long [time]
    # > 0: a silo at rest this long sleeps — the clog is permanent without simulating the
    # rest of rest_time, in which nothing would move (Box2D puts resting bodies to sleep the
    # same way); 0: simulate all of rest_time [time]
    sleep_after: float = 0.0

    def check(self, source="campaign"):
        if not isinstance(self.clogs, int) or isinstance(self.clogs, bool) or self.clogs < 1:
            raise ConfigError(f"{source} [clogs]: must be a whole number ≥ 1, got {self.clogs!r}")
        for name in ("max_time", "no_exit_time", "rest_time", "rest_energy", "tau",
                     "check_every", "checkpoint_seconds"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0):
                raise ConfigError(f"{source} [{name}]: must be a finite number > 0, got "
                                  f"{value!r}")
        for name in ("movie_time", "sleep_after"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{source} [{name}]: must be a finite number ≥ 0, got "
                                  f"{value!r}")
        if self.sleep_after > self.rest_time:
            raise ConfigError(f"{source} [sleep_after]: {self.sleep_after} exceeds rest_time "
                              f"{self.rest_time}; give 0 (off) or at most rest_time")
        if 0 < self.sleep_after < self.check_every:
            raise ConfigError(f"{source} [sleep_after]: {self.sleep_after} is shorter than "
                              f"check_every {self.check_every}; one check at rest would end "
                              "the clog — give 0 (off) or at least check_every")
        if self.restart not in ("local", "global"):
            raise ConfigError(f"{source} [restart]: {self.restart!r}; use 'local' or 'global'")
        if self.check_every > self.rest_time:
            raise ConfigError(f"{source} [check_every]: {self.check_every} exceeds rest_time "
                              f"{self.rest_time}; check at least once per rest_time")
        return self


@dataclass
class _Progress:
    """A campaign's counters: everything besides the silo that a checkpoint must keep."""

    records: list = field(default_factory=list)  # one dict per permanent clog
    exit_time: list = field(default_factory=list)  # discharge time of every exit [time]
    exit_silo: list = field(default_factory=list)
    exit_avalanche: list = field(default_factory=list)  # 1-based: the clog that ends it
    temporary: int = 0
    silos: int = 0  # silos filled so far
    discharge_before: float = 0.0  # discharge time of the earlier silos [time]
    kernel_seconds_before: float = 0.0
    particle_steps_before: int = 0
    wall_before: float = 0.0  # wall time of earlier sessions [s]
    fill_seconds: float = 0.0  # wall time spent filling silos [s]
    fill_particle_steps: int = 0  # kernel work of the fills
    fresh: bool = True  # the current silo still has to be filled and opened
    # the avalanche under way (times are simulation times of the current silo)
    start: float = 0.0
    seen: int = 0  # exit events of the current silo accounted
    last_exit: float = 0.0
    rest_clock: float = 0.0
    avalanche: int = 0
    ended_by: str = "clogs"
    pending_restart: bool = False  # a clog was recorded; its restart is still to do
    movie_frames: int = 0  # frames in trajectory.h5
    outlet: object = None  # analysis.outlet_profile.OutletProfile, when asked for
    backlog_sum: float = 0.0  # Σ over checks of the grains waiting for room at the top
    backlog_checks: int = 0


def _restart(silo, scene, rules, state, seed):
    """After a permanent clog: lift the arch (local) or build a fresh silo (global)."""
    state.pending_restart = False
    if rules.restart == "global":
        sim = silo.sim
        state.discharge_before += sim.time - silo.t_open
        state.kernel_seconds_before += sim.timings["kernel_seconds"]
        state.particle_steps_before += sim.timings["particle_steps"]
        scene = {**scene, "run": {**scene["run"], "seed": seed + state.silos}}
        state.fresh = True
        return build_silo(scene)  # filled and opened by the caller
    silo.lift(silo.arch_grains())
    state.start = state.last_exit = silo.sim.time
    state.rest_clock = 0.0
    state.avalanche = 0
    return silo


def run_campaign(scene, out_dir, rules=None, *, progress=False, overwrite=False, resume=False,
                 outlet_profile=False):
    """Run a clogging campaign of ``scene`` (a scene dict; reinjection is switched on) into
    ``out_dir``; returns the summary dict (also ``out_dir/campaign.json``).

    ``resume=True``: continue the campaign whose checkpoint is in ``out_dir`` (it must have
    been made for the same scene and clog rules; ``rules.clogs`` and ``rules.max_time`` may
    be larger); with no checkpoint there, start afresh (an existing folder is then reused).

    ``outlet_profile=True``: sample the grains at the outlet at every check while the silo
    flows (an exit within ``tau``) into ``outlet_profile.npz``
    (spheropoly.analysis.outlet_profile; the time axis is the discharge time of exits.csv).
    """
    rules = (rules or ClogRules()).check()
    scene = resolve_scene(scene)
    scene["run"]["reinject"] = True
    out = Path(out_dir)
    wall_start = time.perf_counter()
    checkpoint = out / CHECKPOINT
    if resume and not checkpoint.is_file() and (out / checkpoint_file.LEGACY_NAME).is_file():
        raise ConfigError(checkpoint_file.legacy_hint(out))
    if resume and checkpoint.is_file():
        silo, state = _load_checkpoint(checkpoint, scene, rules)
    else:
        if out.exists() and any(out.iterdir()) and not (overwrite or resume):
            raise ConfigError(f"--out {out}: folder exists and is not empty; nothing was "
                              "written — pick a new folder, pass --overwrite, or continue it "
                              "with resume")
        silo = build_silo(scene)  # validates the whole scene before anything is written
        out.mkdir(parents=True, exist_ok=True)
        for stale in ("avalanches.csv", "exits.csv", "campaign.json", "first_clog.npz",
                      "trajectory.h5", "outlet_profile.npz", CHECKPOINT,
                      checkpoint_file.LEGACY_NAME):
            (out / stale).unlink(missing_ok=True)
        state = _Progress()
        if outlet_profile:
            g = silo.geometry
            state.outlet = OutletProfile(
                0.5 * g.width + g.outlet_offset, g.outlet, silo.grains.diameter,
                mean_area=float(np.mean([sh.area for sh in silo.shapes])))
    seed = int(scene["run"]["seed"])
    areas = np.array([sh.area for sh in silo.shapes])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=rules.clogs, initial=min(len(state.records), rules.clogs),
                   desc=f"campaign D = {scene['silo']['outlet']:g}", unit="clog",
                   dynamic_ncols=True, leave=False)
    last_checkpoint = time.perf_counter()
    state.ended_by = "clogs"
    movie = None
    if rules.movie_time > 0 and state.movie_frames:
        movie = TrajectoryWriter.reopen(out / "trajectory.h5", state.movie_frames)

    def save():
        _write(out, scene, rules, state, silo, wall_start)
        _save_checkpoint(checkpoint, scene, rules, silo, state, wall_start)

    while len(state.records) < rules.clogs:
        if state.pending_restart:
            silo = _restart(silo, scene, rules, state, seed)
        if state.fresh:
            areas = np.array([sh.area for sh in silo.shapes])  # a global restart redraws them
            state.silos += 1
            filling, work = time.perf_counter(), silo.sim.timings["particle_steps"]
            silo.fill()
            state.fill_seconds += time.perf_counter() - filling
            state.fill_particle_steps += silo.sim.timings["particle_steps"] - work
            silo.open()
            state.fresh = False
            state.start = state.last_exit = silo.sim.time
            state.seen = state.avalanche = 0
            state.rest_clock = 0.0
            if rules.movie_time > 0 and state.silos == 1:
                movie = TrajectoryWriter(out / "trajectory.h5", silo.sim, silo.labels,
                                         attrs=geometry_attrs(silo))
                movie.save(silo.sim)
                state.movie_frames = 1
        sim = silo.sim
        if state.discharge_before + (sim.time - silo.t_open) >= rules.max_time:
            state.ended_by = "max_time"
            break
        sim.run(until=sim.time + rules.check_every)
        silo.recycle()
        state.backlog_sum += len(silo.waiting)  # a head the reinjection cannot keep shows here
        state.backlog_checks += 1
        if movie is not None and state.silos == 1 and sim.time - silo.t_open <= rules.movie_time:
            movie.save(sim)
            state.movie_frames += 1
        events = sim.exit_events()["time"]
        new = events[state.seen:]
        if len(new):
            gaps = np.diff(np.concatenate([[state.last_exit], new]))
            state.temporary += int((gaps > rules.tau).sum())
            state.last_exit = float(new[-1])
            state.avalanche += len(new)
            state.seen = len(events)
            state.rest_clock = 0.0
            state.exit_time.extend((state.discharge_before + new - silo.t_open).tolist())
            state.exit_silo.extend([state.silos] * len(new))
            state.exit_avalanche.extend([len(state.records) + 1] * len(new))
        else:
            state.rest_clock = state.rest_clock + rules.check_every if (
                silo.kinetic_energy_per_grain() < rules.rest_energy) else 0.0
        silent = sim.time - state.last_exit
        if state.outlet is not None and silent < rules.tau:  # flowing: sample the outlet
            state.outlet.sample(state.discharge_before + sim.time - silo.t_open,
                                sim.positions, sim.velocities, areas,
                                sim.active.astype(bool))
        asleep = 0 < rules.sleep_after <= state.rest_clock
        if silent < rules.no_exit_time and state.rest_clock < rules.rest_time and not asleep:
            if time.perf_counter() - last_checkpoint > rules.checkpoint_seconds:
                save()
                last_checkpoint = time.perf_counter()
            continue
        # a permanent clog: the gap that ends here was counted as temporary if > τ only
        # once an exit closed it, so nothing to undo
        arch = silo.arch_grains()
        t0 = silo.t_open
        state.records.append({
            "clog": len(state.records) + 1, "silo": state.silos,
            "avalanche": state.avalanche,
            "avalanche_start": state.discharge_before + state.start - t0,
            "clog_start": state.discharge_before + state.last_exit - t0,
            "detected": state.discharge_before + sim.time - t0,
            "avalanche_duration": state.last_exit - state.start,
            "flow_rate": (state.avalanche - 1) / (state.last_exit - state.start)
            if state.avalanche > 1 and state.last_exit > state.start else float("nan"),
            "by": "no exit" if silent >= rules.no_exit_time else (
                "at rest" if state.rest_clock >= rules.rest_time else "asleep"),
            "arch_grains": len(arch),
        })
        silo.check_accounting()
        if len(state.records) == 1:
            _save_clog_state(out / "first_clog.npz", silo, arch, state)
        if bar:
            bar.update(1)
            bar.set_postfix(s=state.avalanche)
        state.pending_restart = True  # done at the top of the loop, if more clogs are due
        save()
        last_checkpoint = time.perf_counter()
    if bar:
        bar.close()
    if movie is not None:
        movie.close()
    save()
    return json.loads((out / "campaign.json").read_text())


def _save_checkpoint(path, scene, rules, silo, state, wall_start):
    blob = {"scene": scene, "rules": fixed_rules(rules), "silo": silo,
            "state": _Progress(**{**state.__dict__,
                                  "wall_before": state.wall_before
                                  + time.perf_counter() - wall_start})}
    # whole or not at all: without room for it the previous checkpoint stays (io.room)
    checkpoint_file.save(path, blob, "campaign")


def fixed_rules(rules):
    """The fields of a rules dataclass (ClogRules, FlowRules) that say what a run *is*: not
    how far it goes (EXTENSIBLE) nor how often it checkpoints."""
    # fields added later, at their value that means "off", are left out: the rules (and the
    # run hashes of sweeps) as before they existed
    off = {"sleep_after": 0, "target_error": 0, "max_duration": 0, "width_rule": "none"}
    return {k: v for k, v in asdict(rules).items()
            if k not in EXTENSIBLE and k != "checkpoint_seconds"
            and not (k in off and v == off[k])}


def _load_checkpoint(path, scene, rules):
    blob = checkpoint_file.load(path, "campaign")  # one line for a foreign or truncated file
    if blob["scene"] != scene:
        raise ConfigError(f"{path}: the checkpoint was made for another scene; continue it with "
                          "the scene it was made for (campaign.json [scene]) or use a new folder")
    if blob["rules"] != fixed_rules(rules):
        made, asked = blob["rules"], fixed_rules(rules)
        changed = sorted(k for k in set(made) | set(asked) if made.get(k) != asked.get(k))
        raise ConfigError(f"{path}: the checkpoint was made with other clog rules "
                          f"({', '.join(changed)}); "
                          "only clogs and max_time may change when a campaign is continued")
    state = blob["state"]
    return blob["silo"], state


def _save_clog_state(path, silo, arch, state):
    """The state at a permanent clog, for pictures: positions, angles, active, arch ids."""
    sim = silo.sim
    tmp = path.with_name(path.stem + ".tmp.npz")
    ensure_room(tmp, 33 * sim.n_grains + 1024)  # at most the arrays uncompressed
    np.savez_compressed(tmp, positions=sim.positions, angles=sim.angles, active=sim.active,
                        arch=np.asarray(arch, dtype=np.int64), silo_seed=silo.seed,
                        time=sim.time - silo.t_open + state.discharge_before)
    os.replace(tmp, path)


def _write(out, scene, rules, state, silo, wall_start):
    """(Re)write avalanches.csv, exits.csv and campaign.json from everything recorded."""
    records = state.records
    write_csv_atomic(out / "avalanches.csv", records,
                     ["clog", "silo", "avalanche", "avalanche_start", "clog_start", "detected",
                      "avalanche_duration", "flow_rate", "by", "arch_grains"])
    lines = ["time,silo,avalanche"] + [f"{t:.9g},{s},{a}" for t, s, a in zip(
        state.exit_time, state.exit_silo, state.exit_avalanche)]
    write_text_atomic(out / "exits.csv", "\n".join(lines) + "\n")
    sizes = np.array([r["avalanche"] for r in records], dtype=float)
    mean, err, n = mean_avalanche(sizes)
    seconds = state.wall_before + time.perf_counter() - wall_start
    sim = silo.sim
    ks = state.kernel_seconds_before + sim.timings["kernel_seconds"]
    steps = state.particle_steps_before + sim.timings["particle_steps"]
    discharge = state.discharge_before + sim.time - silo.t_open
    # the flow rate between clogs, pooled over the avalanches: Σ(s − 1)/ΣT (the one
    # definition of the sweeps and the report, analysis.clogging.pooled_flow_rate)
    q, q_err, _ = pooled_flow_rate(sizes, [r["avalanche_duration"] for r in records])
    summary = {
        "spheropoly_version": __version__,
        "scene": scene,
        "rules": asdict(rules),
        "clogs": len(records),
        "temporary_clogs": state.temporary,
        "silos_filled": state.silos,
        "ended_by": "clogs" if len(records) >= rules.clogs else state.ended_by,
        "discharge_time": discharge,
        "exits": len(state.exit_time),
        "mean_avalanche": mean, "mean_avalanche_error": err,
        "jamming": [jamming_probability(sizes, k) for k in JAMMING_N] if n else [],
        "flow_rate": q, "flow_rate_error": q_err,
        "accounting": silo.accounting(),
        # the mean share of the grains waiting for room at the top: above a few per cent the
        # reinjection does not keep the head (a flow faster than the top band refills)
        "reinjection_backlog": state.backlog_sum / state.backlog_checks / silo.inserted
        if state.backlog_checks and silo.inserted else 0.0,
        "timings": {"wall_seconds": seconds, "kernel_seconds": ks, "particle_steps": steps,
                    "wall_seconds_per_clog": seconds / len(records) if records else None,
                    # the discharge alone: what a clog costs once the silo is full
                    "fill_seconds": state.fill_seconds,
                    "discharge_seconds_per_clog": (seconds - state.fill_seconds) / len(records)
                    if records else None,
                    "discharge_particle_steps_per_clog":
                    (steps - state.fill_particle_steps) / len(records) if records else None},
        "dt": sim.dt,
        "kn": sim.model.kn,
    }
    write_text_atomic(out / "campaign.json", json.dumps(summary, indent=2, default=float))
    if state.outlet is not None:
        tmp = out / "outlet_profile.tmp.npz"
        arrays = state.outlet.arrays()
        ensure_room(tmp, sum(np.asarray(a).nbytes for a in arrays.values()) + 4096)
        np.savez(tmp, **arrays)
        os.replace(tmp, out / "outlet_profile.npz")
    return summary
