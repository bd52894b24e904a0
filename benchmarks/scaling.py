"""How the cost grows with the number of grains and with vertices per grain.

    python benchmarks/scaling.py [--duration 1.0]      (writes benchmarks/scaling.md)

Same settling scene as benchmarks/run.py (spheropoly/bench.py). Rows: disks at N = 500…4000
(cost per particle-step should stay flat: linear in N), and 1000 rounded regular polygons
with 4…48 vertices (cost per particle-step should grow about linearly, not quadratically,
with vertices per grain). Compilation is excluded by a warm-up.
"""

import argparse
import math
import time
from pathlib import Path

from spheropoly.bench import settle_scene
from spheropoly.shapes import regular_polygon


def measure(sim, duration):
    sim.ensure_built()
    steps = int(math.ceil(duration / sim.dt))
    start = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - start
    return sim.n_grains * steps / wall, steps


def polygon_scene(n_vertices, n=1000):
    return settle_scene(regular_polygon(n_vertices, 1.0, 0.08), n=n)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=1.0)
    args = parser.parse_args()
    settle_scene("disk", n=100).run(steps=10)  # warm-up: compile or load the kernels
    polygon_scene(6, n=100).run(steps=10)
    rows = ["| scene | grains | vertices | steps | particle-steps/s | ns per particle-step |",
            "|---|---|---|---|---|---|"]
    for n in (500, 1000, 2000, 4000):
        rate, steps = measure(settle_scene("disk", n=n), args.duration)
        rows.append(f"| disks | {n} | 1 | {steps} | {rate:.3g} | {1e9 / rate:.0f} |")
        print(rows[-1], flush=True)
    for nv in (4, 8, 16, 32, 48):
        rate, steps = measure(polygon_scene(nv), args.duration)
        rows.append(f"| rounded {nv}-gons | 1000 | {nv} | {steps} | {rate:.3g} | "
                    f"{1e9 / rate:.0f} |")
        print(rows[-1], flush=True)
    out = Path(__file__).with_name("scaling.md")
    out.write_text("\n".join(rows) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
