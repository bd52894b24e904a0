"""Section 4, clogging campaigns against Δt and k_n: Q and ⟨s⟩."""

import math
import tempfile
from pathlib import Path

import numpy as np

from ..analysis.clogging import pooled_flow_rate
from ..errors import ConfigError, SimulationError
from ..io.run_dir import write_csv_atomic
from .agreement import RESOLUTION, _converged_from, compare
from .common import _auto_dt, _failure, _finite, one_thread
from .draw import _empty, _f, _fig, _log_x, _pct, _plt, _table
from .silo_flow import SILO_MODEL


# ---- 4. clogging campaigns ------------------------------------------------------------
CAMPAIGN_SCENE = {"silo": {"width": 12.0, "height": 30.0, "outlet": 3.0},
                  "grains": {"count": 200, "diameter": 1.0, "dispersion": 0.1, "shape": "disk"},
                  "model": dict(SILO_MODEL), "run": {"seed": 1}}


def _campaign(f, kn, sizes, sleep_after=0.0):
    """One clogging campaign (local restarts) at Δt = f × auto and k_n; returns its numbers."""
    import csv

    from ..io.scene_file import resolve_scene
    from ..studies.scene_run import build_silo
    from ..studies.campaign import ClogRules, run_campaign

    scene = resolve_scene({**CAMPAIGN_SCENE, "model": {**CAMPAIGN_SCENE["model"], "kn": kn}})
    silo = build_silo(scene)
    scene["run"]["dt"] = f * _auto_dt(silo.sim.model, list({id(s): s for s in silo.shapes}
                                                          .values()))
    rules = ClogRules(clogs=sizes.campaign_clogs, max_time=sizes.campaign_time, restart="local",
                      sleep_after=sleep_after)
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as folder:
        s = run_campaign(scene, folder, rules)
        with open(Path(folder) / "avalanches.csv") as fh:
            records = list(csv.DictReader(fh))
    q, q_err, _ = pooled_flow_rate([float(r["avalanche"]) for r in records],
                                   [float(r["avalanche_duration"]) for r in records])
    t = s["timings"]
    return {"dt": s["dt"], "Q": q, "Q_error": q_err, "mean_avalanche": s["mean_avalanche"],
            "mean_avalanche_error": s["mean_avalanche_error"], "clogs": s["clogs"],
            "ended_by": s["ended_by"], "discharge_time": s["discharge_time"],
            "exits": s["exits"], "kernel_seconds": t["kernel_seconds"],
            "particle_steps": t["particle_steps"],
            "ns_per_particle_step": 1e9 * t["kernel_seconds"] / max(1, t["particle_steps"]),
            "wall_seconds": t["wall_seconds"]}


@one_thread
def measure_silo(sizes, tick=lambda label: None):
    """Section 4: Q and ⟨s⟩ of short campaigns (W = 12, D = 3, 200 disks) at (f, k_n)."""
    rows = []
    points = [(f, kn, 0.0) for f, kn in sizes.campaign_points]
    if sizes.sleep_point is not None:
        points.append(tuple(sizes.sleep_point))
    for f, kn, sleep in points:
        row = {"f": f, "kn": kn, "sleep_after": sleep, "status": "ok", "note": ""}
        try:
            row.update(_campaign(f, kn, sizes, sleep_after=sleep))
        except (SimulationError, ConfigError) as exc:
            row["status"], row["note"] = _failure(exc)
        rows.append(row)
        tick(f"campaign f={f:g} kn={kn:.0e}" + (f" sleep {sleep:g}" if sleep else ""))
    return {"scene": CAMPAIGN_SCENE, "clogs": sizes.campaign_clogs,
            "max_time": sizes.campaign_time, "rows": rows}


def _grid_rows(r):
    """The campaigns of the (Δt, k_n) grid that finished (not the sleep_after comparison)."""
    return [x for x in r["rows"] if x["status"] == "ok" and not x.get("sleep_after")]


def _figure_silo(r, stage):
    from ..viz.figure import save_figure

    plt = _plt()
    rows = _grid_rows(r)
    kn0 = min({x["kn"] for x in rows}, key=lambda k: abs(math.log(k / 1e5))) if rows else 1e5
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.0))
    for col, (key, err, ylabel) in enumerate((("Q", "Q_error", "flow rate Q [grains/time]"),
                                              ("mean_avalanche", "mean_avalanche_error",
                                               "mean avalanche ⟨s⟩ [grains]"))):
        for kn in sorted({x["kn"] for x in rows}):
            line = sorted((x for x in rows if x["kn"] == kn and _finite(x.get(key))),
                          key=lambda x: x["f"])
            if line and (len(line) >= 2 or kn == kn0):
                axes[0, col].errorbar([x["f"] for x in line], [x[key] for x in line],
                                      yerr=[x.get(err) or 0 for x in line], fmt="o-",
                                      capsize=3, label=f"k_n = {kn:.0e}")
        _log_x(axes[0, col], [x["f"] for x in rows])
        axes[0, col].set_xlabel("Δt / Δt_auto [-]")
        axes[0, col].set_ylabel(ylabel)
        for f in sorted({x["f"] for x in rows}):
            line = sorted((x for x in rows if x["f"] == f and _finite(x.get(key))),
                          key=lambda x: x["kn"])
            if len(line) >= 2:
                axes[1, col].errorbar([x["kn"] for x in line], [x[key] for x in line],
                                      yerr=[x.get(err) or 0 for x in line], fmt="o-",
                                      capsize=3, label=f"Δt = {f:g} × auto")
        _log_x(axes[1, col], [x["kn"] for x in rows], "{:.0e}")
        axes[1, col].set_xlabel("k_n [force/length]")
        axes[1, col].set_ylabel(ylabel)
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        _empty(ax)
    fig.suptitle(f"Clogging campaigns: W = 12 d, D = 3 d, 200 disks, {r['clogs']} clogs each "
                 "(bars: 1σ)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, stage / "bench_silo.png")
    fields = ["f", "kn", "sleep_after", "status", "dt", "Q", "Q_error", "mean_avalanche",
              "mean_avalanche_error", "clogs", "discharge_time", "kernel_seconds",
              "wall_seconds", "ns_per_particle_step"]
    write_csv_atomic(stage / "bench_silo.csv", [{k: x.get(k) for k in fields}
                                                for x in r["rows"]], fields)


def _silo_text(r):
    """Interpretation of section 4 from its numbers: the Δt line and the k_n line."""
    ok = [x for x in _grid_rows(r) if _finite(x.get("Q"))]
    if not ok:
        return "No campaign finished."
    text = []
    kns = [k for k in sorted({x["kn"] for x in ok})
           if len([x for x in ok if x["kn"] == k]) >= 2]
    if kns:
        kn0 = min(kns, key=lambda k: abs(math.log(k / 1e5)))
        line = sorted((x for x in ok if x["kn"] == kn0), key=lambda x: x["f"])
        ref = line[0]
        for key, name, tol in (("Q", "Q", 0.01), ("mean_avalanche", "⟨s⟩", 0.0)):
            verdict = {x["f"]: compare(x, ref, key=key, tol=tol) for x in line[1:]}
            same, off, blind = ([f"{f:g}" for f, v in verdict.items() if v == kind]
                                for kind in ("same", "differs", "unresolved"))
            text.append(f"At k_n = {kn0:.0e}, {name} at Δt = {ref['f']:g} × auto is "
                        f"{_f(ref[key], '.3g')}; it is the same (to within errors that would "
                        f"see a {RESOLUTION * 100:g} % change) "
                        + (f"at Δt = {', '.join(same)} × auto" if same else "at no other Δt")
                        + (f", differs at {', '.join(off)} × auto" if off else "")
                        + (f", and cannot be told apart at {', '.join(blind)} × auto (errors "
                           f"above {RESOLUTION * 100:g} %)" if blind else "") + ".")
    at_auto = [x for x in ok if x["f"] == 1.0]
    if len(at_auto) >= 2:
        ref = max(at_auto, key=lambda x: x["kn"])
        for key, name, tol in (("Q", "Q", 0.01), ("mean_avalanche", "⟨s⟩", 0.0)):
            start = _converged_from(at_auto, ref, key=key, tol=tol)
            soft = min(at_auto, key=lambda x: x["kn"])
            text.append(f"At Δt = auto, {name} is the same (resolved to {RESOLUTION * 100:g} %) as "
                        f"its value at the stiffest k_n = {ref['kn']:.0e} ({_f(ref[key], '.3g')}) "
                        + (f"from k_n = {start['kn']:.0e} up" if start else
                           "at no softer k_n")
                        + f"; at k_n = {soft['kn']:.0e} it is {_f(soft[key], '.3g')}.")
    rel = [x["mean_avalanche_error"] / x["mean_avalanche"] for x in ok
           if _finite(x.get("mean_avalanche_error")) and x["mean_avalanche"]]
    if rel:
        text.append(f"With {r['clogs']} clogs per point ⟨s⟩ is known to ~"
                    f"{_pct(float(np.median(rel)))}: only changes larger than that are "
                    "resolved here.")
    for x in (x for x in r["rows"] if x.get("sleep_after") and x["status"] == "ok"):
        base = next((y for y in ok if y["f"] == x["f"] and y["kn"] == x["kn"]), None)
        if base is None:
            continue
        verdict = compare(x, base, key="mean_avalanche", tol=0.0)
        text.append(f"With `sleep_after = {x['sleep_after']:g}` the same campaign gives ⟨s⟩ = "
                    f"{_f(x['mean_avalanche'], '.3g')} ± {_f(x['mean_avalanche_error'], '.2g')}"
                    f" against {_f(base['mean_avalanche'], '.3g')} ± "
                    f"{_f(base['mean_avalanche_error'], '.2g')} without "
                    + {"same": "(the same, resolved)", "differs": "(**different beyond 2σ**)",
                       "unresolved": f"(within 2σ, but the errors could not see a "
                                     f"{RESOLUTION * 100:g} % change)"}[verdict]
                    + f", in {_f(x['wall_seconds'] / base['wall_seconds'], '.2g')}× the wall "
                    "time.")
    return " ".join(text)


def _md_silo(r):
    rows = []
    for x in r["rows"]:
        point = [f"{x['f']:g}", f"{x['kn']:.0e}",
                 f"{x['sleep_after']:g}" if x.get("sleep_after") else "off"]
        if x["status"] != "ok":
            rows.append(point + [x["status"], x["note"]] + ["—"] * 5)
            continue
        rows.append(point + [_f(x["dt"], ".3g"),
                             f"{_f(x['Q'], '.3g')} ± {_f(x['Q_error'], '.2g')}",
                             (f"{_f(x['mean_avalanche'], '.3g')} ± "
                             f"{_f(x['mean_avalanche_error'], '.2g')}"),
                             f"{x['clogs']} ({x['ended_by']})", _f(x["discharge_time"], ".3g"),
                             _f(x["kernel_seconds"], ".3g"), _f(x["wall_seconds"], ".3g")])
    return "\n\n".join([
        (f"Clogging campaigns (`run_campaign`, local restarts, {r['clogs']} permanent clogs or "
        f"{r['max_time']:g} time units): a silo 12 d wide, outlet 3 d, 200 disks "
        "(d = 1 ± 10 %), the contact model of section 2. Q pooled over the avalanches "
        "(Σ(s − 1)/ΣT, ratio-estimator error); ⟨s⟩ ± its standard error; `sleep_after`: "
        "ClogRules.sleep_after (a silo at rest that long ends the clog without simulating "
        "the rest of rest_time); one numba thread."),
        _table(["Δt / auto", "k_n", "sleep_after", "Δt", "Q ± σ [grains/time]", "⟨s⟩ ± σ",
                "clogs", "discharge time", "kernel s", "wall s"], rows),
        _fig("bench_silo.png", "flow rate and mean avalanche size against time step and "
             "stiffness"),
        _silo_text(r)])
