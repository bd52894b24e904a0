"""CLI commands that run simulations: ``run``, ``silo`` and ``bench``."""

import copy
import json
import math
from pathlib import Path

from .errors import ConfigError

__all__ = ["add_commands"]


def _quiet_dask():
    """The dask client's own log (reconnection attempts, the tracebacks of a lost scheduler)
    would bury the one line a user gets: the sweep raises or counts what matters."""
    import importlib
    import logging

    importlib.import_module("distributed")  # it sets its loggers' levels when imported

    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.startswith("distributed"):
            logging.getLogger(name).setLevel(logging.CRITICAL)


def _workers_and_threads(args):
    """--workers (default: the cores this process may use, thread_tuner.usable_cores) and
    --threads (numba threads per worker, default 1), checked."""
    from .thread_tuner import usable_cores

    _quiet_dask()
    if args.threads is None:
        args.threads = 1
    if args.threads < 1:
        raise ConfigError(f"--threads {args.threads}: give a whole number ≥ 1 (numba threads "
                          "per worker)")
    if args.workers is None:  # workers × threads never more than the usable cores
        args.workers = max(1, usable_cores()[0] // args.threads)
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give a whole number ≥ 1")


def _cmd_run(args):
    from .io.scene_file import load_scene
    from .studies.scene_run import run_silo

    if args.resume is not None:
        if args.scene is not None or args.out is not None or args.overwrite:
            raise ConfigError(f"--resume {args.resume}: give only the run directory (its "
                              "config.toml is the scene); no SCENE, --out or --overwrite")
        out = Path(args.resume)
        result = run_silo(None, out, label=None, progress=not args.quiet, resume=True,
                          threads=_run_threads(args))
    else:
        if args.scene is None:
            raise ConfigError("run: give a scene file (spheropoly run SCENE.toml --out DIR) or "
                              "--resume DIR")
        scene = load_scene(args.scene)
        out = Path(args.out) if args.out else Path(Path(args.scene).stem + "-run")
        result = run_silo(scene, out, label=Path(args.scene).stem, progress=not args.quiet,
                          overwrite=args.overwrite, source=str(args.scene),
                          threads=_run_threads(args))
    s = result["summary"]
    q = s["flow_rate"]
    print(f"{s['label']}: {s['exits']} exits, flow rate {q['rate']:.4g} ± {q['error']:.2g} "
          f"grains/time, {s['temporary_clogs']} temporary clog(s), ended by {s['ended_by']}")
    print(f"wrote {out}/ (config.toml, trajectory.h5, exits.csv, summary.json, "
          "checkpoint.npz)")
    return 0


def _run_threads(args):
    """--threads of `spheropoly run`: None (the scene's run.threads, else tuned) or N ≥ 1."""
    if args.threads is not None and args.threads < 1:
        raise ConfigError(f"--threads {args.threads}: give a whole number ≥ 1 (or leave it out: "
                          "tuned over the usable cores)")
    return args.threads


def _fresh_folder(base):
    """``base``, or ``base-2``, ``base-3``, … : the first that does not hold anything yet."""
    candidate, k = Path(base), 1
    while candidate.exists() and any(candidate.iterdir()):
        k += 1
        candidate = Path(f"{base}-{k}")
    return candidate


def _cmd_silo(args):
    from .studies.shape_comparison import (
        DEFAULT_CLOGS,
        DEFAULT_OUTLETS,
        DEFAULT_SCENE,
        run_comparison,
    )

    scene = copy.deepcopy(DEFAULT_SCENE)
    if args.width is not None:
        scene["silo"]["width"] = args.width
    if args.count is not None:
        scene["grains"]["count"] = args.count
    if args.seed is not None:
        scene["run"]["seed"] = args.seed
    _workers_and_threads(args)
    if args.out is None and (args.resume or args.overwrite):
        raise ConfigError("--resume/--overwrite: name the report folder with --out")
    out = Path(args.out) if args.out else _fresh_folder("silo-report")
    import shlex
    import sys
    import time

    from .io.provenance import record_invocation

    started, clock = time.time(), time.perf_counter()
    _, table = run_comparison(out, shapes=args.shape or ["disk", "cow"],
                              outlets=args.outlet or list(DEFAULT_OUTLETS),
                              clogs=DEFAULT_CLOGS if args.clogs is None else args.clogs,
                              max_time=args.max_time, scene=scene, workers=args.workers,
                              progress=not args.quiet, resume=args.resume,
                              overwrite=args.overwrite, threads=args.threads)
    # the command as given, its wall time and the machine: the README's table cites them
    record_invocation(out, shlex.join(["spheropoly", *sys.argv[1:]]), started,
                      time.perf_counter() - clock, workers=args.workers)
    print()
    print(table)
    movies = ", ".join(sorted(p.name for p in out.glob("movie-*.mp4")))
    print(f"report: {out}/table.md, table.csv, clogs.png, discharge.png, ccdf.png, "
          f"mean_avalanche.png, jamming.png, {movies}; one campaign folder per shape and "
          f"outlet in {out}/runs/")
    return 0


def _cmd_bench(args):
    from .bench import SHAPES, format_table, run_benchmark, summarize_runs

    if args.report:  # spheropoly bench --report: the generated docs/benchmarks.md
        import shlex
        import sys

        from .bench_report import SECTIONS, run_report

        if args.threads is not None and args.threads < 1:
            raise ConfigError(f"--threads {args.threads}: give a whole number ≥ 1 (or leave it "
                              "out for all cores)")
        for name in args.only or []:
            if name not in SECTIONS:
                raise ConfigError(f"--only {name}: unknown section; use one of "
                                  + ", ".join(SECTIONS))
        if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
            raise ConfigError(f"--out {args.out}: not a folder; give the folder that holds (or "
                              "will hold) benchmarks.md")
        command = "spheropoly " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        report = run_report(args.out, smoke=args.smoke, only=args.only, progress=True,
                            command=command, threads=args.threads)
        where = args.out or "docs"
        print(f"wrote {where}/benchmarks.md, {where}/figures/bench_*.png (+ CSVs) and "
              f"{where}/figures/bench_report.json; measured: "
              f"{', '.join(report['measured']) or 'nothing (read and derived sections only)'}")
        for name, why in report["errors"].items():
            print(f"spheropoly: error: section {name} failed ({why}); its previous results "
                  "(if any) were kept", file=sys.stderr)
        print(f"total time {report['seconds']:.1f} s")
        return 1 if report["errors"] else 0
    if args.out is not None or args.smoke or args.only:
        raise ConfigError("--out/--smoke/--only: these belong to the report; add --report")
    kinds = args.shape or list(SHAPES)
    if args.threads is not None and args.threads < 1:
        raise ConfigError(f"--threads {args.threads}: give a whole number ≥ 1 (or leave it out "
                          "for all cores)")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError(f"--duration {args.duration:g}: give a finite simulated time > 0")
    if args.grains < 1:
        raise ConfigError(f"--grains {args.grains}: give a whole number ≥ 1")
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

    _workers_and_threads(args)
    import shlex
    import time

    from .io.provenance import record_invocation

    started, clock = time.time(), time.perf_counter()
    aggregate = run_sweep(args.sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                          progress=not args.quiet, threads=args.threads, run=not args.no_run,
                          overrides={"clogs": args.clogs, "max_time": args.max_time,
                                     "duration": args.duration})
    given = [("--clogs", args.clogs), ("--max-time", args.max_time),
             ("--duration", args.duration), ("--scheduler", args.scheduler),
             ("--threads", args.threads if args.threads != 1 else None)]
    flags = ["--no-run"] if args.no_run else []
    command = ["spheropoly", "sweep", str(args.sweep), "--out", str(args.out), "--workers",
               str(args.workers)] + [str(x) for flag, v in given if v is not None
                                     for x in (flag, v)] + flags
    record_invocation(args.out, shlex.join(command), started, time.perf_counter() - clock,
                      workers=args.workers)
    if aggregate and "clogs" not in aggregate[0]:  # a flow study
        from .studies.flow import fit_label

        print("| curve | outlet | runs | flow rate ± error [grains/time] | note |")
        print("|---|---|---|---|---|")
        for a in aggregate:
            print(f"| {a.get('series') or a['shape']} | {a['outlet']:g} | {a['runs']} | "
                  f"{a['flow_rate']:.3f} ± "
                  f"{a['flow_rate_error']:.3f} | {a.get('reason', '')} |")
        fits = json.loads((Path(args.out) / "beverloo.json").read_text())
        for shape, fit in fits.items():
            for law, f in fit.items():
                print(f"{shape} ({law}, {f.get('formula', '')}): "
                      + (fit_label(f) if "C" in f else f"not fitted: {f['error']}"))
        print(f"wrote {args.out}/runs.csv, aggregate.csv, beverloo.json, beverloo.csv, "
              "beverloo.png")
        _say_unfinished(args.out)
        return 0
    print("| shape | outlet | runs | clogs | <s> ± error | J_10 | J_30 | J_100 | flow rate |")
    print("|---|---|---|---|---|---|---|---|---|")
    for a in aggregate:
        print(f"| {a['shape']} | {a['outlet']:g} | {a['runs']} | {a['clogs']} | "
              f"{a['mean_avalanche']:.1f} ± {a['mean_avalanche_error']:.1f} | {a['J_10']:.2f} | "
              f"{a['J_30']:.2f} | {a['J_100']:.2f} | {a['flow_rate']:.2f} |")
    print(f"wrote {args.out}/runs.csv, aggregate.csv, mean_avalanche.png, jamming.png, ccdf.png "
          "(each plot with its CSV)")
    _say_unfinished(args.out)
    return 0


def _say_unfinished(out):
    """One line on the runs not (yet) finished, from runs.csv."""
    import csv

    with open(Path(out) / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    left = [r for r in rows if r.get("status") != "done"]
    if left:
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(
            {k: sum(r["status"] == k for r in left) for k in {r["status"] for r in left}}.items()))
        print(f"{len(left)} of {len(rows)} runs not finished ({kinds}; runs.csv): the aggregate "
              "holds the others; run the same command without --no-run to finish them")


def _cmd_shape_series(args):
    import shlex
    import time

    from .studies.shape_series import shape_series_report

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder; pick another path")
    command = shlex.join(["spheropoly", "shape-series", str(args.clogging),
                          *map(str, args.flow), "--out", str(out)])
    report = shape_series_report(args.clogging, args.flow, out, command=command,
                                 started=time.time())
    print("| shape | D where ⟨s⟩ = 100 | C | k | χ²/dof | free n |")
    print("|---|---|---|---|---|---|")
    for shape, e in report["shapes"].items():
        c, f = e["clogging"], e["flow"]
        cell = (f"{c['D_at_mean']:.2f} ± {c['D_at_mean_error']:.2f}"
                if c.get("D_at_mean") == c.get("D_at_mean") else "—")
        flow = (f"{f['C']:.3f} ± {f['C_error']:.3f} | {f['k']:.2f} ± {f['k_error']:.2f} | "
                f"{f['beverloo_chi2']:.3g}/{f['beverloo_dof']} | {f['n']:.2f} ± "
                f"{f['n_error']:.2f}" if "C" in f else "— | — | — | —")
        print(f"| {shape} | {cell} | {flow} |")
    for kind, o in report["ordering"].items():
        steps = "".join(f" {'<' if st['resolved'] else '≈'} {st['to']}" for st in o["steps"])
        print(f"ordering by {'D where ⟨s⟩ = 100' if kind == 'clogging' else 'C'}: "
              f"{o['order'][0] if o['order'] else '—'}{steps} (<: resolved at 2σ, ≈: not)")
    print(f"wrote {out}/shape_series.json, shape_series.csv, shape_series.png, provenance.json")
    return 0


def _cmd_results_collect(args):
    from .io.results_docs import collect

    copied = collect(args.study, args.name, Path(args.root) / "docs" / "results")
    print(f"copied {len(copied)} files into {Path(args.root) / 'docs' / 'results' / args.name}")
    return 0


def _cmd_verify(args):
    import shlex

    from .studies.verification import write_verification

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder; pick another path")
    write_verification(out, command=shlex.join(["spheropoly", "verify", "--out", str(out)]))
    print(f"wrote {args.out}/verification.json, provenance.json; keep them with "
          f"`spheropoly results collect {args.out} --as contact-model`")
    return 0


def _cmd_results_render(args):
    from .io.results_docs import render

    stale = render(args.root, check_only=args.check)
    for page, key in stale:
        print(f"{page}: results block {key} {'is out of date' if args.check else 'rewritten'}")
    if args.check and stale:
        print("run `spheropoly results render` to regenerate them")
        return 1
    if not stale:
        print("every results block matches its files")
    return 0


def _cmd_janssen(args):
    from .studies.janssen import run_janssen

    import shlex
    import time

    from .io.provenance import record_invocation

    started, clock = time.time(), time.perf_counter()
    r = run_janssen(args.file, args.out, progress=not args.quiet, overwrite=args.overwrite)
    record_invocation(args.out, shlex.join(["spheropoly", "janssen", str(args.file), "--out",
                                            str(args.out)]), started,
                      time.perf_counter() - clock)
    a, st = r["apparent_mass_fit"], r["stress_fit"]
    print(f"apparent mass: M_inf = {a['M_inf']:.4g} ± {a['M_inf_error']:.2g}, lambda = "
          f"{a['lambda']:.3g} ± {a['lambda_error']:.2g}")
    print(f"stress profile: sigma_inf = {st['sigma_inf']:.4g} ± {st['sigma_inf_error']:.2g}, "
          f"lambda = {st['lambda']:.3g} ± {st['lambda_error']:.2g} (free); sigma_inf/(rho_b g)"
          f" = {st['lambda_from_sigma_inf']:.3g} ± {st['lambda_from_sigma_inf_error']:.2g}")
    j = r.get("stress_fit_janssen") or {}
    if "lambda" in j:
        print(f"stress profile in Janssen's form rho_b g lambda (1 - exp(-z/lambda)): lambda = "
              f"{j['lambda']:.3g} ± {j['lambda_error']:.2g}, chi2/dof = {j['chi2']:.1f}/"
              f"{j['dof']}")
    print(f"K = {r['K']:.3f} ± {r['K_error']:.3f}; wall friction nominal {r['wall_friction']:g}, "
          f"mobilised {r['mobilised_friction']:.3f}; W/(2 mu K) = "
          f"{r['lambda_janssen_nominal']:.3g} (nominal), {r['lambda_janssen_mobilised']:.3g} "
          "(mobilised)")
    print(f"wrote {args.out}/janssen.json, janssen.csv, stress_profile.csv, janssen.png")
    return 0


def _trajectory_of(run_dir):
    from .io.trajectory import Trajectory

    folder = Path(run_dir)
    path = folder / "trajectory.h5" if folder.is_dir() else folder
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no trajectory.h5 there; give a run directory of "
                          "`spheropoly run` (or a trajectory file)")
    return Trajectory(path)


def _cmd_render(args):
    from .viz.movie import render

    with _trajectory_of(args.run) as traj:
        folder = Path(args.run) if Path(args.run).is_dir() else Path(args.run).parent
        out = Path(args.out) if args.out else folder / "movie.mp4"
        path, frames = render(traj, out, color_by=args.color_by, chains=args.chains,
                              every=args.every, fps=args.fps, width_px=args.width,
                              overwrite=args.overwrite, progress=not args.quiet)
    print(f"wrote {path} ({frames} frames)")
    return 0


def _cmd_export(args):
    from .io.export import FORMATS, export

    if args.format not in (*FORMATS, "vtk"):
        raise ConfigError(f"--format {args.format}: unknown; use one of "
                          + ", ".join((*FORMATS, "vtk")))
    if args.tolerance is not None and args.format != "vtk":
        raise ConfigError("--tolerance: applies to --format vtk (the chords of the outlines)")
    if args.stress is not None and args.format != "vtk":
        raise ConfigError("--stress: applies to --format vtk (the coarse-grained fields)")
    with _trajectory_of(args.run) as traj:
        if args.format == "vtk":
            from .viz.paraview import export_vtk

            if not (isinstance(args.every, int) and args.every >= 1):
                raise ConfigError(f"--every {args.every}: give a whole number ≥ 1")
            path, frames = export_vtk(traj, args.out, every=args.every,
                                      tolerance=args.tolerance, overwrite=args.overwrite,
                                      stress=args.stress)
        else:
            path, frames = export(traj, args.out, args.format, every=args.every,
                                  overwrite=args.overwrite)
    print(f"wrote {path} ({frames} frame{'s' if frames != 1 else ''}, {args.format})")
    return 0


def add_commands(sub):
    run = sub.add_parser("run", help="run a scene described in a TOML file")
    run.add_argument("scene", nargs="?", help="scene file (see docs/scene-files.md)")
    run.add_argument("--out", help="run directory to create (default: SCENE-run)")
    run.add_argument("--resume", metavar="DIR",
                     help="continue the run in DIR from its checkpoint (bitwise as if it had "
                          "not stopped, for any thread count)")
    run.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out")
    run.add_argument("--threads", type=int, help="numba threads per kernel call; turns the "
                                                 "tuning off (default: the scene's "
                                                 "run.threads, else tuned)")
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    run.set_defaults(func=_cmd_run)

    silo = sub.add_parser("silo", help="disks against cows (or any shapes) in a silo that "
                                        "clogs: clogging campaigns with local restarts")
    silo.add_argument("--shape", action="append",
                      help="a shape to compare (repeat; default: disk and cow); library name "
                           "or outline file")
    silo.add_argument("--outlet", type=float, action="append",
                      help="an outlet width [grain diameters] (repeat; default: 2.5 3.0 3.5)")
    silo.add_argument("--clogs", type=int, help="permanent clogs per shape and outlet "
                                                "(default 10; 100+ for a paper)")
    silo.add_argument("--max-time", type=float, default=150.0,
                      help="discharge time budget per campaign (default 150)")
    silo.add_argument("--width", type=float, help="silo width [grain diameters] (default 12)")
    silo.add_argument("--count", type=int, help="grains per silo (default 200)")
    silo.add_argument("--seed", type=int, help="random seed (default 1)")
    silo.add_argument("--threads", type=int,
                      help="numba threads per worker (default 1: one core per worker)")
    silo.add_argument("--workers", type=int, default=None,
                      help="campaigns run at once (default: the cores this process may use — "
                           "affinity, CPU quota, SLURM_CPUS_PER_TASK)")
    silo.add_argument("--out", help="report folder (default: silo-report, or silo-report-2, … "
                                    "if that is taken; an existing report is never overwritten)")
    silo.add_argument("--resume", action="store_true",
                      help="continue the report in --out (more clogs, more shapes or outlets)")
    silo.add_argument("--overwrite", action="store_true",
                      help="replace the report in --out")
    silo.add_argument("--quiet", action="store_true", help="no progress bars")
    silo.set_defaults(func=_cmd_silo)

    sweep = sub.add_parser("sweep", help="a grid of clogging campaigns on dask (jamming "
                                         "probability, <s>(D))")
    sweep.add_argument("sweep", help="sweep file (see spheropoly.studies.sweep, "
                                     "examples/jamming_sweep.toml)")
    sweep.add_argument("--out", required=True, help="study folder; finished runs in it are "
                                                    "kept and skipped")
    sweep.add_argument("--threads", type=int,
                      help="numba threads per worker (default 1: one core per worker)")
    sweep.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: the cores this process may use "
                            "— affinity, CPU quota, SLURM_CPUS_PER_TASK)")
    sweep.add_argument("--scheduler", help="address of a running dask scheduler "
                                           "(tcp://host:port) instead of a local cluster")
    sweep.add_argument("--clogs", type=int, help="clogs per run (overrides [campaign] clogs)")
    sweep.add_argument("--max-time", type=float,
                       help="discharge time budget per run (overrides [campaign] max_time)")
    sweep.add_argument("--duration", type=float,
                       help="discharge time per run of a [flow] study (overrides [flow] "
                            "duration)")
    sweep.add_argument("--no-run", action="store_true",
                       help="start nothing: put together and draw the runs finished so far "
                            "(runs.csv lists the others as missing)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep)

    series = sub.add_parser("shape-series", help="a clogging sweep and a flow sweep of the "
                            "same shapes side by side (D where <s> = 100, Beverloo C and k)")
    series.add_argument("clogging", help="folder of a finished [campaign] sweep "
                                         "(examples/shape_series_clogging.toml)")
    series.add_argument("flow", nargs="+", help="folder of a finished [flow] sweep "
                        "(examples/shape_series_flow.toml), and of more for shapes that need "
                        "other outlets (examples/beverloo_cows.toml): each shape's flow "
                        "figures from the first folder that holds it")
    series.add_argument("--out", required=True, help="folder for shape_series.json/.csv/.png")
    series.set_defaults(func=_cmd_shape_series)

    results = sub.add_parser("results", help="paper-size results kept in docs/results and the "
                             "numbers of the docs generated from them")
    results_sub = results.add_subparsers(dest="results_command", required=True)
    collect = results_sub.add_parser("collect", help="copy a finished study's summary files "
                                     "into docs/results/NAME")
    collect.add_argument("study", help="the study folder (spheropoly sweep --out)")
    collect.add_argument("--as", dest="name", required=True, help="its name under docs/results")
    collect.add_argument("--root", default=".", help="the repository (default: here)")
    collect.set_defaults(func=_cmd_results_collect)
    rend = results_sub.add_parser("render", help="rewrite the generated blocks of docs/*.md "
                                  "and README.md from docs/results")
    rend.add_argument("--check", action="store_true",
                      help="change nothing; exit 1 and list the blocks that are out of date")
    rend.add_argument("--root", default=".", help="the repository (default: here)")
    rend.set_defaults(func=_cmd_results_render)

    verify = sub.add_parser("verify", help="the contact model's accuracy, measured (energy, "
                            "restitution, effective masses): the numbers of "
                            "docs/contact-model.md")
    verify.add_argument("--out", required=True, help="folder for verification.json")
    verify.set_defaults(func=_cmd_verify)

    janssen = sub.add_parser("janssen", help="a Janssen study: columns filled to several "
                                             "heights, apparent mass, stress profile, K")
    janssen.add_argument("file", help="Janssen file (examples/janssen_column.toml)")
    janssen.add_argument("--out", required=True, help="folder to write")
    janssen.add_argument("--overwrite", action="store_true", help="reuse a non-empty --out")
    janssen.add_argument("--quiet", action="store_true", help="no progress bar")
    janssen.set_defaults(func=_cmd_janssen)

    from .viz.movie import COLOR_BY

    render = sub.add_parser("render", help="a movie of a run: true grain shapes, walls, time "
                                           "stamp, scale bar, force chains")
    render.add_argument("run", help="run directory (or its trajectory.h5)")
    render.add_argument("--out", help="movie.mp4, movie.gif or frames/ (PNG frames); default "
                                      "RUN/movie.mp4")
    render.add_argument("--color-by", default="shape", choices=COLOR_BY)
    render.add_argument("--chains", action="store_true",
                        help="draw force chains (line width ∝ the pair's contact force)")
    render.add_argument("--every", type=int, default=1, help="use every k-th saved frame")
    render.add_argument("--fps", type=float, default=20.0, help="frames per second")
    render.add_argument("--width", type=int, default=720, help="width in pixels")
    render.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.set_defaults(func=_cmd_render)

    export = sub.add_parser("export", help="frames for ParaView / OVITO / LAMMPS / ASE: VTK "
                                           "with true outlines, extended XYZ, LAMMPS dump, "
                                           "LAMMPS body data file")
    export.add_argument("run", help="run directory (or its trajectory.h5)")
    export.add_argument("--format", required=True,
                        help="vtk (a ParaView folder: outlines, contacts, walls, run.pvd), xyz "
                             "(extended XYZ), lammps-dump, lammps-data (body rounded/polygon, "
                             "the last frame)")
    export.add_argument("--out", required=True, help="file to write (vtk: a folder)")
    export.add_argument("--every", type=int, default=1, help="every k-th frame (xyz, dump, vtk)")
    export.add_argument("--tolerance", type=float,
                        help="vtk: largest distance between an arc of an outline and its "
                             "chords [length] (default 1 %% of the smallest sweep radius)")
    export.add_argument("--stress", type=float, metavar="SPACING",
                        help="vtk: also the coarse-grained density, momentum and stress on a "
                             "grid of this spacing [length] (Gaussian width the same)")
    export.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    export.set_defaults(func=_cmd_export)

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
    bench.add_argument("--report", action="store_true",
                       help="regenerate the speed-against-error report (docs/benchmarks.md, "
                            "its figures and figures/bench_report.json) from new measurements")
    bench.add_argument("--out", metavar="DIR",
                       help="with --report: folder of benchmarks.md (figures go to "
                            "DIR/figures/; default: the repository's docs/)")
    bench.add_argument("--smoke", action="store_true",
                       help="with --report: tiny sizes (well under a minute), to check it runs")
    bench.add_argument("--only", action="append", metavar="SECTION",
                       help="with --report: measure only this section (repeat); the others "
                            "are kept from DIR/figures/bench_report.json. Sections: "
                            "integrators, stiffness, vertices, silo, scaling, peers, "
                            "recommendations, machine")
    bench.set_defaults(func=_cmd_bench)
