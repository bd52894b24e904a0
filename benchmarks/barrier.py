"""What a step's parallel regions cost, against one region whose threads meet at barriers.

    python benchmarks/barrier.py [--steps 20000] [--grains 1024] [--out benchmarks/barrier]

A step of ``kernels.integrate.advance`` has two parallel regions (the pair loop, the
per-grain pass): at each, numba's OpenMP layer wakes the worker threads and joins them
again. LAMMPS's ranks instead run side by side for the whole run and meet only where they
exchange data. This script times, on this host, per step and with all numba threads:

* ``two regions``: two ``prange`` loops over the grains per step (a light body: each
  element incremented, then decremented) — the fork/join cost of today's step;
* ``one region, two barriers``: one ``prange`` over the threads for all the steps, each
  thread doing its share of the same two loops and meeting the others at a spin barrier
  (an atomic counter and a generation flag) after each — the cost a step would pay with
  persistent workers;
* ``serial``: the same work on one thread, no region at all.

The barrier here is a benchmark's, not the kernel's: it assumes one ``prange`` iteration per
thread, all running at once (numba's static schedule with as many iterations as threads).
Compile time never enters a figure: each kernel runs once before it is timed.
"""

import argparse
import json
import time
from pathlib import Path

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic


@intrinsic
def _fetch_add(typingctx, array, index, value):
    """``array[index] += value`` as one atomic step (sequentially consistent); returns the
    value before."""
    if not (isinstance(array, types.Array) and array.dtype == types.int64):
        return None
    sig = types.int64(array, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        ary_type = signature.args[0]
        ary = context.make_array(ary_type)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, ary_type, ary, [args[1]])
        return builder.atomic_rmw("add", ptr, args[2], "seq_cst")

    return sig, codegen


@numba.njit
def _barrier(sync, workers):
    """Spin until all ``workers`` arrive. ``sync[0]``: arrivals, ``sync[8]``: generation
    (64 bytes apart)."""
    gen = _fetch_add(sync, 8, 0)
    if _fetch_add(sync, 0, 1) == workers - 1:
        sync[0] = 0
        _fetch_add(sync, 8, 1)  # the last to arrive lets the others go
    else:
        while _fetch_add(sync, 8, 0) == gen:
            pass


@numba.njit(parallel=True, cache=True)
def two_regions(a, steps):
    for _ in range(steps):
        for i in numba.prange(a.shape[0]):
            a[i] += 1.0
        for i in numba.prange(a.shape[0]):
            a[i] -= 1.0
    return a[0]


@numba.njit(parallel=True)
def one_region(a, steps, sync, workers):
    n = a.shape[0]
    share = -(-n // workers)
    for w in numba.prange(workers):
        lo = w * share
        hi = min(n, lo + share)
        for _ in range(steps):
            for i in range(lo, hi):
                a[i] += 1.0
            _barrier(sync, workers)
            for i in range(lo, hi):
                a[i] -= 1.0
            _barrier(sync, workers)
    return a[0]


@numba.njit(cache=True)
def serial(a, steps):
    for _ in range(steps):
        for i in range(a.shape[0]):
            a[i] += 1.0
        for i in range(a.shape[0]):
            a[i] -= 1.0
    return a[0]


def _per_step(call, steps, repeats):
    call(10)  # compiled (or loaded) before the timing
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        call(steps)
        times.append((time.perf_counter() - t) / steps)
    return float(np.median(times)) * 1e6, float(min(times)) * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--grains", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).with_name("barrier")))
    args = ap.parse_args(argv)
    workers = numba.get_num_threads()
    a = np.zeros(args.grains)
    sync = np.zeros(16, dtype=np.int64)
    rows = {
        "two regions": _per_step(lambda s: two_regions(a, s), args.steps, args.repeats),
        "one region, two barriers": _per_step(lambda s: one_region(a, s, sync, workers),
                                              args.steps, args.repeats),
        "serial": _per_step(lambda s: serial(a, s), args.steps, args.repeats),
    }
    assert np.all(a == 0.0)
    out = Path(args.out)
    result = {"command": "python benchmarks/barrier.py " + " ".join(argv or []),
              "date": time.strftime("%Y-%m-%d %H:%M"), "threads": workers,
              "grains": args.grains, "steps": args.steps,
              "us_per_step": {k: {"median": m, "best": b} for k, (m, b) in rows.items()}}
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    lines = ["# Parallel regions against barriers", "",
             f"Written by `{result['command']}` ({result['date']}): {workers} threads, "
             f"{args.grains} elements, µs per step (median and best of {args.repeats} runs "
             f"of {args.steps} steps).", "", "| per step | median µs | best µs |",
             "|---|---|---|"]
    lines += [f"| {k} | {m:.2f} | {b:.2f} |" for k, (m, b) in rows.items()]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
