"""Compare the speed of two versions of spheropoly in one process, on the same trajectory.

    python benchmarks/compare.py 17a579c                 # that commit against the working tree
    python benchmarks/compare.py 17a579c HEAD --shape hexagon --duration 8 --chunks 30

Why: this host's speed drifts by up to 30 % over minutes, more than most changes are worth, so
two benchmark runs minutes apart cannot tell a 3 % gain from noise. Here each version is
copied under its own package name and imported side by side; the benchmark scene of
``spheropoly bench`` is built once per version, and the versions advance in alternating
chunks of 500 steps (the order rotating), so a slow spell of the host falls on both. An
exact change (one that leaves the trajectory bitwise the same) is then compared on the very
same states; the script says whether the final positions agree.

Two copies of one version, run side by side so, differ too: by 4–10 % on a settled disk
pile (2026-12-15: two copies of one version gave 1.000 and 1.061 in one run, 0.954 and 0.993
in another), we think from where each copy's code and arrays land in memory. So each version
runs twice, in mirrored order (A B B A), and the ratios are given per copy and as their mean:
a difference smaller than the spread of a version's two copies is not resolved. The mirrored
order cancels a drift, not a first-place effect: the copy built first ran ~9 % faster than the
three after it in both runs of benchmarks/sittings/2026-12-22-amd-4/compare_fused_2threads*.txt,
whichever the version. So a decoy copy of the first version is imported, built and warmed up
before the timed copies, and never timed (``--no-decoy`` leaves it out).

``--scene gas`` times benchmarks/peers' hexagon gas instead (1024 rounded hexagons at
φ = 0.6, no gravity, no friction: benchmarks/peers/lammps_hexagons.py, the scene of the
hexagon target against LAMMPS; built with each copy's own package): few contacts, rebuilds,
the per-grain passes and the skip of apart features. Its "drop and settle" is the first
``--duration`` time units of the gas.

Printed per version: the time of the drop and settle to ``--duration`` (kernel loop only; a
warm-up run compiles first), then the step time of ``--chunks`` chunks of the settled pile:
median [µs per step], particle-steps/s, and the median of the chunk-by-chunk time ratios to
the first version. A version is a git revision (exported with ``git archive``) or ``.`` for
the working tree; revision copies are kept under ``~/.cache/spheropoly-compare`` so their
numba cache is reused.
"""

import argparse
import importlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = Path.home() / ".cache" / "spheropoly-compare"
CHUNK = 500


def _package_copy(version, label, scratch):
    """A copy of the ``spheropoly`` package of ``version`` named ``label``; returns its parent."""
    if version == ".":
        parent = Path(scratch)
        shutil.copytree(REPO / "spheropoly", parent / label,
                        ignore=shutil.ignore_patterns("__pycache__"))
        return parent
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", version + "^{commit}"],
                         capture_output=True, text=True)
    if sha.returncode != 0:
        print(f"compare: error: version {version!r} is not a git revision of {REPO}; give a "
              "commit, a branch or '.' for the working tree", file=sys.stderr)
        sys.exit(2)
    parent = CACHE / sha.stdout.strip()
    if not (parent / label).is_dir():
        tmp = Path(tempfile.mkdtemp(dir=CACHE))  # same file system: the rename below is atomic
        archive = subprocess.run(["git", "-C", str(REPO), "archive", sha.stdout.strip(),
                                  "spheropoly"], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
        parent.mkdir(parents=True, exist_ok=True)
        (tmp / "spheropoly").rename(parent / label)
        tmp.rmdir()
    return parent


def _gas(package):
    """benchmarks/peers' hexagon gas built with ``package`` (a copy of spheropoly)."""
    sys.path.insert(0, str(REPO / "benchmarks" / "peers"))
    import lammps_hexagons

    return lammps_hexagons.build(package=package)[0]


def _lap(sims, k):
    """Advance every simulation by CHUNK steps, in an order rotated by ``k``; their times [s]."""
    took = np.zeros(len(sims))
    for a in np.roll(np.arange(len(sims)), k):
        t0 = time.perf_counter()
        sims[a].run(steps=CHUNK)
        took[a] = time.perf_counter() - t0
    return took


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("versions", nargs="+", help="git revisions, or '.' for the working tree; "
                    "one revision alone is compared with the working tree")
    ap.add_argument("--shape", default="hexagon", help="disk, hexagon or cow")
    ap.add_argument("--grains", type=int, default=2000)
    ap.add_argument("--scene", choices=("settled", "gas"), default="settled",
                    help="the benchmark scene dropped and settled (default), or the peers' "
                         "hexagon gas (see above; --shape and --grains do not apply)")
    ap.add_argument("--duration", type=float, default=8.0, help="simulated time of the drop")
    ap.add_argument("--chunks", type=int, default=30, help="chunks of 500 settled steps")
    ap.add_argument("--same-dt", action="store_true",
                    help="run every version at the first version's Δt = auto (for versions "
                         "whose Δt rule differs: the kernels on the same trajectory length)")
    ap.add_argument("--no-decoy", action="store_true",
                    help="no untimed copy built before the timed ones (see above)")
    args = ap.parse_args(argv)
    versions = args.versions if len(args.versions) > 1 else [args.versions[0], "."]
    CACHE.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        sims = []
        order = list(range(len(versions))) + list(range(len(versions)))[::-1]  # A B B A
        decoy = []  # kept alive to the end, so that the timed copies are built after it
        for place, v in ([] if args.no_decoy else [("decoy", 0)]) + list(enumerate(order)):
            label = f"spheropoly_v{v}_{place}"
            parent = _package_copy(versions[v], label, scratch)
            sys.path.insert(0, str(parent))
            bench = importlib.import_module(label + ".bench")
            if args.scene == "gas":
                package = importlib.import_module(label)

                def make():
                    return _gas(package)
            else:
                def make():
                    return bench.settle_scene(args.shape, n=args.grains)
            # compile or load, not timed: at the timed size, since the size picks the
            # kernels (below simulation.reading.SERIAL_BELOW grains the serial twins)
            make().run(steps=20)
            (decoy if place == "decoy" else sims).append(make())
            if place == "decoy":
                decoy[0].run(steps=CHUNK)
        if args.same_dt:  # versions whose Δt = auto differs: compare the kernels at one Δt
            dt = sims[0].ensure_built().dt
            for sim in sims[1:]:
                sim._dt_request = dt  # (not built yet: the build takes it as a given Δt)
        settle = np.zeros(len(sims))
        laps = 0
        while sims[0].time < args.duration:
            settle += _lap(sims, laps)
            laps += 1
        per_step = np.array([_lap(sims, laps + k) for k in range(args.chunks)]).T / CHUNK
    settle_steps = laps * CHUNK
    what = ("hexagon gas, 1024 grains" if args.scene == "gas"
            else f"{args.shape}, {args.grains} grains")
    print(f"{what}: drop and settle {settle_steps} steps, then "
          f"{args.chunks} × {CHUNK} settled steps; two copies of each version, mirrored order")
    print("| version | place | settle [s] | ratio | settled step [µs] | particle-steps/s | "
          "ratio | same trajectory as the first |")
    print("|---|---|---|---|---|---|---|---|")
    ratio = np.array([np.median(per_step[a] / per_step[0]) for a in range(len(sims))])
    settle_ratio = settle / settle[0]
    for a, v in enumerate(order):
        same = np.array_equal(sims[0].positions, sims[a].positions)
        step = float(np.median(per_step[a]))
        print(f"| {versions[v]} | {a} | {settle[a]:.2f} | {settle_ratio[a]:.3f} | "
              f"{step * 1e6:.1f} | {len(sims[a].positions) / step:.3g} | {ratio[a]:.3f} | "
              f"{'yes' if same else 'no'} |")
    print("mean of the two copies, relative to the first version's:")
    base = [a for a, v in enumerate(order) if v == 0]
    for v, version in enumerate(versions):
        mine = [a for a, w in enumerate(order) if w == v]
        print(f"  {version}: settle {settle_ratio[mine].mean() / settle_ratio[base].mean():.3f}, "
              f"settled step {ratio[mine].mean() / ratio[base].mean():.3f} "
              f"(copies {ratio[mine[0]]:.3f}, {ratio[mine[1]]:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
