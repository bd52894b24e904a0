"""Clogging campaigns with local restarts (spheropoly.studies.campaign)."""

import csv
import json

import pytest

from spheropoly.errors import ConfigError
from spheropoly.studies.campaign import ClogRules, run_campaign

NARROW = {"silo": {"width": 12.0, "height": 30.0, "outlet": 2.5},
          "grains": {"count": 200, "diameter": 1.0, "dispersion": 0.1, "shape": "disk"},
          "model": {"kn": 1e5, "restitution": 0.3, "mu": 0.5},
          "run": {"seed": 3}}


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_local_restarts_give_many_clogs_with_exact_accounting(tmp_path):
    summary = run_campaign(NARROW, tmp_path / "c", ClogRules(clogs=10, max_time=200))
    assert summary["clogs"] == 10 and summary["ended_by"] == "clogs"
    rows = _rows(tmp_path / "c" / "avalanches.csv")
    assert len(rows) == 10
    sizes = [int(r["avalanche"]) for r in rows]
    acc = summary["accounting"]
    # every exit belongs to exactly one avalanche; grains are neither lost nor invented
    assert sum(sizes) == acc["exits"]
    assert acc["in_silo"] + acc["below_outlet"] + acc["waiting_for_reinjection"] \
        + acc["lift_waiting"] == acc["inserted"] == 200
    assert acc["lifted"] >= 10  # every clog lifted its arch
    assert all(int(r["arch_grains"]) > 0 for r in rows)
    # clogs are ordered in time, each after its avalanche began
    starts = [float(r["avalanche_start"]) for r in rows]
    assert starts == sorted(starts)
    assert all(float(r["clog_start"]) >= float(r["avalanche_start"]) for r in rows)
    saved = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert saved["mean_avalanche"] == pytest.approx(sum(sizes) / 10)
    assert saved["mean_avalanche_error"] > 0
    assert saved["timings"]["wall_seconds_per_clog"] > 0


def test_global_restart_refills_a_fresh_silo(tmp_path):
    summary = run_campaign(NARROW, tmp_path / "g", ClogRules(clogs=2, max_time=100,
                                                             restart="global"))
    assert summary["clogs"] == 2 and summary["silos_filled"] == 2


def test_bad_rules_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ConfigError, match=r"campaign \[restart\]: 'both'"):
        run_campaign(NARROW, tmp_path / "x", ClogRules(restart="both"))
    with pytest.raises(ConfigError, match=r"campaign \[max_time\]"):
        run_campaign(NARROW, tmp_path / "x", ClogRules(max_time=float("inf")))
    assert not (tmp_path / "x").exists()
