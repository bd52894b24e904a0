"""Sections 6–8: the peers read from their JSON, the recommendations, the machine."""

import datetime as _dt
import json
import math
import os
import platform
from pathlib import Path

import numba
import numpy as np

from ..io.provenance import cpu_model
from .agreement import _converged_from, _within
from .campaigns import _grid_rows
from .common import MEASURED, TITLES, _finite
from .draw import _f, _pct, _table


# ---- 6.–8. read and derived sections -------------------------------------------------------
def _find_key(meta, keys):
    """The first of ``keys`` in ``meta`` or in a dict one level down (as text), or None."""
    for where in [meta] + [v for v in meta.values() if isinstance(v, dict)]:
        for k in keys:
            if where.get(k) is not None:
                v = where[k]
                return " ".join(map(str, v)) if isinstance(v, list) else str(v)
    return None


#: Benchmarks of their own whose tables the report shows beside the peers' (path of the JSON,
#: the command that writes it, the heading).
EMBEDDED = (("benchmarks/silo_levers.json", "python benchmarks/silo_levers.py",
             "Speed levers in a clogging silo"),
            ("benchmarks/busy_core.json", "python benchmarks/busy_core.py",
             "With one of the two cores busy"),
            ("benchmarks/roofline.json", "python benchmarks/roofline.py",
             "Roofline of the disk step"),
            ("benchmarks/clog_settings.json", "python benchmarks/clog_settings.py",
             "The levers against the main job's settings"))

#: What the clogging recommendation reads: ⟨s⟩ and Q under the levers against the main job's
#: settings, hundreds of clogs per shape (benchmarks/clog_settings.py).
CLOG_SETTINGS = "benchmarks/clog_settings.json"


def read_peers(root=None, relpath="benchmarks/peers/results.json",
               command="python benchmarks/peers/run.py"):
    """A benchmark's JSON (default ``benchmarks/peers/results.json``) as {"found", "path",
    "date", "command", "columns", "rows", "notes"}, whatever keys it holds (rows: a list of
    dicts, or a dict of columns)."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    path = root / relpath
    out = {"found": False, "path": relpath, "command": command}
    if not path.is_file():
        return out
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        out["error"] = f"unreadable: {str(exc)[:100]}"
        return out
    meta, rows = ({}, data) if not isinstance(data, dict) else (data, next(
        (data[k] for k in ("rows", "results", "data", "runs") if k in data), []))
    if isinstance(rows, dict):  # columns of lists
        rows = [dict(zip(rows, vals)) for vals in zip(*rows.values())]
    rows = [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []
    columns = list(dict.fromkeys(k for r in rows for k in r))
    notes = meta.get("notes", [])
    notes = [notes] if isinstance(notes, str) else [str(n) for n in notes] \
        if isinstance(notes, list) else []
    mtime = _dt.datetime.fromtimestamp(path.stat().st_mtime).astimezone()
    out.update(found=True, rows=[{k: r.get(k) for k in columns} for r in rows],
               columns=columns, notes=notes,
               date=_find_key(meta, ("date", "when", "timestamp", "generated"))
               or mtime.isoformat(timespec="minutes"),
               command=_find_key(meta, ("command", "cmd", "argv")) or command)
    return out


def _verlet_restitution_ok(res, bound=0.01):
    """Δt multiples at which velocity Verlet's restitution error (section 1) is below
    ``bound``; None when section 1 is missing."""
    it = res.get("integrators", {}).get("results")
    if not it:
        return None
    return {r["f"] for r in it["restitution"]["rows"] if r["integrator"] == "verlet"
            and r["status"] == "ok" and r["rel_error"] < bound}


def _recommend_disks(res):
    """k_n: the softest from which Q agrees with the stiffest (section 2); Δt: the largest
    multiple whose Q agrees with the finest (section 4) and whose binary-collision restitution
    error stays below 1 % (section 1)."""
    st, si = res.get("stiffness", {}).get("results"), res.get("silo", {}).get("results")
    if not st:
        return None
    rows = [r for r in st["rows"] if not r.get("auto") and _finite(r.get("Q"))]
    if not rows:
        return None
    ref = max(rows, key=lambda r: r["kn"])
    pick = _converged_from(rows, ref) or ref
    out = {"kn": pick["kn"], "dQ_rel": pick.get("dQ_rel"), "Q_rel_error": pick["Q_error"]
           / pick["Q"] if _finite(pick.get("Q_error")) else None,
           "max_overlap": pick.get("max_overlap"),
           "rate": 1e9 / pick["ns_per_particle_step"], "reference_kn": ref["kn"],
           "seconds_per_time": pick["kernel_seconds"] / st["time"],
           "reference_seconds_per_time": ref["kernel_seconds"] / st["time"], "f": 1.0,
           "grains": st["grains"]}
    allowed = _verlet_restitution_ok(res)
    if si:
        grid = _grid_rows(si)
        kn0 = min((r["kn"] for r in grid), key=lambda k: abs(math.log(k / 1e5)), default=1e5)
        line = sorted([r for r in grid if r["kn"] == kn0 and _finite(r.get("Q"))],
                      key=lambda r: r["f"])
        same = [r["f"] for r in line if line and _within(r, line[0])
                and (allowed is None or r["f"] in allowed)]
        if same:
            out.update(f=max(same), f_kn=kn0, f_finest=line[0]["f"])
    return out


def _recommend_cows(res, area_bound=0.01):
    """The fewest vertices whose outline is within the sweep radius of the finest, whose area
    is within ``area_bound``, and whose silo flow rate agrees with the finest cow's."""
    v = res.get("vertices", {}).get("results")
    if not v:
        return None
    rows = [r for r in v["rows"] if _finite(r.get("silo_Q"))]
    if not rows:
        return None
    ref = max(rows, key=lambda r: r["vertices"])
    good = [r for r in rows if r["hausdorff"] <= v["radius"]
            and abs(r["area_error"]) <= area_bound
            and _within({"Q": r["silo_Q"], "Q_error": r["silo_Q_error"]},
                        {"Q": ref["silo_Q"], "Q_error": ref["silo_Q_error"]})]
    pick = min(good, key=lambda r: r["vertices"]) if good else ref
    return {"max_vertices": pick["max_vertices"], "vertices": pick["vertices"],
            "is_reference": pick is ref, "area_error": pick["area_error"],
            "hausdorff": pick["hausdorff"], "radius": v["radius"], "kn": v["kn"],
            "dQ_rel": (pick["silo_Q"] - ref["silo_Q"]) / ref["silo_Q"],
            "Q_rel_error": (pick["silo_Q_error"] or 0.0) / pick["silo_Q"],
            "rate": 1e9 / pick["pile_ns_per_particle_step"]
            if _finite(pick.get("pile_ns_per_particle_step")) else None,
            "reference_rate": 1e9 / ref["pile_ns_per_particle_step"]
            if _finite(ref.get("pile_ns_per_particle_step")) else None,
            "reference_vertices": ref["vertices"]}


def _recommend_gas(res, bound=1e-3):
    it = res.get("integrators", {}).get("results")
    if not it:
        return None
    ok = [r for r in it["gas"]["rows"] if r["status"] == "ok"
          and _finite(r.get("max_rel_error")) is not None and r["max_rel_error"] < bound]
    if not ok:
        return {"bound": bound, "integrator": None}
    pick = min(ok, key=lambda r: r["seconds_per_time_unit"])
    return {"bound": bound, "integrator": pick["integrator"], "f": pick["f"],
            "max_rel_error": pick["max_rel_error"],
            "seconds_per_time_unit": pick["seconds_per_time_unit"],
            "rate": 1e9 / pick["ns_per_particle_step"], "grains": it["gas"]["grains"]}


def recommend_clogging(root=None, relpath=CLOG_SETTINGS, shapes=("disk", "cow")):
    """The settings for clogging campaigns in the main job's silo, from
    benchmarks/clog_settings.json: the levers (Δt factor, sleep_after) where every one of
    ``shapes`` (the main job's) was measured and has ⟨s⟩ and Q unchanged by them (the 95 %
    interval of levers / main inside the file's margins), else the main job's own. None when
    the file is missing or unreadable."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    try:
        data = json.loads((root / relpath).read_text())
        verdicts, settings = data["verdicts"], data["settings"]
    except (OSError, ValueError, KeyError):
        return None
    measured = {}
    for shape, v in verdicts.items():
        measured[shape] = {
            "unchanged": bool(v["unchanged"]), "s_ratio": v["mean_avalanche"]["ratio"],
            "s_low": v["mean_avalanche"]["low"], "s_high": v["mean_avalanche"]["high"],
            "q_ratio": v["flow_rate"]["ratio"], "q_low": v["flow_rate"]["low"],
            "q_high": v["flow_rate"]["high"], "speedup": v["speedup_steps"],
            "clogs": min(r["clogs"] for r in data["rows"] if r["shape"] == shape)}
    if not measured:
        return None
    missing = [shape for shape in shapes if shape not in measured]
    use = ("levers" if not missing and all(m["unchanged"] for m in measured.values())
           else "main")
    return {"use": use, **settings[use], "shapes": measured, "missing": missing,
            "margin": data["margin"], "outlet": data["outlet"], "path": relpath}


def derive_recommendations(results, root=None):
    """Section 7 from the measured sections (``results``: {section: {"results": …}}) and
    the clogging check (:func:`recommend_clogging`, a file under ``root``)."""
    return {"disks": _recommend_disks(results), "cows": _recommend_cows(results),
            "gas": _recommend_gas(results), "clogging": recommend_clogging(root)}


def machine_info(command):
    """Section 8: date, CPU, cores, numba version, threading layer and threads, command."""
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run in this process
        layer = f"not initialised (configured: {numba.config.THREADING_LAYER})"
    return {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__, "threading_layer": layer,
            "numba_threads": numba.get_num_threads(), "command": command}


def _md_peers(p, install="    pip install -e '.[peers]'\n"):
    if not p.get("found"):
        why = f" ({p['error']})" if p.get("error") else ""
        return (f"No results yet: `{p['path']}` does not exist{why}. To produce it:\n\n"
                f"{install}    {p['command']}\n\n"
                "then regenerate this section with `spheropoly bench --report --only peers`.")
    if not p["rows"]:
        return f"`{p['path']}` ({p['date']}) holds no rows."

    def cell(v):
        if isinstance(v, float):
            return _f(v, ".3g")
        return "—" if v is None else str(v).replace("|", "\\|")

    notes = "\n".join(f"* {cell(n)}" for n in p.get("notes", []))
    return "\n\n".join([
        (f"From `{p['path']}`, written {p['date']} by `{p['command']}` (shown as it is, not "
        f"measured by this report; `{p['command'].split(' --')[0]}` measures it again):"),
        _table(p["columns"], [[cell(r.get(k)) for k in p["columns"]] for r in p["rows"]])]
        + ([notes] if notes else []))


def _md_recommendations(rec):
    rows = []
    d = rec.get("disks")
    if d:
        dt = (f"Δt = {d['f']:g} × auto" + (" (largest with Q within error of "
                                           f"Δt = {d['f_finest']:g} × auto at k_n = "
                                           f"{d['f_kn']:.0e} and restitution error < 1 %)"
                                           if d.get("f_kn") else ""))
        rows.append(["disks in a silo", (f"{dt}, k_n = {d['kn']:.0e} (softest from which Q "
                     "stops changing)"),
                     (f"Q {_pct(d['dQ_rel'])} from k_n = {d['reference_kn']:.0e} (σ "
                     f"{_pct(d['Q_rel_error'])}); deepest overlap "
                     f"{_f(d['max_overlap'], '.2g')} d"),
                     (f"{d['rate']:.3g} particle-steps/s; {d['seconds_per_time']:.3g} s of kernel "
                     f"per time unit at Δt_auto for {d['grains']} disks "
                     f"({d['reference_seconds_per_time']:.3g} s at the stiffest)")])
    c = rec.get("cows")
    if c:
        rows.append(["cows in a silo", (f"max_vertices = {c['max_vertices']} ({c['vertices']} "
                     f"vertices), sweep radius {c['radius']:g} d, k_n = {c['kn']:.0e}, "
                     "Δt = auto"),
                     f"outline within {c['hausdorff']:.2g} d of the finest, area "
                     f"{_pct(c['area_error'])}; "
                     + ("the finest measured (no coarser cow met the criteria)"
                        if c.get("is_reference") else
                        f"Q {_pct(c['dQ_rel'])} from the {c['reference_vertices']}-vertex cow "
                        f"(σ {_pct(c['Q_rel_error'])})"),
                     f"{_f(c['rate'], '.3g')} particle-steps/s in a settled pile"
                     + (f" ({c['rate'] / c['reference_rate']:.2g}× the "
                        f"{c['reference_vertices']}-vertex cow)" if not c.get("is_reference")
                        and _finite(c.get("reference_rate")) else "")])
    k = rec.get("clogging")
    if k:
        chosen = ("the levers" if k["use"] == "levers" else
                  f"the main job's own (not measured: {', '.join(k['missing'])})"
                  if k.get("missing") else
                  "the main job's own (the levers moved ⟨s⟩ or Q beyond the margins, or the "
                  "errors could not tell)")
        rows.append(["clogging campaigns (the main job's silo)",
                     f"Δt = {k['dt_factor']:g} × auto, sleep_after = {k['sleep_after']:g}: "
                     f"{chosen}",
                     "; ".join(f"{shape}: ⟨s⟩ × {v['s_ratio']:.3f} [{v['s_low']:.3f}, "
                               f"{v['s_high']:.3f}], Q × {v['q_ratio']:.3f} [{v['q_low']:.3f}, "
                               f"{v['q_high']:.3f}] ({v['clogs']} clogs each)"
                               for shape, v in k["shapes"].items())
                     + f" — levers / main at outlet {k['outlet']:g} d, 95 % intervals; "
                     f"unchanged inside 1 ± {k['margin']['mean_avalanche']:g} (⟨s⟩) and "
                     f"1 ± {k['margin']['flow_rate']:g} (Q) (`{k['path']}`)",
                     "; ".join(f"{shape}: the levers need 1/{v['speedup']:.2f} of the "
                               "particle-steps per clog" for shape, v in k["shapes"].items())])
    g = rec.get("gas")
    if g and g.get("integrator"):
        rows.append(["energy-conserving gases", f"{g['integrator']}, Δt = {g['f']:g} × auto",
                     (f"energy within {g['max_rel_error']:.2g} over the run (bound "
                     f"{g['bound']:g})"),
                     (f"{g['rate']:.3g} particle-steps/s ({g['seconds_per_time_unit']:.3g} s per "
                     f"time unit for {g['grains']} cows, one thread)")])
    elif g:
        rows.append(["energy-conserving gases", "none measured",
                     f"no integrator kept the energy within {g['bound']:g}", "—"])
    if not rows:
        return "Nothing measured yet."
    return "\n\n".join([
        ("Derived from the tables above: the cheapest measured setting that meets the "
        "criterion (\"the same\" as the reference: within 1 %, or within 2σ where the "
        "errors could have seen a 5 % change — a difference the errors cannot resolve "
        "recommends nothing; cows also need the outline within the sweep radius and the "
        "area within 1 % of the finest; gases an energy error below the bound)."),
        _table(["use", "setting", "accuracy", "speed"], rows)])


def _md_machine(m, sections):
    rows = [["date", m["date"]], ["CPU", m["cpu"]], ["cores", m["cores"]],
            ["Python / NumPy", f"{m['python']} / {m['numpy']}"], ["numba", m["numba"]],
            ["threading layer", m["threading_layer"]], ["numba threads", m["numba_threads"]],
            ["command", f"`{m['command']}`"]]
    per = [[TITLES[k], v.get("measured_at", "—"), f"{_f(v.get('seconds'), '.0f')} s",
            "smoke" if v.get("smoke") else "full", f"`{v.get('command', '—')}`"]
           for k, v in sections.items() if k in MEASURED]
    return "\n\n".join([_table(["", ""], rows),
                        ("Each measured section, when and how it was last measured (`--only` "
                        "keeps the others from the previous run):"),
                        _table(["section", "measured", "took", "sizes", "command"], per)])
