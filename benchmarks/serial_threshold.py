"""From how many grains do two threads beat the serial kernels? (SERIAL_BELOW)

    python benchmarks/serial_threshold.py [--sizes 250 500 1000 2000 4000] [--shape disk]
                                          [--steps 3000] [--rounds 5]
                                          [--out benchmarks/serial_threshold]

For each size, the benchmark scene (spheropoly.bench.settle_scene) is dropped and settled to
t = 6, then stepped by three kernels in alternated rounds (the order turned each round, so a
slow spell of the host falls on all three): the serial twins (kernels/serial.py), the parallel
kernels on one thread and on two. Each figure is the median over the rounds of ns per
particle-step (kernel time only; every kernel runs once before it is timed, so compiling never
enters a figure). spheropoly.simulation.reading.SERIAL_BELOW, the size below which a tuned
simulation takes the serial twins, should sit where two threads start to win.

Writes OUT.json and OUT.md.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numba
import numpy as np

from spheropoly.bench import settle_scene
from spheropoly.simulation.reading import SERIAL_BELOW
from spheropoly.thread_tuner import ThreadTuner

KERNELS = (("serial twins", 1, True), ("parallel, 1 thread", 1, False),
           ("parallel, 2 threads", 2, False))


def _time(sim, threads, serial, steps):
    sim.serial_twins = serial
    sim.tuner = ThreadTuner(threads)  # this count for every call
    numba.set_num_threads(threads)
    assert sim.serial_kernels() is serial, (threads, serial)
    k0, s0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
    sim.run(steps=steps)
    return (sim.timings["kernel_seconds"] - k0) / (sim.timings["particle_steps"] - s0) * 1e9


def measure(shape, n, steps, rounds):
    sim = settle_scene(shape, n=n, threads=1)
    sim.run(until=6.0)
    for _, threads, serial in KERNELS:  # each kernel once before any timing
        _time(sim, threads, serial, 50)
    times = {name: [] for name, _, _ in KERNELS}
    for r in range(rounds):
        order = KERNELS if r % 2 == 0 else KERNELS[::-1]
        for name, threads, serial in order:
            times[name].append(_time(sim, threads, serial, steps))
    return {"shape": shape, "grains": n, "contacts_per_grain": sim.contact_count() / n,
            **{name: float(np.median(v)) for name, v in times.items()},
            "ranges": {name: [float(min(v)), float(max(v))] for name, v in times.items()}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000, 4000])
    parser.add_argument("--shape", default="disk")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--out", default=str(Path(__file__).with_name("serial_threshold")))
    args = parser.parse_args(argv)
    rows = []
    for n in args.sizes:
        rows.append(measure(args.shape, n, args.steps, args.rounds))
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "ranges"}), flush=True)
    command = "python benchmarks/serial_threshold.py " + " ".join(argv or [])
    out = Path(args.out)
    out.with_suffix(".json").write_text(json.dumps(
        {"command": command.strip(), "date": time.strftime("%Y-%m-%d %H:%M"),
         "machine": {"cpu": platform.processor() or platform.machine(),
                     "cores": numba.config.NUMBA_NUM_THREADS, "numba": numba.__version__},
         "serial_below": SERIAL_BELOW, "rows": rows}, indent=1))
    lines = ["# Serial twins against the parallel kernels", "",
             f"Written by `{command.strip()}` ({time.strftime('%Y-%m-%d')}); ns per "
             f"particle-step of a settled {args.shape} pile, median of {args.rounds} alternated "
             f"rounds of {args.steps} steps. SERIAL_BELOW = {SERIAL_BELOW} grains.", "",
             "| grains | contacts/grain | " + " | ".join(n for n, _, _ in KERNELS)
             + " | 2 threads / serial |", "|---|---|" + "---|" * (len(KERNELS) + 1)]
    for r in rows:
        lines.append(f"| {r['grains']} | {r['contacts_per_grain']:.2f} | "
                     + " | ".join(f"{r[n]:.1f}" for n, _, _ in KERNELS)
                     + f" | {r['parallel, 2 threads'] / r['serial twins']:.2f} |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
