"""Where a step's time goes, by compiled function: a sampling profile (Linux ``perf``) with
numba's functions named.

    python benchmarks/profile_step.py gas [--threads 2] [--steps 20000] [--out benchmarks/profile_gas]
    python benchmarks/profile_step.py settled-hexagon --steps 3000 --annotate pair_forces

numba's machine code lives in anonymous memory, so ``perf`` shows bare addresses. Here the
kernels are compiled afresh (an empty ``NUMBA_CACHE_DIR`` of its own: code loaded from the
cache carries no symbols), the entry address of every compiled function is written to
``/tmp/perf-PID.map`` (the map ``perf`` reads for code generated at run time), and ``perf
record`` samples the timed steps only (the set-up and the compiling are not in the figures).
A function's share is of all samples of the process's threads: with two threads, the time
the workers wait at a parallel loop's end shows as the OpenMP runtime (``libgomp``).
Functions inlined into their caller count as the caller: the per-grain pass is the
parallel loop of ``advance`` (``parfor`` in its name), the pair loop is ``pair_forces``.
``--annotate NAME`` adds the function's hottest instructions (objdump of its code, read from
memory, with the sample counts).

Scenes: ``gas`` (benchmarks/peers' hexagon gas, the scene of the hexagon target against
LAMMPS), ``settled-disk``, ``settled-hexagon``, ``settled-cow`` (the benchmark scene,
2000 grains dropped and settled to t = 6), ``falling-disk`` (the same 2000 disks from their
loose lattice, falling: the free fall of benchmarks/roofline.py; use ``--steps 4000``, the
roofline's count, before they land). Writes ``OUT.md`` and ``OUT.json``.
"""

import os
import sys
import tempfile

# before numba is imported: compile into an empty cache of our own (see above)
os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="spheropoly-profile-")

import argparse  # noqa: E402
import collections  # noqa: E402
import ctypes  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numba  # noqa: E402

HERE = Path(__file__).resolve().parent
SCENES = ("gas", "settled-disk", "settled-hexagon", "settled-cow", "falling-disk")


def build(scene, threads):
    """The scene's Simulation, run until its timed steps may start."""
    from spheropoly.bench import settle_scene
    from spheropoly.thread_tuner import ThreadTuner

    if scene == "gas":
        sys.path.insert(0, str(HERE / "peers"))
        import lammps_hexagons

        lammps_hexagons.build()[0].run(steps=20)  # compiled for the timed scene's types
        sim = lammps_hexagons.build()[0]
    elif scene == "falling-disk":  # benchmarks/roofline.py's free fall: the loose lattice
        settle_scene("disk", n=200, threads=threads).run(steps=20)
        sim = settle_scene("disk", n=2000, threads=threads)
    else:
        sim = settle_scene(scene.split("-")[1], n=2000, threads=threads)
        sim.run(until=6.0)
    sim.tuner = ThreadTuner(threads)
    sim.run(steps=20)
    return sim


def _functions():
    """(address, name) of every compiled function of the process's numba dispatchers."""
    from numba.core.dispatcher import Dispatcher

    found = {}
    owner = {}  # a parallel loop's function: the smallest library that holds it is its kernel's
    for obj in gc.get_objects():
        if not isinstance(obj, Dispatcher):
            continue
        for cres in obj.overloads.values():
            library = cres.library
            module = getattr(library, "_final_module", None)
            if module is None:
                continue
            defined = [fn.name for fn in module.functions if not fn.is_declaration]
            for name in defined:
                address = library.get_pointer_to_function(name)
                if address:
                    found[address] = name
                if "numba_parfor_gufunc" in name and (
                        name not in owner or owner[name][0] > len(defined)):
                    owner[name] = (len(defined), obj.py_func.__name__)
    return sorted((a, n if n not in owner else f"{n} {owner[n][1]}") for a, n in found.items())


def short(name):
    """A readable name: ``kernels.contact.pair_forces``, ``parfor 0x… (a parallel loop)``."""
    if "numba_parfor_gufunc" in name:
        return f"a parallel loop of {name.rsplit(' ', 1)[-1]}"
    words = []  # the mangled name's length-prefixed parts: _ZN10spheropoly7kernels…
    k = name.find("_ZN") + 3 if "_ZN" in name else len(name)
    while k < len(name) and name[k].isdigit():
        digits = re.match(r"\d+", name[k:]).group(0)
        k += len(digits)
        words.append(name[k:k + int(digits)])
        k += int(digits)
    return ".".join(words[1:] if words[:1] == ["spheropoly"] else words) or name[:60]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", choices=SCENES)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--frequency", type=int, default=4000, help="samples per second")
    ap.add_argument("--annotate", action="append", default=[],
                    help="also list the hottest instructions of the functions whose name "
                         "contains this (repeatable)")
    ap.add_argument("--out", default=None, help="default benchmarks/profile_SCENE")
    args = ap.parse_args(argv)
    if shutil.which("perf") is None:
        print("profile_step: error: Linux perf is not installed (Debian: apt install "
              "linux-perf); nothing written", file=sys.stderr)
        return 2
    out = Path(args.out or HERE / f"profile_{args.scene.replace('-', '_')}")
    numba.set_num_threads(args.threads)
    sim = build(args.scene, args.threads)
    functions = _functions()
    map_path = Path(f"/tmp/perf-{os.getpid()}.map")
    spans = []
    with map_path.open("w") as fh:
        for k, (address, name) in enumerate(functions):
            end = functions[k + 1][0] if k + 1 < len(functions) else address + 4096
            end = min(end, address + (1 << 20))
            spans.append((address, end, name))
            fh.write(f"{address:x} {end - address:x} {name[:300]}\n")
    data = Path(tempfile.mkdtemp(prefix="spheropoly-perf-")) / "perf.data"
    rec = subprocess.Popen(["perf", "record", "-q", "-F", str(args.frequency), "-p",
                            str(os.getpid()), "-o", str(data)], stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # perf attached
    t0 = time.perf_counter()
    sim.run(steps=args.steps)
    seconds = time.perf_counter() - t0
    rec.send_signal(2)
    rec.wait()
    script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip,sym,dso"],
                            capture_output=True, text=True).stdout
    by_name = collections.Counter()
    ips = collections.Counter()
    total = 0
    for line in script.splitlines():
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        total += 1
        ip = int(parts[0], 16)
        ips[ip] += 1
        rest = parts[1]
        if "libgomp" in rest:
            by_name["OpenMP runtime (waiting at a loop's end, waking)"] += 1
        elif "[unknown]" in rest or "perf-" in rest or "JIT" in rest:
            by_name[next((short(n) for a, e, n in spans if a <= ip < e), "compiled, unnamed")] += 1
        else:
            by_name[rest.split("(")[-1].rstrip(")").split("/")[-1] or rest] += 1
    rows = [{"function": name, "share": count / max(total, 1)}
            for name, count in by_name.most_common(25)]
    annotated = {}
    for key in args.annotate:
        for address, end, name in spans:
            if key not in name:
                continue
            blob = Path(tempfile.mkdtemp()) / "code.bin"
            blob.write_bytes(ctypes.string_at(address, end - address))
            dis = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64",
                                  f"--adjust-vma={address:#x}", str(blob)],
                                 capture_output=True, text=True).stdout
            lines = []
            for text in dis.splitlines():
                m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.*)", text)
                if m:
                    a = int(m.group(1), 16)
                    lines.append((ips.get(a, 0), a - address, m.group(2)))
            hot = sorted(lines, reverse=True)[:30]
            if not any(h for h, _, _ in hot):
                continue  # another compiled copy of that name, not run here
            annotated[short(name)] = [{"samples": h, "offset": off, "instruction": ins}
                                      for h, off, ins in hot if h]
    map_path.unlink(missing_ok=True)
    result = {"command": "python benchmarks/profile_step.py " + " ".join(argv or sys.argv[1:]),
              "date": time.strftime("%Y-%m-%d %H:%M"), "scene": args.scene,
              "threads": args.threads, "steps": args.steps,
              "us_per_step": seconds / args.steps * 1e6, "grains": len(sim.positions),
              "samples": total, "functions": rows, "annotated": annotated}
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    md = [f"# Profile of `{args.scene}`, {args.threads} thread(s)", "",
          f"Written by `{result['command']}` ({result['date']}): {args.steps} steps of "
          f"{result['grains']} grains, {result['us_per_step']:.1f} µs per step under the "
          f"profiler, {total} samples over all threads.", "",
          "| function | share of samples |", "|---|---|"]
    md += [f"| {r['function']} | {100 * r['share']:.1f} % |" for r in rows]
    for name, hot in annotated.items():
        md += ["", f"## Hottest instructions of {name}", "", "| samples | offset | instruction |",
               "|---|---|---|"]
        md += [f"| {h['samples']} | {h['offset']:#x} | `{h['instruction']}` |" for h in hot]
    out.with_suffix(".md").write_text("\n".join(md) + "\n")
    print("\n".join(md[:len(rows) + 6]))
    print(f"wrote {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
