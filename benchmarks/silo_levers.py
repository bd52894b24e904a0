"""What each speed lever buys in a clogging campaign, and whether ⟨s⟩ stays put.

    python benchmarks/silo_levers.py [--clogs 20] [--only A --only D] [--out benchmarks/silo_levers]

The Goldberg-style silo (Goldberg, Carlevaro & Pugnaloni, J. Stat. Mech. 2018, 113201): 20 d
wide, walls 60 d high (a few d above the pile: reinjected grains start at the top), 1000
monodisperse disks, outlet 3 d, μ = 0.5, e = 0.3, reinjection; a clog is permanent after
157 √(d/g) without an exit or 5 √(d/g) at rest (kinetic energy per grain < 1e-4 m g d), then a
local restart. Lengths in d, g = 9.81, so √(d/g) = 0.319 time units. Configurations:

* A: k_n = 5e5, Δt = auto — the settings of the main job;
* B: k_n = "auto" (largest static overlap 0.5 % of d);
* C: B + ``sleep_after`` = 0.3 (a silo at rest that long is taken to stay at rest);
* D: C with Δt twice the automatic step (``run.dt_factor = 2``);
* E: D with the overlap target at 1 % of d (the flow rate of docs/benchmarks.md section 2
  starts to drift there).

Each row: ⟨s⟩ ± standard error, its difference from A in standard errors (z), particle-steps
per clog of the discharge (the work: independent of how busy the machine is), wall seconds per
clog of the discharge (the fill of the first silo is left out of both, as for the peers),
kernel rate. The
table goes to OUT.md and the numbers to OUT.json.
"""

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

from spheropoly.studies.campaign import ClogRules, run_campaign

ROOT = math.sqrt(1 / 9.81)  # √(d/g) [time]

CONFIGS = {
    "A": {"kn": 5e5},
    "B": {"kn": "auto", "overlap": 0.005},
    "C": {"kn": "auto", "overlap": 0.005, "sleep_after": 0.3},
    "D": {"kn": "auto", "overlap": 0.005, "sleep_after": 0.3, "dt_factor": 2.0},
    "E": {"kn": "auto", "overlap": 0.01, "sleep_after": 0.3, "dt_factor": 2.0},
}


def goldberg_scene(kn, overlap=None, dt_factor=1.0, seed=1):
    """The scene dict of the silo above (lengths in d)."""
    model = {"kn": kn, "restitution": 0.3, "mu": 0.5}
    if overlap is not None:
        model["overlap"] = overlap
    return {"silo": {"width": 20.0, "height": 60.0, "outlet": 3.0},
            "grains": {"count": 1000, "diameter": 1.0, "dispersion": 0.0, "shape": "disk"},
            "model": model, "run": {"seed": seed, "dt_factor": dt_factor}}


def goldberg_rules(clogs, sleep_after=0.0):
    return ClogRules(clogs=clogs, max_time=100.0 * clogs, no_exit_time=157 * ROOT,
                     rest_time=5 * ROOT, sleep_after=sleep_after)


def run_config(name, clogs, folder):
    cfg = CONFIGS[name]
    scene = goldberg_scene(cfg["kn"], cfg.get("overlap"), cfg.get("dt_factor", 1.0))
    start = time.perf_counter()
    r = run_campaign(scene, Path(folder) / name,
                     goldberg_rules(clogs, cfg.get("sleep_after", 0.0)), overwrite=True)
    t = r["timings"]
    return {"config": name, "kn": r["kn"], "dt": r["dt"],
            "sleep_after": cfg.get("sleep_after", 0.0), "clogs": r["clogs"],
            "mean_s": r["mean_avalanche"], "mean_s_error": r["mean_avalanche_error"],
            "particle_steps_per_clog": t["discharge_particle_steps_per_clog"],
            "discharge_seconds_per_clog": t["discharge_seconds_per_clog"],
            "kernel_rate": t["particle_steps"] / t["kernel_seconds"],
            "wall_seconds": time.perf_counter() - start}


def table(rows):
    ref = next((r for r in rows if r["config"] == "A"), None)
    lines = [("| config | k_n | Δt | sleep_after | clogs | ⟨s⟩ | z vs A | particle-steps/clog | "
             "wall s/clog | kernel particle-steps/s |"), "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        z = "—"
        if ref is not None and r is not ref:
            z = f"{(r['mean_s'] - ref['mean_s']) / math.hypot(r['mean_s_error'], ref['mean_s_error']):+.2f}"
        lines.append(f"| {r['config']} | {r['kn']:.3g} | {r['dt']:.3g} | {r['sleep_after']:g} | "
                     f"{r['clogs']} | {r['mean_s']:.1f} ± {r['mean_s_error']:.1f} | {z} | "
                     f"{r['particle_steps_per_clog']:.3g} | "
                     f"{r['discharge_seconds_per_clog']:.2f} | {r['kernel_rate']:.3g} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clogs", type=int, default=20)
    parser.add_argument("--only", action="append", choices=sorted(CONFIGS))
    parser.add_argument("--out", default="benchmarks/silo_levers")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name in args.only or sorted(CONFIGS):
            rows.append(run_config(name, args.clogs, folder))
            print(table(rows).splitlines()[-1], flush=True)
    text = table(rows)
    print(text)
    out = Path(args.out)
    out.with_suffix(".md").write_text(text)
    out.with_suffix(".json").write_text(json.dumps(
        {"date": time.strftime("%Y-%m-%d %H:%M"), "clogs": args.clogs,
         "command": f"python benchmarks/silo_levers.py --clogs {args.clogs}",
         "notes": [line.strip() for line in __doc__.split("Configurations:")[1]
                   .split("Each row")[0].split("* ") if line.strip()],
         "rows": rows},
        indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
