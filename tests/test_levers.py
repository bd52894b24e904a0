"""Speed levers that must not change the answer they serve (docs/benchmarks.md measures the
speed-ups): k_n = "auto" from the silo's load, and sleeping silos in clogging campaigns."""

import csv

import numpy as np
import pytest

from spheropoly.io.scene_file import resolve_scene
from spheropoly.scenes.silo import GrainMix, SiloGeometry, auto_stiffness
from spheropoly.shapes import disk
from spheropoly.studies.scene_run import build_silo
from spheropoly.studies.campaign import ClogRules, run_campaign

SILO = {"silo": {"width": 12.0, "height": 26.0, "outlet": 2.5},
        "grains": {"count": 200, "diameter": 1.0, "dispersion": 0.1, "shape": "disk"},
        "model": {"kn": "auto", "restitution": 0.3, "mu": 0.5},
        "run": {"seed": 3}}


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_auto_stiffness_follows_the_weight_of_the_column():
    geometry = SiloGeometry(width=20.0, height=60.0, outlet=3.0)
    mix = GrainMix(shapes=[(disk(0.5), 1.0)], count=1000, diameter=1.0, dispersion=0.0)
    kn = auto_stiffness(geometry, mix, gravity=9.81, overlap=0.005)
    # h = N π d²/4 / (φ W) = 49.1; p = φ ρ g h = 385.2; k_n = 4 p / 0.005
    assert kn == pytest.approx(4 * 9.81 * 1000 * np.pi / 4 / 20 / 0.005, rel=1e-12)
    assert auto_stiffness(geometry, mix, 9.81, 0.01) == pytest.approx(kn / 2, rel=1e-12)
    wide = SiloGeometry(width=40.0, height=60.0, outlet=3.0)
    assert auto_stiffness(wide, mix, 9.81, 0.005) == pytest.approx(kn / 2, rel=1e-12)


def test_auto_stiffness_keeps_the_overlap_a_tenth_of_a_thin_rounding():
    # a cow's rounding is 2 % of its size: the target overlap is r/10 = 0.002 d, not 0.5 %
    # of d — 2.5 times stiffer; rounded squares (r = 0.05 d) and disks stay at 0.5 % of d
    from spheropoly.scenes.silo import ROUNDING_FRACTION
    from spheropoly.shapes import load

    geometry = SiloGeometry(width=20.0, height=60.0, outlet=3.0)

    def kn_of(shapes, overlap=0.005):
        mix = GrainMix(shapes=[(s, 1.0) for s in shapes], count=500, diameter=2.0,
                       dispersion=0.1)
        return auto_stiffness(geometry, mix, 9.81, overlap)

    cow, square = load("cow"), load("square")
    disks = kn_of([disk(0.5)])
    r = cow.radius / cow.equivalent_diameter
    assert kn_of([cow]) == pytest.approx(disks * 0.005 / (ROUNDING_FRACTION * r), rel=1e-12)
    assert kn_of([cow]) > 2.4 * disks
    assert kn_of([square]) == pytest.approx(disks, rel=1e-9)  # r/10 = 0.005 d: no change
    assert kn_of([disk(0.5), cow]) == pytest.approx(kn_of([cow]), rel=1e-12)  # the thinnest
    assert kn_of([cow], overlap=0.001) == pytest.approx(5 * disks, rel=1e-12)  # asked stiffer


def test_auto_kn_puts_the_largest_overlap_of_a_settled_silo_near_its_target():
    for overlap in (0.005, 0.02):
        scene = resolve_scene({**SILO, "model": {**SILO["model"], "overlap": overlap}})
        silo = build_silo(scene)
        silo.fill()
        sim = silo.sim
        sim.run(until=sim.time + 0.5)
        force = np.hypot(*sim.contact_forces()["force"].T)
        deepest = force.max() / sim.model.kn  # linear spring at rest: δ = F / k_n [d]
        # the estimate is an upper bound of the static load (hydrostatic, chain factor 4):
        # measured 0.74 (0.5 %) and 0.59 (2 %) of the target: neither over nor far too stiff
        assert 0.3 * overlap < deepest < 1.0 * overlap, (overlap, deepest)


def test_a_sleeping_silo_ends_the_same_clog_earlier(tmp_path):
    """Up to the first permanent clog both campaigns are the same simulation (bitwise): the
    avalanche and the clog's start agree exactly; the sleeping one declares it
    rest_time − sleep_after earlier (to one check)."""
    rules = {"clogs": 1, "max_time": 100.0, "rest_time": 1.0, "no_exit_time": 5.0}
    awake = run_campaign(SILO, tmp_path / "awake", ClogRules(**rules))
    asleep = run_campaign(SILO, tmp_path / "asleep", ClogRules(**rules, sleep_after=0.3))
    a, b = _rows(tmp_path / "awake" / "avalanches.csv")[0], \
        _rows(tmp_path / "asleep" / "avalanches.csv")[0]
    assert a["by"] == "at rest" and b["by"] == "asleep"
    assert a["avalanche"] == b["avalanche"] and a["clog_start"] == b["clog_start"]
    early = float(a["detected"]) - float(b["detected"])
    assert early == pytest.approx(0.7, abs=0.051)
    assert asleep["timings"]["particle_steps"] < awake["timings"]["particle_steps"]


def test_continuing_with_another_sleep_rule_is_refused_by_name(tmp_path):
    from spheropoly.errors import ConfigError

    rules = {"clogs": 1, "max_time": 100.0, "rest_time": 1.0, "no_exit_time": 5.0}
    run_campaign(SILO, tmp_path / "c", ClogRules(**rules))
    with pytest.raises(ConfigError, match=r"other clog rules \(sleep_after\)"):
        run_campaign(SILO, tmp_path / "c", ClogRules(**{**rules, "clogs": 2}, sleep_after=0.3),
                     resume=True)
    with pytest.raises(ConfigError, match=r"\[sleep_after\]: 0.01 is shorter than check_every"):
        ClogRules(sleep_after=0.01).check()


def test_a_scene_can_cap_the_vertices_of_its_shapes():
    from spheropoly.shapes import load

    scene = resolve_scene({**SILO, "grains": {**SILO["grains"], "shape": [
        {"name": "cow", "radius": 0.05, "max_vertices": 16}]}})
    assert scene["grains"]["shape"][0]["max_vertices"] == 16
    silo = build_silo(scene)
    counts = {s.n_vertices for s in silo.shapes}
    assert counts == {load("cow", radius=0.05, max_vertices=16).n_vertices} and max(counts) <= 16
    assert max(counts) < load("cow", radius=0.05).n_vertices
    plain = resolve_scene(SILO)  # not given: not in the resolved scene (sweep hashes unchanged)
    assert "max_vertices" not in plain["grains"]["shape"][0]


def _clog_check(tmp_path, unchanged):
    """A benchmarks/clog_settings.json of two shapes with the given verdicts."""
    import json

    verdicts = {shape: {"unchanged": ok, "speedup_steps": 2.1,
                        "mean_avalanche": {"ratio": 1.02, "low": 0.9, "high": 1.14},
                        "flow_rate": {"ratio": 0.99, "low": 0.97, "high": 1.01}}
                for shape, ok in unchanged.items()}
    rows = [{"shape": shape, "setting": name, "clogs": 400}
            for shape in unchanged for name in ("main", "levers")]
    path = tmp_path / "benchmarks" / "clog_settings.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "outlet": 3.0, "margin": {"mean_avalanche": 0.15, "flow_rate": 0.05},
        "settings": {"main": {"dt_factor": 1.0, "sleep_after": 0.0},
                     "levers": {"dt_factor": 2.0, "sleep_after": 0.3}},
        "rows": rows, "verdicts": verdicts}))


def test_the_clogging_recommendation_takes_the_levers_only_where_every_shape_allows(tmp_path):
    from spheropoly.bench_report.derived import _md_recommendations, recommend_clogging

    assert recommend_clogging(tmp_path) is None  # no check measured: nothing recommended
    _clog_check(tmp_path, {"disk": True, "cow": True})
    rec = recommend_clogging(tmp_path)
    assert (rec["use"], rec["dt_factor"], rec["sleep_after"]) == ("levers", 2.0, 0.3)
    assert "clogging campaigns" in _md_recommendations({"clogging": rec})
    _clog_check(tmp_path, {"disk": True, "cow": False})  # one shape not shown unchanged
    rec = recommend_clogging(tmp_path)
    assert (rec["use"], rec["dt_factor"], rec["sleep_after"]) == ("main", 1.0, 0.0)
    _clog_check(tmp_path, {"disk": True})  # the main job's cows not measured at all
    rec = recommend_clogging(tmp_path)
    assert (rec["use"], rec["missing"]) == ("main", ["cow"])
    assert "not measured: cow" in _md_recommendations({"clogging": rec})
    (tmp_path / "benchmarks" / "clog_settings.json").write_text("{not json")
    assert recommend_clogging(tmp_path) is None


def test_the_main_job_and_its_example_sweep_run_what_the_report_recommends():
    """The settings of `spheropoly silo` and of examples/jamming_sweep.toml (the same silo)
    are those the checked-in clogging check recommends (benchmarks/clog_settings.json)."""
    import tomllib
    from pathlib import Path

    from spheropoly.bench_report.derived import recommend_clogging
    from spheropoly.studies.shape_comparison import DEFAULT_SCENE, main_rules

    rec = recommend_clogging()
    assert rec is not None, "benchmarks/clog_settings.json is missing or unreadable"
    assert DEFAULT_SCENE["run"].get("dt_factor", 1.0) == rec["dt_factor"]
    assert main_rules(clogs=10).sleep_after == rec["sleep_after"]
    sweep = tomllib.loads((Path(__file__).parents[1] / "examples" / "jamming_sweep.toml")
                          .read_text())
    for key, value in sweep["base"]["model"].items():  # the same silo and model
        assert DEFAULT_SCENE["model"][key] == value, key
    assert sweep["base"]["silo"] == DEFAULT_SCENE["silo"]
    assert sweep["base"].get("run", {}).get("dt_factor", 1.0) == rec["dt_factor"]
    assert sweep["campaign"].get("sleep_after", 0.0) == rec["sleep_after"]
