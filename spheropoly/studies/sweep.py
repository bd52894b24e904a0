"""Sweeps: a grid over scene fields, one clogging campaign per point, on dask.distributed.

A sweep file (TOML)::

    [base]                    # a scene: the sections of a scene file (docs/scene-files.md)
    silo = { width = 12.0, height = 30.0 }
    grains = { count = 200, dispersion = 0.1 }
    [campaign]                # ClogRules (spheropoly.studies.campaign)
    clogs = 10
    [grid]                    # "section.key" = [values]: the sweep is their product
    "silo.outlet" = [2.5, 3.0]
    "grains.shape" = ["disk", "cow"]
    "run.seed" = [1, 2]

Several ``[[grid]]`` tables with the same keys instead of one ``[grid]``: each is a product of
its own values and the sweep is their union (outlets that differ by shape; a point two tables
share is one run).

Each point of the grid is one task: a campaign written to ``DIR/runs/<name>/`` with
``<name>`` = a readable label plus 10 hex digits of the SHA-1 of its resolved scene and
clog rules (not of ``clogs`` and ``max_time``: how far a campaign goes is not what it is). A
run is finished when its ``result.json`` holds at least ``clogs`` clogs (or used up
``max_time``): running the sweep again skips it, so a killed sweep loses no finished run; an
unfinished run continues from its checkpoint (the last clog, or at most a minute of work back),
so asking for more clogs later extends the runs already made. A run that raises leaves
``error.txt`` and the others go on (it is tried again next time). The progress bar counts
clogs over all runs. Tasks run on a ``LocalCluster`` (``workers`` processes,
one thread each, numba set to one thread: no oversubscription of the cores) or on the
scheduler at ``scheduler`` (``tcp://host:port``; dask-jobqueue gives one on SLURM/PBS).

At the end, from every finished run: ``DIR/runs.csv`` (a row per run), ``DIR/aggregate.csv``
(a row per state point — the grid without ``run.seed``, avalanches of its seeds pooled),
and the plots of ``spheropoly.viz.clogging_plots`` with their CSVs.
"""

import copy
import csv
import hashlib
import io
import itertools
import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..analysis.clogging import JAMMING_N, jamming_probability, mean_avalanche, pooled_flow_rate
from ..errors import ConfigError, OutputFullError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..io.scene_file import SCHEMA, read_toml, resolve_scene
from .campaign import ClogRules, fixed_rules, run_campaign
from .flow import (FlowRules, aggregate_flow, beverloo_report, flow_row, mankoc_width,
                   run_flow)

__all__ = ["load_sweep", "expand", "run_sweep", "run_points", "finished", "JAMMING_N"]

#: Seconds without a scheduler after which a sweep stops (it can be run again).
LOST_AFTER = 20.0



def load_sweep(path, overrides=None):
    """Read and check a sweep file; returns (base scene, ClogRules, grid, points).
    ``overrides``: ClogRules fields that replace the file's [campaign] (e.g. a smoke run)."""
    path = Path(path)
    data = read_toml(path, "sweep")
    unknown = set(data) - {"base", "campaign", "flow", "grid"}
    if unknown:
        raise ConfigError(f"{path}: unknown section [{min(unknown)}]; allowed: [base], "
                          "[campaign] or [flow], [grid]")
    if "campaign" in data and "flow" in data:
        raise ConfigError(f"{path}: give [campaign] (a clogging study) or [flow] (a flow-rate "
                          "study), not both")
    base = data.get("base", {})
    section = "flow" if "flow" in data else "campaign"
    cls = FlowRules if section == "flow" else ClogRules
    fields = set(cls.__dataclass_fields__)
    given = data.get(section, {})
    bad = set(given) - fields
    if bad:
        raise ConfigError(f"{path} [{section}.{min(bad)}]: unknown key; allowed: "
                          + ", ".join(sorted(fields)))
    extra = {k: v for k, v in (overrides or {}).items() if v is not None}
    if set(extra) - fields:
        other = "[campaign] (clogging)" if section == "flow" else "[flow]"
        raise ConfigError(f"--{min(set(extra) - fields).replace('_', '-')}: applies to "
                          f"{other} studies, not to the [{section}] study of {path}")
    rules = cls(**{**given, **extra}).check(source=f"{path}: {section}")
    blocks = _grid_blocks(path, data.get("grid", {}))
    # every point checked before anything runs
    points = {}
    for block in blocks:  # a point two tables share is one run
        for label, scene in expand(base, block, source=str(path)):
            points.setdefault(json.dumps(label, sort_keys=True), (label, scene))
    points = list(points.values())
    grid = {key: list({json.dumps(v, sort_keys=True): v for block in blocks
                       for v in block[key]}.values()) for key in blocks[0]}  # a table is a value
    if getattr(rules, "width_rule", "none") == "mankoc":
        points = [(label, mankoc_width(scene)) for label, scene in points]
    return base, rules, grid, points


def _grid_blocks(path, grid):
    """The grid as a list of products: one ``[grid]`` table, or several ``[[grid]]`` tables
    (a sweep whose outlets differ by shape) with the same keys; each checked."""
    blocks = grid if isinstance(grid, list) else [grid]
    if not all(isinstance(b, dict) for b in blocks):
        raise ConfigError(f"{path} [grid]: expected tables of \"section.key\" = [values]")
    if not blocks or not all(blocks):
        raise ConfigError(f"{path} [grid]: give at least one \"section.key\" = [values]")
    for number, block in enumerate(blocks, start=1):
        table = "grid" if len(blocks) == 1 else f"grid {number}"
        if set(block) != set(blocks[0]):
            differ = sorted(set(block) ^ set(blocks[0]))[0]
            raise ConfigError(f"{path} [[grid]] number {number}: every [[grid]] table must name "
                              "the same keys; "
                              f"\"{differ}\" is in one and not in another")
        for key, values in block.items():
            section, _, name = key.partition(".")
            if section not in SCHEMA or name not in SCHEMA[section]:
                raise ConfigError(f"{path} [{table}.\"{key}\"]: not a scene field; use "
                                  "\"section.key\" with a key of docs/scene-files.md, e.g. "
                                  "\"silo.outlet\"")
            if not isinstance(values, list) or not values:
                raise ConfigError(f"{path} [{table}.\"{key}\"]: expected a non-empty list of "
                                  f"values, got {values!r}")
    return [{key: block[key] for key in blocks[0]} for block in blocks]  # one key order


def expand(base, grid, source="sweep"):
    """The grid's points: list of (label dict, resolved scene), each validated."""
    keys = list(grid)
    points = []
    for values in itertools.product(*(grid[k] for k in keys)):
        scene = copy.deepcopy(base)
        label = {}
        for key, value in zip(keys, values):
            section, _, name = key.partition(".")
            scene.setdefault(section, {})[name] = value
            label[key] = value
        where = source + " [" + ", ".join(f"{k} = {v!r}" for k, v in label.items()) + "]"
        points.append((label, resolve_scene(scene, source=where)))
    return points


def run_name(label, scene, rules):
    """Readable label plus a hash of everything that defines the run."""
    # the thread count changes the speed only, never the trajectory: not part of the run
    plain = scene
    if "threads" in scene.get("run", {}):
        plain = {**scene, "run": {k: v for k, v in scene["run"].items() if k != "threads"}}
    blob = json.dumps({"scene": plain, "rules": fixed_rules(rules)}, sort_keys=True,
                      default=str)
    digest = hashlib.sha1(blob.encode()).hexdigest()[:10]
    parts = []
    for key, value in label.items():
        short = key.partition(".")[2]
        text = Path(str(value)).stem if isinstance(value, str) else f"{value:g}" \
            if isinstance(value, (int, float)) else str(value)
        parts.append(f"{short}{text}" if short not in ("shape",) else text)
    return "-".join(parts + [digest]).replace("/", "_")


def _task(scene, kind, rules_dict, run_dir, threads=1):
    """One run, on a worker: a campaign or a flow run into ``run_dir``; result.json marks it
    finished. ``threads``: numba threads of the worker's kernel calls (default one core per
    worker: the workers share the machine)."""
    import numba

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    run_dir = Path(run_dir)
    try:
        if kind == "flow":
            summary = run_flow(scene, run_dir, FlowRules(**rules_dict))
        else:
            summary = run_campaign(scene, run_dir, ClogRules(**rules_dict), resume=True)
    except OutputFullError as exc:  # no room for error.txt either: the message goes back
        return {"status": "full", "error": str(exc)}
    except Exception as exc:  # noqa: BLE001 — any failure of one run is recorded; the rest go on
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(f"{type(exc).__name__}: {exc}\n\n"
                                           + traceback.format_exc())
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    write_text_atomic(run_dir / "result.json", json.dumps(summary, default=float))
    (run_dir / "error.txt").unlink(missing_ok=True)
    return {"status": "done"}


def run_sweep(sweep_path, out_dir, *, workers=2, scheduler=None, progress=True,
              overrides=None, threads=1, run=True):
    """Run (or finish) a sweep; returns the aggregate rows. See the module docstring.
    ``threads``: numba threads per worker; ``run=False``: start nothing, only put together
    (and draw) the runs finished so far (a long study looked at while it runs)."""
    _, rules, grid, points = load_sweep(sweep_path, overrides)
    if not run and not (Path(out_dir) / "runs").is_dir():
        raise ConfigError(f"--out {out_dir}: no runs yet; run the sweep without --no-run first")
    rows, aggregate = run_points(points, list(grid), rules, out_dir, workers=workers,
                                 scheduler=scheduler, progress=progress, threads=threads,
                                 run=run)
    from ..viz.clogging_plots import save_clogging_plots

    if isinstance(rules, FlowRules):
        from .outlet_study import outlet_report

        scene = points[0][1]
        diameter = float(scene["grains"]["diameter"])
        beverloo_report(aggregate, out_dir, diameter=diameter)
        outlet_report(rows, aggregate, out_dir, gravity=float(scene["run"]["gravity"]),
                      diameter=diameter)
    else:
        save_clogging_plots(aggregate, out_dir)
    return aggregate


def run_points(points, keys, rules, out_dir, *, workers=2, scheduler=None, progress=True,
               threads=1, run=True):
    """Run (or finish) one campaign per point ``(label, resolved scene)`` into
    ``out_dir/runs/``; ``keys`` are the grid's "section.key" names; ``threads``: numba
    threads per worker. Writes runs.csv and aggregate.csv; returns (rows, aggregate)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder; pick another path")
    if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise ConfigError(f"--workers {workers!r}: give a whole number ≥ 1")
    runs = [(label, scene, run_name(label, scene, rules)) for label, scene in points]
    (out / "runs").mkdir(parents=True, exist_ok=True)
    todo = [(label, scene, name) for label, scene, name in runs
            if not finished(out / "runs" / name, rules)]
    if not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1):
        raise ConfigError(f"--threads {threads!r}: give a whole number ≥ 1 (numba threads per "
                          "worker)")
    if todo and run:
        _submit(todo, rules, out, workers, scheduler, progress, threads)
    flow = isinstance(rules, FlowRules)
    rows = _run_rows(runs, out, flow)
    return rows, _aggregate(rows, keys, out, flow)


def finished(run_dir, rules):
    """Whether the campaign in ``run_dir`` reached ``rules.clogs`` or used ``rules.max_time``."""
    result = Path(run_dir) / "result.json"
    if not result.is_file():
        return False
    if isinstance(rules, FlowRules):
        return True
    s = json.loads(result.read_text())
    return s["clogs"] >= rules.clogs or s["discharge_time"] >= rules.max_time


def _clogs_so_far(folders, cap):
    """Clogs recorded so far in each run folder (from campaign.json), each capped at ``cap``;
    ``cap`` None: finished runs (flow studies)."""
    if cap is None:
        return sum((folder / "result.json").is_file() for folder in folders)
    total = 0
    for folder in folders:
        try:
            total += min(json.loads((folder / "campaign.json").read_text())["clogs"], cap)
        except (OSError, ValueError, KeyError):
            pass  # not started yet (or a file from an older version)
    return total


def _submit(todo, rules, out, workers, scheduler, progress, threads=1):
    from dask.distributed import Client, LocalCluster, wait
    try:  # distributed ≥ 2024.6; before it, cancelled futures raised CancelledError
        from distributed.client import FuturesCancelledError
    except ImportError:
        from concurrent.futures import CancelledError as FuturesCancelledError

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc}); start one "
                              "with `dask scheduler` or check the address") from None
    bar = None
    flow = isinstance(rules, FlowRules)
    cap = None if flow else rules.clogs
    folders = [out / "runs" / name for _, _, name in todo]
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo) * (cap or 1), desc=f"sweep ({len(todo)} runs)",
                   unit="run" if flow else "clog", initial=_clogs_so_far(folders, cap),
                   dynamic_ncols=True)
    try:
        futures = [client.submit(_task, scene, "flow" if flow else "campaign",
                                 rules.__dict__, str(folder), threads,
                                 key=f"spheropoly-{folder.name}", pure=False)
                   for (_, scene, _), folder in zip(todo, folders)]
        pending, failed, done = set(futures), 0, 0
        lost_since = None

        def lost(why):
            where = f"--scheduler {scheduler}" if scheduler else "the local dask cluster"
            return ConfigError(f"{where}: lost the scheduler ({why}); finished runs are kept in "
                               f"{out} and unfinished ones continue from their checkpoints: "
                               "start a scheduler and run the same command again")

        while pending:
            try:
                finished_now, pending = wait(pending, timeout=1.0,
                                             return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished this second: refresh the bar
                finished_now = ()
            except FuturesCancelledError as exc:  # e.g. scheduler-connection-lost
                raise lost("the connection was lost" if "connection-lost" in str(exc)
                           else "its tasks were cancelled") from None
            # a scheduler that went away while the client still tries to reconnect: after
            # LOST_AFTER seconds without it, stop with one line (every finished run is on disk,
            # every unfinished one has its checkpoint: the same command continues)
            if client.status != "running":
                lost_since = lost_since or time.perf_counter()
                if time.perf_counter() - lost_since > LOST_AFTER:
                    raise lost(f"{client.status} for {LOST_AFTER:g} s")
            else:
                lost_since = None
            for future in finished_now:
                try:
                    result = future.result()
                    failed += result["status"] != "done"
                    if result["status"] == "full":  # the study folder cannot grow: stop
                        raise OutputFullError(result["error"].split(" — ")[0] + " — free "
                                              "some space (or raise the limit) and run the "
                                              "same `spheropoly sweep` command again: "
                                              "finished runs are kept")
                except OutputFullError:
                    raise
                except Exception as exc:  # noqa: BLE001 — e.g. KilledWorker: a task whose
                    # workers kept dying; the run is left for the next call
                    failed += 1
                    print(f"spheropoly: warning: {future.key}: {type(exc).__name__}: {exc}",
                          file=sys.stderr)
                done += 1
            if bar:
                bar.n = _clogs_so_far(folders, cap)
                bar.set_postfix(runs_done=done, failed=failed)
                bar.refresh()
    finally:
        if bar:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()


def _settings_ran(summary):
    """The settings a campaign ran with, as resolved (its result.json): k_n [force/length],
    Δt [time], Δt's factor on the automatic step, sleep_after [time]."""
    run = summary.get("scene", {}).get("run", {})
    return {"kn": summary.get("kn"), "dt": summary.get("dt"),
            "dt_factor": run.get("dt_factor", 1.0) if run.get("dt", "auto") == "auto" else "",
            "sleep_after": summary.get("rules", {}).get("sleep_after", 0.0)}


def _run_rows(runs, out, flow=False):
    rows = []
    for label, scene, name in runs:
        folder = out / "runs" / name
        row = {"run": name, **{k.partition(".")[2]: _plain(v) for k, v in label.items()}}
        row.setdefault("shape", _plain(scene["grains"]["shape"][0]["name"]))
        row.setdefault("outlet", scene["silo"]["outlet"])
        row.setdefault("width", scene["silo"]["width"])
        result = folder / "result.json"
        if result.is_file() and flow:
            row.update(status="done", error="",
                       **flow_row(json.loads(result.read_text()), folder))
        elif result.is_file():
            s = json.loads(result.read_text())
            records = list(csv.DictReader(io.StringIO((folder / "avalanches.csv").read_text())))
            sizes = [int(r["avalanche"]) for r in records]
            durations = [float(r["avalanche_duration"]) for r in records]
            q, q_err, _ = pooled_flow_rate(sizes, durations)
            row.update(status="done", clogs=s["clogs"], mean_avalanche=s["mean_avalanche"],
                       mean_avalanche_error=s["mean_avalanche_error"],
                       flow_rate=q, flow_rate_error=q_err, temporary_clogs=s["temporary_clogs"],
                       wall_seconds=s["timings"]["wall_seconds"], error="", sizes=sizes,
                       durations=durations, **_settings_ran(s))
        else:
            err = folder / "error.txt"
            row.update(status="failed" if err.is_file() else "missing",
                       error=err.read_text().splitlines()[0] if err.is_file() else "",
                       sizes=[])
        rows.append(row)
    fields = list(dict.fromkeys(k for r in rows for k in r if k not in ("sizes", "durations")))
    write_csv_atomic(out / "runs.csv", [{k: r.get(k, "") for k in fields} for r in rows], fields)
    return rows


def _order(value):
    """Sort key: numbers by value (2.5 before 10), anything else by its text after them."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _plain(value):
    return Path(value).stem if isinstance(value, str) else value


def series_label(row, keys):
    """The curve of a state point across outlets: its shape, and the other grid keys (not the
    outlet, not the seed) with their values — ``"disk"`` or ``"disk, mu = 0.1"``."""
    extra = [f"{k} = {row[k]:g}" if isinstance(row[k], (int, float)) else f"{k} = {row[k]}"
             for k in keys if k not in ("shape", "outlet")]
    return ", ".join([str(row["shape"])] + extra)


def curve_keys(rows, keys):
    """The keys that name a state point's curve: its shape and the grid keys that tell one
    shape's curves apart. A key with one value per shape (a stiffness given per shape) names
    no curve: ``"cow"``, not ``"cow, kn = 1e+06"``."""
    shapes = {r["shape"] for r in rows}
    return ["shape", "outlet"] + [
        k for k in keys if k not in ("shape", "outlet")
        and any(len({json.dumps(r[k], default=str) for r in rows if r["shape"] == shape}) > 1
                for shape in shapes)]


def _aggregate(rows, grid_keys, out, flow=False):
    keys = [k.partition(".")[2] for k in grid_keys if k != "run.seed"] or ["outlet"]
    if "shape" not in keys:
        keys.insert(0, "shape")
    if "outlet" not in keys:
        keys.insert(1, "outlet")
    splitting = curve_keys(rows, keys)
    groups = {}
    for row in rows:
        row["series"] = series_label(row, splitting)
        # a flow study keeps every point, also one whose runs all failed: its row says why
        if row["status"] == "done" or flow:
            groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    agg = []
    for point, members in sorted(groups.items(), key=lambda kv: [_order(x) for x in kv[0]]):
        if flow:
            done = [m for m in members if m["status"] == "done"]
            entry = {**dict(zip(keys, point)), "series": members[0]["series"],
                     "runs": len(done), **aggregate_flow(done)}
            if not done:
                entry["reason"] = "no finished run: " + "; ".join(
                    dict.fromkeys(m["error"] or m["status"] for m in members))
            agg.append(entry)
            continue
        sizes = np.concatenate([m["sizes"] for m in members]).astype(float)
        durations = np.concatenate([m["durations"] for m in members]).astype(float)
        mean, err, n = mean_avalanche(sizes)
        q, q_err, _ = pooled_flow_rate(sizes, durations)
        entry = dict(zip(keys, point))
        entry.update(series=members[0]["series"], runs=len(members), clogs=n, mean_avalanche=mean, mean_avalanche_error=err,
                     flow_rate=q, flow_rate_error=q_err,
                     temporary_clogs=sum(m["temporary_clogs"] for m in members),
                     wall_seconds_per_clog=sum(m["wall_seconds"] for m in members) / max(n, 1))
        for n_grains in JAMMING_N:
            j = jamming_probability(sizes, n_grains)
            entry.update({f"J_{n_grains}": j["J"], f"J_{n_grains}_low": j["low"],
                          f"J_{n_grains}_high": j["high"]})
        entry["sizes"] = sizes.astype(int).tolist()
        agg.append(entry)
    if agg:
        fields = [k for k in agg[0] if k != "sizes"] if agg else []
        write_csv_atomic(out / "aggregate.csv", [{k: a[k] for k in fields} for a in agg], fields)
    return agg
