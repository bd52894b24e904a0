"""The main job: disks against other shapes in a silo narrow enough to clog.

For every shape and outlet a clogging campaign with local restarts (spheropoly.studies.campaign)
runs in the same silo, all of them on a local dask cluster (spheropoly.studies.sweep: one core
per campaign). The report folder holds:

* ``table.md`` / ``table.csv``: per shape and outlet — clogs, ⟨s⟩ ± standard error, J_N with
  Wilson 95 % intervals, the flow rate between clogs (pooled over avalanches) ± error,
  temporary clogs, wall time per clog;
* ``clogs.png``: the first permanent clog of each campaign, zoomed on the outlet;
* ``discharge.png``: grains out against discharge time, a tick at each permanent clog;
* ``movie-<shape>-D<outlet>.mp4``: the first ten time units of each shape's campaign at the
  middle outlet (discharge, the first clogs and restarts);
* ``ccdf.png``, ``mean_avalanche.png``, ``jamming.png`` with their CSVs (and ``fits.json``: the
  Thomas–Durian fit of ⟨s⟩(D) per shape once three outlets or more are given);
* ``runs/<name>/``: each campaign's folder (avalanches, exits, checkpoint), ``runs.csv``,
  ``aggregate.csv``, and ``comparison.json`` (what was asked for).

``resume=True`` continues a report: finished campaigns are kept, unfinished ones continue
from their checkpoints, and a larger ``clogs`` extends all of them.

Lengths in grain diameters (every shape has the same area-equivalent diameter), times in
√(d/g)-free simulation units of the scene (g = 9.81).
"""

import copy
import json
import shutil
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..io.scene_file import resolve_scene
from .scene_run import build_silo, check_shapes_exist
from .campaign import ClogRules
from .sweep import JAMMING_N, expand, run_name, run_points

__all__ = ["DEFAULT_SCENE", "DEFAULT_OUTLETS", "DEFAULT_CLOGS", "LEVERS", "main_rules",
           "run_comparison"]

#: The speed levers the main job runs with: the time step as a multiple of the automatic one
#: and ``sleep_after`` [time] (spheropoly.studies.campaign). They are the settings the
#: speed-against-error report recommends for clogging (docs/benchmarks.md, section 7) from the
#: check in benchmarks/clog_settings.json — the levers where it shows ⟨s⟩ and Q of both shapes
#: unchanged, the plain settings otherwise; tests/test_levers.py holds the two together.
LEVERS = {"dt_factor": 1.0, "sleep_after": 0.0}
#: The silo of the main job: 12 d wide, 200 grains of d = 1 ± 10 %; k_n = 5e5 keeps the cow's
#: deepest overlap in the loaded silo within its sweep radius (docs/tutorial-jamming.md).
DEFAULT_SCENE = {
    "silo": {"width": 12.0, "height": 30.0},
    "grains": {"count": 200, "diameter": 1.0, "dispersion": 0.1},
    "model": {"normal": "spring-dashpot", "tangential": "cundall-strack", "kn": 5e5,
              "restitution": 0.3, "mu": 0.5},
    "run": {"seed": 1, "dt_factor": LEVERS["dt_factor"]},
}
#: Outlets [grain diameters] at which both disks and cows clog within seconds of wall time.
DEFAULT_OUTLETS = (2.5, 3.0, 3.5)
#: Permanent clogs per shape and outlet.
DEFAULT_CLOGS = 10
MARKER = "comparison.json"
#: Discharge time at the start of each campaign recorded for the movies [time].
MOVIE_TIME = 10.0


def main_rules(clogs, max_time=150.0):
    """The main job's clog rules: ``clogs`` permanent clogs per campaign within ``max_time``
    of discharge [time], local restarts, the movie's first MOVIE_TIME recorded, and the
    sleep_after of :data:`LEVERS`."""
    return ClogRules(clogs=clogs, max_time=max_time, movie_time=MOVIE_TIME,
                     sleep_after=LEVERS["sleep_after"]).check(source="spheropoly silo")


def comparison_points(shapes, outlets, scene):
    """(label, resolved scene) for every shape × outlet, each validated."""
    check_shapes_exist(shapes)
    for d in outlets:
        if not (isinstance(d, (int, float)) and d > 0 and np.isfinite(d)):
            raise ConfigError(f"--outlet {d!r}: give a width > 0 in grain diameters")
    grid = {"grains.shape": list(shapes), "silo.outlet": [float(d) for d in outlets]}
    points = expand(scene, grid, source="spheropoly silo")
    for _, point in points:
        build_silo(point)  # grains against silo and outlet: checked now, not in a worker
    return points, list(grid)


def prepare_folder(out, *, resume, overwrite, settings):
    """Refuse, reuse or clear the report folder (nothing is touched before this call)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder; pick another path")
    used = out.is_dir() and any(out.iterdir())
    marker = out / MARKER
    if used and not (resume or overwrite):
        raise ConfigError(f"--out {out}: folder exists and is not empty; nothing was written — "
                          "pick a new folder, --resume to continue it or --overwrite")
    if used and not marker.is_file():
        raise ConfigError(f"--out {out}: not a silo report (no {MARKER}); refusing to "
                          + ("continue" if resume else "clear") + " it — pick a new folder")
    if used and resume:
        before = json.loads(marker.read_text())
        if before.get("scene") != settings["scene"]:
            raise ConfigError(f"--out {out}: its campaigns were made for another scene "
                              "(count, width, seed or model); continue with the options it was "
                              f"made with ({MARKER}) or pick a new folder")
        for key in ("shapes", "outlets"):  # a continued report may add shapes or outlets
            settings[key] = list(dict.fromkeys(before.get(key, []) + settings[key]))
    if used and overwrite and not resume:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(marker, json.dumps(settings, indent=2))
    return out


def run_comparison(out, *, shapes=("disk", "cow"), outlets=DEFAULT_OUTLETS, clogs=DEFAULT_CLOGS,
                   max_time=150.0, scene=None, workers=2, progress=True, resume=False,
                   overwrite=False, threads=1):
    """Run (or continue) the comparison into ``out``; returns (aggregate rows, table text).

    ``scene``: a scene dict without outlet and shape (default :data:`DEFAULT_SCENE`);
    ``max_time``: discharge time budget per campaign [time] (a wide outlet may not clog);
    ``threads``: numba threads per worker.
    """
    scene = copy.deepcopy(DEFAULT_SCENE if scene is None else scene)
    resolve_scene({**scene, "silo": {**scene["silo"], "outlet": min(outlets, default=1.0)}},
                  source="spheropoly silo")
    rules = main_rules(clogs, max_time)
    settings = {"scene": scene, "shapes": list(shapes), "outlets": [float(d) for d in outlets],
                "clogs": clogs, "max_time": max_time}
    points, keys = comparison_points(settings["shapes"], settings["outlets"], scene)
    out = prepare_folder(out, resume=resume, overwrite=overwrite, settings=settings)
    if settings["shapes"] != list(shapes) or settings["outlets"] != list(outlets):
        points, keys = comparison_points(settings["shapes"], settings["outlets"], scene)
    rows, aggregate = run_points(points, keys, rules, out, workers=workers, progress=progress,
                                 threads=threads)
    failed = [r for r in rows if r["status"] != "done"]
    if failed:
        raise ConfigError(f"{out / 'runs' / failed[0]['run']}: the campaign failed "
                          f"({failed[0]['error']}); see its error.txt — the others are kept "
                          "and --resume runs it again")
    from ..viz.campaign_plots import save_campaign_discharge, save_clog_snapshots, shape_color
    from ..viz.clogging_plots import save_clogging_plots

    rank = {Path(s).stem: k for k, s in enumerate(settings["shapes"])}  # shapes as asked,
    aggregate.sort(key=lambda a: (rank.get(a["shape"], len(rank)), a["outlet"]))  # one colour
    save_clogging_plots(aggregate, out)  # each in every picture
    order = {s: k for k, s in enumerate(dict.fromkeys(a["shape"] for a in aggregate))}
    panels, curves = [], []
    ran = {}  # per shape: the stiffness and time step its campaigns ran with (resolved)
    for (label, point), row in zip(points, rows):
        folder = out / "runs" / run_name(label, point, rules)
        summary = json.loads((folder / "campaign.json").read_text())
        ran.setdefault(row["shape"], (summary["kn"], summary["dt"]))
        colour = shape_color(order[row["shape"]])
        panels.append({"shape": row["shape"], "outlet": row["outlet"], "color": colour,
                       "snapshot": _clog_snapshot(folder, point),
                       "title": f"{row['shape']}, D = {row['outlet']:g}: "
                                f"{row['clogs']} clogs, ⟨s⟩ = {row['mean_avalanche']:.1f}"})
        times, clog_times, end = _exits(folder)
        curves.append({"shape": row["shape"], "outlet": row["outlet"], "color": colour,
                       "times": times, "clogs": clog_times, "end": end})
    save_clog_snapshots(panels, out / "clogs.png")
    save_campaign_discharge(curves, out / "discharge.png")
    movies = _movies(out, points, rules, settings, progress)
    text = _write_table(out, aggregate, scene, rules, movies, ran, resolved=points[0][1])
    return aggregate, text


def _movies(out, points, rules, settings, progress):
    """A movie of the first MOVIE_TIME of each shape's campaign at the middle outlet."""
    from ..io.trajectory import Trajectory
    from ..viz.movie import render

    outlets = sorted(settings["outlets"])
    middle = outlets[len(outlets) // 2]
    made = []
    for label, point in points:
        if point["silo"]["outlet"] != middle:
            continue
        folder = out / "runs" / run_name(label, point, rules)
        shape = Path(point["grains"]["shape"][0]["name"]).stem
        target = out / f"movie-{shape}-D{middle:g}.mp4"
        source = folder / "trajectory.h5"
        if not source.is_file():
            continue
        if target.is_file() and target.stat().st_mtime >= source.stat().st_mtime:
            made.append(target.name)  # a continued report: the movie is already there
            continue
        with Trajectory(source) as traj:
            render(traj, target, width_px=480, overwrite=True, progress=progress)
        made.append(target.name)
    return made


def _clog_snapshot(folder, scene):
    path = folder / "first_clog.npz"
    if not path.is_file():
        return None
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    one = copy.deepcopy(scene)
    one["run"]["seed"] = int(data["silo_seed"])
    silo = build_silo(one)  # the same seed draws the same grains (nothing is simulated)
    return {"geometry": silo.geometry, "shapes": silo.shapes, "positions": data["positions"],
            "angles": data["angles"], "active": data["active"], "arch": data["arch"]}


def _exits(folder):
    lines = (folder / "exits.csv").read_text().splitlines()[1:]  # no exit at all: no rows
    exits = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, 3))
    # clog_start (the last exit before the clog) and detected (when it was found permanent)
    clogs = np.loadtxt(folder / "avalanches.csv", delimiter=",", skiprows=1, ndmin=2,
                       usecols=(4, 5)).reshape(-1, 2)
    times = exits[:, 0] if exits.size else np.zeros(0)
    end = max(float(clogs[:, 1].max(initial=0.0)), float(times.max(initial=0.0)))
    return times, clogs[:, 0], end


def _settings_line(resolved, rules, ran):
    """Which settings the campaigns ran with, from a point's resolved scene: the contact model,
    per shape k_n and Δt as they became (campaign.json), the rules for Δt and k_n, and
    sleep_after."""
    m, run = resolved["model"], resolved["run"]
    per_shape = "; ".join(f"{shape}: k_n = {kn:.3g}, Δt = {dt:.3g}"
                          for shape, (kn, dt) in ran.items())
    law = ", ".join(f"{k} {m[k]:g}" for k in ("restitution", "gamma_n", "mu")
                    if isinstance(m.get(k), (int, float)))
    kn_rule = (f"k_n = auto at {m.get('overlap', 0.005):g} static overlap"
               if m.get("kn") == "auto" else "k_n given")
    dt_rule = (f"Δt = {run.get('dt_factor', 1.0):g} × auto" if run.get("dt") == "auto"
               else "Δt given")
    return (f"Settings: {m['normal']} + {m['tangential']} ({law}), {run['integrator']}; "
            f"{per_shape} ({kn_rule}, {dt_rule}); sleep_after = "
            f"{getattr(rules, 'sleep_after', 0.0):g} (the levers: docs/benchmarks.md).\n\n")


def _write_table(out, aggregate, scene, rules, movies=(), ran=None, resolved=None):
    fields = ["shape", "outlet", "clogs", "mean_avalanche", "mean_avalanche_error",
              *[f"J_{n}{x}" for n in JAMMING_N for x in ("", "_low", "_high")],
              "flow_rate", "flow_rate_error", "temporary_clogs", "wall_seconds_per_clog"]
    write_csv_atomic(out / "table.csv", [{k: a[k] for k in fields} for a in aggregate], fields)
    lines = ["| shape | outlet D | clogs | ⟨s⟩ ± error | "
             + " | ".join(f"J_{n} [95 %]" for n in JAMMING_N)
             + " | flow rate ± error [grains/time] | temporary clogs | wall s / clog |",
             "|---|---|---|---|" + "---|" * len(JAMMING_N) + "---|---|---|"]
    for a in aggregate:
        jam = " | ".join(f"{a[f'J_{n}']:.2f} [{a[f'J_{n}_low']:.2f}, {a[f'J_{n}_high']:.2f}]"
                         for n in JAMMING_N)
        lines.append(f"| {a['shape']} | {a['outlet']:g} | {a['clogs']} | "
                     f"{a['mean_avalanche']:.1f} ± {a['mean_avalanche_error']:.1f} | {jam} | "
                     f"{a['flow_rate']:.2f} ± {a['flow_rate_error']:.2f} | "
                     f"{a['temporary_clogs']} | {a['wall_seconds_per_clog']:.1f} |")
    g, gr = scene["silo"], scene["grains"]
    header = (f"# Clogging: {', '.join(dict.fromkeys(a['shape'] for a in aggregate))}\n\n"
              f"Silo {g['width']:g} wide, {gr['count']} grains of area-equivalent diameter "
              f"{gr.get('diameter', 1.0):g} ± {100 * gr.get('dispersion', 0.0):g} %, reinjected at "
              f"the top; a clog is permanent after {rules.no_exit_time:g} time units without "
              f"an exit or {rules.rest_time:g} at rest; each is followed by a local restart "
              "(the arch region lifted to the top). ⟨s⟩: grains out between two permanent "
              "clogs; J_N = P(s < N).\n\n")
    settings = _settings_line(resolved, rules, ran) if ran and resolved else ""
    text = header + settings + "\n".join(lines) + "\n"
    write_text_atomic(out / "table.md", text + "\n![first clogs](clogs.png)\n\n"
                      "![discharge](discharge.png)\n\n![avalanche CCDFs](ccdf.png)\n\n"
                      "![mean avalanche](mean_avalanche.png)\n\n"
                      + "".join(f"Movie: [{m}]({m})\n\n" for m in movies))
    return text
