"""spheropoly against peer engines, in one sitting: prints each ratio, writes results.md/json.

    python benchmarks/peers/run.py [--only disks|hexagons|silo ...] [--quick] [--steps N]
                                   [--clogs N] [--kn 5e5|auto] [--busy]

Scenes (README.md): 1 "disks" — a settled pile of 2000 polydisperse disks, spheropoly
against LAMMPS (GRANULAR; 1 rank, 2 MPI ranks, 1 rank × 2 OpenMP threads); 2 "hexagons" —
a gas of 1024 rounded hexagons, against LAMMPS (BODY; 1 and 2 ranks); 3 "silo" — wall
seconds per permanent clog of a Goldberg-style clogging campaign, against Box2D; 4 (--busy)
— spheropoly's scene 1 with one core kept busy by another process.

Ratio = spheropoly speed / peer speed (particle-steps/s; for the silo 1 / wall s per clog),
against the peer's best configuration. Timings: spheropoly's kernel loop after a warm-up run
(no numba compilation), LAMMPS's "Loop time" of the run command, Box2D's stepping loop with
its Python bookkeeping, each campaign from the opening of the outlet.
"""

import argparse
import shlex
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common
from common import INSTALL_HINT

SCENES = ("disks", "hexagons", "silo")
DEFAULTS = {"steps": 20000, "clogs": 20, "disks": 2000, "hex_side": 32, "silo_grains": 1000}
QUICK = {"steps": 2000, "clogs": 3, "disks": 400, "hex_side": 16, "silo_grains": 300}


def kn_value(text):
    """--kn: a number, or "auto" passed through unchanged to spheropoly's scene."""
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--kn {text!r}: give a number or 'auto'") from None


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", action="append", choices=SCENES,
                   help="run only this scene (repeatable); default: all")
    p.add_argument("--quick", action="store_true",
                   help="much smaller sizes (~2 min in all): checks that the scripts work")
    p.add_argument("--steps", type=int, help="steps of scenes 1 and 2 (default 20000; quick 2000)")
    p.add_argument("--clogs", type=int, help="permanent clogs per engine in scene 3 "
                   "(default 20; quick 3)")
    p.add_argument("--kn", type=kn_value, default=5e5,
                   help="spheropoly's k_n in the silo (a number or 'auto'; default 5e5)")
    p.add_argument("--seed", type=int, default=1, help="silo filling seed (default 1)")
    p.add_argument("--threads", type=int, default=2, help="numba threads (default 2)")
    p.add_argument("--busy", action="store_true",
                   help="also time scene 1 in spheropoly with one core kept busy (scene 4)")
    return p.parse_args(argv)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = parse(argv)
    size = dict(QUICK if args.quick else DEFAULTS)
    steps = args.steps or size["steps"]
    clogs = args.clogs or size["clogs"]
    scenes = args.only or list(SCENES)
    command = "python benchmarks/peers/run.py" + "".join(" " + shlex.quote(a) for a in argv)
    info = common.machine_info(command)
    with common.foreign_load() as load:
        time.sleep(2.0)
    info["others_load_at_start"] = load["cores"]
    print(f"{command}\n{info['date']}; nproc {info['nproc']}; {info['cpu']}; "
          f"load average {info['loadavg_at_start'][0]:.2f}; other processes keep "
          f"{load['cores'] or 0:.2f} cores busy")
    if (load["cores"] or 0) > 0.3:
        print("warning: the machine is not quiet; the timings will be pessimistic (see the "
              "others' load column)")
    have_lmp, have_mpi, have_b2d = (common.find_lmp() is not None,
                                    common.find_mpirun() is not None, common.have_box2d())
    rows, notes, details = [], [], {}
    t_all = time.perf_counter()

    failed = []

    def attempt(name, fn, *a):
        """Run one scene; an error is shown (traceback) and noted, the other scenes go on."""
        try:
            done(name, *fn(*a))
        except Exception as exc:  # noqa: BLE001 — report and continue with the next scene
            traceback.print_exc()
            failed.append(name)
            notes.append(f"{name}: FAILED — {type(exc).__name__}: {exc}")
            print(f"scene {name} failed: {type(exc).__name__}: {exc}")

    def done(name, r, n, d):
        rows.extend(r)
        notes.extend(n)
        details[name] = d
        for row in r:
            if row.get("ratio") is not None and row["scene"] in SCENES:
                print(f"  ratio {name}: spheropoly / best peer = {row['ratio']:.3g}")

    if "disks" in scenes and not have_lmp:
        print(f"LAMMPS (lmp) not found: {INSTALL_HINT}; skipping scene 1 (disks)")
    if "hexagons" in scenes and not have_lmp:
        print(f"LAMMPS (lmp) not found: {INSTALL_HINT}; skipping scene 2 (hexagons)")
    if have_lmp and not have_mpi and ("disks" in scenes or "hexagons" in scenes):
        print(f"mpirun not found: {INSTALL_HINT}; the 2-rank LAMMPS runs are skipped")
    if "silo" in scenes and not have_b2d:
        print(f"Box2D not found: {INSTALL_HINT}; skipping scene 3 (silo)")

    import lammps_disks
    import lammps_hexagons

    lammps_disks.HAVE_MPI = lammps_hexagons.HAVE_MPI = have_mpi
    if "disks" in scenes and have_lmp:
        attempt("disks", lammps_disks.run_scene, steps, size["disks"], args.threads)
    if "hexagons" in scenes and have_lmp:
        attempt("hexagons", lammps_hexagons.run_scene, steps, size["hex_side"], args.threads)
    if "silo" in scenes and have_b2d:
        import box2d_silo

        attempt("silo", box2d_silo.run_scene, size["silo_grains"], clogs, args.kn, args.seed,
                args.threads)
    if args.busy:
        attempt("busy", busy_scene, steps, size["disks"], args.threads)

    info["loadavg_at_end"] = [float(x) for x in __import__("os").getloadavg()]
    info["total_wall_seconds"] = time.perf_counter() - t_all
    common.write_results(info, rows, notes, details)
    print()
    print(common.markdown(info, rows, notes))
    print(f"wrote {common.HERE / 'results.md'} and results.json "
          f"({info['total_wall_seconds']:.0f} s in all)")
    return 1 if failed else 0


def busy_scene(steps, n, threads):
    """Scene 4: spheropoly's scene 1 run with one core kept busy by a spinning process."""
    import lammps_disks

    print(f"scene 4: spheropoly, {n} settled disks, {steps} steps, with one core kept busy")
    state = lammps_disks.settled_state(n)
    quiet = lammps_disks.run_spheropoly(state, steps, threads)  # just before, same sitting
    q = quiet["particle_steps_per_second"]
    out = [{"scene": "disks, quiet (scene 4 reference)", "engine": "spheropoly",
            "settings": f"{n} disks, {steps} steps, {threads} numba threads",
            "particle_steps_per_second": q, "others_load": quiet["others_load"]}]
    print(f"  {threads} threads, quiet: {q:.3g} particle-steps/s")
    det = {"quiet": quiet}
    for t in sorted({threads, 1}, reverse=True):
        with common.busy_core() as pid:
            r = lammps_disks.run_spheropoly(state, steps, t)
        rate = r["particle_steps_per_second"]
        det[f"busy_{t}_threads"] = r
        out.append({"scene": "disks, one core busy", "engine": "spheropoly",
                    "settings": f"{n} disks, {steps} steps, {t} numba thread(s) at most "
                                f"(tuner: {r['threads_used']}), a spinning process (pid {pid}) "
                                "beside it",
                    "particle_steps_per_second": rate, "slowdown": q / rate, "threads_cap": t,
                    "others_load": r["others_load"]})
        print(f"  {t} thread(s), one core busy: {rate:.3g} particle-steps/s: slowdown "
              f"{q / rate:.2f} against the quiet {threads}-thread run")
    notes = [f"disks, one core busy (scene 4): slowdown = quiet {threads}-thread rate / busy "
             "rate: " + ", ".join(f"≤ {r['threads_cap']} thread(s) {r['slowdown']:.2f}"
                                  for r in out[1:])]
    return out, notes, det


if __name__ == "__main__":
    sys.exit(main())
