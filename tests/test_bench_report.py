"""`spheropoly bench --report --smoke`: the generated benchmark page, its figures and its JSON.

One smoke report (tiny sizes, ~40 s warm) is made through the command line into a temporary
folder; the tests read it. Besides the form (every section, every figure a PNG, finite numbers)
they check physics the smoke sizes resolve with margin and a broken integrator or contact law
would fail: velocity Verlet's restitution error is below 2 % and second order in Δt, the fitted
trajectory orders are ~2 (verlet) and ~1 (euler), the energy error of the elastic cow gas falls
with Δt, softer springs overlap more, coarser cows are farther from the finest outline, and the
piles are settled when timed. ``--only`` re-measures one section and keeps the others.
"""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from spheropoly.bench_report import JSON_NAME, SECTIONS, TITLES

ROOT = Path(__file__).parents[1]


def _report(out, *extra):
    done = subprocess.run([sys.executable, "-m", "spheropoly", "bench", "--report", "--smoke",
                           "--out", str(out), *extra], cwd=ROOT, capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    return done


def _no_nan(constant):
    raise AssertionError(f"the report's JSON holds {constant}")


def _load(out):
    return json.loads((out / "figures" / JSON_NAME).read_text(), parse_constant=_no_nan)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench-report")
    done = _report(out)
    assert "total time" in done.stdout
    return out, _load(out)


def _rows(report, section, part=None):
    res = report["sections"][section]["results"]
    return res[part]["rows"] if part else res["rows"]


def _pick(rows, **match):
    found = [r for r in rows if all(r.get(k) == v for k, v in match.items())]
    assert len(found) == 1, (match, len(found))
    return found[0]


def test_page_has_every_section_and_its_figures(smoke):
    out, _ = smoke
    page = (out / "benchmarks.md").read_text()
    for name in SECTIONS:
        assert f"## {TITLES[name]}\n" in page, name
    figures = re.findall(r"\]\((figures/[^)]+)\)", page)
    assert len(figures) >= 6
    for rel in figures:
        data = (out / rel).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, rel
        assert (out / rel).with_suffix(".csv").is_file() or "pareto" in rel, rel
    assert "benchmarks-history.md" in page
    assert "spheropoly bench --report --smoke --out" in page  # the command, in section 8
    leftovers = [p.name for p in (out / "figures").iterdir()
                 if p.name.startswith(".bench-stage") or p.suffix == ".tmp" or ".tmp." in p.name]
    assert not leftovers


def test_json_holds_finite_numbers_for_every_measured_section(smoke):
    _, report = smoke
    numbers = []

    def walk(x):
        if isinstance(x, dict):
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            numbers.append(x)

    walk(report)
    assert len(numbers) > 300 and all(math.isfinite(v) for v in numbers)
    # non-finite numbers are written as null: the measured figures must not be among them
    for row in report["sections"]["stiffness"]["results"]["rows"]:
        assert row["status"] != "ok" or None not in (row["Q"], row["max_overlap"]), row
    for pile in report["sections"]["scaling"]["results"]["disks"]:
        assert pile["ns_per_particle_step"] is not None
    assert set(report["sections"]) == {"integrators", "stiffness", "vertices", "silo", "scaling"}
    assert all(s["smoke"] for s in report["sections"].values())


def test_verlet_restitution_is_within_two_percent_and_second_order(smoke):
    _, report = smoke
    rows = _rows(report, "integrators", "restitution")
    verlet = sorted((r for r in rows if r["integrator"] == "verlet" and r["f"] <= 1.0),
                    key=lambda r: r["f"])
    assert len(verlet) == 3 and all(r["status"] == "ok" for r in verlet)
    assert max(r["rel_error"] for r in verlet) < 0.02  # measured 0.7 % at Δt_auto
    slope = math.log(verlet[-1]["rel_error"] / verlet[0]["rel_error"]) / math.log(
        verlet[-1]["f"] / verlet[0]["f"])
    assert 1.5 < slope < 2.6  # the onset-weighted dashpot: O(Δt²) (measured 2.0)
    # Δt = 4 × auto is above t_c/10: refused for every integrator, never silently run
    assert all(r["status"] == "refused" for r in rows if r["f"] == 4.0)


def test_trajectory_orders_and_energy_error_follow_the_schemes(smoke):
    _, report = smoke
    slopes = report["sections"]["integrators"]["results"]["order"]["slopes"]
    assert 1.6 < slopes["verlet"] < 2.4  # measured 2.04
    assert 0.7 < slopes["euler"] < 1.4  # measured 1.09: symplectic Euler is first order
    gas = _rows(report, "integrators", "gas")
    coarse = _pick(gas, integrator="verlet", f=1.0)
    fine = _pick(gas, integrator="verlet", f=0.25)
    assert coarse["max_pairs_in_contact"] >= 1  # the cows did collide
    assert coarse["max_rel_error"] < 5e-3  # measured 5.7e-4
    assert fine["max_rel_error"] < coarse["max_rel_error"] / 5  # Δt²: 16× (measured 35×)
    assert _pick(gas, integrator="euler", f=1.0)["max_rel_error"] > coarse["max_rel_error"]


def test_stiffness_overlaps_and_flow_rate(smoke):
    _, report = smoke
    rows = [r for r in _rows(report, "stiffness") if not r["auto"]]
    soft, stiff = (_pick(rows, kn=1e4), _pick(rows, kn=1e5))
    for r in (soft, stiff):
        assert r["status"] == "ok" and r["Q"] > 5 and r["exits"] > 40
        assert 0 < r["mean_overlap"] < r["max_overlap"] < 0.2
    assert soft["max_overlap"] > 2 * stiff["max_overlap"]  # δ ∝ 1/k_n (static) … 1/√k_n
    assert abs(soft["Q"] - stiff["Q"]) < 0.25 * stiff["Q"]


def test_cow_vertex_count_fidelity_and_settled_piles(smoke):
    _, report = smoke
    res = report["sections"]["vertices"]["results"]
    coarse, fine = _pick(res["rows"], max_vertices=8), _pick(res["rows"], max_vertices=56)
    assert coarse["hausdorff"] > 10 * fine["hausdorff"]
    assert fine["hausdorff"] < res["radius"] and abs(fine["area_error"]) < 0.01
    # speeds are measured, not compared: at smoke size on a shared machine a 56-vertex pile
    # has been timed faster than an 8-vertex one (CI, 2026-12-18); the cost ordering is the
    # report's to show at full size, not a unit test's to assert
    for r in (coarse, fine):
        assert 0 < r["pile_ns_min"] <= r["pile_ns_per_particle_step"] <= r["pile_ns_max"]
    assert coarse["silo_Q"] > 0 and fine["silo_Q"] > 0
    scaling = report["sections"]["scaling"]["results"]
    for pile in scaling["disks"] + list(scaling["shapes"].values()):
        assert pile["contacts_per_grain"] > 2.0 and pile["kinetic_ratio"] < 1e-2, pile
    ns = [pile["ns_per_particle_step"] for pile in scaling["disks"]]
    assert all(v > 0 for v in ns)
    assert scaling["spread"] == pytest.approx(max(ns) / min(ns), rel=1e-9)
    assert 0 < scaling["cow_over_square"] < float("inf")  # a measured ratio, not asserted


def test_campaigns_clog(smoke):
    _, report = smoke
    rows = _rows(report, "silo")
    done = [r for r in rows if r["status"] == "ok" and r["clogs"] >= 1]
    assert done and all(r["Q"] > 0 and r["mean_avalanche"] >= 1 for r in done)


def test_only_keeps_the_other_sections(smoke, tmp_path):
    out, before = smoke
    copy = tmp_path / "copy"
    (copy / "figures").mkdir(parents=True)
    for p in (out / "figures").iterdir():
        (copy / "figures" / p.name).write_bytes(p.read_bytes())
    (copy / "figures" / "bench_scaling.png").unlink()  # so that "re-drawn" can fail
    _report(copy, "--only", "integrators")
    after = _load(copy)
    assert after["measured"] == ["integrators"]
    for name in ("stiffness", "vertices", "silo", "scaling"):
        assert after["sections"][name] == before["sections"][name], name
    page = (copy / "benchmarks.md").read_text()
    assert all(f"## {TITLES[name]}\n" in page for name in SECTIONS)
    assert (copy / "figures" / "bench_scaling.png").stat().st_size > 10_000  # re-drawn


def test_the_agreement_rule_says_what_its_errors_can_resolve():
    """'same' only where the errors could have seen a 5 % change; within 2σ of a noisy
    reference is 'unresolved' and recommends nothing (the 56-vertex cow's Q = 25.1 ± 4.7 made
    every vertex count 'agree', and a cow 28 % slower was recommended)."""
    from spheropoly.bench_report.agreement import compare
    from spheropoly.bench_report.derived import _recommend_cows

    ref = {"Q": 25.1, "Q_error": 4.7}
    assert compare({"Q": 18.1, "Q_error": 3.0}, ref) == "unresolved"  # 28 % lower, within 2σ
    assert compare({"Q": 25.2, "Q_error": 0.3}, {"Q": 25.0, "Q_error": 0.3}) == "same"  # <1 %
    # 1.6 % apart, within 2σ = 0.85, and 2σ below 5 % of 25: the same, resolved by the errors
    assert compare({"Q": 25.4, "Q_error": 0.3}, {"Q": 25.0, "Q_error": 0.3}) == "same"
    assert compare({"Q": 25.4, "Q_error": 0.3}, {"Q": 25.0, "Q_error": 0.3},
                   resolution=0.02) == "unresolved"  # the same errors cannot resolve 2 %
    assert compare({"Q": 26.0, "Q_error": 0.3}, {"Q": 25.0, "Q_error": 0.3}) == "differs"
    assert compare({"Q": 25.1, "Q_error": 9.0}, {"Q": 25.0}, tol=0.01) == "same"  # within 1 %
    assert compare({"Q": None}, ref) == "unresolved"
    rows = [{"vertices": m, "max_vertices": m, "hausdorff": 0.001, "area_error": 0.001,
             "silo_Q": q, "silo_Q_error": e}
            for m, q, e in ((56, 25.1, 4.7), (32, 18.1, 3.0), (40, 24.0, 3.5))]
    rec = _recommend_cows({"vertices": {"results": {"rows": rows, "radius": 0.02,
                                                    "kn": 1e5}}})
    assert rec["vertices"] == 56 and rec["is_reference"]  # nothing resolved: the finest
    precise = [dict(r, silo_Q_error=r["silo_Q_error"] / 20) for r in rows]
    precise[2]["silo_Q"] = 25.15  # the same to 0.2 %, with errors that see 5 %
    rec = _recommend_cows({"vertices": {"results": {"rows": precise, "radius": 0.02,
                                                    "kn": 1e5}}})
    assert rec["vertices"] == 40 and not rec["is_reference"]
