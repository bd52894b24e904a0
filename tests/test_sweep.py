"""Sweeps of clogging campaigns on dask.distributed (spheropoly.studies.sweep, the CLI)."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from spheropoly.cli import main

SWEEP = """
[base]
silo = { width = 12.0, height = 30.0 }
grains = { count = 200, diameter = 1.0, dispersion = 0.1, shape = "disk" }
model = { kn = 1e5, restitution = 0.3, mu = 0.5 }

[campaign]
clogs = 3
max_time = 60.0

[grid]
"silo.outlet" = [2.5, 3.0]
"silo.height" = [30.0, %s]
"""


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _write(tmp_path, failing_height="4.0"):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP % failing_height)
    return path


def _results(out):
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.json")}


def test_sweep_runs_records_failures_and_skips_finished_runs(tmp_path, capsys):
    # 2 outlets × 2 heights; the 4-high silo cannot hold its grains: those two runs fail
    # (recorded with their error) and the others go on
    path = _write(tmp_path)
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = _rows(out / "runs.csv")
    assert sorted(r["status"] for r in rows) == ["done", "done", "failed", "failed"]
    assert all("can hold" in r["error"] for r in rows if r["status"] == "failed")
    agg = _rows(out / "aggregate.csv")
    assert [float(a["outlet"]) for a in agg] == [2.5, 3.0]
    assert all(int(a["clogs"]) == 3 for a in agg)
    for name in ("mean_avalanche", "jamming", "ccdf"):
        assert (out / f"{name}.png").stat().st_size > 5000
        assert _rows(out / f"{name}.csv"), name
    # the plotted ⟨s⟩ are the aggregate's
    plotted = {float(r["outlet"]): float(r["mean_avalanche"])
               for r in _rows(out / "mean_avalanche.csv")}
    assert plotted == {float(a["outlet"]): pytest.approx(float(a["mean_avalanche"]))
                       for a in agg}
    finished = _results(out)
    assert len(finished) == 2
    # again: nothing finished is recomputed (the failed ones are tried again, and fail again)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    assert _results(out) == finished
    assert "| disk | 2.5 | 1 | 3 |" in capsys.readouterr().out


def test_killed_sweep_loses_no_finished_run(tmp_path):
    path = _write(tmp_path, failing_height="20.0")  # four runs that all succeed
    out = tmp_path / "study"
    cmd = [sys.executable, "-m", "spheropoly", "sweep", str(path), "--out", str(out),
           "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 300
    while not _results(out) and time.time() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its cluster and its workers
    proc.wait()
    first = _results(out)
    assert 1 <= len(first) < 4
    # --no-run: the finished runs put together, nothing started, the others named missing
    assert main(["sweep", str(path), "--out", str(out), "--no-run", "--quiet"]) == 0
    assert _results(out) == first
    status = [r["status"] for r in _rows(out / "runs.csv")]
    assert status.count("done") == len(first) and len(status) == 4
    assert len(_rows(out / "aggregate.csv")) >= 1
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    after = _results(out)
    assert len(after) == 4
    assert all(after[name] == stamp for name, stamp in first.items())


def test_sweep_on_a_scheduler_and_workers_started_by_hand(tmp_path):
    # what a user with a cluster does: `dask scheduler`, `dask worker ADDRESS` (here two
    # workers on localhost), then `spheropoly sweep --scheduler ADDRESS`
    path = _write(tmp_path, failing_height="20.0")
    out = tmp_path / "study"
    bindir = Path(sys.executable).parent
    port = 18786 + os.getpid() % 1000
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(3)
        for _ in range(2):
            procs.append(subprocess.Popen([str(bindir / "dask"), "worker", address,
                                           "--nthreads", "1", "--no-dashboard"], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        assert main(["sweep", str(path), "--out", str(out), "--scheduler", address,
                     "--quiet"]) == 0
        assert len(_results(out)) == 4
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)


WORKER_SWEEP = """
[base]
silo = { width = 10.0, height = 25.0 }
grains = { count = 120, diameter = 1.0, dispersion = 0.1, shape = "disk" }
model = { kn = 1e5, restitution = 0.3, mu = 0.5 }
[campaign]
clogs = 6
max_time = 120.0
restart = "local"
[grid]
"silo.outlet" = [2.5]
"run.seed" = [1, 2]
"""


def _avalanches(out):
    return {d.name: (d / "avalanches.csv").read_bytes() for d in (out / "runs").iterdir()}


def test_a_worker_killed_mid_sweep_loses_nothing_and_changes_nothing(tmp_path):
    """Two workers on a scheduler, one SIGKILLed while both campaigns are half done: the
    scheduler gives the lost campaign to the other worker, it continues from its checkpoint,
    the sweep finishes, and every run's avalanches are bitwise those of an undisturbed sweep.
    Then the scheduler itself is killed under a running sweep: one line, exit code 2, and the
    same command against a new scheduler finishes it."""
    path = tmp_path / "sweep.toml"
    path.write_text(WORKER_SWEEP)
    calm = tmp_path / "calm"
    assert main(["sweep", str(path), "--out", str(calm), "--workers", "2", "--quiet"]) == 0
    expected = _avalanches(calm)
    assert len(expected) == 2
    bindir = Path(sys.executable).parent
    port = 19786 + os.getpid() % 1000
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")

    def start(what, *extra):
        args = ([str(bindir / "dask"), "scheduler", "--port", str(port), "--no-dashboard"]
                if what == "scheduler" else
                [str(bindir / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard",
                 "--no-nanny", *extra])
        return subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)

    import json

    def progress(out):
        done = []
        for d in sorted((out / "runs").glob("*")) if (out / "runs").is_dir() else []:
            try:
                done.append(json.loads((d / "campaign.json").read_text())["clogs"])
            except (OSError, ValueError, KeyError):
                done.append(0)
        return done

    out = tmp_path / "disturbed"
    procs = [start("scheduler")]
    try:
        time.sleep(3)
        workers = [start("worker"), start("worker")]
        procs += workers
        sweep = subprocess.Popen([sys.executable, "-m", "spheropoly", "sweep", str(path),
                                  "--out", str(out), "--scheduler", address, "--quiet"],
                                 env=env, start_new_session=True)
        deadline = time.time() + 300
        while time.time() < deadline:  # both campaigns under way, neither finished
            seen = progress(out)
            if len(seen) == 2 and all(1 <= c < 6 for c in seen):
                break
            time.sleep(0.1)
        seen = progress(out)
        assert len(seen) == 2 and all(1 <= c < 6 for c in seen), seen  # killed mid-campaign
        os.killpg(workers[0].pid, signal.SIGKILL)  # a node lost mid-campaign
        assert sweep.wait(timeout=600) == 0
        assert _avalanches(out) == expected
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    # a lost scheduler: one line, exit code 2, nothing finished lost; the command again
    # (against a new scheduler) finishes the sweep
    again = tmp_path / "again"
    procs = [start("scheduler")]
    try:
        time.sleep(3)
        procs.append(start("worker"))
        sweep = subprocess.Popen([sys.executable, "-m", "spheropoly", "sweep", str(path),
                                  "--out", str(again), "--scheduler", address, "--quiet"],
                                 env=env, start_new_session=True, stderr=subprocess.PIPE,
                                 text=True)
        deadline = time.time() + 300
        while time.time() < deadline and not any(c >= 1 for c in progress(again)):
            time.sleep(0.1)
        os.killpg(procs[0].pid, signal.SIGKILL)
        err = sweep.communicate(timeout=120)[1]
        assert sweep.returncode == 2, err
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1 and f"--scheduler {address}" in lines[0], err
        assert "run the same command again" in lines[0]
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    procs = [start("scheduler")]
    try:
        time.sleep(3)
        procs.append(start("worker"))
        assert main(["sweep", str(path), "--out", str(again), "--scheduler", address,
                     "--quiet"]) == 0
        assert _avalanches(again) == expected
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


@pytest.mark.parametrize("text, message", [
    ("[grid]\n\"silo.outlet\" = 3.0\n", r"\[grid.\"silo.outlet\"\]: expected a non-empty list"),
    ("[grid]\n\"silo.outlett\" = [3.0]\n", r"\[grid.\"silo.outlett\"\]: not a scene field"),
    ("[grid]\n\"silo.outlet\" = [30.0]\n",
     r"silo.outlet = 30.0\] \[silo.outlet\]: 30.0 is not narrower"),
    ("[campaign]\nclogs = 0\n[grid]\n\"run.seed\" = [1]\n", r"campaign \[clogs\]"),
    ("[campaing]\n", r"unknown section \[campaing\]"),
    ("[flow]\nwidth_rule = \"wide\"\n[grid]\n\"run.seed\" = [1]\n",
     r"flow \[width_rule\]: 'wide'; use 'mankoc'"),
    ("[flow]\ntarget_error = -0.1\n[grid]\n\"run.seed\" = [1]\n",
     r"flow \[target_error\]: must be a finite number ≥ 0"),
    ("[flow]\nduration = 20.0\nmax_duration = 10.0\n[grid]\n\"run.seed\" = [1]\n",
     r"flow \[max_duration\]: 10.0 is shorter than duration 20.0"),
    ("[flow]\ntarget_error = 0.02\nrestart = \"none\"\n[grid]\n\"run.seed\" = [1]\n",
     r"flow \[target_error\]: needs restart = 'local'"),
    ("[grid\n", r"not valid TOML"),
    ("[[grid]]\n\"silo.outlet\" = [3.0]\n[[grid]]\n\"run.seed\" = [1]\n",
     r"\[\[grid\]\] number 2: every \[\[grid\]\] table must name the same keys"),
    ("[[grid]]\n\"silo.outlet\" = [3.0]\n[[grid]]\n\"silo.outlet\" = []\n",
     r"\[grid 2.\"silo.outlet\"\]: expected a non-empty list"),
])
def test_bad_sweep_files_get_one_line_and_nothing_written(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err
    import re

    assert re.search(message, err), err
    assert not out.exists()


def test_grid_tables_are_a_union_of_products(tmp_path):
    """[[grid]] tables: each a product of its own values (outlets that differ by shape), the
    sweep their union; a point two tables share is one run, and every key keeps one order."""
    from spheropoly.studies.sweep import load_sweep, run_name

    path = tmp_path / "series.toml"
    path.write_text(SWEEP.split("[grid]")[0]
                    + '[[grid]]\n"grains.shape" = ["disk"]\n"silo.outlet" = [2.5, 3.0]\n'
                    + '[[grid]]\n"silo.outlet" = [3.0, 3.5, 4.0]\n"grains.shape" = ["cow", '
                    + '"disk"]\n')
    _, rules, grid, points = load_sweep(path)
    labels = [(lab["grains.shape"], lab["silo.outlet"]) for lab, _ in points]
    assert labels == [("disk", 2.5), ("disk", 3.0), ("cow", 3.0), ("cow", 3.5), ("cow", 4.0),
                      ("disk", 3.5), ("disk", 4.0)]
    assert grid == {"grains.shape": ["disk", "cow"], "silo.outlet": [2.5, 3.0, 3.5, 4.0]}
    assert all(list(lab) == ["grains.shape", "silo.outlet"] for lab, _ in points)
    assert all(scene["silo"]["outlet"] == lab["silo.outlet"]
               and scene["grains"]["shape"][0]["name"] == lab["grains.shape"]
               for lab, scene in points)
    assert len({run_name(lab, scene, rules) for lab, scene in points}) == 7


def test_the_example_sweep_at_smoke_size(tmp_path):
    # examples/jamming_sweep.toml as shipped (disks and cows, its model, levers and rules)
    # with one seed and one clog per run: four campaigns on a LocalCluster with two workers
    import json
    import re

    text = (Path(__file__).parents[1] / "examples" / "jamming_sweep.toml").read_text()
    text, seeds = re.subn(r'^"run.seed" = \[[^\]]*\]', '"run.seed" = [1]', text,
                          flags=re.M)
    assert seeds == 1
    example = tmp_path / "jamming_sweep.toml"
    example.write_text(text)
    out = tmp_path / "jamming"
    assert main(["sweep", str(example), "--out", str(out), "--clogs", "1", "--max-time", "30",
                 "--quiet"]) == 0
    rows = _rows(out / "runs.csv")
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows), rows
    import tomllib

    shipped = tomllib.loads(text)  # each run's row says which settings it ran with
    for r in rows:
        assert float(r["kn"]) == shipped["base"]["model"]["kn"]
        assert float(r["dt_factor"]) == shipped["base"].get("run", {}).get("dt_factor", 1.0)
        assert float(r["sleep_after"]) == shipped["campaign"].get("sleep_after", 0.0)
        result = json.loads((out / "runs" / r["run"] / "result.json").read_text())
        assert float(r["dt"]) == pytest.approx(result["dt"], rel=1e-12) and result["dt"] > 0
    agg = _rows(out / "aggregate.csv")
    assert sorted((a["shape"], float(a["outlet"])) for a in agg) == [
        ("cow", 2.5), ("cow", 3.0), ("disk", 2.5), ("disk", 3.0)]


FLOW_SWEEP = """
[base]
silo = { width = 12.0, height = 30.0 }
grains = { count = 120, dispersion = 0.1 }
model = { kn = 1e5, restitution = 0.3, mu = 0.5 }
[flow]
duration = 5.0
restart = "none"      # full run directories (trajectory, wall loads)
[grid]
"silo.outlet" = [5.0, 6.0, 7.0, 9.0]
"grains.shape" = ["disk"]
"""


def test_a_flow_study_gives_q_of_d_and_the_beverloo_fits(tmp_path, capsys):
    import json

    path = tmp_path / "flow.toml"
    path.write_text(FLOW_SWEEP)
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "disk (beverloo, Q = C (D - k d)^(3/2)): C =" in printed
    rows = list(csv.DictReader(open(out / "aggregate.csv")))
    q = [float(r["flow_rate"]) for r in rows]
    assert [float(r["outlet"]) for r in rows] == [5.0, 6.0, 7.0, 9.0]
    assert all(np.diff(q) > 0), q  # wider outlets flow faster
    assert all(float(r["flow_rate_error"]) > 0 for r in rows)
    fits = json.loads((out / "beverloo.json").read_text())["disk"]
    # the 3/2 fit is the weighted least-squares fit of these points: its χ² is theirs and
    # moving C or k by 1 % raises it
    d = np.array([float(r["outlet"]) for r in rows])
    e = np.array([float(r["flow_rate_error"]) for r in rows])

    def chi2(c, k):
        return float((((np.array(q) - c * (d - k) ** 1.5) / e) ** 2).sum())

    c, k = fits["beverloo"]["C"], fits["beverloo"]["k"]
    assert fits["beverloo"]["dof"] == 2
    assert chi2(c, k) == pytest.approx(fits["beverloo"]["chi2"], rel=1e-9)
    assert all(chi2(c * f, k) > chi2(c, k) for f in (0.99, 1.01))
    if k > 0.05:  # k = 0 may be the bound
        assert all(chi2(c, k * f) > chi2(c, k) for f in (0.99, 1.01))
    assert fits["free"]["dof"] == 1 and 0.5 < fits["free"]["n"] < 3.0
    assert (out / "beverloo.png").is_file() and (out / "beverloo.csv").is_file()
    # each run is a full run directory: trajectory with wall loads, summary with the cut
    run = next((out / "runs").iterdir())
    summary = json.loads((run / "summary.json").read_text())
    assert summary["flow_rate"]["cut"] > 0 and summary["wall_loads"][2]["samples"] > 10
    stamp = (out / "aggregate.csv").stat().st_mtime_ns, [
        (d / "result.json").stat().st_mtime_ns for d in (out / "runs").iterdir()]
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0  # nothing reruns
    assert [(d / "result.json").stat().st_mtime_ns for d in (out / "runs").iterdir()] \
        == stamp[1]
    assert main(["sweep", str(path), "--out", str(tmp_path / "x"), "--clogs", "3",
                 "--quiet"]) == 2
    assert "--clogs: applies to [campaign] (clogging) studies" in capsys.readouterr().err


def test_a_flow_study_with_local_restarts_measures_grains_that_clog(tmp_path):
    """Disks at a narrow outlet clog every few time units; with local restarts the flow run
    goes on and gives the rate of its flowing periods, pooled."""
    import json

    path = tmp_path / "flow.toml"
    path.write_text(FLOW_SWEEP.replace('restart = "none"', 'restart = "local"')
                    .replace("[5.0, 6.0, 7.0, 9.0]", "[2.5]")
                    .replace("duration = 5.0", "duration = 25.0")
                    .replace('["disk"]', '["disk"]\n"run.seed" = [1]'))
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert len(rows) == 1 and int(rows[0]["permanent_clogs"]) >= 1
    q = float(rows[0]["flow_rate"])
    assert q > 0 and float(rows[0]["flow_rate_error"]) > 0
    run = out / "runs" / rows[0]["run"]
    summary = json.loads((run / "result.json").read_text())
    # a lifted clog splits the run into flowing periods: the rate pools every period with
    # two exits or more (the exits' third column is the period)
    exits = np.loadtxt(run / "exits.csv", delimiter=",", skiprows=1, ndmin=2)
    ids, sizes = np.unique(exits[:, 2], return_counts=True)
    assert summary["flow_rate"]["periods"] == int((sizes >= 2).sum()) >= 2


def test_the_paper_size_clogging_study_at_smoke_size(tmp_path):
    """examples/clogging_disks.toml with a small silo, four outlets, one seed and three clogs
    each: the laws compared by likelihood, the tails, the plots."""
    import json
    import re

    text = (Path(__file__).parents[1] / "examples" / "clogging_disks.toml").read_text()
    text = re.sub(r"silo = \{[^}]*\}", "silo = { width = 10.0, height = 25.0 }", text)
    text = re.sub(r"count = \d+", "count = 120", text)
    text = re.sub(r'"silo.outlet" = \[[^\]]*\]', '"silo.outlet" = [2.0, 2.5, 3.0, 3.5]', text)
    text = re.sub(r'"run.seed" = \[[^\]]*\]', '"run.seed" = [1]', text)
    path = tmp_path / "clogging.toml"
    path.write_text(text)
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--clogs", "3", "--max-time", "60",
                 "--quiet"]) == 0
    agg = _rows(out / "aggregate.csv")
    assert [float(a["outlet"]) for a in agg] == [2.0, 2.5, 3.0, 3.5]
    assert all(int(a["clogs"]) == 3 for a in agg)
    laws = json.loads((out / "clogging.json").read_text())["disk"]
    assert set(laws["laws"]) == {"thomas-durian", "power"}
    assert sum(laws["akaike_weights"].values()) == pytest.approx(1.0)
    assert len(laws["tails"]) == 4
    for name in ("mean_avalanche.png", "ccdf.png", "jamming.png"):
        assert (out / name).stat().st_size > 10_000, name
    record = json.loads((out / "provenance.json").read_text())
    assert record["invocations"][0]["command"].startswith(f"spheropoly sweep {path}")
    assert record["runs"] == 4


def test_a_key_with_one_value_per_shape_names_no_curve():
    """A stiffness given per shape (every [[grid]] table names it, one value each) does not
    split the shape's curve; friction that varies within a shape does."""
    from spheropoly.studies.sweep import curve_keys, series_label

    rows = [{"shape": s, "outlet": d, "kn": kn, "mu": mu}
            for s, kn in (("disk", "auto"), ("cow", 1e6)) for d in (3.0, 4.0)
            for mu in ((0.1, 0.5) if s == "disk" else (0.5,))]
    keys = curve_keys(rows, ["shape", "outlet", "kn", "mu"])
    assert keys == ["shape", "outlet", "mu"]
    assert {series_label(r, keys) for r in rows} == {"disk, mu = 0.1", "disk, mu = 0.5",
                                                      "cow, mu = 0.5"}
    assert curve_keys(rows, ["shape", "outlet", "kn"]) == ["shape", "outlet"]
