"""Flow studies: steady discharge at constant head, one run per state point, and the Beverloo
fit of Q(D) per shape.

A sweep file with a ``[flow]`` section (instead of ``[campaign]``) runs, for each point of its
grid, a silo with reinjection for ``duration`` time units. With ``restart = "local"`` (the
default) a permanent clog is followed by a local restart, as in a campaign, and the rate is
that of the flowing periods (grains that clog easily — cows below ~10 d — still give a
rate); with ``restart = "none"`` the run ends at a permanent clog and is a full run directory
(spheropoly.silo_job.run_silo: trajectory, wall loads). The steady flow rate comes from
spheropoly.analysis.flow.steady_flow (the start-up transient cut by MSER-5, batch-means
error), pooled over the flowing periods when there are several. Seeds of a state point are
pooled by their inverse-variance weighted mean. Per shape,
the Beverloo law Q = C (D − k d)^{3/2} and its free-exponent form are fitted over the outlets
(three or more), and ``DIR/beverloo.json``, ``beverloo.csv`` and ``beverloo.png`` (Q^{2/3}
against D — a straight line where Beverloo holds — with both fits over the outlets they used)
are written. ``examples/beverloo_sweep.toml`` is a small study of this kind.

Rates in grains per time unit; outlets and diameters in the grains' length unit.
"""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.flow import fit_beverloo, periods_flow_rate
from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..silo_job import build_silo, run_silo
from .campaign import ClogRules, run_campaign

__all__ = ["FlowRules", "run_flow", "flow_row", "aggregate_flow", "beverloo_report"]


@dataclass(frozen=True)
class FlowRules:
    """How long each flow run discharges, and how often it saves a frame."""

    duration: float = 20.0  # discharge time with reinjection [time]
    save_every: int = 20000  # steps between frames (nothing else depends on it)
    # after a permanent clog: "local" lifts the arch and the flow goes on (the rate is that
    # of the flowing periods); "none" ends the run there (a full run directory with
    # trajectory and wall loads)
    restart: str = "local"

    def check(self, source="flow"):
        if self.restart not in ("local", "none"):
            raise ConfigError(f"{source} [restart]: {self.restart!r}; use 'local' or 'none'")
        if not (isinstance(self.duration, (int, float)) and not isinstance(self.duration, bool)
                and math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"{source} [duration]: must be a finite number > 0, got "
                              f"{self.duration!r}")
        if not (isinstance(self.save_every, int) and not isinstance(self.save_every, bool)
                and self.save_every >= 1):
            raise ConfigError(f"{source} [save_every]: must be a whole number ≥ 1, got "
                              f"{self.save_every!r}")
        return self


def run_flow(scene, run_dir, rules):
    """One steady-discharge run of ``scene`` into ``run_dir``; returns its summary."""
    if rules.restart == "local":
        return _flow_with_restarts(scene, run_dir, rules)
    scene = {**scene, "run": {**scene["run"], "reinject": True, "duration": rules.duration,
                              "save_every": rules.save_every}}
    result = run_silo(scene, run_dir, progress=False, overwrite=True)
    return result["summary"]


def _flow_with_restarts(scene, run_dir, rules):
    """A campaign that runs for ``duration`` whatever the clogs; the rate of its flowing
    periods (analysis.flow.periods_flow_rate)."""
    summary = run_campaign(scene, run_dir, ClogRules(clogs=10 ** 9, max_time=rules.duration,
                                                     restart="local"), overwrite=True)
    lines = (Path(run_dir) / "exits.csv").read_text().splitlines()[1:]
    ex = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, 3))
    periods = [ex[ex[:, 2] == a, 0] for a in np.unique(ex[:, 2])] if len(ex) else []
    q = periods_flow_rate(periods)
    silo = build_silo(summary["scene"])  # the same grains (nothing is simulated)
    mass = float(np.mean([sh.area for sh in silo.shapes])) * silo.grains.density
    return {"flow_rate": q, "exits": len(ex), "clogs": summary["clogs"],
            "mass_flow_rate": q["rate"] * mass,
            "ended_by": f"duration, {summary['clogs']} permanent clog(s) lifted",
            "timings": {"total_wall_seconds": summary["timings"]["wall_seconds"]}}


def flow_row(summary):
    """The runs.csv fields of a finished flow run."""
    q = summary["flow_rate"]
    return {"flow_rate": q["rate"], "flow_rate_error": q["error"], "exits": summary["exits"],
            # a campaign counts its permanent clogs; a run lists every clog with a flag
            "permanent_clogs": summary["clogs"] if isinstance(summary["clogs"], int)
            else sum(1 for c in summary["clogs"] if c["permanent"]),
            "transient_cut": q.get("cut", float("nan")),
            "mass_flow_rate": summary["mass_flow_rate"], "ended_by": summary["ended_by"],
            "wall_seconds": summary["timings"]["total_wall_seconds"]}


def aggregate_flow(members):
    """A state point's flow rate from its runs (seeds): inverse-variance weighted mean."""
    q = np.array([m["flow_rate"] for m in members], float)
    e = np.array([m["flow_rate_error"] for m in members], float)
    good = np.isfinite(q) & np.isfinite(e) & (e > 0)
    if not good.any():
        return {"flow_rate": float("nan"), "flow_rate_error": float("nan"), "seeds_used": 0}
    w = 1 / e[good] ** 2
    return {"flow_rate": float((w * q[good]).sum() / w.sum()),
            "flow_rate_error": float(1 / math.sqrt(w.sum())), "seeds_used": int(good.sum()),
            "mass_flow_rate": float(np.nanmean([m["mass_flow_rate"] for m in members])),
            "exits": int(sum(m["exits"] for m in members))}


def beverloo_report(aggregate, out, diameter=1.0):
    """Fit Beverloo per shape, write beverloo.json / .csv / .png into ``out``; returns the
    fits {shape: {"fixed": …, "free": …}} (a shape with too few outlets gets its reason)."""
    out = Path(out)
    shapes = list(dict.fromkeys(a["shape"] for a in aggregate))
    fits, table = {}, []
    for shape in shapes:
        pts = sorted((a for a in aggregate if a["shape"] == shape), key=lambda a: a["outlet"])
        d = [a["outlet"] for a in pts]
        q = [a["flow_rate"] for a in pts]
        e = [a["flow_rate_error"] for a in pts]
        table += [{"shape": shape, "outlet": a["outlet"], "flow_rate": a["flow_rate"],
                   "flow_rate_error": a["flow_rate_error"],
                   "flow_rate_2_3": a["flow_rate"] ** (2 / 3) if a["flow_rate"] > 0
                   else float("nan")} for a in pts]
        entry = {}
        for name, free in (("fixed", False), ("free", True)):
            try:
                entry[name] = fit_beverloo(d, q, e, diameter=diameter, free_exponent=free)
            except (ValueError, RuntimeError) as exc:
                entry[name] = {"error": str(exc)}
        fits[shape] = entry
    write_text_atomic(out / "beverloo.json", json.dumps(fits, indent=2))
    write_csv_atomic(out / "beverloo.csv", table,
                     ["shape", "outlet", "flow_rate", "flow_rate_error", "flow_rate_2_3"])
    _plot(aggregate, fits, shapes, out / "beverloo.png")
    return fits


def _plot(aggregate, fits, shapes, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..viz.figure import save_figure
    from ..viz.silo_plots import COLORS

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for k, shape in enumerate(shapes):
        colour = COLORS[k % len(COLORS)]
        pts = sorted((a for a in aggregate if a["shape"] == shape), key=lambda a: a["outlet"])
        d = np.array([a["outlet"] for a in pts])
        q = np.array([a["flow_rate"] for a in pts])
        e = np.array([a["flow_rate_error"] for a in pts])
        y = np.where(q > 0, q, np.nan) ** (2 / 3)
        ax.errorbar(d, y, yerr=np.nan_to_num(2 / 3 * e / np.where(q > 0, q, np.nan) * y),
                    fmt="o", color=colour, capsize=3, label=shape)
        for name, style in (("fixed", "-"), ("free", "--")):
            fit = fits[shape].get(name, {})
            if "C" not in fit or fit.get("at_bound"):
                if fit.get("at_bound"):
                    ax.plot([], [], style, color=colour,
                            label=f"{shape}: free exponent not determined by these outlets")
                continue
            x = np.linspace(min(fit["outlets"]), max(fit["outlets"]), 100)
            model = fit["C"] * np.clip(x - fit["k"] * fit["diameter"], 0, None) ** fit["n"]
            text = (f"{shape}: C = {fit['C']:.3g}, k = {fit['k']:.2f} ± {fit['k_error']:.2f}"
                    + (f", n = {fit['n']:.2f} ± {fit['n_error']:.2f}" if name == "free"
                       else ", n = 3/2") + f"; χ²/dof = {fit['chi2']:.1f}/{fit['dof']}")
            ax.plot(x, model ** (2 / 3), style, color=colour, lw=1.2, label=text)
    ax.set_xlabel("outlet D [grain diameters]")
    ax.set_ylabel("Q^(2/3)  [(grains/time)^(2/3)]")
    ax.set_title("Beverloo: Q^(2/3) is linear in D where Q = C (D − k d)^(3/2)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)
