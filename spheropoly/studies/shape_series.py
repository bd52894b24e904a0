"""A shape series: how readily each shape clogs and how fast it flows, side by side.

Two finished sweeps over the same shapes, made with ``spheropoly sweep`` — a clogging study
(``[campaign]``: ⟨s⟩(D) per shape, clogging.json with the Thomas–Durian and power laws fitted to
the avalanches) and a flow study (``[flow]``: Q(D) per shape, beverloo.json) — are read and put
together per shape (``examples/shape_series_clogging.toml`` and ``shape_series_flow.toml``):

* ⟨s⟩ at each outlet, the Thomas–Durian law ln⟨s⟩ = a + bD² and the outlet D₁₀₀ at which it
  gives ⟨s⟩ = 100 grains (analysis.clogging_laws.outlet_at_mean, with its error from the
  fit's covariance): one number that orders the shapes by how readily they clog;
* Beverloo's C and k (Q = C (D − k d)^{3/2}, grains per unit time, outlet and d in grain
  diameters), its χ²/dof, and the free exponent n;
* the orderings by D₁₀₀ and by C, each neighbour pair marked resolved where the two values
  differ by more than twice their combined error.

Shapes that need other silos (cows flow only through outlets of 10–24 d,
``examples/beverloo_cows.toml``) come from further flow sweeps: each shape's flow figures are
those of the first flow folder that holds it.

Writes ``shape_series.json`` / ``.csv`` / ``.png`` and ``provenance.json`` (this command and
the provenance of every sweep) into ``out``.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..analysis.clogging_laws import outlet_at_mean
from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic

__all__ = ["shape_series_report", "SERIES_MEAN"]

#: ⟨s⟩ [grains] at which the outlets of the shapes are compared (D₁₀₀).
SERIES_MEAN = 100.0

#: A difference is "resolved" when it exceeds this many combined standard errors.
RESOLVED_Z = 2.0

_NEEDED = {"clogging": ("aggregate.csv", "clogging.json", "provenance.json"),
           "flow": ("aggregate.csv", "beverloo.json", "provenance.json")}


def _read(folder, kind):
    folder = Path(folder)
    for name in _NEEDED[kind]:
        if not (folder / name).is_file():
            study = "[campaign]" if kind == "clogging" else "[flow]"
            raise ConfigError(f"{folder}: no {name}; give the folder of a finished {study} "
                              f"sweep (spheropoly sweep FILE --out {folder})")
    rows = list(csv.DictReader(open(folder / "aggregate.csv")))
    fits = json.loads((folder / _NEEDED[kind][1]).read_text())
    return rows, fits, json.loads((folder / "provenance.json").read_text())


def _f(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _clogging_entry(shape, rows, laws):
    pts = sorted((r for r in rows if (r.get("series") or r["shape"]) == shape),
                 key=lambda r: _f(r["outlet"]))
    entry = {"outlets": [_f(r["outlet"]) for r in pts], "clogs": [int(r["clogs"]) for r in pts],
             "mean_avalanche": [_f(r["mean_avalanche"]) for r in pts],
             "mean_avalanche_error": [_f(r["mean_avalanche_error"]) for r in pts]}
    td = laws.get("laws", {}).get("thomas-durian")
    if td is None:
        entry["reason"] = laws.get("skipped", {}).get("thomas-durian", "no Thomas–Durian fit")
        entry["D_at_mean"] = entry["D_at_mean_error"] = float("nan")
        return entry
    d, err = outlet_at_mean(td, SERIES_MEAN)
    weights = laws.get("akaike_weights", {})
    entry.update(thomas_durian={k: td["params"][k] for k in ("a", "b")},
                 thomas_durian_errors={k: td["errors"][k] for k in ("a", "b")},
                 thomas_durian_chi2=td["chi2"], thomas_durian_dof=td["dof"],
                 thomas_durian_weight=weights.get("thomas-durian", float("nan")),
                 preferred=laws.get("preferred"), D_at_mean=d, D_at_mean_error=err,
                 D_at_mean_extrapolated=bool(entry["outlets"]) and math.isfinite(d) and not (
                     min(entry["outlets"]) <= d <= max(entry["outlets"])))
    return entry


def _flow_entry(shape, rows, fits):
    pts = sorted((r for r in rows if (r.get("series") or r["shape"]) == shape),
                 key=lambda r: _f(r["outlet"]))
    entry = {"outlets": [_f(r["outlet"]) for r in pts],
             "flow_rate": [_f(r["flow_rate"]) for r in pts],
             "flow_rate_error": [_f(r["flow_rate_error"]) for r in pts],
             "excluded": [r.get("excluded") == "True" or bool(r.get("reason")) for r in pts]}
    law = fits.get(shape, {})
    bev, free = law.get("beverloo", {}), law.get("free", {})
    if "C" not in bev:
        entry["reason"] = bev.get("error", "no Beverloo fit")
        return entry
    entry.update(C=bev["C"], C_error=bev["C_error"], k=bev["k"], k_error=bev["k_error"],
                 beverloo_chi2=bev["chi2"], beverloo_dof=bev["dof"], beverloo=bev,
                 n=free.get("n", float("nan")) if "C" in free else float("nan"),
                 n_error=free.get("n_error", float("nan")) if "C" in free else float("nan"),
                 n_at_bound=list(free.get("at_bound", [])))
    return entry


def _ordering(entries, key):
    """Shapes by ``key`` (ascending) with, for each neighbour pair, the z of the difference
    and whether it is resolved (|z| > RESOLVED_Z)."""
    known = [(s, e[key], e[key + "_error"]) for s, e in entries.items()
             if math.isfinite(e.get(key, float("nan")))]
    known.sort(key=lambda t: t[1])
    steps = []
    for (s1, v1, e1), (s2, v2, e2) in zip(known, known[1:]):
        spread = math.hypot(e1, e2)
        z = (v2 - v1) / spread if math.isfinite(spread) and spread > 0 else math.nan
        steps.append({"from": s1, "to": s2, "z": z, "resolved": bool(z > RESOLVED_Z)})
    return {"order": [s for s, _, _ in known], "steps": steps}


def _series_of(rows):
    return list(dict.fromkeys(r.get("series") or r["shape"] for r in rows))


def shape_series_report(clogging_dir, flow_dir, out, command=None, started=None):
    """Put a clogging sweep and a flow sweep of the same shapes together (module docstring);
    returns the report dict. ``flow_dir``: one folder, or a list of them (each shape's flow
    figures from the first that holds it). Shapes in only one of the studies keep the half
    they have."""
    import time

    from ..io.provenance import record_invocation

    t0 = time.time() if started is None else started
    flow_dirs = [flow_dir] if isinstance(flow_dir, (str, Path)) else list(flow_dir)
    clog_rows, clog_laws, clog_prov = _read(clogging_dir, "clogging")
    flows = [(folder, *_read(folder, "flow")) for folder in flow_dirs]
    # the runs not finished yet (runs.csv of each sweep): a shape with none finished keeps
    # its row, with the reason
    pending = {}
    for folder in (clogging_dir, *flow_dirs):
        runs = Path(folder) / "runs.csv"
        for r in (csv.DictReader(open(runs)) if runs.is_file() else []):
            if r.get("status") != "done":
                key = (str(folder), r["shape"])
                pending[key] = pending.get(key, 0) + 1
    shapes = list(dict.fromkeys(_series_of(clog_rows)
                                + [s for _, rows, _, _ in flows for s in _series_of(rows)]
                                + [shape for _, shape in pending]))
    if not shapes:
        raise ConfigError(f"{clogging_dir}, {', '.join(map(str, flow_dirs))}: no state "
                          "points; finish the sweeps first")
    # each shape's flow folder: the first that holds rows of it (or runs still to come)
    flow_of = {}
    for shape in shapes:
        flow_of[shape] = next((f for f in flows if shape in _series_of(f[1])), None) or next(
            (f for f in flows if (str(f[0]), shape) in pending), flows[0])
    # the provenance key of each flow folder: "flow", then "flow (cow)" by the shapes it gives
    keys = ["flow"] + [_extra_key(folder, flow_of) for folder, *_ in flows[1:]]
    report = {"shapes": {}, "mean_compared": SERIES_MEAN, "resolved_z": RESOLVED_Z,
              "sources": {"clogging": str(clogging_dir),
                          **{k: str(f[0]) for k, f in zip(keys, flows)}}}
    for shape in shapes:
        folder_f, flow_rows, flow_fits, _ = flow_of[shape]
        entry = {"clogging": _clogging_entry(shape, clog_rows, clog_laws.get(shape, {})),
                 "flow": _flow_entry(shape, flow_rows, flow_fits)}
        if folder_f != flow_dirs[0]:
            entry["flow"]["source"] = str(folder_f)
        for kind, folder in (("clogging", clogging_dir), ("flow", folder_f)):
            left = pending.get((str(folder), shape), 0)
            if left:
                entry[kind]["unfinished_runs"] = left
                if not entry[kind]["outlets"]:
                    entry[kind]["reason"] = f"no finished run yet ({left} in runs.csv)"
        report["shapes"][shape] = entry
    report["ordering"] = {
        "clogging": _ordering({s: e["clogging"] for s, e in report["shapes"].items()},
                              "D_at_mean"),
        "flow": _ordering({s: e["flow"] for s, e in report["shapes"].items()}, "C")}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "shape_series.json", json.dumps(report, indent=2, default=float))
    write_csv_atomic(out / "shape_series.csv", _table(report), list(_table(report)[0]))
    _plot(report, out / "shape_series.png")
    sources = {"clogging": clog_prov, **{k: f[3] for k, f in zip(keys, flows)}}
    record_invocation(out, command or "spheropoly shape-series " + " ".join(
        map(str, [clogging_dir, *flow_dirs])) + f" --out {out}", t0, time.time() - t0,
        sources=sources)
    return report


def _extra_key(folder, flow_of):
    """The provenance key of a further flow folder, by the shapes it gives: "flow (cow)"."""
    given = [s for s, f in flow_of.items() if f[0] == folder]
    return f"flow ({', '.join(given) or Path(folder).name})"


def _table(report):
    rows = []
    for shape, e in report["shapes"].items():
        c, f = e["clogging"], e["flow"]
        rows.append({"shape": shape,
                     "clog_outlets": " ".join(f"{d:g}" for d in c.get("outlets", [])),
                     "clogs_per_point": min(c["clogs"]) if c.get("clogs") else "",
                     "td_a": c.get("thomas_durian", {}).get("a", ""),
                     "td_b": c.get("thomas_durian", {}).get("b", ""),
                     "td_b_error": c.get("thomas_durian_errors", {}).get("b", ""),
                     "D_at_100": c.get("D_at_mean", ""), "D_at_100_error":
                     c.get("D_at_mean_error", ""),
                     "flow_outlets": " ".join(f"{d:g}" for d in f.get("outlets", [])),
                     "C": f.get("C", ""), "C_error": f.get("C_error", ""), "k": f.get("k", ""),
                     "k_error": f.get("k_error", ""),
                     "beverloo_chi2_dof": (f"{f['beverloo_chi2']:.3g}/{f['beverloo_dof']}"
                                           if "C" in f else ""),
                     "n": f.get("n", ""), "n_error": f.get("n_error", ""),
                     "reason": "; ".join(x for x in (c.get("reason"), f.get("reason")) if x)})
    return rows


def _plot(report, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analysis.flow_laws import flow_law_value
    from ..viz.figure import save_figure
    from ..viz.silo_plots import COLORS

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12.5, 5.0))
    for k, (shape, e) in enumerate(report["shapes"].items()):
        colour = COLORS[k % len(COLORS)]
        c, f = e["clogging"], e["flow"]
        if c.get("outlets"):
            d = np.array(c["outlets"])
            label = shape
            if math.isfinite(c.get("D_at_mean", float("nan"))):
                label += f" (D₁₀₀ = {c['D_at_mean']:.2f} ± {c['D_at_mean_error']:.2f})"
            ax.errorbar(d, c["mean_avalanche"], yerr=np.nan_to_num(c["mean_avalanche_error"]),
                        fmt="o", ms=4, color=colour, capsize=3, label=label)
            if "thomas_durian" in c:
                x = np.linspace(d.min(), d.max(), 200)
                p = c["thomas_durian"]
                ax.plot(x, np.exp(p["a"] + p["b"] * x * x), "-", color=colour, lw=1.0)
        if f.get("outlets"):
            d = np.array(f["outlets"])
            q, err = np.array(f["flow_rate"]), np.array(f["flow_rate_error"])
            label = shape
            if "C" in f:
                label += f" (C = {f['C']:.2f} ± {f['C_error']:.2f}, k = {f['k']:.2f} ± " \
                         f"{f['k_error']:.2f})"
            ok = np.isfinite(q) & (q > 0)
            out = np.array(f.get("excluded", [False] * len(d)), dtype=bool)
            ax2.errorbar(d[ok & ~out], q[ok & ~out], yerr=np.nan_to_num(err[ok & ~out]),
                         fmt="o", ms=4, color=colour, capsize=3, label=label)
            if (ok & out).any():  # left out of the fit (feed-limited): hollow
                ax2.errorbar(d[ok & out], q[ok & out], yerr=np.nan_to_num(err[ok & out]),
                             fmt="o", ms=4, mfc="white", color=colour, capsize=3)
            if "C" in f:
                x = np.linspace(min(f["beverloo"]["outlets"]), max(f["beverloo"]["outlets"]),
                                200)
                ax2.plot(x, flow_law_value(f["beverloo"], x), "-", color=colour, lw=1.0)
    ax.set_yscale("log")
    ax.axhline(report["mean_compared"], color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("outlet D [grain diameters]")
    ax.set_ylabel("mean avalanche ⟨s⟩ [grains]")
    ax.set_title("⟨s⟩(D) with ln⟨s⟩ = a + bD² (maximum likelihood); dotted: ⟨s⟩ = "
                 f"{report['mean_compared']:g}", fontsize=10)
    ax2.set_xlabel("outlet D [grain diameters]")
    ax2.set_ylabel("flow rate Q [grains / time]")
    ax2.set_title("Q(D) with Q = C (D − k d)^(3/2); hollow: left out of the fit", fontsize=10)
    for a in (ax, ax2):
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="upper left")
    fig.suptitle("Shapes of equal area (d = area-equivalent diameter)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)
