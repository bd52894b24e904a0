"""Section 2, stiffness: the constant-head silo of disks against k_n (overlaps, Q, cost)."""

import math
import time

import numpy as np

from ..analysis.flow_rate import periods_flow_rate
from ..errors import ConfigError, SimulationError, SpheropolyError
from ..io.run_dir import write_csv_atomic
from ..model import ContactModel
from ..scenes.silo import GrainMix, Silo, SiloGeometry
from ..shapes import disk
from .agreement import _converged_from
from .common import _auto_dt, _failure, _finite, _mark, _rate, _slope, one_thread
from .draw import _empty, _f, _fig, _log_x, _pct, _plt, _table


# ---- constant-head silo --------------------------------------------------------------
SILO_MODEL = {"normal": "spring-dashpot", "tangential": "cundall-strack", "restitution": 0.3,
              "mu": 0.5}


def _silo_model(kn):
    return ContactModel(kn=kn, **SILO_MODEL)


#: Constant-head silos (width W, outlet D [d]): disks (section 2) and cows (section 3, wider:
#: cows clog a 6 d outlet within seconds).
DISK_SILO = {"width": 12.0, "outlet": 6.0}
COW_SILO = {"width": 16.0, "outlet": 8.0}


def _flow_silo(shape, count, model, dt_factor=1.0, width=12.0, outlet=6.0, seed=1):
    """A silo W = ``width``, D = ``outlet`` [d], 40 d high, ``count`` grains of ``shape``
    (d = 1 ± 10 %), reinjection on (constant head), Δt = ``dt_factor`` × auto; not filled."""
    geometry = SiloGeometry(width=width, height=40.0, outlet=outlet)
    mix = GrainMix(shapes=[(shape, 1.0)], count=count, diameter=1.0, dispersion=0.1,
                   labels=[shape.name])
    probe = Silo(geometry, mix, model, seed=seed, reinject=True)
    dt = dt_factor * _auto_dt(model, list({id(s): s for s in probe.shapes}.values()))
    return Silo(geometry, mix, model, dt=dt, seed=seed, reinject=True)


def _disk_overlaps(sim):
    """Grain–grain overlaps δ [length] of the disk contacts now (δ = r_i + r_j − |x_i − x_j|)."""
    c = sim.contact_forces()
    i, j = c["i"][~c["wall"]], c["j"][~c["wall"]]
    if not len(i):
        return np.zeros(0)
    r = np.array([s.radius for s in sim.unique_shapes])[sim.shape_of]
    return r[i] + r[j] - np.hypot(*(sim.positions[i] - sim.positions[j]).T)


def run_flow(silo, duration, overlaps=False, check_every=0.05, no_exit_time=2.0):
    """Fill ``silo``, open it and discharge at constant head for ``duration`` [time]; a
    permanent clog (no exit for ``no_exit_time``) is lifted (a local restart) and the flow goes
    on. Returns Q ± error [grains/time], lifts, overlaps / d (disks), cost."""
    wall = time.perf_counter()
    silo.fill()
    fill_seconds = time.perf_counter() - wall
    silo.open()
    sim = silo.sim
    mark, periods, seen, last, lifts = _mark(sim), [[]], 0, 0.0, 0
    worst, total, samples = 0.0, 0.0, 0
    while sim.time - silo.t_open < duration:
        sim.run(until=sim.time + check_every)
        silo.recycle()
        now = sim.time - silo.t_open
        times = sim.exit_events()["time"]
        new = times[seen:] - silo.t_open
        seen = len(times)
        if len(new):
            periods[-1].extend(new.tolist())
            last = float(new[-1])
        elif now - last > no_exit_time:
            silo.lift(silo.arch_grains())
            periods.append([])
            last, lifts = now, lifts + 1
        if overlaps and now > 1.0:
            delta = _disk_overlaps(sim) / silo.grains.diameter
            if len(delta):
                worst = max(worst, float(delta.max()))
                total, samples = total + float(delta.sum()), samples + len(delta)
    flow = periods_flow_rate([p for p in periods if len(p)])
    q, err = flow["rate"], flow["error"]
    out = {"Q": q, "Q_error": err, "exits": seen, "lifts": lifts, "dt": sim.dt,
           "kernel_seconds": sim.timings["kernel_seconds"] - mark[0],
           "particle_steps": sim.timings["particle_steps"] - mark[1],
           "ns_per_particle_step": 1e9 * _rate(sim, mark), "fill_seconds": fill_seconds,
           "wall_seconds": time.perf_counter() - wall, "threads": sim.threads_in_use(),
           "kn": sim.model.kn}
    if overlaps:
        out.update(max_overlap=worst, mean_overlap=total / samples if samples else None)
    return out


def _auto_kn_silo(count):
    """The section-2 silo with k_n = "auto" — through a scene's ``model.kn``
    (studies.scene_run), else ``ContactModel(kn="auto")`` — or None with the reason it is not
    accepted."""
    from ..io.scene_file import resolve_scene
    from ..studies.scene_run import build_silo

    scene = {"silo": {**DISK_SILO, "height": 40.0},
             "grains": {"count": count, "diameter": 1.0, "dispersion": 0.1, "shape": "disk"},
             "model": {**SILO_MODEL, "kn": "auto"}, "run": {"seed": 1, "reinject": True}}
    try:
        silo = build_silo(resolve_scene(scene))
        return silo, "accepted through a scene's model.kn = \"auto\" (studies.scene_run.build_silo)"
    except (SpheropolyError, TypeError, ValueError) as exc:
        scene_error = str(exc).splitlines()[0][:100]
    try:
        model = ContactModel(kn="auto", **SILO_MODEL)
        return (_flow_silo(disk(0.5), count, model, **DISK_SILO),
                "accepted by ContactModel(kn=\"auto\")")
    except (SpheropolyError, TypeError, ValueError) as exc:
        model_error = str(exc).splitlines()[0][:100]
    return None, f"not accepted yet — scene: {scene_error}; ContactModel: {model_error}"


@one_thread
def measure_stiffness(sizes, tick=lambda label: None):
    """Section 2: k_n on a constant-head silo of disks (``DISK_SILO``, Δt = auto)."""
    rows = []
    for kn in sizes.kns:
        row = {"kn": kn, "label": f"{kn:.0e}", "auto": False, "status": "ok", "note": ""}
        try:
            row.update(run_flow(_flow_silo(disk(0.5), sizes.flow_grains, _silo_model(kn),
                                           **DISK_SILO), sizes.flow_time, overlaps=True))
        except (SimulationError, ConfigError) as exc:
            row["status"], row["note"] = _failure(exc)
        rows.append(row)
        tick(f"stiffness {kn:.0e}")
    silo, auto_status = _auto_kn_silo(sizes.flow_grains)
    if silo is not None:
        row = {"kn": _finite(silo.sim.model.kn), "label": "auto", "auto": True,
               "status": "ok", "note": ""}
        try:
            row.update(run_flow(silo, sizes.flow_time, overlaps=True))
        except (SpheropolyError, TypeError, ValueError) as exc:
            row["status"], row["note"] = _failure(exc) if isinstance(
                exc, (SimulationError, ConfigError)) else ("failed", str(exc)[:160])
        rows.append(row)
    tick("stiffness auto")
    good = [r for r in rows if not r["auto"] and _finite(r.get("Q"))]
    ref = max(good, key=lambda r: r["kn"]) if good else None
    for r in rows:
        if ref is not None and _finite(r.get("Q")):
            r["dQ"] = r["Q"] - ref["Q"]
            r["dQ_rel"] = r["dQ"] / ref["Q"]
            r["dQ_error"] = math.hypot(r["Q_error"] or 0.0, ref["Q_error"] or 0.0) \
                if r is not ref else r["Q_error"]
    return {"grains": sizes.flow_grains, **DISK_SILO, "time": sizes.flow_time,
            "model": SILO_MODEL,
            "reference_kn": ref["kn"] if ref else None, "auto_kn": auto_status, "rows": rows}


def _figure_stiffness(r, stage):
    from ..viz.figure import save_figure

    plt = _plt()
    rows = [x for x in r["rows"] if _finite(x.get("Q")) and not x["auto"]]
    auto = [x for x in r["rows"] if x["auto"] and _finite(x.get("Q")) and _finite(x.get("kn"))]
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.0))
    kn = [x["kn"] for x in rows]
    axes[0].errorbar(kn, [x["Q"] for x in rows], yerr=[x["Q_error"] or 0 for x in rows],
                     fmt="o-", capsize=3, label="disks, Δt = auto")
    for x in auto:
        axes[0].errorbar([x["kn"]], [x["Q"]], yerr=[x["Q_error"] or 0], fmt="s", color="k",
                         capsize=3, label="k_n = auto")
    _log_x(axes[0], kn, "{:.0e}")
    axes[0].set_xlabel("k_n [force/length]")
    axes[0].set_ylabel("steady flow rate Q [grains/time]")
    axes[0].set_title(f"W = {r['width']:g} d, D = {r['outlet']:g} d, constant head", fontsize=9)
    axes[1].loglog(kn, [x["max_overlap"] for x in rows], "o-", label="max over run")
    axes[1].loglog(kn, [x["mean_overlap"] for x in rows], "s--", label="mean over contacts")
    _log_x(axes[1], kn, "{:.0e}")
    axes[1].set_xlabel("k_n [force/length]")
    axes[1].set_ylabel("grain–grain overlap δ / d [-]")
    axes[1].set_title("overlaps in the discharging silo", fontsize=9)
    ref = [x for x in rows if _finite(x.get("dQ")) is not None]
    axes[2].errorbar([x["kernel_seconds"] for x in ref], [abs(x["dQ"]) for x in ref],
                     yerr=[x["dQ_error"] or 0 for x in ref], fmt="o", capsize=3)
    for x in ref:
        axes[2].annotate(f"{x['kn']:.0e}", (x["kernel_seconds"], abs(x["dQ"])), fontsize=7,
                         xytext=(3, 3), textcoords="offset points")
    axes[2].set_xscale("log")
    from matplotlib.ticker import NullFormatter

    axes[2].xaxis.set_minor_formatter(NullFormatter())
    axes[2].set_xlabel(f"kernel wall time for {r['time']:g} time units [s]")
    axes[2].set_ylabel("|Q − Q(stiffest)| [grains/time]")
    axes[2].set_title("Pareto (labels: k_n; bars: 1σ combined)", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        _empty(ax)
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, stage / "bench_stiffness.png")
    fields = ["label", "kn", "auto", "status", "dt", "Q", "Q_error", "dQ", "dQ_error",
              "max_overlap", "mean_overlap", "exits", "lifts", "kernel_seconds",
              "ns_per_particle_step"]
    write_csv_atomic(stage / "bench_stiffness.csv", [{k: x.get(k) for k in fields}
                                                     for x in r["rows"]], fields)


def _md_stiffness(r):
    rows = []
    for x in r["rows"]:
        label = (f"auto → {_f(x.get('kn'), '.2g')} *(auto)*" if x["auto"]
                 else f"{x['kn']:.0e}")
        if x["status"] != "ok":
            rows.append([label, x["status"], x["note"]] + ["—"] * 7)
            continue
        rows.append([label, _f(x["dt"], ".3g"), f"{x['Q']:.3g} ± {_f(x['Q_error'], '.2g')}",
                     f"{_f(x.get('dQ'), '+.2g')} ± {_f(x.get('dQ_error'), '.2g')}",
                     _f(x["max_overlap"], ".2e"), _f(x["mean_overlap"], ".2e"),
                     x["lifts"], _f(x["kernel_seconds"], ".3g"),
                     _f(x["ns_per_particle_step"], ".3g"), x.get("threads", "—")])
    good = [x for x in r["rows"] if not x["auto"] and _finite(x.get("Q"))]
    text = []
    if good:
        ref = max(good, key=lambda x: x["kn"])
        soft = _converged_from(good, ref) or ref
        softest = min(good, key=lambda x: x["kn"])
        text.append(f"Against the stiffest k_n = {ref['kn']:.0e} (Q = {ref['Q']:.3g} ± "
                    f"{_f(ref['Q_error'], '.2g')}), the flow rate stops changing (within 1 %, or "
                    f"within 2σ where the errors would see a 5 % change) from k_n = "
                    f"{soft['kn']:.0e} up "
                    f"({_pct(soft.get('dQ_rel'))} off, at {_f(soft['max_overlap'], '.2g')} d "
                    f"deepest overlap); at k_n = {softest['kn']:.0e} it is "
                    f"{_pct(softest.get('dQ_rel'))} off.")
        lo, hi = min(good, key=lambda x: x["kn"]), ref
        if lo is not hi and _finite(lo.get("max_overlap")) and _finite(hi.get("max_overlap")):
            text.append(f"The deepest overlap falls from {lo['max_overlap']:.2g} d to "
                        f"{hi['max_overlap']:.2g} d over the range (slope "
                        f"{_slope([x['kn'] for x in good], [x['max_overlap'] for x in good]):.2f}"
                        " on log–log: −1 for a static load, −1/2 for impacts), while the cost "
                        f"per time unit grows {hi['kernel_seconds'] / lo['kernel_seconds']:.2g}×"
                        " (Δt ∝ k_n^−1/2).")
    text.append(f"k_n = \"auto\": {r['auto_kn']}.")
    return "\n\n".join([
        (f"A silo {r['width']:g} d wide with an outlet of {r['outlet']:g} d, {r['grains']} disks "
        f"(d = 1 ± 10 %), reinjection at the top (constant head), spring–dashpot e = "
        f"{r['model']['restitution']}, Cundall–Strack μ = {r['model']['mu']}, Δt = auto, "
        f"{r['time']:g} time units of discharge; Q from the exit times (start-up cut by "
        "MSER-5, batch-means error; pooled over the flowing periods where a clog was "
        "lifted); overlaps over every grain–grain contact sampled each "
        "0.05 time units after t = 1; one numba thread (a silo of a few hundred grains runs "
        "fastest on one; spheropoly.thread_tuner). ΔQ = Q − Q(stiffest)."),
        _table(["k_n", "Δt", "Q ± σ [grains/time]", "ΔQ ± σ", "max δ/d", "mean δ/d",
                "lifted clogs", "kernel s", "ns/particle-step", "threads"], rows),
        _fig("bench_stiffness.png", "flow rate, overlaps and cost against stiffness"),
        " ".join(text)])
