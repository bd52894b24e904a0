"""Where a step's time goes: the pair loop, the list rebuild and the per-grain passes apart.

    python benchmarks/step_split.py [--grains 2000] [--steps 2000] [--out benchmarks/step_split]

numba's compiled code shows as bare addresses in a sampling profiler here, so the step is
taken apart by calling its parts on their own: for a scene in a given state, the time of
``kernels.integrate.advance`` per step (everything), of ``kernels.pair_loop.all_pair_forces``
alone on the same lists (the pair loop, one parallel region; less the time of the same call
with no pairs, which is Python's call), and of
``kernels.broadphase.rebuild`` alone (times the rebuilds per step the run made). What is left
is the two per-grain passes (pre-force update, sums of the pairs' rows and post-force
update, one parallel loop) and the serial bookkeeping between them. A kernel with two empty
parallel loops over the grains gives the fork/join cost of a step's two parallel regions (the
pair loop and the per-grain pass). Each figure with one
and with two threads; each part is run once before it is timed (compile time never enters a
figure), and the median of ``--repeats`` timings is reported.

Scenes (``spheropoly.bench.settle_scene``, the benchmark scene): disks on their loose lattice
before the fall ("falling": no contacts), the same disks settled, and settled piles of rounded
squares and cows of equal area (the cow / square ratio of the kernel issue) and of rounded
hexagons (the benchmark scene's), and the main job's silo (200 disks, its own size) two time
units after it opened (clogged, usually) and 0.25 after (flowing). One thread runs the serial
twins of the parallel kernels (kernels/serial.py), as every one-thread simulation does.

Writes ``OUT.json`` and ``OUT.md``.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numba
import numpy as np

from spheropoly.bench import settle_scene
from spheropoly.kernels.broadphase import rebuild
from spheropoly.kernels.pair_loop import all_pair_forces
from spheropoly.bench_report.scaling import cow_and_square
from spheropoly.thread_tuner import ThreadTuner


@numba.njit(parallel=True, cache=True)
def _two_regions(a, steps):
    """Two empty parallel loops over ``a`` per step: the fork/join cost of a step's two
    parallel regions (kernels/integrate.py: the pair loop and the per-grain pass)."""
    for _ in range(steps):
        for i in numba.prange(a.shape[0]):
            a[i] += 1.0
        for i in numba.prange(a.shape[0]):
            a[i] -= 1.0


def _pair_args(sim):
    # Δt = 0: springs not advanced; the thread count of this call
    consts = np.array([0.0, sim.max_overlap_fraction, 0.0, numba.get_num_threads(),
                       1.0 if sim.disks_only_path() else 0.0])
    grains, shapes, walls, laws, lists, _, work, _, _ = sim._records()
    return (int(sim._counts[0]), lists, grains, shapes, walls, laws, consts, work.pair_out)


def _rebuild_args(sim):
    nf = int(sim._counts[1])
    sim._old_key[:nf] = sim._f_key[:nf]
    sim._old_spring[:nf] = sim._f_spring[:nf]
    grains, shapes, walls, _, lists, staging, _, _, _ = sim._records()
    return grains, shapes, walls, lists, staging, nf


def _median_time(call, repeats):
    call()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def split(sim, threads, steps, repeats):
    """µs per step of the whole step, the pair loop, the rebuild share and the rest."""
    numba.set_num_threads(threads)
    sim.tuner = ThreadTuner(threads)  # this count for every kernel call of the run
    # the kernels of this count loaded (or compiled) before the timing: the first call of the
    # parallel kernels in a process loads them from the cache, tens of ms
    sim.run(steps=10)
    r0, s0 = int(sim._counts[2]), sim.timings["steps"]
    k0 = sim.timings["kernel_seconds"]
    sim.run(steps=steps)
    whole = (sim.timings["kernel_seconds"] - k0) / (sim.timings["steps"] - s0)
    rebuilds_per_step = (int(sim._counts[2]) - r0) / steps
    numba.set_num_threads(threads)
    args = _pair_args(sim)
    empty = (0,) + args[1:]  # the cost of the call itself (unboxing the records), taken off
    pairs = (_median_time(lambda: all_pair_forces(*args), repeats)
             - _median_time(lambda: all_pair_forces(*empty), repeats))
    numba.set_num_threads(threads)
    build = _median_time(lambda: rebuild(*_rebuild_args(sim)), max(3, repeats // 10))
    numba.set_num_threads(threads)
    a = np.zeros(len(sim.positions))
    regions = _median_time(lambda: _two_regions(a, 100), max(3, repeats // 10)) / 100
    n = len(sim.positions)
    rest = whole - pairs - build * rebuilds_per_step
    return {"threads": threads, "grains": n, "listed_pairs": int(sim._counts[0]),
            "contacts": int(sim.contact_count()), "rebuilds_per_step": rebuilds_per_step,
            "step_us": whole * 1e6, "pairs_us": pairs * 1e6, "rebuild_us": build * 1e6,
            "rebuild_share_us": build * rebuilds_per_step * 1e6, "per_grain_us": rest * 1e6,
            "two_regions_us": regions * 1e6,
            "ns_per_listed_pair": pairs / max(int(sim._counts[0]), 1) * 1e9,
            "per_grain_ns": rest / n * 1e9}


SCENES = ("falling disks", "settled disk", "settled rounded square", "settled cow",
          "settled hexagon", "opened silo", "flowing silo")


def opened_silo(recycles=40):
    """The main job's silo (spheropoly silo: 200 disks, 12 d wide, outlet 3 d, its model and
    time step) filled, opened and run for ``recycles`` × 0.05 time units with the fallen
    grains put back on top, as in a campaign. After 2 time units (40, "opened silo") it has
    usually clogged at this outlet (no rebuilds in the timed steps of
    benchmarks/sittings/2026-12-22-amd-2/step_split_silo.md): a silo at rest, walls, the
    outlet. After 0.25 ("flowing silo") it is discharging: grains falling through the
    outlet, rebuilds, the flow a clogging campaign spends its steps on."""
    import copy

    from spheropoly.io.scene_file import resolve_scene
    from spheropoly.studies.scene_run import build_silo
    from spheropoly.studies.shape_comparison import DEFAULT_SCENE

    scene = copy.deepcopy(DEFAULT_SCENE)
    scene["silo"]["outlet"] = 3.0
    scene["grains"]["shape"] = "disk"
    silo = build_silo(resolve_scene(scene, source="step_split"))
    silo.fill(progress=False)
    silo.open()
    for _ in range(recycles):  # the fallen grains put back on top as in a campaign
        silo.sim.run(until=silo.sim.time + 0.05)
        silo.recycle()
    return silo.sim


def scenes(grains, only=SCENES):
    """The scenes by name, each built and (but the falling one) settled to t = 6."""
    # the report's square (docs/benchmarks.md, scaling); the benchmark scene's cow
    square = dict((name, shape) for name, shape, _ in cow_and_square())["square"]
    kinds = {"falling disks": "disk", "settled disk": "disk",
             "settled rounded square": square, "settled cow": "cow",
             "settled hexagon": "hexagon"}
    for name in only:
        if name in ("opened silo", "flowing silo"):  # their own size: the main job's
            yield name, opened_silo(40 if name == "opened silo" else 5)
            continue
        sim = settle_scene(kinds[name], n=grains, threads=1)
        if name.startswith("settled"):
            sim.run(until=6.0)
        yield name, sim


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grains", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--threads", type=int, action="append",
                        help="this numba thread count only (repeatable); default: 1 and 2")
    parser.add_argument("--only", action="append", choices=SCENES,
                        help="this scene only (repeatable); default: all")
    parser.add_argument("--out", default=str(Path(__file__).with_name("step_split")))
    args = parser.parse_args(argv)
    warm = settle_scene("disk", n=100, threads=1)
    warm.run(steps=10)
    rows = {}
    for name, sim in scenes(args.grains, args.only or SCENES):
        sim.ensure_built()
        rows[name] = [split(sim, t, args.steps, args.repeats) for t in (args.threads or (1, 2))]
        for r in rows[name]:
            print(name, json.dumps({k: round(v, 3) if isinstance(v, float) else v
                                    for k, v in r.items()}), flush=True)
    machine = {"cpu": platform.processor() or platform.machine(), "cores": numba.config.NUMBA_NUM_THREADS,
               "numba": numba.__version__}
    out = Path(args.out)
    out.with_suffix(".json").write_text(json.dumps({
        "command": "python benchmarks/step_split.py " + " ".join(argv or []),
        "date": time.strftime("%Y-%m-%d %H:%M"), "machine": machine, "scenes": rows}, indent=1))
    lines = ["# Where a step's time goes", "",
             f"Written by `python benchmarks/step_split.py` ({time.strftime('%Y-%m-%d')}, "
             f"{machine['cores']} cores). µs per step; 'per-grain passes' is the step minus the "
             "pair loop and the rebuild's share: the pre-force and post-force passes and the "
             "serial bookkeeping; 'two empty regions' is the fork/join cost of a step's two "
             "parallel loops.", "",
             "| scene | threads | grains | listed pairs | contacts | step | pair loop | ns per "
             "listed pair | rebuilds/step | rebuild | rebuild share | per-grain passes | ns "
             "per grain | two empty regions |", "|" + "---|" * 14]
    for name, rs in rows.items():
        for r in rs:
            lines.append(
                f"| {name} | {r['threads']} | {r['grains']} | {r['listed_pairs']} | "
                f"{r['contacts']} | {r['step_us']:.1f} | {r['pairs_us']:.1f} | "
                f"{r['ns_per_listed_pair']:.1f} | {r['rebuilds_per_step']:.3f} | "
                f"{r['rebuild_us']:.0f} | {r['rebuild_share_us']:.1f} | "
                f"{r['per_grain_us']:.1f} | {r['per_grain_ns']:.1f} | "
                f"{r['two_regions_us']:.1f} |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("wrote", out.with_suffix(".md"))


if __name__ == "__main__":
    main()
