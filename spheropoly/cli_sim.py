"""CLI commands that run simulations: ``run``, ``silo`` and ``bench``."""

import copy
import csv
import json
from pathlib import Path

from .errors import ConfigError

__all__ = ["add_commands"]


def _cmd_run(args):
    from .io.scene_file import load_scene
    from .silo_job import run_silo

    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path(Path(args.scene).stem + "-run")
    result = run_silo(scene, out, label=Path(args.scene).stem, progress=not args.quiet,
                      overwrite=args.overwrite)
    s = result["summary"]
    q = s["flow_rate"]
    print(f"{s['label']}: {s['exits']} exits, flow rate {q['rate']:.4g} ± {q['error']:.2g} "
          f"grains/time, {s['temporary_clogs']} temporary clog(s), ended by {s['ended_by']}")
    print(f"wrote {out}/ (config.toml, trajectory.h5, exits.csv, summary.json)")
    return 0


def _report_table(results):
    rows = []
    for r in results:
        s = r["summary"]
        q = s["flow_rate"]
        rows.append({
            "shape": s["label"], "grains": s["accounting"]["inserted"],
            "flow_rate": q["rate"], "flow_rate_error": q["error"],
            "packing_fraction": s["packing_fraction"], "exits": s["exits"],
            "temporary_clogs": s["temporary_clogs"], "permanent_clog": s["permanent_clog"],
            "mean_avalanche": s["mean_avalanche"], "ended_by": s["ended_by"],
            "kernel_seconds": s["timings"]["kernel_seconds"],
        })
    return rows


def _write_report(out, results, scene):
    from .viz.silo_plots import save_discharge_curves, save_snapshots

    rows = _report_table(results)
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| shape | grains | flow rate [grains/time] | packing fraction | exits | "
             "temporary clogs | permanent clog | mean avalanche | ended by |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rate = (f"{r['flow_rate']:.3g} ± {r['flow_rate_error']:.2g}"
                if r["flow_rate"] == r["flow_rate"] else "—")
        lines.append(f"| {r['shape']} | {r['grains']} | {rate} | {r['packing_fraction']:.3f} | "
                     f"{r['exits']} | {r['temporary_clogs']} | {r['permanent_clog']} | "
                     + (f"{r['mean_avalanche']:.1f}" if r["mean_avalanche"] is not None
                        else "no clog") + f" | {r['ended_by']} |")
    g = scene["silo"]
    header = (f"# Silo comparison\n\nSilo {g['width']:g} wide, {g['height']:g} high, outlet "
              f"{g['outlet']:g} (lengths in grain diameters: every shape has the same area-"
              f"equivalent diameter 1 ± {scene['grains']['dispersion']:g}, and the same "
              f"count).\n\n")
    (out / "table.md").write_text(header + "\n".join(lines) + "\n\n![discharge](discharge.png)"
                                  "\n\n![snapshots](snapshots.png)\n")
    save_discharge_curves(results, out / "discharge.png")
    save_snapshots(results, out / "snapshots.png")
    return rows


def _fresh_folder(base):
    """``base``, or ``base-2``, ``base-3``, … : the first that does not hold anything yet."""
    candidate, k = Path(base), 1
    while candidate.exists() and any(candidate.iterdir()):
        k += 1
        candidate = Path(f"{base}-{k}")
    return candidate


def _cmd_silo(args):
    from .io.run_dir import RunDirectory
    from .io.scene_file import resolve_scene
    from .silo_job import DEFAULT_SILO, check_shapes_exist, run_silo

    shapes = args.shape or ["disk", "cow"]
    check_shapes_exist(shapes)
    scene = copy.deepcopy(DEFAULT_SILO)
    for key, value in (("outlet", args.outlet), ("width", args.width)):
        if value is not None:
            scene["silo"][key] = value
    if args.count is not None:
        scene["grains"]["count"] = args.count
    if args.duration is not None:
        scene["run"]["duration"] = args.duration
    if args.seed is not None:
        scene["run"]["seed"] = args.seed
    resolve_scene(scene, source="spheropoly silo")  # every option checked before any work
    out = Path(args.out) if args.out else _fresh_folder("silo-report")
    report = RunDirectory(out, overwrite=args.overwrite)  # refuses a non-empty folder
    results = []
    for name in shapes:
        one = copy.deepcopy(scene)
        one["grains"]["shape"] = name
        label = Path(name).stem
        results.append(run_silo(one, report.path / label, label=label,
                                progress=not args.quiet))
    rows = _write_report(report.path, results, resolve_scene(scene))
    (report.path / "comparison.json").write_text(json.dumps(rows, indent=2))
    print()
    print((report.path / "table.md").read_text().split("\n\n![")[0])
    print(f"\nreport: {report.path}/table.md, table.csv, discharge.png, snapshots.png; "
          "one run directory per shape: " + ", ".join(f"{report.path}/{Path(n).stem}/"
                                                      for n in shapes))
    return 0


def _cmd_bench(args):
    from .bench import SHAPES, format_table, run_benchmark, summarize_runs

    kinds = args.shape or list(SHAPES)
    rows = []
    for kind in kinds:
        if kind not in SHAPES:
            raise ConfigError(f"--shape {kind}: unknown benchmark shape; use one of "
                              + ", ".join(SHAPES))
        if args.skin is not None and not args.skin > 0:
            raise ConfigError(f"--skin {args.skin}: the Verlet skin must be a positive length "
                              "(in grain diameters)")
        if args.repeat < 1:
            raise ConfigError(f"--repeat {args.repeat}: need at least one run")
        runs = []
        for _ in range(args.repeat):  # the same run again: a shared host's speed drifts
            runs.append(run_benchmark(kind, n=args.grains, duration=args.duration,
                                      threads=args.threads, skin=args.skin))
        r = summarize_runs(runs)
        rows.append(r)
        print(f"{kind}: {r['particle_steps_per_second']:.3g} particle-steps/s "
              f"(last quarter {r['last_quarter_particle_steps_per_second']:.3g}; "
              f"{r['grains']} grains, {r['steps']} steps, energy residual "
              f"{r['energy_residual']:.2g})", flush=True)
    table = format_table(rows)
    print(table)
    if args.table:
        Path(args.table).write_text(table + "\n")
        print(f"wrote {args.table}")
    return 0


def _cmd_sweep(args):
    from .studies.sweep import run_sweep

    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give a whole number ≥ 1")
    aggregate = run_sweep(args.sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                          progress=not args.quiet,
                          overrides={"clogs": args.clogs, "max_time": args.max_time})
    print("| shape | outlet | runs | clogs | <s> ± error | J_10 | J_30 | J_100 | flow rate |")
    print("|---|---|---|---|---|---|---|---|---|")
    for a in aggregate:
        print(f"| {a['shape']} | {a['outlet']:g} | {a['runs']} | {a['clogs']} | "
              f"{a['mean_avalanche']:.1f} ± {a['mean_avalanche_error']:.1f} | {a['J_10']:.2f} | "
              f"{a['J_30']:.2f} | {a['J_100']:.2f} | {a['flow_rate']:.2f} |")
    print(f"wrote {args.out}/runs.csv, aggregate.csv, mean_avalanche.png, jamming.png, ccdf.png "
          "(each plot with its CSV)")
    return 0


def add_commands(sub):
    run = sub.add_parser("run", help="run a scene described in a TOML file")
    run.add_argument("scene", help="scene file (see docs/scene-files.md)")
    run.add_argument("--out", help="run directory to create (default: SCENE-run)")
    run.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out")
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    run.set_defaults(func=_cmd_run)

    silo = sub.add_parser("silo", help="disk-vs-cow silo comparison (embedded default scene)")
    silo.add_argument("--shape", action="append",
                      help="a shape to compare (repeat; default: disk and cow); library name "
                           "or outline file")
    silo.add_argument("--outlet", type=float, help="outlet width [grain diameters]")
    silo.add_argument("--width", type=float, help="silo width [grain diameters]")
    silo.add_argument("--count", type=int, help="grains per silo")
    silo.add_argument("--duration", type=float, help="discharge time after opening")
    silo.add_argument("--seed", type=int, help="random seed")
    silo.add_argument("--out", help="report folder (default: silo-report, or silo-report-2, … "
                                    "if that is taken; an existing run is never overwritten)")
    silo.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out")
    silo.add_argument("--quiet", action="store_true", help="no progress bars")
    silo.set_defaults(func=_cmd_silo)

    sweep = sub.add_parser("sweep", help="a grid of clogging campaigns on dask (jamming "
                                         "probability, <s>(D))")
    sweep.add_argument("sweep", help="sweep file (see spheropoly.studies.sweep, "
                                     "examples/jamming_sweep.toml)")
    sweep.add_argument("--out", required=True, help="study folder; finished runs in it are "
                                                    "kept and skipped")
    sweep.add_argument("--workers", type=int, default=2,
                       help="local worker processes, one core each (default 2)")
    sweep.add_argument("--scheduler", help="address of a running dask scheduler "
                                           "(tcp://host:port) instead of a local cluster")
    sweep.add_argument("--clogs", type=int, help="clogs per run (overrides [campaign] clogs)")
    sweep.add_argument("--max-time", type=float,
                       help="discharge time budget per run (overrides [campaign] max_time)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep)

    bench = sub.add_parser("bench", help="particle-steps per second on the settling benchmark")
    bench.add_argument("--shape", action="append", help="disk, hexagon, cow (default: all)")
    bench.add_argument("--grains", type=int, default=2000)
    bench.add_argument("--duration", type=float, default=4.0, help="simulated time")
    bench.add_argument("--threads", type=int, help="numba threads (default: all cores)")
    bench.add_argument("--skin", type=float,
                       help="one fixed Verlet skin for all pairs, in grain diameters (default: "
                            "per-grain skins set from each grain's speed)")
    bench.add_argument("--repeat", type=int, default=1,
                       help="runs per shape; the table gives the median run and the range")
    bench.add_argument("--table", help="also write the markdown table here")
    bench.set_defaults(func=_cmd_bench)
