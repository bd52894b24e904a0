"""Silo jobs: run one scene into a run directory, and the disk-vs-shape comparison.

This sits at the top layer (with analysis, viz and the CLI): it builds a
:class:`~spheropoly.scenes.silo.Silo` from a resolved scene dict, runs filling and discharge
with a progress bar, writes the run directory as it goes, and analyses the exits.
"""

import math
import time
from pathlib import Path

import numpy as np

from . import __version__
from .analysis.discharge import avalanche_sizes, clogs, flow_rate
from .errors import ConfigError
from .io.run_dir import RunDirectory
from .io.scene_file import dump_scene, resolve_scene
from .model import ContactModel
from .scenes.silo import GrainMix, Silo, SiloGeometry
from .shapes import load

__all__ = ["build_silo", "run_silo", "DEFAULT_SILO"]

#: The embedded default of ``spheropoly silo`` (one dict per TOML section).
DEFAULT_SILO = {
    "silo": {"width": 24.0, "height": 40.0, "outlet": 10.0},
    "grains": {"count": 400, "diameter": 1.0, "dispersion": 0.2, "shape": "disk"},
    "model": {"normal": "spring-dashpot", "tangential": "cundall-strack", "kn": 5e5,
              "restitution": 0.5, "mu": 0.5},
    "run": {"duration": 12.0, "save_every": 500, "seed": 1},
    "clogs": {"tau": 1.0, "permanent_after": 5.0},
}


def _model(section, fallback=None):
    merged = dict(fallback or {})
    merged.update({k: v for k, v in section.items() if v is not None})
    if "gamma_n" in section:
        merged.pop("restitution", None)
    if merged.get("normal") == "spring":
        merged.pop("restitution", None)
        merged.pop("gamma_n", None)
    return ContactModel(**merged), merged


def build_silo(scene):
    """A :class:`Silo` (not yet filled) from a resolved scene dict."""
    g = scene["silo"]
    geometry = SiloGeometry(width=float(g["width"]), height=float(g["height"]),
                            outlet=float(g["outlet"]),
                            outlet_offset=float(g.get("outlet_offset", 0.0)),
                            hopper_angle=g.get("hopper_angle"),
                            wall_radius=float(g.get("wall_radius", 0.0)))
    gr = scene["grains"]
    shapes, labels = [], []
    for entry in gr["shape"]:
        radius = entry.get("radius")
        shape = load(entry["name"], radius=radius, size=1.0)
        shapes.append((shape, entry["fraction"]))
        labels.append(Path(entry["name"]).stem)
    mix = GrainMix(shapes=shapes, count=int(gr["count"]), diameter=float(gr["diameter"]),
                   dispersion=float(gr["dispersion"]), density=float(gr["density"]),
                   labels=labels)
    model, _ = _model(scene["model"])
    wall_model = None
    if any(v is not None for v in scene.get("wall_model", {}).values()):
        wall_model, _ = _model(scene["wall_model"], fallback=scene["model"])
    run = scene["run"]
    return Silo(geometry, mix, model, wall_model=wall_model, dt=run["dt"], seed=run["seed"],
                gravity=run["gravity"], reinject=run["reinject"], integrator=run["integrator"])


def run_silo(scene, out_dir, *, label=None, progress=True, overwrite=False, snapshot_at=2.0):
    """Fill and discharge one silo; write ``out_dir``; returns a result dict.

    The run ends at ``run.duration`` after the gate opens, when the silo is empty, or at a
    permanent clog (no exit for ``clogs.permanent_after``, or an arch at rest with no exit for
    ``clogs.tau``).
    """
    scene = resolve_scene(scene)
    out = RunDirectory(out_dir, overwrite=overwrite)
    out.write_text("config.toml", dump_scene(scene))
    wall_start = time.perf_counter()
    silo = build_silo(scene)
    sim = silo.sim
    name = label or "+".join(e["name"] for e in scene["grains"]["shape"])
    bar = _bar(progress, f"{name}: filling", total=silo.grains.count, unit="grain")
    silo.fill(progress=(lambda k, n: bar.update(k - bar.n)) if bar else None)
    if bar:
        bar.close()
    fill_seconds = time.perf_counter() - wall_start
    packing = silo.packing_fraction()
    unique = sim.unique_shapes
    out.open_trajectory(unique, sim.shape_of, silo.labels)
    silo.open()
    out.set_attr("t_open", silo.t_open)
    run, clog_cfg = scene["run"], scene["clogs"]
    save_every = int(run["save_every"])
    duration = float(run["duration"])
    total_steps = int(math.ceil(duration / sim.dt))
    bar = _bar(progress, f"{name}: discharge", total=round(duration, 3), unit="s")
    out.save_frame(sim.time, sim.positions, sim.angles, sim.active)
    written = 0
    ended_by = "duration"
    snapshot = None
    steps = 0
    accounting_checks = 0
    while steps < total_steps:
        chunk = min(save_every, total_steps - steps)
        sim.run(steps=chunk)
        steps += chunk
        silo.recycle()
        ev = silo.exits()
        n_ev = len(ev["time"])
        if n_ev > written:
            out.append_exits(ev["time"][written:], ev["grain"][written:],
                             ev["label"][written:], ev["vx"][written:], ev["vy"][written:])
            written = n_ev
        out.save_frame(sim.time, sim.positions, sim.angles, sim.active)
        silo.check_accounting()
        accounting_checks += 1
        t = sim.time - silo.t_open
        if bar:
            bar.update(round(t - bar.n, 3))
            bar.set_postfix(exits=n_ev, in_silo=silo.in_silo())
        if snapshot is None and t >= snapshot_at:
            snapshot = _snapshot(silo)
        last_exit = ev["time"][-1] if n_ev else 0.0
        if silo.in_silo() == 0 and not silo.reinject:
            ended_by = "empty"
            break
        if t - last_exit >= clog_cfg["permanent_after"]:
            ended_by = "permanent clog (no exit for permanent_after)"
            break
        if t - last_exit >= clog_cfg["tau"] and silo.kinetic_energy_per_grain() < 1e-3:
            ended_by = "permanent clog (static arch)"
            break
    if bar:
        bar.close()
    if snapshot is None:
        snapshot = _snapshot(silo)
    t_end = sim.time - silo.t_open
    ev = silo.exits()
    times = ev["time"]
    clog_list = clogs(times, clog_cfg["tau"], t_end, clog_cfg["permanent_after"])
    permanent = [c for c in clog_list if c["permanent"]]
    if ended_by.startswith("permanent") and not permanent:
        permanent = [{"start": float(times[-1]) if len(times) else 0.0,
                      "duration": float(t_end - (times[-1] if len(times) else 0.0)),
                      "permanent": True, "static_arch": True}]
        clog_list.append(permanent[0])
    until = permanent[0]["start"] if permanent else None
    # steady regime: while ≥ 30 % of the grains are still in a silo that is emptying
    last_exit = None if silo.reinject else int(0.7 * silo.inserted)
    q = flow_rate(times, until=until, last_exit=last_exit)
    aval = avalanche_sizes(times, clog_cfg["tau"])
    summary = {
        "spheropoly_version": __version__,
        "label": name,
        "seed": run["seed"],
        "model": silo.sim.model.as_dict(),
        "dt": sim.dt,
        "kernel": sim.kernel_choice(),
        "timings": {"fill_wall_seconds": fill_seconds,
                    "total_wall_seconds": time.perf_counter() - wall_start,
                    "kernel_seconds": sim.timings["kernel_seconds"],
                    "particle_steps": sim.timings["particle_steps"],
                    "particle_steps_per_second": sim.timings["particle_steps"]
                    / max(sim.timings["kernel_seconds"], 1e-12)},
        "accounting": silo.check_accounting() | {"checks": accounting_checks},
        "fill_time": silo.fill_time,
        "packing_fraction": packing,
        "discharge_time": t_end,
        "ended_by": ended_by,
        "exits": len(times),
        "flow_rate": q.as_dict(),
        "mass_flow_rate": q.rate * silo.grains.density * float(np.mean(
            [s.area for s in silo.shapes])) if np.isfinite(q.rate) else float("nan"),
        "clogs": clog_list,
        "temporary_clogs": sum(1 for c in clog_list if not c["permanent"]),
        "permanent_clog": bool(permanent),
        "avalanche_sizes": aval.tolist(),
        # an avalanche ends at a clog: with none, there is no avalanche size to report (the
        # exits of an unclogged run are not one), so None ("no clog" in the table)
        "mean_avalanche": float(aval.mean()) if clog_list else None,
    }
    out.write_summary(summary)
    out.close()
    return {"summary": summary, "times": times, "snapshot": snapshot, "silo": silo,
            "out": out.path}


def _snapshot(silo):
    sim = silo.sim
    return {"time": sim.time - silo.t_open, "positions": sim.positions.copy(),
            "angles": sim.angles.copy(), "active": sim.active.copy(),
            "shapes": silo.shapes, "labels": silo.labels, "geometry": silo.geometry}


def _bar(enabled, desc, total, unit):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, leave=True, mininterval=0.5,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} {unit} "
                           "[{elapsed}<{remaining}{postfix}]")


def check_shapes_exist(names):
    for name in names:
        try:
            load(name)
        except Exception as exc:  # turn any load problem into the CLI's one line
            raise ConfigError(f"--shape {name}: {exc}") from None
