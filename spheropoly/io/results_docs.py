"""Numbers in the docs that come from files, by a command, never typed.

A paper-size study is kept in ``docs/results/<study>/``: its summary files (aggregate,
fits, profiles, pictures) and ``provenance.json`` (the command, its wall time, the machine),
copied there by ``spheropoly results collect DIR --as <study>``. A markdown page shows them
in generated blocks::

    <!-- results: beverloo-disks/fits -->
    …generated text…
    <!-- /results -->

``spheropoly results render`` rewrites every block of every page under ``docs/`` (and the
README) from the files; ``spheropoly results render --check`` lists the blocks that no longer
match their files (tests/test_results_docs.py fails on any). A block names a study and one of
the tables of RENDERERS.
"""

import csv
import json
import math
import re
import shutil
from pathlib import Path

from ..errors import ConfigError
from .run_dir import write_text_atomic

__all__ = ["RENDERERS", "check", "collect", "render", "render_block"]

#: The files of a study that are kept in docs/results/<study>/ (those that exist are copied).
KEPT = ("aggregate.csv", "runs.csv", "beverloo.json", "beverloo.csv", "beverloo.png",
        "outlet.json", "outlet.csv", "outlet.png", "mean_avalanche.png", "mean_avalanche.csv",
        "ccdf.png", "ccdf.csv", "jamming.png", "jamming.csv", "clogging.json", "provenance.json",
        "shape_series.json", "shape_series.csv", "shape_series.png", "janssen.json", "janssen.png", "janssen.csv",
        "stress_profile.csv", "table.csv", "verification.json")

_BLOCK = re.compile(r"(<!-- results: (?P<key>[\w./:-]+) -->\n)(?P<body>.*?)(<!-- /results -->)",
                    re.S)


def collect(study_dir, name, results_dir="docs/results"):
    """Copy a finished study's summary files (KEPT) into ``results_dir/name``; returns the
    paths copied. Nothing is copied when the study has no provenance.json (no command to cite)."""
    src = Path(study_dir)
    if not (src / "provenance.json").is_file():
        raise ConfigError(f"{src}: no provenance.json; run the study with `spheropoly sweep`, "
                          "`spheropoly janssen` or `spheropoly silo` (they record the command "
                          "and its wall time) before collecting it")
    dest = Path(results_dir) / name
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for file in KEPT:
        if (src / file).is_file():
            shutil.copy2(src / file, dest / file)
            copied.append(dest / file)
    return copied


def _num(x, fmt=".3g"):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "—"
    return format(x, fmt) if math.isfinite(x) else "—"


def _pm(value, error, fmt=".3g"):
    if _num(value, fmt) == "—":  # not measured: no error to give either
        return "—"
    return f"{_num(value, fmt)} ± {_num(error, '.2g')}"


def _load(folder, name):
    path = folder / name
    if name.endswith(".json"):
        return json.loads(path.read_text())
    return list(csv.DictReader(open(path)))


def _provenance(folder):
    rec = _load(folder, "provenance.json")
    first = rec["invocations"][0]
    m = first["machine"]
    work = rec.get("runs_wall_seconds")
    workers = first.get("workers")
    if work:  # a sweep: the work is in its runs, whichever invocations made them
        cost = (f"{rec.get('runs', '?')} runs, {_num(work / 3600, '.2g')} core-hours in them"
                + (f" (≈ {_num(work / 60 / workers, '.2g')} min on {workers} workers)"
                   if workers else ""))
    else:
        cost = f"{_num(rec['wall_seconds'] / 60, '.2g')} min"
    return (f"Made by `{first['command']}` ({first['started'][:10]}; {cost}) on "
            f"{m['cores']} cores ({m['cpu']}), spheropoly {m['spheropoly']}, "
            f"numba {m['numba']}.\n")


def _flow_points(folder):
    rows = _load(folder, "aggregate.csv")
    out = ["| shape | D | width W | Q ± error [grains/time] | seeds | Birge ratio | note |",
           "|---|---|---|---|---|---|---|"]
    runs = _load(folder, "runs.csv")
    for r in rows:
        widths = sorted({float(x["width"]) for x in runs if x["shape"] == r["shape"]
                         and float(x["outlet"]) == float(r["outlet"]) and x.get("width")})
        out.append(f"| {r['shape']} | {_num(r['outlet'], 'g')} | "
                   f"{', '.join(_num(w, 'g') for w in widths) or '—'} | "
                   f"{_pm(r['flow_rate'], r['flow_rate_error'], '.4g')} | {r['seeds_used']} | "
                   f"{_num(r['birge_ratio'], '.2f')} | {r.get('reason', '')} |")
    return "\n".join(out) + "\n"


def _flow_fits(folder):
    fits = _load(folder, "beverloo.json")
    out = ["| shape | law | parameters | χ²/dof | p | AIC | outlets |", "|---|---|---|---|---|---|---|"]
    for shape, laws in fits.items():
        for law, f in laws.items():
            if "C" not in f:
                out.append(f"| {shape} | {law} | not fitted: {f.get('error', '')} | | | | |")
                continue
            names = f.get("params") or [k[:-6] for k in f if k.endswith("_error")
                                        and k != "n_error" or k == "n_error" and law == "free"]
            params = ", ".join(f"{p} = {_pm(f[p], f[p + '_error'])}" for p in names)
            bound = f" ({', '.join(f['at_bound'])} at bound)" if f.get("at_bound") else ""
            out.append(f"| {shape} | {law}: `{f['formula']}` | {params}{bound} | "
                       f"{_num(f['chi2'], '.3g')}/{f['dof']} | {_num(f['p_value'], '.2g')} | "
                       f"{_num(f['aic'], '.3g')} | {_num(min(f['outlets']), 'g')}–"
                       f"{_num(max(f['outlets']), 'g')} ({len(f['outlets'])}) |")
    return "\n".join(out) + "\n"


def _flow_outlet(folder):
    rep = _load(folder, "outlet.json")
    out = ["| shape | D | v(0) ± error | v(0)/√(gD) | φ(0) ± error | collapse RMS | RMS where a "
           "centre can be | flux ∫φv dx/ā | counted Q | z | |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in rep["points"]:
        out.append(f"| {p.get('series', p['shape'])} | {_num(p['outlet'], 'g')} | "
                   f"{_pm(p['v0'], p['v0_error'])} "
                   f"| {_num(p['v0_over_sqrt_gD'], '.3f')} | "
                   f"{_pm(p['phi0'], p['phi0_error'])} | {_num(p['collapse_rms'], '.3f')} | "
                   f"{_num(p.get('collapse_rms_reachable'), '.3f')} | "
                   f"{_pm(p['flux'], p['flux_error'], '.4g')} | "
                   f"{_pm(p['flow_rate'], p['flow_rate_error'], '.4g')} | "
                   f"{_num(p['flux_z'], '.2f')} | "
                   f"{'left out of the fits: feed-limited' if p.get('excluded') else ''} |")
    lines = ["\n".join(out) + "\n"]
    for shape, f in rep["fits"].items():
        g = f.get("gamma", {})
        ph = f.get("phi0", {})
        b = f.get("v0_power", {})
        text = (f"- {shape}: v(0) = √(γ g D) with γ = {_pm(g.get('gamma'), g.get('gamma_error'))}"
                f" (χ²/dof = {_num(g.get('chi2'), '.3g')}/{g.get('dof', '—')}); v(0) = A D^β "
                f"with β = {_pm(b.get('beta'), b.get('beta_error'))} (χ²/dof = "
                f"{_num(b.get('chi2'), '.3g')}/{b.get('dof', '—')})")
        if "phi_inf" in ph:
            text += (f"; φ(0) = φ∞(1 − α₁ e^(−D/(2α₂d))) with φ∞ = "
                     f"{_pm(ph['phi_inf'], ph['phi_inf_error'])}, α₁ = "
                     f"{_pm(ph['alpha1'], ph['alpha1_error'])}, α₂ = "
                     f"{_pm(ph['alpha2'], ph['alpha2_error'])} (χ²/dof = "
                     f"{_num(ph['chi2'], '.3g')}/{ph['dof']})")
        text += (f"; largest collapse RMS at D ≥ 6: {_num(f.get('collapse_rms_max_D6'), '.3f')}"
                 f" ({_num(f.get('collapse_rms_reachable_max_D6'), '.3f')} over the bins a "
                 "grain's centre can occupy at the outlet plane);"
                 f" largest |z| of the flux check: {_num(f.get('flux_z_max'), '.2f')}\n")
        lines.append(text)
    return "".join(lines)


def _clog_points(folder):
    rows = _load(folder, "aggregate.csv")
    cmp = _load(folder, "clogging.json")
    out = ["| shape | D | clogs | ⟨s⟩ ± error | λ⟨s⟩ (tail) | J_10 | J_100 | Q between clogs |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tails = {t["outlet"]: t for t in cmp.get(r["shape"], {}).get("tails", [])}
        t = tails.get(float(r["outlet"]), {})
        rate = t.get("rate")
        scaled = rate * float(r["mean_avalanche"]) if rate else None
        out.append(f"| {r['shape']} | {_num(r['outlet'], 'g')} | {r['clogs']} | "
                   f"{_pm(r['mean_avalanche'], r['mean_avalanche_error'])} | "
                   f"{_num(scaled, '.2f')} | {_num(r['J_10'], '.2f')} | "
                   f"{_num(r['J_100'], '.2f')} | {_pm(r['flow_rate'], r['flow_rate_error'])} |")
    return "\n".join(out) + "\n"


def _clog_laws(folder):
    cmp = _load(folder, "clogging.json")
    out = ["| shape | law | parameters (max. likelihood) | ln L | AIC | Akaike weight | "
           "χ²/dof of the means |", "|---|---|---|---|---|---|---|"]
    for shape, c in cmp.items():
        for law, f in c["laws"].items():
            params = ", ".join(f"{k} = {_pm(v, f['errors'][k])}" for k, v in f["params"].items())
            out.append(f"| {shape} | {law} | {params} | {_num(f['loglike'], '.1f')} | "
                       f"{_num(f['aic'], '.1f')} | {_num(c['akaike_weights'][law], '.2g')} | "
                       f"{_num(f['chi2'], '.3g')}/{f['dof']} |")
    return "\n".join(out) + "\n"


def _janssen(folder):
    r = _load(folder, "janssen.json")
    a, st, j = r["apparent_mass_fit"], r["stress_fit"], r.get("stress_fit_janssen") or {}
    rows = [("apparent mass M_app = M∞(1 − e^(−M/M∞)), λ = M∞/(ρ_b W)",
             _pm(a["lambda"], a["lambda_error"]), f"{len(r['columns'])} columns"),
            ("stress profile, Janssen's form ρ_b g λ (1 − e^(−z/λ))",
             _pm(j.get("lambda"), j.get("lambda_error")),
             f"χ²/dof = {_num(j.get('chi2'), '.3g')}/{j.get('dof', '—')}"),
            ("stress profile, σ∞ and λ free", _pm(st["lambda"], st["lambda_error"]),
             f"σ∞ = {_pm(st['sigma_inf'], st['sigma_inf_error'])}"),
            ("σ∞ of the free fit read as ρ_b g λ",
             _pm(st.get("lambda_from_sigma_inf"), st.get("lambda_from_sigma_inf_error")), ""),
            ("Janssen's W/(2 μ K) with the mobilised wall friction",
             _num(r["lambda_janssen_mobilised"], ".3g"),
             f"μ_mob = {_num(r['mobilised_friction'], '.3f')}, K = {_pm(r['K'], r['K_error'])}"),
            ("Janssen's W/(2 μ K) with the nominal wall friction",
             _num(r["lambda_janssen_nominal"], ".3g"), f"μ_w = {_num(r['wall_friction'], 'g')}")]
    worst = max(abs(c["carried"] - 1.0) for c in r["columns"])
    out = [f"Seeds {', '.join(str(k) for k in r['seeds'])}; column width "
           f"{_num(r['width'], 'g')}, bulk density ρ_b = {_num(r['bulk_density'], '.3f')}; "
           f"bottom and side walls carry each column's weight to {_num(100 * worst, '.2g')} %."
           "\n",
           "| measure of λ | λ [length] | |", "|---|---|---|"]
    out += [f"| {a_} | {b_} | {c_} |" for a_, b_, c_ in rows]
    return "\n".join(out) + "\n"


def _sources(folder):
    """The sweeps a combined study was made from: their commands and the work in their runs."""
    rec = _load(folder, "provenance.json")
    parts = []
    for kind, src in rec["invocations"][-1].get("sources", {}).items():
        commands = list(dict.fromkeys(i["command"] for i in src.get("invocations", [])))
        work = src.get("runs_wall_seconds")
        parts.append(f"the {kind} sweep {', then '.join(f'`{c}`' for c in commands)}"
                     + (f" ({src.get('runs', '?')} runs, {_num(work / 3600, '.2g')} core-hours "
                        "in them)" if work else ""))
    return ("Put together by `" + rec["invocations"][-1]["command"] + "` from "
            + " and ".join(parts) + ".\n\n") if parts else ""


def _shape_series(folder):
    rep = _load(folder, "shape_series.json")
    mean = _num(rep["mean_compared"], "g")
    out = [f"| shape | outlets of ⟨s⟩ | clogs per point | b of ln⟨s⟩ = a + bD² | D where ⟨s⟩ = "
           f"{mean} | outlets of Q | C | k | χ²/dof | free n |", "|---" * 10 + "|"]
    for shape, e in rep["shapes"].items():
        c, f = e["clogging"], e["flow"]
        td = c.get("thomas_durian")
        span = (lambda o: f"{_num(min(o), 'g')}–{_num(max(o), 'g')} ({len(o)})" if o else "—")
        d_at = _pm(c.get("D_at_mean"), c.get("D_at_mean_error"))
        if c.get("D_at_mean_extrapolated"):
            d_at += " (beyond the outlets run)"
        flow = (f"{_pm(f['C'], f['C_error'])} | {_pm(f['k'], f['k_error'])} | "
                f"{_num(f['beverloo_chi2'], '.3g')}/{f['beverloo_dof']} | "
                f"{_pm(f['n'], f['n_error'])}" if "C" in f else
                f"not fitted: {f.get('reason', '')} | | |")
        out.append(f"| {shape} | {span(c.get('outlets'))} | "
                   f"{min(c['clogs']) if c.get('clogs') else '—'} | "
                   f"{_pm(td['b'], c['thomas_durian_errors']['b']) if td else '—'} | "
                   f"{d_at if td else c.get('reason', '—')} | {span(f.get('outlets'))} | "
                   f"{flow} |")
    lines = [_sources(folder), "\n".join(out) + "\n\n"]
    for kind, name in (("clogging", f"D where ⟨s⟩ = {mean}, smallest first (the last clogs "
                                    "most readily)"), ("flow", "Beverloo's C, smallest first")):
        o = rep["ordering"][kind]
        steps = "".join(f" {'<' if st['resolved'] else '≈'} {st['to']} "
                        f"(z = {_num(st['z'], '.1f')})" for st in o["steps"])
        lines.append(f"- Ordered by {name}: {o['order'][0] if o['order'] else '—'}{steps}; "
                     f"`<` where the step exceeds {_num(rep['resolved_z'], 'g')} combined "
                     "standard errors, `≈` where the errors cannot tell.\n")
    return "".join(lines)


def _main_job(folder):
    """The main job's table (``spheropoly silo``): per shape and outlet ⟨s⟩, J_10, the flow
    rate between clogs and the wall time per clog."""
    rows = _load(folder, "table.csv")
    out = ["| shape | outlet D | clogs | ⟨s⟩ ± error | J_10 | flow rate [grains/time] | "
           "wall s / clog |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['shape']} | {_num(r['outlet'], 'g')} | {r['clogs']} | "
                   f"{_pm(r['mean_avalanche'], r['mean_avalanche_error'], '.3g')} | "
                   f"{_num(r['J_10'], '.2f')} | {_pm(r['flow_rate'], r['flow_rate_error'])} | "
                   f"{_num(r['wall_seconds_per_clog'], '.2g')} |")
    wall = _load(folder, "provenance.json")["invocations"][0]["wall_seconds"]
    out += ["", f"The whole job took {_num(wall / 60, '.2g')} min of wall time here (campaigns, "
            "pictures and movies; kernels compiled before)."]
    return "\n".join(out) + "\n"


def _effective_mass(folder):
    """m_eff/m of the library shapes (``spheropoly verify``), largest first."""
    f = _load(folder, "verification.json")["effective_mass_factors"]
    return ", ".join(f"{name} {_num(v, '.2f')}" for name, v in
                     sorted(f.items(), key=lambda kv: -kv[1])) + ".\n"


def _restitution(folder):
    """Restitution and duration errors of head-on disk collisions (``spheropoly verify``)."""
    rows = _load(folder, "verification.json")["restitution"]
    out = ["| e asked | Δt | relative error of e | relative error of t_c |", "|---|---|---|---|"]
    for r in rows:
        out.append(f"| {_num(r['restitution'], 'g')} | t_c/{r['steps_per_contact']} | "
                   f"{_num(r['restitution_error'], '.2g')} | {_num(r['duration_error'], '.2g')} |")
    return "\n".join(out) + "\n"


def _range(values):
    v = [float(x) for x in values]
    return f"{_num(min(v), '.2g')}–{_num(max(v), '.2g')}, mean {_num(sum(v) / len(v), '.2g')}"


def _energy(folder):
    """The energy measurements of ``spheropoly verify``: the two-cow step, the elastic boxes,
    the binary collisions and the thin pill's corner."""
    v = _load(folder, "verification.json")
    two, box, coll, corner = v["two_cows"], v["box"], v["binary_collisions"], v["corner"]
    cows, half = box["cow"]["auto"], box["cow"]["half"]
    auto, fine = coll["auto"]["errors"], coll["half"]["errors"]
    med = sorted(auto)[len(auto) // 2]
    out = ["| case | measured |", "|---|---|",
           f"| the reported two-cow contact, first step | relative energy change "
           f"{_num(two[0]['first_step'], '.2g')} at Δt = {_num(two[0]['dt'], 'g')}, "
           f"{_num(two[1]['first_step'], '.2g')} at Δt/2 |",
           f"| the same, worst over 200 steps of the collision | {_num(two[0]['worst'], '.2g')}"
           f" at Δt, {_num(two[1]['worst'], '.2g')} at Δt/2 |",
           f"| thirty elastic cows in a box, 20 time units, Δt = auto | largest relative error "
           f"per seed {_range(cows)} ({len(cows)} seeds); {_num(sum(cows) / sum(half), '.2g')}×"
           f" less at Δt/2 |",
           f"| the same box of disks of equal area, Δt = auto | {_range(box['disk']['auto'])} "
           f"({len(box['disk']['auto'])} seeds) |",
           f"| {len(auto)} binary collisions of library shapes, Δt = auto | worst "
           f"{_num(max(auto), '.2g')}, median {_num(med, '.2g')}; the sum "
           f"{_num(sum(auto) / sum(fine), '.2g')}× less at Δt/2; largest one-step change of the "
           f"total {_num(coll['auto']['largest_step'], '.2g')} |",
           f"| a thin pill's worst corner on a wall, Δt = auto | {corner['steps']} steps in "
           f"contact (a disk on a wall: {_num(corner['disk_on_wall_steps'], '.3g')}); m_eff/m = "
           f"{_num(corner['factor'], '.3f')} |"]
    return "\n".join(out) + "\n"


#: table name -> function(folder of the study) -> markdown text
RENDERERS = {"main-job": _main_job, "provenance": _provenance, "flow-points": _flow_points,
             "flow-fits": _flow_fits, "outlet": _flow_outlet, "clog-points": _clog_points,
             "clog-laws": _clog_laws, "janssen": _janssen, "shape-series": _shape_series,
             "effective-mass": _effective_mass, "restitution": _restitution, "energy": _energy}


def _compare(folder, other):
    """The points of a control study beside the same (shape, outlet) of the study ``other``
    (a folder): Q, their ratio and its z, v(0)/√(gD) of both; extra grid keys name a row."""
    mine, base = _load(folder, "aggregate.csv"), _load(other, "aggregate.csv")
    def key(p):
        return (p.get("series") or p["shape"], float(p["outlet"]))

    prof = {key(p): p for p in _load(folder, "outlet.json")["points"]}
    prof_b = {(p["shape"], float(p["outlet"])): p  # the study's own curves, by shape
              for p in _load(other, "outlet.json")["points"]}
    ref = {(r["shape"], float(r["outlet"])): r for r in base}
    extra = [k for k in mine[0] if k not in base[0]
             and k not in ("runs", "reason", "series")] if mine else []
    head = "| shape | D | " + "".join(f"{k} | " for k in extra)
    out = [head + f"Q here | Q in {other.name} | ratio | z | v(0)/√(gD) here | there |",
           "|---" * (8 + len(extra)) + "|"]
    for r in mine:
        b = ref.get((r["shape"], float(r["outlet"])))
        if b is None:
            continue
        q, e, qb, eb = (float(r["flow_rate"]), float(r["flow_rate_error"]),
                        float(b["flow_rate"]), float(b["flow_rate_error"]))
        ratio = q / qb
        z = (q - qb) / math.hypot(e, eb)
        v = prof.get(key(r), {}).get("v0_over_sqrt_gD")
        vb = prof_b.get((r["shape"], float(r["outlet"])), {}).get("v0_over_sqrt_gD")
        out.append(f"| {r['shape']} | {_num(r['outlet'], 'g')} | "
                   + "".join(f"{_num(r[k], 'g') if _num(r[k]) != '—' else r[k]} | "
                             for k in extra)
                   + f"{_pm(q, e, '.4g')} | {_pm(qb, eb, '.4g')} | "
                   f"{_pm(ratio, ratio * math.hypot(e / q, eb / qb), '.3f')} | "
                   f"{_num(z, '.1f')} | {_num(v, '.3f')} | {_num(vb, '.3f')} |")
    return "\n".join(out) + "\n"


def render_block(key, results_dir):
    """The generated text of the block ``<study>/<table>`` (``<study>/compare:<other>``
    sets a study beside another)."""
    study, _, table = key.rpartition("/")
    if table.startswith("compare:"):
        folder, other = Path(results_dir) / study, Path(results_dir) / table.split(":", 1)[1]
        for f in (folder, other):
            if not f.is_dir():
                raise ConfigError(f"results block {key!r}: no folder {f}; collect the study "
                                  f"first (spheropoly results collect DIR --as {f.name})")
        return _compare(folder, other)
    if table not in RENDERERS:
        raise ConfigError(f"results block {key!r}: unknown table {table!r}; one of "
                          + ", ".join(RENDERERS))
    folder = Path(results_dir) / study
    if not folder.is_dir():
        raise ConfigError(f"results block {key!r}: no folder {folder}; collect the study "
                          f"first (spheropoly results collect DIR --as {study})")
    return RENDERERS[table](folder)


def _pages(root):
    root = Path(root)
    return sorted(root.glob("docs/**/*.md")) + [p for p in (root / "README.md",) if p.is_file()]


def render(root=".", check_only=False):
    """Rewrite (or, with ``check_only``, compare) every results block under ``root``'s docs
    and README; returns the list of (page, key) that were (or would be) changed."""
    root = Path(root)
    results_dir = root / "docs" / "results"
    stale, missing = [], []
    for page in _pages(root):
        text = page.read_text()

        def fill(m, page=page):
            try:
                body = render_block(m.group("key"), results_dir)
            except ConfigError as exc:  # the other blocks are still rendered
                missing.append(str(exc))
                return m.group(0)
            if body != m.group("body"):
                stale.append((str(page.relative_to(root)), m.group("key")))
            return m.group(1) + body + m.group(4)

        new = _BLOCK.sub(fill, text)
        if new != text and not check_only:
            write_text_atomic(page, new)
    if missing:
        raise ConfigError("; ".join(dict.fromkeys(missing)))
    return stale


def check(root="."):
    """The results blocks under ``root`` that do not match their files."""
    return render(root, check_only=True)
