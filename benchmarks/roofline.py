"""Where the time of a disk step goes, against what the machine can do (a roofline estimate).

    python benchmarks/roofline.py [--grains 2000] [--out benchmarks/roofline]

1. The machine: memory bandwidth (a parallel triad on arrays far larger than the caches, and
   on arrays that fit the L2 cache) [GB/s] and arithmetic throughput (independent fused
   multiply-adds) [GFlop/s], on all cores, measured with numba like the kernel itself.
2. The kernel: ns per particle-step of settled disks and of the same disks in free fall (no
   contacts), with one and two threads, and the time of a step of 64 disks (what a step costs
   whatever its size: calls, parallel regions, list checks). The difference, per contact, is the cost of a contact;
   the free fall is the cost of a grain (integration, list checks, the parallel regions).
3. The bound: bytes and flops each part must move and do — counted from the arrays the disk
   path reads and writes (docs/benchmarks.md has the count) — over the machine's bandwidth and
   throughput. The ratio measured / bound says how far the kernel is from the roofline and
   which roof is nearer.

Compile time never enters a figure: each kernel is run once before it is timed.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numba
import numpy as np

from spheropoly.bench import settle_scene

# Bytes and flops of the disk path, counted from spheropoly/kernels (integrate.advance,
# contact.pair_forces for the disk–disk fast path, laws.spring_dashpot + Cundall–Strack):
# per grain and step: the pre-force pass reads and writes position, velocity, spin, angle,
# its frame (cos, sin, θ) and displacement, and reads acceleration, inverse mass and inertia,
# active flag, skin (≈ 21 doubles read, 11 written); the post-force pass reads the grain's
# pair-list span and, per listed pair, one 8-double row of pair results, and writes velocity,
# acceleration, spin (≈ 8 doubles + 2 ints read, 6 written, plus 9 values per pair).
GRAIN_BYTES = 8 * (21 + 11 + 8 + 6) + 8 * 2
GRAIN_FLOPS = 40  # two half kicks, drift, frame update (Taylor), displacement check
# per pair and step: indices, kind, feature span, gap and spring (2) of the pair; position,
# velocity, spin, inverse mass, radius, displacement of both grains; writes 8 results and the
# spring (≈ 26 doubles + 5 ints read, 10 doubles written)
PAIR_BYTES = 8 * (26 + 10) + 4 * 5
PAIR_FLOPS = 75  # distance (sqrt), normal, relative velocity, law, spring update, Coulomb cap


@numba.njit(parallel=True, cache=True)
def _triad(a, b, c, s, reps):
    for _ in range(reps):
        for i in numba.prange(a.size):
            a[i] = b[i] + s * c[i]
    return a[0]


@numba.njit(parallel=True, cache=True, fastmath=True)
def _fma(n, reps):
    out = np.zeros(numba.get_num_threads() * 8)
    for t in numba.prange(numba.get_num_threads()):
        x0 = x1 = x2 = x3 = x4 = x5 = x6 = x7 = 1.0 + t
        for _ in range(reps):
            for _ in range(n):
                x0 = x0 * 0.999999 + 1e-7
                x1 = x1 * 0.999998 + 1e-7
                x2 = x2 * 0.999997 + 1e-7
                x3 = x3 * 0.999996 + 1e-7
                x4 = x4 * 0.999995 + 1e-7
                x5 = x5 * 0.999994 + 1e-7
                x6 = x6 * 0.999993 + 1e-7
                x7 = x7 * 0.999992 + 1e-7
        out[8 * t] = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7
    return out.sum()


def machine():
    """Bandwidth [GB/s] (DRAM-sized and L2-sized triads) and FMA throughput [GFlop/s]."""
    result = {}
    for name, n, reps in (("memory_GBps", 20_000_000, 5), ("l2_GBps", 40_000, 5000)):
        a, b, c = np.zeros(n), np.ones(n), np.ones(n)
        _triad(a, b, c, 0.5, 1)
        t = time.perf_counter()
        _triad(a, b, c, 0.5, reps)
        # one parallel region per repeat: its fork and join are in the L2 figure (a lower bound)
        result[name] = 3 * 8 * n * reps / (time.perf_counter() - t) / 1e9
    _fma(10, 1)
    n, reps = 1_000_000, 50
    t = time.perf_counter()
    _fma(n, reps)
    # 8 chains × 2 flops per iteration per thread; a loop-carried chain is latency-bound, so
    # this is a lower bound on the peak (vector units would give several times more)
    result["fma_GFlops"] = numba.get_num_threads() * 8 * 2 * n * reps / (
        time.perf_counter() - t) / 1e9
    return result


def disk_costs(grains, threads, steps=4000):
    """ns per particle-step of free-falling and of settled disks, contacts per grain."""
    numba.set_num_threads(threads)
    warm = settle_scene("disk", n=200, threads=threads)
    warm.run(steps=20)
    sim = settle_scene("disk", n=grains, threads=threads)
    sim.ensure_built()
    k0, p0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
    sim.run(steps=steps)  # the loose lattice: no contacts yet
    falling = (sim.timings["kernel_seconds"] - k0) / (sim.timings["particle_steps"] - p0)
    sim.run(until=6.0)  # fall and settle
    k0, p0 = sim.timings["kernel_seconds"], sim.timings["particle_steps"]
    sim.run(steps=steps)
    settled = (sim.timings["kernel_seconds"] - k0) / (sim.timings["particle_steps"] - p0)
    tiny = settle_scene("disk", n=64, threads=threads)  # the fixed cost of a step: parallel
    tiny.run(steps=200)                                 # regions, calls, list checks
    k0, s0 = tiny.timings["kernel_seconds"], tiny.timings["steps"]
    tiny.run(steps=steps)
    fixed = (tiny.timings["kernel_seconds"] - k0) / (tiny.timings["steps"] - s0)
    return {"threads": threads, "falling_ns": falling * 1e9, "settled_ns": settled * 1e9,
            "contacts_per_grain": 2.0 * sim.contact_count() / grains, "step_us": fixed * 1e6}


def bound_ns(part_bytes, part_flops, roof, threads):
    """The roofline time [ns] of a part of the step: the slower of moving its bytes at the
    L2 bandwidth and doing its flops at the FMA throughput (both scaled to ``threads``)."""
    share = threads / numba.config.NUMBA_NUM_THREADS
    return max(part_bytes / (roof["l2_GBps"] * share), part_flops / (roof["fma_GFlops"] * share))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grains", type=int, default=2000)
    parser.add_argument("--out", default="benchmarks/roofline",
                        help="writes OUT.md (the table) and OUT.json (for the report)")
    args = parser.parse_args(argv)
    roof = machine()
    machine_line = (f"Machine: {platform.processor() or platform.machine()}, "
                    f"{numba.config.NUMBA_NUM_THREADS} cores; triad {roof['memory_GBps']:.1f} "
                    f"GB/s (memory), {roof['l2_GBps']:.1f} GB/s (L2-sized), FMA chains "
                    f"{roof['fma_GFlops']:.1f} GFlop/s.")
    rows = []
    lines = [machine_line, "",
             ("| threads | µs per step of 64 disks | falling ns/particle-step | settled "
             "ns/particle-step | contacts/grain | ns per contact | grain bound ns | contact bound "
             "ns | measured / bound |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        c = disk_costs(args.grains, threads)
        pairs = c["contacts_per_grain"] / 2  # each contact is shared by two grains
        per_contact = (c["settled_ns"] - c["falling_ns"]) / max(pairs, 1e-9)
        grain_bound = bound_ns(GRAIN_BYTES, GRAIN_FLOPS, roof, threads)
        pair_bound = bound_ns(PAIR_BYTES + 9 * 8 * 2, PAIR_FLOPS, roof, threads)
        total_bound = grain_bound + pairs * pair_bound
        lines.append(f"| {threads} | {c['step_us']:.1f} | {c['falling_ns']:.1f} | {c['settled_ns']:.1f} | "
                     f"{c['contacts_per_grain']:.2f} | {per_contact:.1f} | {grain_bound:.2f} | "
                     f"{pair_bound:.2f} | {c['settled_ns'] / total_bound:.0f}× |")
        rows.append({"threads": threads, "µs per step of 64 disks": c["step_us"],
                     "falling ns/particle-step": c["falling_ns"],
                     "settled ns/particle-step": c["settled_ns"],
                     "contacts/grain": c["contacts_per_grain"], "ns per contact": per_contact,
                     "grain bound ns": grain_bound, "contact bound ns": pair_bound,
                     "measured / bound": c["settled_ns"] / total_bound})
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.with_suffix(".md").write_text(text)
    notes = [machine_line,
             (f"Counted per grain and step: {GRAIN_BYTES} bytes, {GRAIN_FLOPS} flops; per pair: "
             f"{PAIR_BYTES + 9 * 8 * 2} bytes (with its two rows of results), {PAIR_FLOPS} "
             "flops (benchmarks/roofline.py). A bound is the slower of moving the bytes at the "
             "L2-sized triad bandwidth and doing the flops at the FMA-chain rate.")]
    out.with_suffix(".json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "command": "python benchmarks/roofline.py",
         "notes": notes, "roofs": roof, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
