"""Clogging campaigns: many clogs in one silo (Goldberg et al., J. Stat. Mech. 2018, 113201).

The silo discharges with reinjection (constant head). A clog is *permanent* once no grain has
left for ``no_exit_time`` or the grains in the silo have been at rest (kinetic energy per grain
below ``rest_energy`` × m g d) for ``rest_time`` with no exit meanwhile; gaps without exits
longer than ``tau`` that end by themselves are *temporary* clogs. After a permanent clog:

* ``restart="local"``: the grains of the arch region (centres within the outlet width plus
  two diameters of the outlet centre) are lifted and put back at rest at the top; the
  discharge goes on — exact accounting: lifted grains are not exits;
* ``restart="global"``: a fresh silo (next seed) is filled and opened instead.

Each avalanche (grains out between two permanent clogs) and each clog (its start = the last
exit, its detection time, its duration, the arch's grains) is recorded; the run goes on
until ``clogs`` permanent clogs or ``max_time`` of discharge. Results are written as they
come: ``avalanches.csv`` one row per clog, ``campaign.json`` the summary so far (both
replaced atomically), so a killed campaign keeps every finished avalanche.

Times in the scene's unit [time]; sizes in grains.
"""

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..analysis.clogging import jamming_probability, mean_avalanche
from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..io.scene_file import resolve_scene
from ..silo_job import build_silo

__all__ = ["ClogRules", "run_campaign"]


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

    def check(self, source="campaign"):
        if not isinstance(self.clogs, int) or isinstance(self.clogs, bool) or self.clogs < 1:
            raise ConfigError(f"{source} [clogs]: must be a whole number ≥ 1, got {self.clogs!r}")
        for name in ("max_time", "no_exit_time", "rest_time", "rest_energy", "tau",
                     "check_every"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0):
                raise ConfigError(f"{source} [{name}]: must be a finite number > 0, got "
                                  f"{value!r}")
        if self.restart not in ("local", "global"):
            raise ConfigError(f"{source} [restart]: {self.restart!r}; use 'local' or 'global'")
        if self.check_every > self.rest_time:
            raise ConfigError(f"{source} [check_every]: {self.check_every} exceeds rest_time "
                              f"{self.rest_time}; check at least once per rest_time")
        return self


def run_campaign(scene, out_dir, rules=None, *, progress=False, overwrite=False):
    """Run a clogging campaign of ``scene`` (a scene dict; reinjection is switched on) into
    ``out_dir``; returns the summary dict (also ``out_dir/campaign.json``)."""
    rules = (rules or ClogRules()).check()
    scene = resolve_scene(scene)
    scene["run"]["reinject"] = True
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"--out {out}: folder exists and is not empty; nothing was written — "
                          "pick a new folder or pass --overwrite")
    wall_start = time.perf_counter()
    silo = build_silo(scene)  # validates the whole scene before anything is written
    out.mkdir(parents=True, exist_ok=True)
    seed = int(scene["run"]["seed"])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=rules.clogs, desc=f"campaign D = {scene['silo']['outlet']:g}",
                   unit="clog", dynamic_ncols=True, leave=False)
    records = []
    temporary = 0
    discharge_time = 0.0  # summed over silos (global restarts)
    kernel = {"kernel_seconds": 0.0, "particle_steps": 0}
    silos = 0
    ended_by = "clogs"
    while len(records) < rules.clogs:
        silos += 1
        silo.fill()
        silo.open()
        sim = silo.sim
        start = sim.time  # of the current avalanche
        seen = 0  # exit events accounted
        last_exit = start
        rest_clock = 0.0
        avalanche = 0
        while len(records) < rules.clogs:
            sim.run(until=sim.time + rules.check_every)
            silo.recycle()
            events = sim.exit_events()["time"]
            new = events[seen:]
            if len(new):
                gaps = np.diff(np.concatenate([[last_exit], new]))
                temporary += int((gaps > rules.tau).sum())
                last_exit = float(new[-1])
                avalanche += len(new)
                seen = len(events)
                rest_clock = 0.0
            else:
                rest_clock = rest_clock + rules.check_every if (
                    silo.kinetic_energy_per_grain() < rules.rest_energy) else 0.0
            if discharge_time + (sim.time - silo.t_open) > rules.max_time:
                ended_by = "max_time"
                break
            silent = sim.time - last_exit
            if silent < rules.no_exit_time and rest_clock < rules.rest_time:
                continue
            # a permanent clog: the gap that ends here was counted as temporary if > τ only
            # once an exit closed it, so nothing to undo
            arch = silo.arch_grains()
            records.append({
                "clog": len(records) + 1, "silo": silos,
                "avalanche": avalanche,
                "avalanche_start": start - silo.t_open,
                "clog_start": last_exit - silo.t_open,
                "detected": sim.time - silo.t_open,
                "avalanche_duration": last_exit - start,
                "flow_rate": (avalanche - 1) / (last_exit - start)
                if avalanche > 1 and last_exit > start else float("nan"),
                "by": "no exit" if silent >= rules.no_exit_time else "at rest",
                "arch_grains": len(arch),
            })
            silo.check_accounting()
            if bar:
                bar.update(1)
                bar.set_postfix(s=avalanche)
            _write(out, scene, rules, records, temporary, silo, silos, discharge_time
                   + sim.time - silo.t_open, ended_by, wall_start, kernel, sim)
            if rules.restart == "global" or len(records) == rules.clogs:
                break
            silo.lift(arch)
            start = last_exit = sim.time
            rest_clock = 0.0
            avalanche = 0
        discharge_time += sim.time - silo.t_open
        kernel["kernel_seconds"] += sim.timings["kernel_seconds"]
        kernel["particle_steps"] += sim.timings["particle_steps"]
        if ended_by == "max_time" or len(records) == rules.clogs:
            break
        scene["run"]["seed"] = seed + silos  # global restart: a fresh silo
        silo = build_silo(scene)
    if bar:
        bar.close()
    return _write(out, scene, rules, records, temporary, silo, silos, discharge_time, ended_by,
                  wall_start, kernel, None)


def _write(out, scene, rules, records, temporary, silo, silos, discharge_time, ended_by,
           wall_start, kernel, sim):
    """(Re)write avalanches.csv and campaign.json from everything recorded so far."""
    write_csv_atomic(out / "avalanches.csv", records,
                     ["clog", "silo", "avalanche", "avalanche_start", "clog_start", "detected",
                      "avalanche_duration", "flow_rate", "by", "arch_grains"])
    sizes = np.array([r["avalanche"] for r in records], dtype=float)
    mean, err, n = mean_avalanche(sizes)
    seconds = time.perf_counter() - wall_start
    ks = kernel["kernel_seconds"] + (sim.timings["kernel_seconds"] if sim else 0.0)
    steps = kernel["particle_steps"] + (sim.timings["particle_steps"] if sim else 0)
    rates = np.array([r["flow_rate"] for r in records], dtype=float)
    summary = {
        "spheropoly_version": __version__,
        "scene": scene,
        "rules": asdict(rules),
        "clogs": len(records),
        "temporary_clogs": temporary,
        "silos_filled": silos,
        "ended_by": ended_by if len(records) < rules.clogs else "clogs",
        "discharge_time": discharge_time,
        "mean_avalanche": mean, "mean_avalanche_error": err,
        "jamming": [jamming_probability(sizes, k) for k in (10, 30, 100, 300)] if n else [],
        "flow_rate": float(np.nanmean(rates)) if np.isfinite(rates).any() else float("nan"),
        "accounting": silo.accounting(),
        "timings": {"wall_seconds": seconds, "kernel_seconds": ks, "particle_steps": steps,
                    "wall_seconds_per_clog": seconds / len(records) if records else None},
        "dt": silo.sim.dt,
    }
    write_text_atomic(out / "campaign.json", json.dumps(summary, indent=2, default=float))
    return summary

