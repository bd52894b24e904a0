"""Flow studies: steady discharge at constant head, one run per state point, and the laws of
Q(D) per curve (a shape, with any other grid key).

A sweep file with a ``[flow]`` section (instead of ``[campaign]``) runs, for each point of its
grid, a silo with reinjection for ``duration`` time units — and, with ``target_error``, on
from its checkpoint until the rate is known that well with its blocking error at the plateau,
or ``max_duration``. ``width_rule = "mankoc"`` makes every silo at least max(2.5 D, D + 30 d)
wide with its grain count scaled by the width (``mankoc_width``). With ``restart = "local"``
(the default) a permanent clog is followed by a local restart, as in a campaign, and the rate
is that of the flowing periods (grains that clog easily — cows below ~10 d — still give a
rate), and the grains at the outlet are sampled for the outlet profiles
(spheropoly.studies.outlet_study); with ``restart = "none"`` the run ends at a permanent clog
and is a full run directory (spheropoly.studies.scene_run.run_silo: trajectory, wall loads). The
steady flow rate comes from spheropoly.analysis.flow_rate (MSER-5 cut of the start-up, blocking
error of the intervals, pooled over the flowing periods). Seeds of a state point are pooled
by their inverse-variance weighted mean, the error widened by the Birge ratio where they
scatter more than their errors say; a point without a rate keeps its row with the reason, and
a feed-limited point (more than MAX_BACKLOG of the grains waiting for reinjection: the head
was not kept) is reported and left out of the fits. Per curve, the laws of
spheropoly.analysis.flow_laws (Beverloo's 3/2 law, a free exponent, Mankoc's and Janda's
forms) are fitted over the outlets, and ``DIR/beverloo.json``, ``beverloo.csv`` and
``beverloo.png`` (Q^{2/3} and Q/D^{3/2} against D with every law) are written.
``examples/beverloo_disks.toml`` is a paper-size study of this kind,
``examples/beverloo_sweep.toml`` a small one.

Rates in grains per time unit; outlets and diameters in the grains' length unit.
"""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.flow_rate import periods_flow_rate
from ..analysis.flow_laws import FORMULAS, LAWS, fit_flow_law
from ..analysis.outlet_profile import OutletProfile
from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from .scene_run import build_silo, run_silo
from .campaign import ClogRules, run_campaign

__all__ = ["FLOW_LAWS", "FlowRules", "aggregate_flow", "beverloo_report", "fit_label", "flow_row",
           "run_flow"]


#: A point whose runs kept more than this share of their grains waiting for reinjection
#: did not keep its head: it is reported and left out of the fits.
MAX_BACKLOG = 0.02

@dataclass(frozen=True)
class FlowRules:
    """How long each flow run discharges, how wide its silo is, how often it saves a frame."""

    duration: float = 20.0  # discharge time with reinjection [time]; the least with target_error
    save_every: int = 20000  # steps between frames (nothing else depends on it)
    # after a permanent clog: "local" lifts the arch and the flow goes on (the rate is that
    # of the flowing periods); "none" ends the run there (a full run directory with
    # trajectory and wall loads)
    restart: str = "local"
    # > 0: a run goes on past ``duration`` until the relative error of its rate is at most
    # this, with the blocking error at its plateau (the run is longer than the exits'
    # correlation time), or until max_duration [-]
    target_error: float = 0.0
    max_duration: float = 0.0  # the longest run with target_error [time]; 0: 5 × duration
    # "mankoc": every silo at least max(2.5 D, D + 30 d) wide, where the flow rate does not
    # depend on the width (Mankoc et al. 2007 after Nedderman), with its grain count scaled
    # by the width so that the head stays; "none": the scene's width
    width_rule: str = "none"

    def check(self, source="flow"):
        if self.restart not in ("local", "none"):
            raise ConfigError(f"{source} [restart]: {self.restart!r}; use 'local' or 'none'")
        if self.width_rule not in ("none", "mankoc"):
            raise ConfigError(f"{source} [width_rule]: {self.width_rule!r}; use 'mankoc' "
                              "(wide enough for every outlet) or 'none' (the scene's width)")
        for name, low in (("duration", "> 0"), ("target_error", "≥ 0"),
                          ("max_duration", "≥ 0")):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
                math.isfinite(value) and (value > 0 if low == "> 0" else value >= 0)
            if not ok:
                raise ConfigError(f"{source} [{name}]: must be a finite number {low}, got "
                                  f"{value!r}")
        if 0 < self.max_duration < self.duration:
            raise ConfigError(f"{source} [max_duration]: {self.max_duration} is shorter than "
                              f"duration {self.duration}; give at least duration (or 0)")
        if self.target_error > 0 and self.restart != "local":
            raise ConfigError(f"{source} [target_error]: needs restart = 'local' (a run that "
                              "is extended continues from its checkpoint)")
        if not (isinstance(self.save_every, int) and not isinstance(self.save_every, bool)
                and self.save_every >= 1):
            raise ConfigError(f"{source} [save_every]: must be a whole number ≥ 1, got "
                              f"{self.save_every!r}")
        return self

    @property
    def longest(self):
        """The longest a run may discharge [time]."""
        if self.target_error <= 0:
            return self.duration
        return self.max_duration or 5 * self.duration


def mankoc_width(scene):
    """``scene`` (resolved) with the silo at least max(2.5 D, D + 30 d) wide and the grain
    count scaled by the width (the same head); unchanged when it is wide enough."""
    silo, grains = scene["silo"], scene["grains"]
    d = float(grains["diameter"])
    need = max(2.5 * silo["outlet"], silo["outlet"] + 30 * d)
    if silo["width"] >= need:
        return scene
    count = int(round(grains["count"] * need / silo["width"]))
    return {**scene, "silo": {**silo, "width": float(need)},
            "grains": {**grains, "count": count}}


def run_flow(scene, run_dir, rules):
    """One steady-discharge run of ``scene`` into ``run_dir``; returns its summary."""
    if rules.restart == "local":
        return _flow_with_restarts(scene, run_dir, rules)
    scene = {**scene, "run": {**scene["run"], "reinject": True, "duration": rules.duration,
                              "save_every": rules.save_every}}
    result = run_silo(scene, run_dir, progress=False, overwrite=True)
    return result["summary"]


def _rate(run_dir):
    lines = (Path(run_dir) / "exits.csv").read_text().splitlines()[1:]
    ex = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, 3))
    periods = [ex[ex[:, 2] == a, 0] for a in np.unique(ex[:, 2])] if len(ex) else []
    return periods_flow_rate(periods), len(ex)


def _flow_with_restarts(scene, run_dir, rules):
    """A campaign that runs for ``duration`` whatever the clogs — and, with a target error,
    on until its rate is known that well (each extension continues from the checkpoint, to
    the length the measured error asks for) — then the rate of its flowing periods
    (analysis.flow_rate.periods_flow_rate) and the outlet profiles over the same window."""
    length, extensions = rules.duration, 0
    while True:
        # resume=True from the first call: a run interrupted (a worker lost, a node down)
        # goes on from its checkpoint; with none there it starts afresh
        summary = run_campaign(scene, run_dir,
                               ClogRules(clogs=10 ** 9, max_time=length, restart="local"),
                               resume=True, outlet_profile=True)
        q, exits = _rate(run_dir)
        rel = q["error"] / q["rate"] if q["rate"] > 0 else float("nan")
        done = (rules.target_error <= 0 or length >= rules.longest
                or (np.isfinite(rel) and rel <= rules.target_error
                    and q.get("converged", True)))
        if done:
            break
        # the error falls as 1/√T: ask for the length it needs, at least a quarter more
        need = length * (rel / rules.target_error) ** 2 * 1.1 if np.isfinite(rel) else 2 * length
        length = float(min(rules.longest, max(1.25 * length, need)))
        extensions += 1
    silo = build_silo(summary["scene"])  # the same grains (nothing is simulated)
    mass = float(np.mean([sh.area for sh in silo.shapes])) * silo.grains.density
    profile = _outlet_profile(run_dir, q)
    rel = q["error"] / q["rate"] if q["rate"] > 0 else float("nan")
    return {"flow_rate": q, "exits": exits, "clogs": summary["clogs"],
            "target_reached": bool(rules.target_error <= 0 or (
                np.isfinite(rel) and rel <= rules.target_error)),
            "mass_flow_rate": q["rate"] * mass, "grain_mass": mass,
            "discharge_time": summary["discharge_time"],
            "reinjection_backlog": summary.get("reinjection_backlog", 0.0),
            "extensions": extensions, "outlet_profile": profile,
            "silo_width": summary["scene"]["silo"]["width"],
            "grains": summary["scene"]["grains"]["count"],
            "ended_by": f"duration, {summary['clogs']} permanent clog(s) lifted",
            "timings": {"total_wall_seconds": summary["timings"]["wall_seconds"],
                        "particle_steps": summary["timings"]["particle_steps"]}}


def _outlet_profile(run_dir, q):
    """The outlet profiles of a flow run over its steady window (after the transient cut);
    writes outlet_profile.csv; returns the outlet's numbers for the summary."""
    path = Path(run_dir) / "outlet_profile.npz"
    if not path.is_file():
        return {}
    with np.load(path) as data:
        profile = OutletProfile.from_arrays(data)
    cut = q["cut"] if np.isfinite(q["cut"]) else 0.0
    r = profile.result(cut=cut)
    if "phi" in r:
        write_csv_atomic(Path(run_dir) / "outlet_profile.csv",
                         [{"x": x, "phi": p, "phi_error": pe, "v": v, "v_error": ve,
                           "grains_seen": n} for x, p, pe, v, ve, n in zip(
                               r["x"], r["phi"], r["phi_error"], r["v"], r["v_error"],
                               r["grains_seen"])],
                         ["x", "phi", "phi_error", "v", "v_error", "grains_seen"])
    return r


def flow_row(summary, folder=None):
    """The runs.csv fields of a finished flow run. With its ``folder``, a run with local
    restarts gets its rate recomputed from its exits.csv by this version's rules (a study
    does not depend on the version that ran each run)."""
    q = summary["flow_rate"]
    restarts = "lifted" in str(summary.get("ended_by", ""))  # made by _flow_with_restarts
    if folder is not None and restarts and (Path(folder) / "exits.csv").is_file():
        fresh, _ = _rate(folder)
        mass = summary.get("grain_mass")
        if mass is None and np.isfinite(q.get("rate", float("nan"))) and q["rate"] > 0:
            mass = summary["mass_flow_rate"] / q["rate"]
        if mass is not None:
            summary = {**summary, "mass_flow_rate": fresh["rate"] * mass}
        q = fresh
    backlog = summary.get("reinjection_backlog")
    if backlog is None:
        # runs made before the backlog was sampled, and runs without restarts (a run
        # directory): the grains waiting at their end
        acc = summary.get("accounting")
        if acc is None and folder is not None and (Path(folder) / "campaign.json").is_file():
            acc = json.loads((Path(folder) / "campaign.json").read_text())["accounting"]
        if acc is not None:
            backlog = acc["waiting_for_reinjection"] / max(acc["inserted"], 1)
    return {"flow_rate": q["rate"], "flow_rate_error": q["error"], "exits": summary["exits"],
            "reinjection_backlog": float("nan") if backlog is None else float(backlog),
            # a campaign counts its permanent clogs; a run lists every clog with a flag
            "permanent_clogs": summary["clogs"] if isinstance(summary["clogs"], int)
            else sum(1 for c in summary["clogs"] if c["permanent"]),
            "transient_cut": q.get("cut", float("nan")),
            "mass_flow_rate": summary["mass_flow_rate"], "ended_by": summary["ended_by"],
            "wall_seconds": summary["timings"]["total_wall_seconds"],
            "correlation_time": q.get("correlation_time", float("nan")),
            "converged": q.get("converged", ""),
            "discharge_time": summary.get("discharge_time", float("nan")),
            **{f"outlet_{k}": summary.get("outlet_profile", {}).get(k, float("nan"))
               for k in ("v0", "v0_error", "phi0", "phi0_error", "flux", "flux_error",
                         "number_flux", "number_flux_error")}}


def aggregate_flow(members):
    """A state point's flow rate from its runs (seeds).

    The runs with a rate and an error are pooled by their inverse-variance weighted mean; when
    they scatter more than their errors say (Birge ratio R = √(χ²/(k − 1)) > 1 over k seeds)
    the error is multiplied by R (Birge, Phys. Rev. 40 (1932) 207), so that it covers the
    scatter between the seeds; the plain standard error of the seeds' rates is reported
    beside as ``seed_scatter_error``. A point with no usable run keeps its row: rate NaN and
    ``reason`` saying why (every key is always present, so a table of points never breaks)."""
    q = np.array([m["flow_rate"] for m in members], float)
    e = np.array([m["flow_rate_error"] for m in members], float)
    good = np.isfinite(q) & np.isfinite(e) & (e > 0)
    mass = np.array([m.get("mass_flow_rate", float("nan")) for m in members], float)
    row = {"flow_rate": float("nan"), "flow_rate_error": float("nan"),
           "seeds_used": int(good.sum()), "birge_ratio": float("nan"), "excluded": False,
           "reinjection_backlog": float("nan"),
           "seed_scatter_error": float("nan"),
           "mass_flow_rate": float("nan"), "exits": int(sum(int(m.get("exits") or 0)
                                                            for m in members)),
           "reason": ""}
    if not good.any():
        row["reason"] = ("no run gave a steady flow rate (too few exits between clogs: "
                         "the grains jam at this outlet)")
        return row
    w = 1 / e[good] ** 2
    mean = float((w * q[good]).sum() / w.sum())
    err = float(1 / math.sqrt(w.sum()))
    k = int(good.sum())
    if k > 1:
        birge = math.sqrt(float((w * (q[good] - mean) ** 2).sum()) / (k - 1))
        row["birge_ratio"] = birge
        row["seed_scatter_error"] = float(q[good].std(ddof=1) / math.sqrt(k))
        err *= max(1.0, birge)
    ratio = mass[good] / q[good]  # mass per grain of each run
    row.update(flow_rate=mean, flow_rate_error=err,
               mass_flow_rate=mean * float(np.nanmean(ratio)) if np.isfinite(ratio).any()
               else float("nan"))
    if k < len(members):
        row["reason"] = f"{len(members) - k} of {len(members)} runs without a steady rate"
    known = [b for b in (float(m.get("reinjection_backlog", float("nan"))) for m in members)
             if math.isfinite(b)]
    backlog = max(known, default=float("nan"))
    row["reinjection_backlog"] = backlog
    if backlog > MAX_BACKLOG:
        row["excluded"] = True
        row["reason"] = (f"feed-limited: {100 * backlog:.0f} % of the grains waited for room "
                         "at the top, so the head was not kept; left out of the fits")
    return row


#: The laws of Q(D) fitted per shape (spheropoly.analysis.flow_laws), in the report's order.
FLOW_LAWS = ("beverloo", "free", "mankoc", "janda")


def beverloo_report(aggregate, out, diameter=1.0):
    """Fit every law of FLOW_LAWS per shape over the outlets with a flow rate; write
    beverloo.json / .csv / .png into ``out``; returns the fits {shape: {law: fit}} (a law
    that cannot be fitted gets {"error": reason}). Points without a rate stay in the CSV with
    their reason and are left out of the fits."""
    out = Path(out)
    shapes = list(dict.fromkeys(_series(a) for a in aggregate))
    fits, table = {}, []
    for shape in shapes:
        pts = sorted((a for a in aggregate if _series(a) == shape), key=lambda a: a["outlet"])
        fitted = [a for a in pts if not a.get("excluded")]
        d = [a["outlet"] for a in fitted]
        q = [a["flow_rate"] for a in fitted]
        e = [a["flow_rate_error"] for a in fitted]
        table += [{"shape": a["shape"], "series": shape, "outlet": a["outlet"], "flow_rate": a["flow_rate"],
                   "flow_rate_error": a["flow_rate_error"],
                   "flow_rate_2_3": a["flow_rate"] ** (2 / 3) if a["flow_rate"] > 0
                   else float("nan"), "reason": a.get("reason", "")} for a in pts]
        entry = {}
        for law in FLOW_LAWS:
            try:
                entry[law] = fit_flow_law(d, q, e, law, diameter=diameter)
            except (ValueError, RuntimeError) as exc:
                entry[law] = {"law": law, "formula": FORMULAS[law], "error": str(exc)}
        fits[shape] = entry
    write_text_atomic(out / "beverloo.json", json.dumps(fits, indent=2))
    write_csv_atomic(out / "beverloo.csv", table,
                     ["shape", "series", "outlet", "flow_rate", "flow_rate_error",
                      "flow_rate_2_3", "reason"])
    _plot(aggregate, fits, shapes, out / "beverloo.png")
    return fits


def _series(point):
    """The curve a point belongs to (studies.sweep.series_label), or its shape."""
    return point.get("series") or point["shape"]


def fit_label(fit):
    """One line for a fitted law: its parameters ± errors and χ²/dof."""
    names = fit.get("params") or LAWS[fit["law"]][1]
    parts = [f"{n} = {fit[n]:.3g} ± {fit[n + '_error']:.2g}" for n in names]
    bound = f" ({', '.join(fit['at_bound'])} at bound)" if fit.get("at_bound") else ""
    return ", ".join(parts) + f"; χ²/dof = {fit['chi2']:.1f}/{fit['dof']}" + bound


def _plot(aggregate, fits, shapes, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analysis.flow_laws import flow_law_value
    from ..viz.figure import save_figure
    from ..viz.silo_plots import COLORS

    styles = {"beverloo": "-", "free": "--", "mankoc": ":", "janda": "-."}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12.5, 5.0))
    for k, shape in enumerate(shapes):
        colour = COLORS[k % len(COLORS)]
        pts = sorted((a for a in aggregate if _series(a) == shape), key=lambda a: a["outlet"])
        d = np.array([a["outlet"] for a in pts], float)
        q = np.array([a["flow_rate"] for a in pts], float)
        e = np.array([a["flow_rate_error"] for a in pts], float)
        left_out = np.array([bool(a.get("excluded")) for a in pts])
        ok = np.isfinite(q) & (q > 0)
        y = np.where(ok, q, np.nan) ** (2 / 3)
        for sel, face, text in ((ok & ~left_out, colour, "measured"),
                                (ok & left_out, "none", "left out: feed-limited")):
            if not sel.any():
                continue
            ax.errorbar(d[sel], y[sel], yerr=(2 / 3 * e / q * y)[sel], fmt="o", ms=4,
                        color=colour, mfc=face, capsize=3, label=f"{shape} ({text})")
            ax2.errorbar(d[sel], (q / d ** 1.5)[sel], yerr=(e / d ** 1.5)[sel], fmt="o", ms=4,
                         color=colour, mfc=face, capsize=3, label=f"{shape} ({text})")
        for miss in d[~ok]:
            ax.axvline(miss, color=colour, lw=0.6, alpha=0.4)
        for law, style in styles.items():
            fit = fits[shape].get(law, {})
            if "C" not in fit:
                continue
            x = np.linspace(min(fit["outlets"]), max(fit["outlets"]), 200)
            model = flow_law_value(fit, x)
            label = f"{shape} {law}: {fit_label(fit)}"
            ax.plot(x, model ** (2 / 3), style, color=colour, lw=1.1, label=label)
            ax2.plot(x, model / x ** 1.5, style, color=colour, lw=1.1)
    ax.set_xlabel("outlet D [grain diameters]")
    ax.set_ylabel("Q^(2/3)  [(grains/time)^(2/3)]")
    ax.set_title("Q^(2/3) against D: a straight line where Q = C (D − k d)^(3/2)", fontsize=10)
    ax2.set_xlabel("outlet D [grain diameters]")
    ax2.set_ylabel("Q / D^(3/2)  [grains / time / d^(3/2)]")
    ax2.set_title("Q / D^(3/2): flat for D^(3/2) without corrections", fontsize=10)
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if handles:  # nothing to name when no point has a rate
        # the fits' legend under both panels, never over the data: the figure grows with it
        lines = len(labels)
        height = 5.0 + 0.16 * lines
        fig.set_size_inches(12.5, height)
        fig.legend(handles, labels, loc="lower center", fontsize=7, ncol=1, frameon=False)
        fig.tight_layout(rect=(0, (0.16 * lines + 0.25) / height, 1, 1))
    else:
        fig.tight_layout()
    save_figure(fig, path)
