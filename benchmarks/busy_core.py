"""How much slower a run gets when another process keeps one core busy.

    python benchmarks/busy_core.py [--out benchmarks/busy_core]

Two jobs, each timed on the quiet machine and with a busy loop (``while True: pass`` in
another process) started before and killed after, with the thread rule ``auto`` (the thread
tuner, spheropoly/thread_tuner.py) and with the count fixed at all cores (what numba does on
its own):

* ``disks``: the settling benchmark (spheropoly.bench.settle_scene), 2000 disks, 1.5 time
  units after a warm-up;
* ``cow silo``: filling a silo 12 d wide with 200 cows (the job of the main comparison).

Reported: particle-steps/s of the kernel loop, and the slowdown busy/quiet per rule. The
project's target is a slowdown of at most 2.5 with ``auto``. The quiet runs need a machine
that is otherwise idle; ``others`` is the load the other processes put on the cores during
each run (from /proc/stat minus this process's CPU time) so a reader can check.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numba

from spheropoly.bench import settle_scene
from spheropoly.io.scene_file import resolve_scene
from spheropoly.studies.scene_run import build_silo
from spheropoly.thread_tuner import CoreMonitor, ThreadTuner


def _disks(threads):
    sim = settle_scene("disk", n=2000, threads=threads)
    sim.run(steps=200)  # lists built, first tuning done
    return sim, lambda: sim.run(until=sim.time + 1.5)


def _cow_silo(threads):
    scene = resolve_scene({"silo": {"width": 12.0, "height": 30.0, "outlet": 3.0},
                           "grains": {"count": 200, "dispersion": 0.1, "shape": "cow"},
                           "model": {"kn": 5e5, "restitution": 0.3, "mu": 0.5}})
    silo = build_silo(scene)
    silo.sim.tuner = ThreadTuner(threads)
    return silo.sim, silo.fill


JOBS = {"disks": _disks, "cow silo": _cow_silo}


def measure(job, threads, busy):
    """particle-steps/s of one job under one rule, and the others' load [cores]."""
    sim, work = JOBS[job](threads)
    loop = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        time.sleep(0.5)
        monitor = CoreMonitor(window=0.0)
        k0, p0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
        work()
        others = monitor.others()
    finally:
        if loop is not None:
            loop.kill()
            loop.wait()
    rate = (sim.timings["particle_steps"] - p0) / (sim.timings["kernel_seconds"] - k0)
    return {"job": job, "threads": str(threads), "busy": busy, "rate": rate,
            "others": others, "chosen": sim.tuner.describe()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/busy_core")
    args = parser.parse_args(argv)
    warm = settle_scene("cow", n=100)
    warm.run(steps=20)  # compile (or load) the kernels before anything is timed
    cores = numba.config.NUMBA_NUM_THREADS
    rows = []
    for job in JOBS:
        for threads in ("auto", cores):
            quiet = measure(job, threads, False)
            busy = measure(job, threads, True)
            rows.append({"job": job, "threads": str(threads), "quiet": quiet["rate"],
                         "busy": busy["rate"], "slowdown": quiet["rate"] / busy["rate"],
                         "others_quiet": quiet["others"], "others_busy": busy["others"],
                         "chosen_busy": busy["chosen"]})
            r = rows[-1]
            print(f"{job:9s} threads={r['threads']:4s} quiet {r['quiet']:.3g} busy "
                  f"{r['busy']:.3g} particle-steps/s: slowdown {r['slowdown']:.2f} "
                  f"(others {r['others_quiet']:.2f} / {r['others_busy']:.2f} cores)", flush=True)
    lines = [("| job | threads | quiet particle-steps/s | one core busy | slowdown | "
             "others' load quiet / busy [cores] |"), "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['job']} | {r['threads']} | {r['quiet']:.3g} | {r['busy']:.3g} | "
                     f"{r['slowdown']:.2f} | {r['others_quiet']:.2f} / {r['others_busy']:.2f} |")
    out = Path(args.out)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "command": "python benchmarks/busy_core.py",
         "notes": [("slowdown = quiet rate / rate with a busy loop on one core; target ≤ 2.5 with "
                   "threads = auto (spheropoly/thread_tuner.py); 'others' is the load other "
                   "processes put on the cores [cores]")],
         "rows": rows}, indent=2))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
