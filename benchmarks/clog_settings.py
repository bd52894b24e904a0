"""Do the speed levers leave the main job's answer unchanged? ⟨s⟩ and Q with enough clogs to say.

    python benchmarks/clog_settings.py [--seeds 6] [--clogs 100] [--shape disk --shape cow]
                                       [--outlet 3] [--workers 2] [--out benchmarks/clog_settings]

The silo of the main job (``spheropoly silo``: spheropoly.studies.shape_comparison.DEFAULT_SCENE,
12 d wide, 200 grains of d = 1 ± 10 %, k_n = 5e5, e = 0.3, μ = 0.5, reinjection, local
restarts) at one outlet, each shape under two settings:

* ``main``: Δt = auto, a clog permanent after 5 time units without an exit or 1 at rest — the
  main job's settings before this check;
* ``levers``: Δt = 2 × auto (``run.dt_factor``) and ``sleep_after`` = 0.3 (a silo at rest that
  long is taken to stay at rest: the clog is permanent without simulating the rest of
  ``rest_time``). The contact model is the same for both shapes and both settings — the main
  job compares shapes, so they share one model (k_n stays 5e5: the cow's rounding is 0.02 d,
  and a softer k_n lets grains falling onto the pile overlap it).

Every setting runs ``seeds`` independent campaigns of ``clogs`` permanent clogs (one campaign per
worker at a time, on the local dask cluster of the sweeps). Pooled over the seeds: ⟨s⟩ ± its
standard error, Q (grains per time between clogs, ratio estimator) ± error, J_10; the ratio
levers / main of ⟨s⟩ and of Q with a 95 % interval (delta method), and a two-sample
Kolmogorov–Smirnov test of the avalanche sizes (scipy). "Unchanged" means the 95 % interval of
the ratio lies inside 1 ± MARGIN (stated in the output), which is what
spheropoly.bench_report.derived reads to recommend the levers for clogging. The cost: wall
seconds of discharge per clog (the fill left out) and particle-steps per clog (the latter does
not depend on how busy the host was, nor on the kernel's speed).

Writes OUT.json (numbers, command, date) and OUT.md (the table); the campaigns go to a
temporary folder unless ``--keep DIR`` is given. Shapes run one at a time keep the others: a
later ``--shape cow`` replaces the cow's rows in OUT.json and leaves the disk's (each shape's
rows record the command that made them).
"""

import argparse
import copy
import json
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import stats

from spheropoly.studies.shape_comparison import DEFAULT_SCENE, main_rules
from spheropoly.studies.sweep import expand, run_points

#: Relative change of ⟨s⟩ or Q the check must exclude (95 % interval of the ratio inside 1 ± it).
MARGIN = {"mean_avalanche": 0.15, "flow_rate": 0.05}

SETTINGS = {
    "main": {"dt_factor": 1.0, "sleep_after": 0.0},
    "levers": {"dt_factor": 2.0, "sleep_after": 0.3},
}


def scene_for(setting):
    """The main job's scene with the setting's time-step factor."""
    scene = copy.deepcopy(DEFAULT_SCENE)
    scene["run"]["dt_factor"] = SETTINGS[setting]["dt_factor"]
    return scene


def rules_for(setting, clogs):
    """The main job's clog rules (shape_comparison.main_rules) with the setting's sleep_after
    and no movie recorded (the check needs no trajectories)."""
    return replace(main_rules(clogs, max_time=150.0 * max(1, clogs // 10)), movie_time=0.0,
                   sleep_after=SETTINGS[setting]["sleep_after"]).check(source="clog_settings")


def ratio(a, a_err, b, b_err):
    """a / b with its standard error (first-order propagation, independent a and b)."""
    r = a / b
    return r, abs(r) * math.hypot(a_err / a, b_err / b)


def run_setting(setting, shapes, outlet, seeds, clogs, folder, workers):
    grid = {"grains.shape": list(shapes), "silo.outlet": [float(outlet)],
            "run.seed": list(range(1, seeds + 1))}
    scene = scene_for(setting)
    scene["silo"]["outlet"] = float(outlet)
    points = expand(scene, grid, source="clog_settings")
    rules = rules_for(setting, clogs)
    start = time.perf_counter()
    runs, aggregate = run_points(points, list(grid), rules, Path(folder) / setting,
                                 workers=workers, progress=True)
    wall = time.perf_counter() - start
    failed = [r for r in runs if r["status"] != "done"]
    if failed:
        raise SystemExit(f"clog_settings: a campaign failed ({failed[0]['error']})")
    out = {}
    for a in aggregate:
        members = [r for r in runs if r["shape"] == a["shape"]]
        folders = [Path(folder) / setting / "runs" / r["run"] for r in members]
        done = [json.loads((f / "result.json").read_text()) for f in folders]
        steps = sum(d["timings"]["discharge_particle_steps_per_clog"] * d["clogs"]
                    for d in done)
        kernel = sum(d["timings"]["kernel_seconds"] for d in done)
        # the discharge alone: the fill (and any compiling on a first call) left out
        discharge = sum(d["timings"]["discharge_seconds_per_clog"] * d["clogs"] for d in done)
        out[a["shape"]] = {
            "setting": setting, **SETTINGS[setting], "kn": done[0]["kn"], "dt": done[0]["dt"],
            "runs": a["runs"], "clogs": a["clogs"],
            "mean_avalanche": a["mean_avalanche"],
            "mean_avalanche_error": a["mean_avalanche_error"],
            "flow_rate": a["flow_rate"], "flow_rate_error": a["flow_rate_error"],
            "J_10": a["J_10"], "J_10_low": a["J_10_low"], "J_10_high": a["J_10_high"],
            "temporary_clogs": a["temporary_clogs"],
            "wall_seconds_per_clog": a["wall_seconds_per_clog"],
            "particle_steps_per_clog": steps / max(a["clogs"], 1),
            "discharge_seconds_per_clog": discharge / max(a["clogs"], 1),
            "kernel_seconds": kernel, "sizes": a["sizes"]}
    return out, wall


def compare(shapes_rows):
    """levers / main for each shape: ratios with 95 % intervals, the KS test, the verdict."""
    verdicts = {}
    for shape, rows in shapes_rows.items():
        m, lv = rows["main"], rows["levers"]
        entry = {}
        for key, margin in MARGIN.items():
            r, err = ratio(lv[key], lv[f"{key}_error"], m[key], m[f"{key}_error"])
            low, high = r - 1.96 * err, r + 1.96 * err
            entry[key] = {"ratio": r, "error": err, "low": low, "high": high,
                          "margin": margin,
                          "unchanged": bool(1 - margin <= low and high <= 1 + margin)}
        ks = stats.ks_2samp(m["sizes"], lv["sizes"])
        entry["ks_statistic"], entry["ks_pvalue"] = float(ks.statistic), float(ks.pvalue)
        entry["speedup_seconds"] = (m["discharge_seconds_per_clog"]
                                    / lv["discharge_seconds_per_clog"])
        entry["speedup_steps"] = m["particle_steps_per_clog"] / lv["particle_steps_per_clog"]
        entry["unchanged"] = all(entry[k]["unchanged"] for k in MARGIN)
        verdicts[shape] = entry
    return verdicts


def table(shapes_rows, verdicts):
    lines = ["| shape | setting | Δt | sleep_after | clogs | ⟨s⟩ ± σ | Q ± σ [grains/time] | "
             "J_10 [95 %] | particle-steps / clog | discharge s / clog |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for shape, rows in shapes_rows.items():
        for name in SETTINGS:
            r = rows[name]
            lines.append(
                f"| {shape} | {name} | {r['dt']:.3g} ({r['dt_factor']:g} × auto) | "
                f"{r['sleep_after']:g} | {r['clogs']} | {r['mean_avalanche']:.2f} ± "
                f"{r['mean_avalanche_error']:.2f} | {r['flow_rate']:.3f} ± "
                f"{r['flow_rate_error']:.3f} | {r['J_10']:.2f} [{r['J_10_low']:.2f}, "
                f"{r['J_10_high']:.2f}] | {r['particle_steps_per_clog']:.3g} | "
                f"{r['discharge_seconds_per_clog']:.2f} |")
    lines += ["", "| shape | ⟨s⟩ levers / main [95 %] | Q levers / main [95 %] | KS p | "
              "work per clog main / levers | unchanged |", "|---|---|---|---|---|---|"]
    for shape, v in verdicts.items():
        s, q = v["mean_avalanche"], v["flow_rate"]
        lines.append(f"| {shape} | {s['ratio']:.3f} [{s['low']:.3f}, {s['high']:.3f}] | "
                     f"{q['ratio']:.3f} [{q['low']:.3f}, {q['high']:.3f}] | "
                     f"{v['ks_pvalue']:.2f} | {v['speedup_steps']:.2f} | "
                     f"{'yes' if v['unchanged'] else 'no'} |")
    lines.append("")
    lines.append(f"Unchanged: the 95 % interval of the ratio inside 1 ± "
                 f"{MARGIN['mean_avalanche']:g} for ⟨s⟩ and 1 ± {MARGIN['flow_rate']:g} for Q.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--clogs", type=int, default=100, help="permanent clogs per campaign")
    parser.add_argument("--shape", action="append", help="default: disk and cow")
    parser.add_argument("--outlet", type=float, default=3.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", help="keep the campaigns in this folder")
    parser.add_argument("--out", default="benchmarks/clog_settings")
    args = parser.parse_args(argv)
    shapes = args.shape or ["disk", "cow"]
    command = "python benchmarks/clog_settings.py " + " ".join(sys.argv[1:] if argv is None
                                                                 else argv)
    rows = {s: {} for s in shapes}
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.keep) if args.keep else Path(scratch)
        for name in SETTINGS:
            result, _ = run_setting(name, shapes, args.outlet, args.seeds,
                                       args.clogs, folder, args.workers)
            for shape, r in result.items():
                rows[shape][name] = r
    for shape in rows:
        for r in rows[shape].values():
            r.update(command=command.strip(), date=time.strftime("%Y-%m-%d %H:%M"),
                     outlet=args.outlet, seeds=args.seeds, clogs_per_campaign=args.clogs)
    out = Path(args.out)
    before = out.with_suffix(".json")
    if before.is_file():  # the shapes not run now keep their rows
        kept = json.loads(before.read_text())
        if kept.get("outlet") == args.outlet and kept.get("margin") == MARGIN:
            old = {}
            for r in kept.get("details", kept["rows"]):
                old.setdefault(r["shape"], {})[r["setting"]] = {
                    **r, "sizes": kept["sizes"][r["shape"]][r["setting"]]}
            rows = {**{s: r for s, r in old.items() if s not in rows}, **rows}
    verdicts = compare(rows)
    text = table(rows, verdicts)
    print(text)
    out.with_suffix(".md").write_text(
        f"# The levers against the main job's settings (outlet {args.outlet:g} d)\n\n"
        + "".join(f"{shape}: written by `{r['main']['command']}` on {r['main']['date']}.\n\n"
                  for shape, r in rows.items()) + text)
    flat = [{"shape": shape, **{k: v for k, v in r.items() if k != "sizes"}}
            for shape, pair in rows.items() for r in pair.values()]
    shown = ["shape", "setting", "dt_factor", "sleep_after", "kn", "dt", "clogs",
             "mean_avalanche", "mean_avalanche_error", "flow_rate", "flow_rate_error", "J_10",
             "particle_steps_per_clog", "discharge_seconds_per_clog"]
    out.with_suffix(".json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "command": command.strip(),
         "outlet": args.outlet, "margin": MARGIN, "settings": SETTINGS,
         "notes": [f"unchanged: the 95 % interval of levers / main inside 1 ± "
                   f"{MARGIN['mean_avalanche']:g} for ⟨s⟩ and 1 ± {MARGIN['flow_rate']:g} "
                   "for Q (benchmarks/clog_settings.py)",
                   "discharge seconds per clog depend on how busy the host was while each "
                   "setting ran; particle-steps per clog (the work) do not"],
         "rows": [{k: r[k] for k in shown} for r in flat], "details": flat,
         "verdicts": verdicts,
         "sizes": {shape: {name: r["sizes"] for name, r in pair.items()}
                   for shape, pair in rows.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
