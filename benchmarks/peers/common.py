"""Shared helpers of the peer benchmarks: machine facts, peer discovery, LAMMPS runs, tables.

Units everywhere are spheropoly's: lengths in grain diameters d, g = 9.81, so a time unit is
√(d/9.81)·√9.81 ≈ 3.13 √(d/g); LAMMPS runs in ``units lj`` with the same numbers.
Rates are particle-steps per second of wall time [1/s]: grains × steps / seconds of the
timed loop only (spheropoly: the numba kernel loop after a warm-up run; LAMMPS: the
"Loop time" it prints for the ``run`` command; Box2D: the stepping loop).
"""

import datetime
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from spheropoly.thread_tuner import CoreMonitor

HERE = Path(__file__).resolve().parent
WORK = HERE / "_work"  # data files, logs and campaign folders (not committed)

INSTALL_HINT = "install the peers with  pip install -e '.[peers]'  (lammps, mpich, box2d)"


# ---- machine -------------------------------------------------------------------------------
def cpu_model():
    """The CPU model name from /proc/cpuinfo ('unknown' elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def nproc():
    """What `nproc` prints (the cores this process may use)."""
    try:
        return int(subprocess.run(["nproc"], capture_output=True, text=True, check=False).stdout.strip())
    except (OSError, ValueError):
        return os.cpu_count()


def versions():
    """Versions of the engines that are importable or on PATH (None if missing)."""
    out = {"python": platform.python_version()}
    for mod in ("spheropoly", "numba", "numpy", "Box2D"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "?")
        except ImportError:
            out[mod] = None
    lmp = find_lmp()
    out["lammps"] = None
    if lmp:
        head = subprocess.run([lmp, "-h"], capture_output=True, text=True, check=False).stdout
        m = re.search(r"LAMMPS \(([^)]+)\)|Simulator - ([^\n]+)", head)
        out["lammps"] = (m.group(1) or m.group(2)).strip() if m else "?"
    out["mpirun"] = find_mpirun()
    from importlib import metadata

    for dist in ("lammps", "mpich", "box2d"):
        try:
            out[f"pip {dist}"] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[f"pip {dist}"] = None
    return out


def machine_info(command):
    return {"command": command, "loadavg_at_start": list(os.getloadavg()),
            "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "nproc": nproc(), "cpu": cpu_model(), "platform": platform.platform(),
            "versions": versions()}


# ---- peers ---------------------------------------------------------------------------------
def find_lmp():
    """Path of the LAMMPS executable `lmp`, or None."""
    return shutil.which("lmp")


def find_mpirun():
    return shutil.which("mpirun") or shutil.which("mpiexec")


def have_box2d():
    try:
        import Box2D  # noqa: F401
    except ImportError:
        return False
    return True


LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_loop_time(text):
    """(seconds, procs, steps, atoms) of the last "Loop time of ..." line LAMMPS printed."""
    hits = LOOP_RE.findall(text)
    if not hits:
        raise RuntimeError("LAMMPS printed no 'Loop time' line; see its log")
    s, p, n, a = hits[-1]
    return float(s), int(p), int(n), int(a)


def parse_thermo(text):
    """The thermo table of the last run: list of dicts (column name → float)."""
    lines = text.splitlines()
    rows, header = [], None
    for line in lines:
        parts = line.split()
        if parts and parts[0] == "Step":
            header, rows = parts, []
            continue
        if header is not None:
            if line.startswith("Loop time"):
                header = None
                continue
            try:
                vals = [float(x) for x in parts]
            except ValueError:
                continue
            if len(vals) == len(header):
                rows.append(dict(zip(header, vals)))
    return rows


class LammpsTimeout(RuntimeError):
    """A LAMMPS run took longer than its time limit and was stopped."""


def run_lammps(script, tag, ranks=1, omp_threads=0, timeout=300):
    """Run LAMMPS on ``script`` (text) in WORK; returns a dict with the loop time [s], procs,
    steps, atoms, the thermo rows and the log path. ``ranks`` > 1 uses mpirun; ``omp_threads``
    > 0 runs the OPENMP styles (-sf omp -pk omp N) with that many threads per rank. A run
    longer than ``timeout`` seconds is stopped (its process group, by id) and raises
    LammpsTimeout."""
    WORK.mkdir(parents=True, exist_ok=True)
    inp = WORK / f"in.{tag}"
    inp.write_text(script)
    log = WORK / f"log.{tag}"
    cmd = [find_lmp(), "-in", inp.name, "-log", log.name, "-screen", "none", "-nocite"]
    env = dict(os.environ, OMP_NUM_THREADS=str(max(1, omp_threads)))
    if omp_threads:
        cmd += ["-sf", "omp", "-pk", "omp", str(omp_threads)]
    if ranks > 1:
        cmd = [find_mpirun(), "-np", str(ranks)] + cmd
    shown = " ".join(Path(c).name if "/" in c else c for c in cmd)
    t0 = time.perf_counter()
    with foreign_load() as load:
        proc = subprocess.Popen(cmd, cwd=WORK, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the session this call started
            proc.communicate()
            raise LammpsTimeout(f"{shown}: stopped after {timeout} s") from None
    wall = time.perf_counter() - t0
    text = log.read_text() if log.exists() else ""
    if proc.returncode != 0 or "ERROR" in text:
        err = [ln for ln in (text + stdout + stderr).splitlines() if "ERROR" in ln]
        raise RuntimeError(f"LAMMPS failed ({shown}, exit code {proc.returncode}): "
                           f"{err[-1] if err else stderr[-400:]} — log {log}")
    seconds, procs, steps, atoms = parse_loop_time(text)
    return {"loop_seconds": seconds, "procs": procs, "steps": steps, "atoms": atoms,
            "particle_steps_per_second": steps * atoms / seconds, "process_wall": wall,
            "others_load": load["cores"],
            "thermo": parse_thermo(text), "log": str(log.relative_to(HERE)), "command": shown}


# ---- load of other processes -------------------------------------------------------------------
@contextmanager
def foreign_load():
    """Measure how many cores other processes kept busy during the block (spheropoly's
    CoreMonitor: busy time of this process's cores minus its own and its finished children's
    CPU time, over the wall time): the yielded dict gets "cores" at the end (None where
    /proc/stat is missing)."""
    out = {}
    monitor = CoreMonitor(window=0.0, children=True)
    try:
        yield out
    finally:
        out["cores"] = monitor.others() if monitor.available else None


# ---- spheropoly timing -----------------------------------------------------------------------
def timed_spheropoly(make, steps, threads=2, warm_steps=20):
    """Run ``steps`` steps of a fresh ``make()`` Simulation and time its kernel loop only.

    A first ``make()`` runs ``warm_steps`` steps untimed: numba compiles (or loads its cache)
    for exactly the types of the timed scene, so compilation never enters the figure.
    Returns (simulation, dict with particle_steps_per_second, kernel_seconds, steps, threads).
    """
    import numba

    numba.set_num_threads(threads)
    make().run(steps=warm_steps)
    sim = make()
    sim.ensure_built()
    k0, p0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
    with foreign_load() as load:
        sim.run(steps=steps)
    seconds = sim.timings["kernel_seconds"] - k0
    return sim, {"particle_steps_per_second": (sim.timings["particle_steps"] - p0) / seconds,
                 "others_load": load["cores"],
                 "kernel_seconds": seconds, "steps": steps, "dt": sim.dt,
                 "threads": numba.get_num_threads(),
                 # the count the thread tuner used at the end (spheropoly/thread_tuner.py)
                 "threads_used": sim.tuner.describe(),
                 "skin": sim.kernel_choice()["skin_rule"]}


# ---- threads and load ------------------------------------------------------------------------
@contextmanager
def busy_core():
    """Keep one core busy with a spinning child process while the block runs (killed after,
    by its pid)."""
    child = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)  # let it start spinning
        yield child.pid
    finally:
        child.kill()
        child.wait()


# ---- tables --------------------------------------------------------------------------------
def fmt(x, digits=3):
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


def markdown(info, rows, notes):
    """The results page: machine facts, the table, and the notes (physics checks)."""
    v = info["versions"]
    lines = [
        "# spheropoly against peer engines",
        "",
        f"- command: `{info['command']}`",
        f"- date: {info['date']}",
        f"- nproc: {info['nproc']}; CPU: {info['cpu']}",
        (f"- versions: spheropoly {v.get('spheropoly')}, numba {v.get('numba')}, "
        f"LAMMPS {v.get('lammps')}, Box2D {v.get('Box2D')}, Python {v.get('python')}"),
        "",
        ("Ratio = spheropoly speed / peer speed (> 1: spheropoly is faster); for the silo, speed "
        "= 1 / (wall seconds per clog). The peer's best configuration is the denominator of "
        "the scene's headline ratio (rows marked **best**)."),
        "",
        ("Others' load: cores kept busy by other processes during the measurement (from "
        "/proc/stat minus this benchmark's own CPU time); a figure well above 0 means the "
        "run shared the machine and its numbers are pessimistic."),
        "",
        ("| scene | engine | settings | particle-steps/s | wall s per clog | ratio | "
        "others' load (cores) | command |"),
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        eng = r["engine"] + (" **best**" if r.get("best") else "")
        lines.append(f"| {r['scene']} | {eng} | {r['settings']} | "
                     f"{fmt(r.get('particle_steps_per_second'))} | "
                     f"{fmt(r.get('wall_seconds_per_clog'))} | {fmt(r.get('ratio'))} | "
                     f"{fmt(r.get('others_load'), 2)} | "
                     f"{'`' + r['command'] + '`' if r.get('command') else '–'} |")
    if notes:
        lines += ["", "## Physics checks", ""]
        lines += [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def write_results(info, rows, notes, extra):
    (HERE / "results.md").write_text(markdown(info, rows, notes))
    blob = {"machine": info, "rows": rows, "notes": notes, "details": extra}
    (HERE / "results.json").write_text(json.dumps(blob, indent=2, default=_json_default) + "\n")


def _json_default(x):
    try:
        import numpy as np

        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:
        pass
    return str(x)
