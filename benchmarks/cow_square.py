"""Cow against rounded square, step cost at equal N and Δt, on a lattice and a dropped pile.

    python benchmarks/cow_square.py [--pile lattice|dropped] [--grains 1000] [--rounds 20]
                                    [--own-dt] [--out FILE.json]

Two piles, as the target names them, of the cow (56 vertices, r = 0.05) and the square rounded
by 0.1 (spheropoly.bench_report.scaling.cow_and_square): ``lattice``, the pile of the
speed-against-error report's scaling section (a dense pile on the lattice of the shapes'
bounding boxes, k_n = 1e5, relaxed to KE < 1e-3 m g d per grain or 2 time units), and
``dropped``, the benchmark scene of ``spheropoly bench`` (grains dropped from a loose lattice
into a box 38 d wide, k_n = 1e6) settled to t = 6. The cow's pile and the square's are
built and relaxed first; then the two are timed in alternating blocks of ``--steps`` steps
(the order swapped every round), so that the host's drift between sittings and within one
falls on both members of every round. Each round gives a ratio of ns per
particle-step; printed: each shape's median and the median and range of the ratios (the
kernel issue's target: ≤ 2). Both run at the cow's Δt (its auto step, the smaller), unless
``--own-dt`` gives each its own. ``benchmarks/step_split.py`` takes the step of the dropped
pile apart.
"""

import argparse
import json
import time

import numpy as np

from spheropoly.bench import settle_scene
from spheropoly.bench_report.common import _mark, _rate
from spheropoly.bench_report.scaling import cow_and_square, relaxed_pile


def relaxed(pile, shape, n, angle, dt):
    """The lattice pile of ``shape`` relaxed as the report relaxes it (up to 2 time units), or
    the dropped pile settled to t = 6."""
    if pile == "dropped":
        sim = settle_scene(shape, n=n, dt=dt)
        sim.run(until=6.0)
        return sim
    return relaxed_pile(shape, n, 2.0, angle=angle, dt=dt)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pile", choices=("lattice", "dropped"), default="lattice")
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--steps", type=int, default=300, help="steps per timed block")
    ap.add_argument("--own-dt", action="store_true",
                    help="each shape at its own auto Δt (the report's way) instead of the cow's")
    ap.add_argument("--out", default=None, help="write the figures to this JSON file")
    args = ap.parse_args(argv)
    shapes = {name: (shape, angle) for name, shape, angle in cow_and_square()}
    sims = {"cow": relaxed(args.pile, shapes["cow"][0], args.grains, shapes["cow"][1], "auto")}
    dt = "auto" if args.own_dt else sims["cow"].dt
    sims["square"] = relaxed(args.pile, shapes["square"][0], args.grains, shapes["square"][1],
                             dt)
    for sim in sims.values():
        sim.run(steps=args.steps)  # every kernel compiled and warm before the clock
    ns = {"cow": [], "square": []}
    for k in range(args.rounds):
        for name in (("cow", "square") if k % 2 == 0 else ("square", "cow")):
            mark = _mark(sims[name])
            sims[name].run(steps=args.steps)
            ns[name].append(1e9 * _rate(sims[name], mark))
    ratios = np.array(ns["cow"]) / np.array(ns["square"])
    result = {
        "pile": args.pile, "grains": args.grains, "rounds": args.rounds,
        "steps_per_block": args.steps,
        "dt": {name: sim.dt for name, sim in sims.items()},
        "threads": {name: sim.tuner.current for name, sim in sims.items()},
        "contacts_per_grain": {name: 2.0 * sim.contact_count() / args.grains
                               for name, sim in sims.items()},
        "ns_per_particle_step": {name: float(np.median(v)) for name, v in ns.items()},
        "ns_range": {name: [float(min(v)), float(max(v))] for name, v in ns.items()},
        "ratio_median": float(np.median(ratios)),
        "ratio_range": [float(ratios.min()), float(ratios.max())],
        "ratios": ratios.tolist()}
    for name in ("square", "cow"):
        lo, hi = result["ns_range"][name]
        print(f"{name}: {result['ns_per_particle_step'][name]:.1f} ns/particle-step "
              f"({lo:.1f}–{hi:.1f}), {result['contacts_per_grain'][name]:.2f} contacts/grain, "
              f"{result['threads'][name]} threads, Δt = {result['dt'][name]:.3g}")
    print(f"cow / square = {result['ratio_median']:.2f} (median of {args.rounds} alternated "
          f"rounds; {result['ratio_range'][0]:.2f}–{result['ratio_range'][1]:.2f})")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"command": "python benchmarks/cow_square.py " + " ".join(argv or []),
                       "date": time.strftime("%Y-%m-%d %H:%M"), **result}, f, indent=1)


if __name__ == "__main__":
    main()
