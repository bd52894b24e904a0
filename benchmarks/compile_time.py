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


def _probe(cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True)
    if out.returncode != 0:
        sys.exit(f"compile_time: the probe failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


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


if __name__ == "__main__":
    main()
