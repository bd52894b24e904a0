"""Janssen study: how much of a column's weight reaches its bottom.

A column is the scene's silo with its gate never opened (bottom = the two bottom pieces and the
gate), side walls of their own material (``[wall_model]``, e.g. μ_w). It is filled with each of
``counts`` grains, settled until at rest, and measured:

* the apparent mass M_app = (vertical force on the bottom)/g against the filled mass M; Janssen
  (2D, two walls): M_app = M∞ (1 − e^{−M/M∞}), M∞ = ρ_b W λ, with ρ_b the bulk density;
* in the tallest column, the coarse-grained vertical stress averaged across the width,
  σ_yy(depth), fitted with σ∞ (1 − e^{−depth/λ}), and K = σ_xx/σ_yy next to the side walls
  (within one grain of them) where the depth exceeds λ;
* the friction the side walls carry, its mobilised ratio μ_mob = |F_t|/|F_n| at the walls,
  and the check that bottom plus walls carry the whole weight (loads averaged over half a
  time unit after the column is at rest);
* Janssen's λ = W/(2 μ K) with the nominal μ_w and with μ_mob, against the fitted λ.

Writes ``DIR/janssen.json`` (the fits with their standard errors, per column the loads),
``DIR/janssen.csv`` (M, M_app per column), ``DIR/stress_profile.csv`` and ``DIR/janssen.png``
(M_app against M with the fit and the hydrostatic line; σ_yy against depth with the fit).
``examples/janssen_column.toml`` is a small study. Masses [mass], lengths [length], stresses
[force/length] (2D).
"""

import copy
import json
import math
from pathlib import Path

import numpy as np
from scipy import optimize

from ..analysis.stress import coarse_grained
from ..errors import ConfigError
from ..io.run_dir import write_csv_atomic, write_text_atomic
from ..io.scene_file import read_toml, resolve_scene
from ..io.trajectory import frame_of
from .scene_run import build_silo

__all__ = ["load_janssen", "run_janssen"]

SECTION_KEYS = {"counts", "seeds", "settle_time", "rest_energy", "kernel_width"}


def load_janssen(path):
    """Read a Janssen file: [base] a scene, [janssen] counts = [...], settle_time [time],
    rest_energy (KE per grain / m g d), kernel_width [length]."""
    path = Path(path)
    data = read_toml(path, "janssen")
    unknown = set(data) - {"base", "janssen"}
    if unknown:
        raise ConfigError(f"{path}: unknown section [{min(unknown)}]; allowed: [base], [janssen]")
    cfg = {"settle_time": 6.0, "rest_energy": 1e-5, "kernel_width": 1.0, **data.get("janssen",
                                                                                     {})}
    bad = set(cfg) - SECTION_KEYS
    if bad:
        raise ConfigError(f"{path} [janssen.{min(bad)}]: unknown key; allowed: "
                          + ", ".join(sorted(SECTION_KEYS)))
    counts = cfg.get("counts")
    if not (isinstance(counts, list) and len(counts) >= 3
            and all(isinstance(c, int) and not isinstance(c, bool) and c > 0 for c in counts)):
        raise ConfigError(f"{path} [janssen.counts]: give three or more whole numbers of grains "
                          f"(one column each), got {counts!r}")
    seeds = cfg.setdefault("seeds", [int(data.get("base", {}).get("run", {}).get("seed", 1))])
    if not (isinstance(seeds, list) and seeds and len(set(seeds)) == len(seeds)
            and all(isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in seeds)):
        raise ConfigError(f"{path} [janssen.seeds]: give a list of distinct whole numbers ≥ 0 "
                          f"(one set of columns each), got {seeds!r}")
    for key in ("settle_time", "rest_energy", "kernel_width"):
        v = cfg[key]
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v > 0):
            raise ConfigError(f"{path} [janssen.{key}]: must be a finite number > 0, got {v!r}")
    scenes = []
    for seed in seeds:
        for n in sorted(counts):
            scene = copy.deepcopy(data.get("base", {}))
            scene.setdefault("grains", {})["count"] = n
            scene.setdefault("run", {})["seed"] = seed
            scene = resolve_scene(scene, source=f"{path} [base] (count {n}, seed {seed})")
            if seed == seeds[0]:
                build_silo(scene)  # every column checked before anything runs
            scenes.append(scene)
    return scenes, cfg


def _settle(silo, cfg):
    sim = silo.sim
    t0 = sim.time
    while sim.time - t0 < cfg["settle_time"]:
        sim.run(until=sim.time + 0.25)
        if silo.kinetic_energy_per_grain() < cfg["rest_energy"]:
            break
    return silo.kinetic_energy_per_grain()


def _column(scene, cfg):
    silo = build_silo(scene)
    silo.fill()
    ke = _settle(silo, cfg)
    sim = silo.sim
    # the loads averaged over half a time unit: a packing at rest still rings elastically,
    # and an instant's wall forces differ from the weight by m·a of that ringing
    samples = []
    for _ in range(50):
        sim.run(until=sim.time + 0.01)
        samples.append(sim.wall_loads()[0])
    force = np.mean(samples, axis=0)
    g = float(np.hypot(*sim.gravity))
    mass = float(sim.masses[sim.active.astype(bool)].sum())
    bottom = force[list(silo.geometry.BOTTOM)].sum(axis=0)  # the bottom pieces and the gate
    sides = force[list(silo.geometry.SIDES)]
    top = float(sim.positions[:, 1].max() + silo.reach)
    return silo, {
        "grains": int(sim.n_grains), "mass": mass, "apparent_mass": -float(bottom[1]) / g,
        "side_walls_vertical": -float(sides[:, 1].sum()) / g,
        "carried": (-float(bottom[1]) - float(sides[:, 1].sum())) / (mass * g),
        "mobilised_friction": [abs(float(f[1])) / max(abs(float(f[0])), 1e-300) for f in sides],
        "fill_height": top, "bulk_density": mass / (silo.geometry.width * top),
        "kinetic_energy_per_grain": ke,
    }


def _fit_saturation(x, y):
    """y = a (1 − e^{−x/b}) by least squares; (a, b, σ_a, σ_b) from the residual scatter."""
    x, y = np.asarray(x, float), np.asarray(y, float)

    def model(x, a, b):
        return a * (1 - np.exp(-x / b))

    p0 = [max(y.max(), 1e-9) * 1.2, max(x.max(), 1e-9) / 2]
    p, cov = optimize.curve_fit(model, x, y, p0=p0, bounds=([0, 1e-9], [np.inf, np.inf]),
                                maxfev=20000)
    err = np.sqrt(np.diag(cov))
    return float(p[0]), float(p[1]), float(err[0]), float(err[1])


def _profile(silo, top, depths, w):
    """σ_yy across the width and σ_xx, σ_yy next to the side walls at ``depths`` below the
    surface ``top`` of a settled column [force/length]."""
    sim = silo.sim
    frame, walls = frame_of(sim), sim.walls
    width = silo.geometry.width
    zs = top - depths
    xs = np.linspace(1.5 * w, width - 1.5 * w, 9)
    grid = np.array([(x, z) for z in zs for x in xs])
    cg = coarse_grained(frame, sim.masses, walls, grid, w)
    syy = cg["stress"][:, 1, 1].reshape(len(zs), len(xs)).mean(axis=1)
    near = np.array([(x, z) for z in zs for x in (0.75, width - 0.75)])
    cgw = coarse_grained(frame, sim.masses, walls, near, w)
    sxx_w = cgw["stress"][:, 0, 0].reshape(len(zs), 2).mean(axis=1)
    syy_w = cgw["stress"][:, 1, 1].reshape(len(zs), 2).mean(axis=1)
    return syy, sxx_w, syy_w


def _fit_janssen_profile(depth, syy, err, slope):
    """σ_yy = ρ_b g λ (1 − e^{−z/λ}) — Janssen's profile, whose initial slope is the
    hydrostatic ρ_b g (``slope``) — with λ the one parameter, weighted by ``err``; returns
    (λ, σ_λ, χ², dof)."""
    def model(z, lam):
        return slope * lam * (1 - np.exp(-z / lam))

    ok = np.isfinite(err) & (err > 0)
    (lam,), cov = optimize.curve_fit(model, depth[ok], syy[ok], p0=[depth.max() / 2],
                                     sigma=err[ok], absolute_sigma=True, bounds=(1e-6, np.inf))
    chi2 = float((((syy[ok] - model(depth[ok], lam)) / err[ok]) ** 2).sum())
    return float(lam), float(math.sqrt(cov[0, 0])), chi2, int(ok.sum() - 1)


def run_janssen(path, out, *, progress=True, overwrite=False):
    """Run the Janssen study of file ``path`` into ``out``; returns the janssen.json dict.

    Every count of grains is filled once per seed (``[janssen] seeds``). The apparent-mass fit
    takes every column; the stress profile is that of the tallest column of each seed,
    averaged over the seeds at equal depths (errors: the scatter between seeds), fitted both
    with σ∞ and λ free and with Janssen's own form σ∞ = ρ_b g λ (one parameter: the initial
    slope is hydrostatic) — λ of that form per seed, its error the scatter between seeds."""
    scenes, cfg = load_janssen(path)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"--out {out}: folder exists and is not empty; nothing was written — "
                          "pick a new folder or pass --overwrite")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scenes), desc="janssen columns", unit="column", dynamic_ncols=True)
    columns, tallest = [], {}
    biggest = max(scene["grains"]["count"] for scene in scenes)
    for scene in scenes:
        silo, col = _column(scene, cfg)
        col["seed"] = int(scene["run"]["seed"])
        columns.append(col)
        if scene["grains"]["count"] == biggest:
            tallest[col["seed"]] = (silo, col)
        if bar:
            bar.update(1)
    if bar:
        bar.close()
    out.mkdir(parents=True, exist_ok=True)
    width = float(scenes[-1]["silo"]["width"])
    mu_w = scenes[-1].get("wall_model", {}).get("mu")
    mu_w = float(mu_w if mu_w is not None else scenes[-1]["model"]["mu"])
    m = [c["mass"] for c in columns]
    ma = [c["apparent_mass"] for c in columns]
    m_inf, m_scale, m_inf_err, m_scale_err = _fit_saturation(m, ma)
    rho_b = float(np.mean([c["bulk_density"] for c in columns]))
    lam_mass = m_inf / (rho_b * width)
    lam_mass_err = m_inf_err / (rho_b * width)
    g = float(np.hypot(*next(iter(tallest.values()))[0].sim.gravity))
    # stress profiles of the tallest columns, on one grid of depths below each surface
    w = cfg["kernel_width"]
    top = min(col["fill_height"] for _, col in tallest.values())
    depth = np.arange(1.5 * w, top - 1.5 * w, 0.5 * w)
    profiles = np.array([_profile(silo, col["fill_height"], depth, w)
                         for silo, col in tallest.values()])  # [seeds, 3, depths]
    syy, sxx_w, syy_w = profiles.mean(axis=0)
    k = len(profiles)
    syy_err = profiles[:, 0].std(axis=0, ddof=1) / math.sqrt(k) if k > 1 else np.full_like(
        syy, np.nan)
    s_inf, lam_s, s_inf_err, lam_s_err = _fit_saturation(depth, syy)
    slope = rho_b * g
    janssen_fit = {}
    if k > 1:
        # λ of each seed's own profile (least squares, one parameter), and their scatter as
        # the error: neighbouring depths are 0.5 w apart under a kernel of width w, so the
        # points of one profile are not independent; a pooled χ² is taken at depths 2 w
        # apart only
        per_seed = [_fit_janssen_profile(depth, prof[0], np.ones_like(depth), slope)[0]
                    for prof in profiles]
        apart = slice(None, None, 4)
        _, _, chi2_j, dof_j = _fit_janssen_profile(depth[apart], syy[apart], syy_err[apart],
                                                   slope)
        janssen_fit = {"lambda": float(np.mean(per_seed)),
                       "lambda_error": float(np.std(per_seed, ddof=1) / math.sqrt(k)),
                       "lambda_per_seed": [float(x) for x in per_seed],
                       "chi2": chi2_j, "dof": dof_j,
                       "form": "sigma_yy = rho_b g lambda (1 - exp(-z/lambda))"}
    deep = depth > min(lam_s, 0.6 * depth.max())
    k_ratio = sxx_w[deep] / syy_w[deep]
    K, K_err = float(k_ratio.mean()), float(k_ratio.std(ddof=1) / math.sqrt(len(k_ratio)))
    mu_mob = float(np.mean([c["mobilised_friction"] for _, c in tallest.values()]))
    # the stress at the bottom of the tallest columns is the apparent mass's pressure there
    bottom_stress = float(np.mean([c["apparent_mass"] * g / width for _, c in tallest.values()]))
    result = {
        "width": width, "wall_friction": mu_w, "bulk_density": rho_b, "columns": columns,
        "seeds": sorted(tallest),
        "apparent_mass_fit": {"M_inf": m_inf, "M_inf_error": m_inf_err, "lambda": lam_mass,
                              "lambda_error": lam_mass_err},
        "stress_fit": {"sigma_inf": s_inf, "sigma_inf_error": s_inf_err, "lambda": lam_s,
                       "lambda_error": lam_s_err, "kernel_width": w,
                       # σ∞ read as Janssen's ρ_b g λ
                       "lambda_from_sigma_inf": s_inf / slope,
                       "lambda_from_sigma_inf_error": s_inf_err / slope},
        "stress_fit_janssen": janssen_fit,
        "bottom_stress_tallest": bottom_stress,
        "K": K, "K_error": K_err, "mobilised_friction": mu_mob,
        "lambda_janssen_nominal": width / (2 * mu_w * K),
        "lambda_janssen_mobilised": width / (2 * mu_mob * K),
        "hydrostatic_slope": slope,
    }
    write_text_atomic(out / "janssen.json", json.dumps(result, indent=2))
    write_csv_atomic(out / "janssen.csv", [{"seed": c["seed"], "grains": c["grains"],
                                           "mass": c["mass"],
                                           "apparent_mass": c["apparent_mass"]}
                                          for c in columns],
                     ["seed", "grains", "mass", "apparent_mass"])
    write_csv_atomic(out / "stress_profile.csv",
                     [{"depth": float(d), "sigma_yy": float(a), "sigma_yy_error": float(ae),
                       "sigma_xx_wall": float(b), "sigma_yy_wall": float(e)}
                      for d, a, ae, b, e in zip(depth, syy, syy_err, sxx_w, syy_w)],
                     ["depth", "sigma_yy", "sigma_yy_error", "sigma_xx_wall", "sigma_yy_wall"])
    _plot(result, m, ma, depth, syy, out / "janssen.png", syy_err)
    return result


def _plot(r, m, ma, depth, syy, path, syy_err=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..viz.figure import save_figure

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    x = np.linspace(0, max(m) * 1.05, 100)
    fit = r["apparent_mass_fit"]
    a1.plot(m, ma, "o", label="columns")
    a1.plot(x, fit["M_inf"] * (1 - np.exp(-x / fit["M_inf"])), "-",
            label=f"Janssen fit: M∞ = {fit['M_inf']:.3g} ± {fit['M_inf_error']:.2g}, "
                  f"λ = {fit['lambda']:.2f} ± {fit['lambda_error']:.2f}")
    a1.plot(x, x, ":", color="grey", label="hydrostatic (M_app = M)")
    a1.set_xlabel("filled mass M [mass]")
    a1.set_ylabel("apparent mass on the bottom [mass]")
    a1.legend(fontsize=7)
    s = r["stress_fit"]
    d = np.linspace(0, depth.max(), 100)
    if syy_err is not None and np.isfinite(syy_err).any():
        a2.fill_between(depth, syy - syy_err, syy + syy_err, alpha=0.3,
                        label=f"σ_yy across the width, ± error over {len(r['seeds'])} seeds")
    a2.plot(depth, syy, ".", ms=3, label="σ_yy across the width")
    a2.plot(d, s["sigma_inf"] * (1 - np.exp(-d / s["lambda"])), "-",
            label=f"free fit: σ∞ = {s['sigma_inf']:.3g}, λ = {s['lambda']:.2f} ± "
                  f"{s['lambda_error']:.2f}")
    j = r.get("stress_fit_janssen") or {}
    if "lambda" in j:
        a2.plot(d, r["hydrostatic_slope"] * j["lambda"] * (1 - np.exp(-d / j["lambda"])), "--",
                label=f"Janssen's ρ_b g λ (1 − e^(−z/λ)): λ = {j['lambda']:.2f} ± "
                      f"{j['lambda_error']:.2f}, χ²/dof = {j['chi2']:.0f}/{j['dof']}")
    lam_m = fit["lambda"]
    a2.plot(d, r["hydrostatic_slope"] * lam_m * (1 - np.exp(-d / lam_m)), ":", color="C3",
            label=f"the same with the apparent-mass λ = {lam_m:.2f}")
    a2.plot(d, r["hydrostatic_slope"] * d, ":", color="grey", label="hydrostatic ρ_b g z")
    a2.set_ylim(0, max(syy.max(), s["sigma_inf"]) * 1.3)
    a2.set_xlabel("depth below the surface [length]")
    a2.set_ylabel("σ_yy [force/length]")
    a2.set_title(f"K = {r['K']:.2f} ± {r['K_error']:.2f}; W/(2 μ_w K) = "
                 f"{r['lambda_janssen_nominal']:.2f}, W/(2 μ_mob K) = "
                 f"{r['lambda_janssen_mobilised']:.2f}", fontsize=8)
    a2.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
