"""Cow against rounded square, step cost at equal N, on the report's lattice pile.

    python benchmarks/cow_square.py [--grains 1000] [--pairs 2] [--out FILE.json]

The pile of the speed-against-error report's scaling section (spheropoly.bench_report.scaling:
a dense pile on the lattice of the shapes' bounding boxes, k_n = 1e5, relaxed to KE < 1e-3 m g d
per grain or 2 time units, then timed in blocks of 300 steps), for the cow (56 vertices,
r = 0.05) and the square rounded by 0.1, alternated ``--pairs`` times so a slow spell of the
host falls on both. Prints ns per particle-step of each and their ratio (the kernel issue's
target: ≤ 2); ``benchmarks/step_split.py`` gives the same ratio on a dropped-and-settled
pile, with the step taken apart.
"""

import argparse
import json
import time
from types import SimpleNamespace

from spheropoly.bench_report.scaling import cow_and_square, time_pile


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--out", default=None, help="write the figures to this JSON file")
    args = ap.parse_args(argv)
    sizes = SimpleNamespace(relax_time=2.0, timed_steps=300, repeats=5)
    rows = []
    for _ in range(args.pairs):
        pair = {}
        for name, shape, angle in cow_and_square():
            r = time_pile(shape, args.grains, sizes, angle=angle)
            pair[name] = r
            print(f"{name}: {r['ns_per_particle_step']:.1f} ns/particle-step "
                  f"({r['ns_min']:.1f}–{r['ns_max']:.1f}), {r['contacts_per_grain']:.2f} "
                  f"contacts/grain, {r['threads']} threads, Δt = {r['dt']:.3g}", flush=True)
        pair["ratio"] = pair["cow"]["ns_per_particle_step"] / pair["square"]["ns_per_particle_step"]
        print(f"cow / square = {pair['ratio']:.2f}", flush=True)
        rows.append(pair)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"command": "python benchmarks/cow_square.py " + " ".join(argv or []),
                       "date": time.strftime("%Y-%m-%d %H:%M"), "pairs": rows}, f, indent=1,
                      default=float)


if __name__ == "__main__":
    main()
