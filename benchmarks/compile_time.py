"""Cold first call: how long a new user waits for numba before the first step.

    python benchmarks/compile_time.py [--repeat 1] [--table benchmarks/compile_time.md]

Each measurement runs in a fresh Python process with an empty ``NUMBA_CACHE_DIR`` (a new
temporary folder), builds a small silo of disks and cows (40 grains, the main job's contact
model), fills it and runs 200 steps, and reports, in seconds of wall time:

* ``import``: ``import spheropoly``;
* ``cold``: the first fill-and-step call from the empty cache (compiling included);
* ``warm``: the same call in a second fresh process that reuses the cache just written;
* ``second``: the same call again in the second process (no compiling, no cache loading).

So ``cold − warm`` is the compiling, ``warm − second`` the cache loading. The table goes to
``benchmarks/compile_time.md`` and ``benchmarks/compile_time.json``.

``--breakdown FILE.md`` also runs the cold call once more with a listener on numba's compile
events (``numba.core.event``: "numba:compile" per function, "numba:run_pass" per compiler
pass) and writes where the seconds went: per compiled function, its own time (callees
compiled from inside it subtracted) and its largest passes (``native_lowering`` is numba's
lowering to LLVM IR plus LLVM's optimisation and machine code). A JSON twin goes beside it.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import spheropoly as sp
from spheropoly.scenes.silo import GrainMix, Silo, SiloGeometry
t_import = time.perf_counter() - t0


def once(seed):
    geometry = SiloGeometry(width=8.0, height=14.0, outlet=3.0)
    grains = GrainMix(shapes=[(sp.shapes.disk(0.5), 0.5), (sp.shapes.load("cow"), 0.5)],
                      count=40, dispersion=0.1)
    silo = Silo(geometry, grains, Silo.default_model(), seed=seed)
    silo.fill(max_time=20.0, max_settle=0.2)
    silo.sim.advance(200)


t1 = time.perf_counter()
once(1)
t_first = time.perf_counter() - t1
t2 = time.perf_counter()
once(2)
t_second = time.perf_counter() - t2
print(json.dumps({"import": t_import, "first": t_first, "second": t_second}))
"""


# prepended to PROBE for --breakdown: each compile event's own seconds, per (function, pass)
LISTENER = r"""
import atexit, json, time
from numba.core import event


class _Own(event.Listener):
    # a stack of open events; an event's own time is its duration minus its children's
    def __init__(self):
        self.stack, self.own = [], {}

    def on_start(self, ev):
        if ev.kind == "numba:compile":
            name, step = ev.data["dispatcher"].py_func.__qualname__, "(outside passes)"
        else:
            # a pass is named "native_lowering [advance_serial]": the function is the key
            name, step = (self.stack[-1][0] if self.stack else "?"), ev.data["name"].split(" [")[0]
        self.stack.append([name, step, time.perf_counter(), 0.0])

    def on_end(self, ev):
        name, step, start, children = self.stack.pop()
        took = time.perf_counter() - start
        key = name + "\t" + step
        self.own[key] = self.own.get(key, 0.0) + took - children
        if self.stack:
            self.stack[-1][3] += took


_own = _Own()
event.register("numba:compile", _own)
event.register("numba:run_pass", _own)
atexit.register(lambda: print("BREAKDOWN " + json.dumps(_own.own)))
"""


def _probe(cache, listen=False):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    code = (LISTENER + PROBE) if listen else PROBE
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True)
    if out.returncode != 0:
        sys.exit(f"compile_time: the probe failed:\n{out.stderr[-3000:]}")
    lines = out.stdout.strip().splitlines()
    result = json.loads([x for x in lines if x.startswith("{")][-1])
    if listen:
        own = json.loads([x for x in lines if x.startswith("BREAKDOWN ")][-1][len("BREAKDOWN "):])
        result["own"] = own
    return result


def breakdown(path):
    """The cold call once more, with the compile listener; writes ``path`` (markdown) and its
    JSON twin: per function its own seconds and its three largest passes."""
    with tempfile.TemporaryDirectory(prefix="spheropoly-cold-cache-") as cache:
        run = _probe(cache, listen=True)
    per = {}
    for key, sec in run["own"].items():
        name, step = key.split("\t")
        per.setdefault(name, {})[step] = sec
    order = sorted(per, key=lambda n: -sum(per[n].values()))
    total = sum(sum(v.values()) for v in per.values())
    lines = ["# Where a cold first call compiles", "",
             f"Written by `python benchmarks/compile_time.py --breakdown {path}`: the probe of "
             "compile_time.py (40-grain disk–cow silo) from an empty cache, with a listener on "
             "numba's compile events. Own seconds per compiled function (its callees' compiles "
             "subtracted); `native_lowering` = numba's lowering to LLVM IR, LLVM's "
             "optimisation and machine code.", "",
             f"First call {run['first']:.1f} s, of which compiling {total:.1f} s.", "",
             "| function | own s | share | largest passes (s) |", "|---|---|---|---|"]
    for name in order:
        steps = per[name]
        own = sum(steps.values())
        if own < 0.005 * total:  # the many tiny overloads (min, max, int …)
            continue
        top = sorted(steps.items(), key=lambda kv: -kv[1])[:3]
        lines.append(f"| `{name}` | {own:.2f} | {own / total:.0%} | "
                     + ", ".join(f"{k} {v:.2f}" for k, v in top) + " |")
    Path(path).write_text("\n".join(lines) + "\n")
    Path(path).with_suffix(".json").write_text(json.dumps(
        {"first": run["first"], "compile_total": total, "own": per}, indent=1) + "\n")
    print(f"wrote {path}: first call {run['first']:.1f} s, compiling {total:.1f} s")


def measure():
    with tempfile.TemporaryDirectory(prefix="spheropoly-cold-cache-") as cache:
        t = time.perf_counter()
        cold = _probe(cache)
        cold_total = time.perf_counter() - t
        warm = _probe(cache)
    return {"import": cold["import"], "cold": cold["first"], "warm": warm["first"],
            "second": warm["second"], "cold_process": cold_total}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1)
    here = Path(__file__).parent
    parser.add_argument("--table", default=str(here / "compile_time.md"))
    parser.add_argument("--breakdown", metavar="FILE.md",
                        help="also write where the cold call's compile seconds go")
    args = parser.parse_args(argv)
    rows = []
    for k in range(args.repeat):
        row = measure()
        rows.append(row)
        print(f"run {k + 1}: import {row['import']:.1f} s, cold first call {row['cold']:.1f} s, "
              f"warm (cache) {row['warm']:.1f} s, again {row['second']:.2f} s", flush=True)
    lines = ["# Cold first call (empty NUMBA_CACHE_DIR)", "",
             "Written by `python benchmarks/compile_time.py`: a 40-grain silo of disks and cows "
             "filled and stepped 200 times, in a fresh process. Seconds of wall time.", "",
             "| run | import | cold first call | warm first call (cache) | second call |",
             "|---|---|---|---|---|"]
    for k, r in enumerate(rows, 1):
        lines.append(f"| {k} | {r['import']:.1f} | {r['cold']:.1f} | {r['warm']:.1f} | "
                     f"{r['second']:.2f} |")
    Path(args.table).write_text("\n".join(lines) + "\n")
    Path(args.table).with_suffix(".json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {args.table}")
    if args.breakdown:
        breakdown(args.breakdown)


if __name__ == "__main__":
    main()
