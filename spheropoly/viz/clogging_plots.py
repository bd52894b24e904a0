"""Plots of a jamming study, each written with the CSV of the data behind it.

* ``mean_avalanche.png`` / ``.csv``: ⟨s⟩ against the outlet D per shape, error bars = standard
  error, log scale, with the Thomas–Durian fit ln⟨s⟩ = a + bD² drawn over the outlets it used
  (three outlets or more);
* ``jamming.png`` / ``.csv``: J_N(D) = P(s < N) per shape for each N, Wilson 95 % intervals;
* ``ccdf.png`` / ``.csv``: the avalanche size CCDF P(S ≥ s) of every state point.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..analysis.clogging import avalanche_ccdf, fit_mean_avalanche
from ..io.run_dir import write_csv_atomic, write_text_atomic
from .figure import save_figure
from .silo_plots import COLORS

__all__ = ["save_clogging_plots"]


def _points(aggregate, shape):
    """A shape's state points, by outlet, and their outlets [grain diameters]."""
    pts = sorted((a for a in aggregate if a["shape"] == shape), key=lambda a: a["outlet"])
    return pts, np.array([a["outlet"] for a in pts], float)


def save_clogging_plots(aggregate, out, jamming_n=(10, 30, 100)):
    """Write the three plots and their CSVs into ``out``; returns the fits per shape."""
    out = Path(out)
    shapes = list(dict.fromkeys(a["shape"] for a in aggregate))
    fits = {}
    # ⟨s⟩(D)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    table = []
    for k, shape in enumerate(shapes):
        pts, d = _points(aggregate, shape)
        m = np.array([a["mean_avalanche"] for a in pts], float)
        e = np.array([a["mean_avalanche_error"] for a in pts], float)
        colour = COLORS[k % len(COLORS)]
        ax.errorbar(d, m, yerr=np.nan_to_num(e), fmt="o", color=colour, capsize=3,
                    label=f"{shape}")
        table += [{"shape": shape, "outlet": a["outlet"], "clogs": a["clogs"],
                   "mean_avalanche": a["mean_avalanche"],
                   "mean_avalanche_error": a["mean_avalanche_error"]} for a in pts]
        good = np.isfinite(e) & (e > 0) & (m > 0)
        if good.sum() >= 3:
            fit = fit_mean_avalanche(d[good], m[good], e[good])
            fits[shape] = fit
            x = np.linspace(d[good].min(), d[good].max(), 100)
            a, b = fit["params"]["a"], fit["params"]["b"]
            ax.plot(x, np.exp(a + b * x ** 2), color=colour, lw=1.2,
                    label=f"{shape}: ln⟨s⟩ = {a:.2f} + {b:.3f} D²")
    ax.set_yscale("log")
    ax.set_xlabel("outlet D [grain diameters]")
    ax.set_ylabel("mean avalanche ⟨s⟩ [grains]")
    ax.set_title("Mean avalanche size between clogs (± standard error)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "mean_avalanche.png")
    write_csv_atomic(out / "mean_avalanche.csv", table,
               ["shape", "outlet", "clogs", "mean_avalanche", "mean_avalanche_error"])
    write_text_atomic(out / "fits.json", json.dumps(fits, indent=2))
    # J_N(D)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    table = []
    styles = ["o-", "s--", "^:"]
    for k, shape in enumerate(shapes):
        pts, d = _points(aggregate, shape)
        for q, n in enumerate(jamming_n):
            j = np.array([a[f"J_{n}"] for a in pts], float)
            lo = np.array([a[f"J_{n}_low"] for a in pts], float)
            hi = np.array([a[f"J_{n}_high"] for a in pts], float)
            # (a Wilson bound equals J to rounding at J = 0 or 1)
            ax.errorbar(d, j, yerr=[np.clip(j - lo, 0, None), np.clip(hi - j, 0, None)],
                        fmt=styles[q % 3], capsize=3,
                        color=COLORS[k % len(COLORS)], label=f"{shape}, N = {n}")
            table += [{"shape": shape, "outlet": a["outlet"], "N": n, "J": a[f"J_{n}"],
                       "low": a[f"J_{n}_low"], "high": a[f"J_{n}_high"], "clogs": a["clogs"]}
                      for a in pts]
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("outlet D [grain diameters]")
    ax.set_ylabel("J_N = P(avalanche < N)")
    ax.set_title("Jamming probability (Wilson 95 % intervals)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, out / "jamming.png")
    write_csv_atomic(out / "jamming.csv", table,
                     ["shape", "outlet", "N", "J", "low", "high", "clogs"])
    # CCDFs
    fig, ax = plt.subplots(figsize=(6, 4.2))
    table = []
    for k, a in enumerate(sorted(aggregate, key=lambda a: (a["shape"], a["outlet"]))):
        if not a["sizes"]:
            continue
        s, p = avalanche_ccdf(a["sizes"])
        colour = COLORS[shapes.index(a["shape"]) % len(COLORS)]
        ax.step(s, p, where="post", color=colour,
                alpha=0.45 + 0.55 * (k % 3) / 2, label=f"{a['shape']}, D = {a['outlet']:g}")
        table += [{"shape": a["shape"], "outlet": a["outlet"], "s": int(x), "ccdf": float(y)}
                  for x, y in zip(s, p)]
    ax.set_yscale("log")
    ax.set_xlabel("avalanche size s [grains]")
    ax.set_ylabel("P(S ≥ s)")
    ax.set_title("Avalanche size distributions")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "ccdf.png")
    write_csv_atomic(out / "ccdf.csv", table, ["shape", "outlet", "s", "ccdf"])
    return fits
