"""The paper-size Beverloo study (examples/beverloo_disks.toml) at smoke size: silos widened by
Mankoc's rule, runs extended to a target error, outlet profiles whose flux matches the counted
rate, the record of the command, and the results collected for the docs."""

import csv
import json
import re
from pathlib import Path

import numpy as np

from spheropoly.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "beverloo_disks.toml"


def _smoke(text):
    """The example with a small base silo, two outlets, one seed and short runs."""
    text = re.sub(r"silo = \{[^}]*\}", "silo = { width = 10.0, height = 30.0 }", text)
    text = re.sub(r"count = \d+", "count = 150", text)
    text = re.sub(r"duration = [\d.]+", "duration = 3.0", text, count=1)
    text = re.sub(r"target_error = [\d.]+", "target_error = 0.01", text)
    text = re.sub(r"max_duration = [\d.]+", "max_duration = 5.0", text)
    text = re.sub(r'"silo.outlet" = \[[^\]]*\]', '"silo.outlet" = [4.0, 6.0]', text)
    return re.sub(r'"run.seed" = \[[^\]]*\]', '"run.seed" = [1]', text)


def test_the_beverloo_study_at_smoke_size(tmp_path, capsys):
    path = tmp_path / "beverloo.toml"
    path.write_text(_smoke(EXAMPLE.read_text()))
    out = tmp_path / "study"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "disk (beverloo, Q = C (D - k d)^(3/2)): not fitted: need at least 3 outlets" in printed
    runs = list(csv.DictReader(open(out / "runs.csv")))
    # Mankoc's rule: W = max(2.5 D, D + 30 d) and the grain count scaled with the width
    assert [float(r["width"]) for r in runs] == [34.0, 36.0]
    results = [json.loads((out / "runs" / r["run"] / "result.json").read_text()) for r in runs]
    assert [s["grains"] for s in results] == [round(150 * 34 / 10), round(150 * 36 / 10)]
    # a 1 % target is out of reach in 3 time units: each run was extended, up to max_duration
    assert all(s["extensions"] >= 1 and 3.0 < s["discharge_time"] <= 5.0 + 0.06
               for s in results)
    report = json.loads((out / "outlet.json").read_text())
    for p in report["points"]:
        assert np.isfinite(p["v0"]) and 0.5 < p["v0_over_sqrt_gD"] < 2.0
        assert 0.2 < p["phi0"] < 0.9
        assert abs(p["flux_z"]) < 3.0  # the profiles carry the counted flow
    assert (out / "outlet.png").stat().st_size > 20_000
    record = json.loads((out / "provenance.json").read_text())
    assert record["invocations"][0]["command"].startswith(f"spheropoly sweep {path}")
    assert record["runs"] == 2 and record["runs_wall_seconds"] > 0
    assert main(["results", "collect", str(out), "--as", "smoke", "--root", str(tmp_path)]) == 0
    kept = tmp_path / "docs" / "results" / "smoke"
    assert (kept / "outlet.json").is_file() and (kept / "beverloo.png").is_file()
    assert not (kept / "runs").exists()  # summaries only, not the run folders


def test_the_quick_study_is_the_paper_study_cut_short():
    """examples/beverloo_quick.toml must measure the same thing as the paper-size file — the
    same silo, grains, model and width rule — at fewer outlets (within the same range), seeds and time units, so that
    a referee's ten-minute rerun can be set beside docs/results/beverloo-disks."""
    from spheropoly.studies.sweep import load_sweep

    base, rules, grid, _ = load_sweep(EXAMPLE)
    q_base, q_rules, q_grid, _ = load_sweep(EXAMPLE.with_name("beverloo_quick.toml"))
    assert q_base == base
    assert (q_rules.width_rule, q_rules.restart) == (rules.width_rule, rules.restart)
    outlets = grid["silo.outlet"]
    assert min(outlets) <= min(q_grid["silo.outlet"]) <= max(q_grid["silo.outlet"]) <= max(
        outlets)
    assert q_grid["grains.shape"] == grid["grains.shape"] and len(q_grid["run.seed"]) >= 2


def test_the_friction_and_shape_studies_are_the_quick_study_at_other_grains():
    """examples/beverloo_friction.toml, shape_series_flow.toml and beverloo_cows.toml change
    only what they study (the friction; the shape) against examples/beverloo_quick.toml: the
    same silo, grains' size, stiffness, restitution, width rule, run length and seeds, so that
    their rows can be set beside the quick study's (and the disk points of the shape series
    are its runs)."""
    from spheropoly.studies.sweep import load_sweep

    q_base, q_rules, q_grid, _ = load_sweep(EXAMPLE.with_name("beverloo_quick.toml"))
    for name, studied in (("beverloo_friction.toml", {"model"}),
                          ("shape_series_flow.toml", set()), ("beverloo_cows.toml", set())):
        base, rules, grid, points = load_sweep(EXAMPLE.with_name(name))
        assert rules == q_rules, name
        assert grid["run.seed"] == q_grid["run.seed"], name
        for section in ("silo", "grains"):
            assert base[section] == q_base[section], (name, section)
        model = {k: v for k, v in base["model"].items() if k != "mu"}
        assert model == {k: v for k, v in q_base["model"].items() if k != "mu"}, name
        if "model" not in studied:
            assert base["model"] == q_base["model"], name
    _, _, grid, points = load_sweep(EXAMPLE.with_name("beverloo_friction.toml"))
    assert grid["silo.outlet"] == q_grid["silo.outlet"]
    frictions = sorted({(s["model"]["tangential"], s["model"]["mu"]) for _, s in points})
    assert frictions == [("cundall-strack", 0.1), ("cundall-strack", 0.25), ("none", 0.0)]


def test_the_width_control_is_the_paper_study_in_a_wider_silo():
    """examples/beverloo_width_control.toml changes only the silo's width against the
    paper-size file: every silo wider than Mankoc's rule asks at its outlet (by 30 % at least),
    the grain count scaled with the width (the same head), the same grains, model and run
    lengths — so its rows set beside docs/results/beverloo-disks test the width alone."""
    from spheropoly.studies.flow import mankoc_width
    from spheropoly.studies.sweep import load_sweep

    base, rules, _, points = load_sweep(EXAMPLE)
    w_base, w_rules, w_grid, w_points = load_sweep(EXAMPLE.with_name(
        "beverloo_width_control.toml"))
    assert w_rules.width_rule == "none" and rules.width_rule == "mankoc"
    assert (w_rules.duration, w_rules.target_error, w_rules.max_duration, w_rules.restart) == (
        rules.duration, rules.target_error, rules.max_duration, rules.restart)
    assert w_base["model"] == base["model"]
    assert {k: v for k, v in w_base["grains"].items() if k != "count"} == {
        k: v for k, v in base["grains"].items() if k != "count"}
    per_width = base["grains"]["count"] / base["silo"]["width"]
    assert abs(w_base["grains"]["count"] / w_base["silo"]["width"] - per_width) < 0.02
    assert set(w_grid["silo.outlet"]) <= {s["silo"]["outlet"] for _, s in points}
    for _, scene in w_points:  # 30 % wider than the rule's own width at its outlet
        need = max(2.5 * scene["silo"]["outlet"], scene["silo"]["outlet"] + 30.0)
        assert scene["silo"]["width"] >= 1.3 * need
        assert mankoc_width(scene) is scene  # the study's rule leaves it as it is
