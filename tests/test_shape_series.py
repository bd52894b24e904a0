"""The shape series (spheropoly.studies.shape_series, `spheropoly shape-series`): a clogging
sweep and a flow sweep of the same shapes put together. On study folders built from known
laws the report must give back the laws' numbers, order the shapes as the laws do, and say
which steps of the ordering the errors resolve; the two example files at smoke size must go
through the whole chain (sweeps, report, picture)."""

import csv
import json
import re
from pathlib import Path

import numpy as np

from spheropoly.analysis.clogging import mean_avalanche
from spheropoly.analysis.clogging_laws import compare_clogging_laws
from spheropoly.cli import main
from spheropoly.studies.flow import beverloo_report

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: shape -> (Thomas–Durian a, b; Beverloo C, k)
LAWS = {"disk": (-1.0, 0.30, 3.7, 1.5), "square": (-1.0, 0.18, 3.3, 2.0),
        "squarish": (-1.0, 0.179, 3.31, 2.0)}


def _write_csv(path, rows):
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _studies(tmp_path, seed=1):
    """A clogging and a flow study folder with the files a sweep writes, drawn from LAWS:
    geometric avalanches with ln⟨s⟩ = a + bD² (200 per outlet), and rates on the 3/2 law
    with a 1 % error."""
    rng = np.random.default_rng(seed)
    clog, flow = tmp_path / "clog", tmp_path / "flow"
    clog.mkdir()
    flow.mkdir()
    rows, laws, frows = [], {}, []
    for shape, (a, b, c, k) in LAWS.items():
        outlets = np.array([3.5, 4.0, 4.5, 5.0]) if shape == "disk" else np.array(
            [4.5, 5.0, 5.5, 6.0])  # each around its own D₁₀₀, as the paper file does
        sizes = [rng.geometric(1 / (1 + np.exp(a + b * d * d)), 200) - 1 for d in outlets]
        for d, s in zip(outlets, sizes):
            m, e, n = mean_avalanche(s)
            rows.append({"outlet": d, "shape": shape, "series": shape, "clogs": n,
                         "mean_avalanche": m, "mean_avalanche_error": e})
        laws[shape] = compare_clogging_laws(outlets, sizes)
        for d in (5.0, 7.0, 10.0, 13.0, 16.0):
            q = c * (d - k) ** 1.5
            frows.append({"outlet": d, "shape": shape, "series": shape,
                          "flow_rate": q * (1 + 0.01 * rng.standard_normal()),
                          "flow_rate_error": 0.01 * q, "excluded": False})
    _write_csv(clog / "aggregate.csv", rows)
    (clog / "clogging.json").write_text(json.dumps(laws))
    _write_csv(flow / "aggregate.csv", frows)
    beverloo_report(frows, flow)
    for folder in (clog, flow):
        (folder / "provenance.json").write_text(json.dumps(
            {"invocations": [{"command": f"spheropoly sweep {folder.name}.toml",
                              "wall_seconds": 1.0}], "wall_seconds": 1.0}))
    return clog, flow


def test_the_report_gives_back_the_laws_and_orders_the_shapes(tmp_path, capsys):
    clog, flow = _studies(tmp_path)
    out = tmp_path / "series"
    assert main(["shape-series", str(clog), str(flow), "--out", str(out)]) == 0
    report = json.loads((out / "shape_series.json").read_text())
    for shape, (a, b, c, k) in LAWS.items():
        e = report["shapes"][shape]
        true_d = np.sqrt((np.log(100.0) - a) / b)
        got, err = e["clogging"]["D_at_mean"], e["clogging"]["D_at_mean_error"]
        assert 0 < err < 0.2 and abs(got - true_d) < 3 * err, shape
        f = e["flow"]
        assert abs(f["C"] - c) < 3 * f["C_error"] and abs(f["k"] - k) < 3 * f["k_error"], shape
        assert f["C_error"] < 0.05 * c
    # a larger D₁₀₀: clogs at wider outlets. square and squarish differ by less than their
    # errors can see: that step of the ordering is not resolved, disk → the squares is
    order = report["ordering"]["clogging"]
    assert order["order"][0] == "disk" and set(order["order"][1:]) == {"square", "squarish"}
    assert [s["resolved"] for s in order["steps"]] == [True, False]
    rows = list(csv.DictReader(open(out / "shape_series.csv")))
    assert [r["shape"] for r in rows] == list(LAWS)
    assert (out / "shape_series.png").stat().st_size > 30_000
    record = json.loads((out / "provenance.json").read_text())
    assert record["invocations"][0]["command"].startswith("spheropoly shape-series")
    assert set(record["invocations"][0]["sources"]) == {"clogging", "flow"}
    printed = capsys.readouterr().out
    assert "ordering by D where ⟨s⟩ = 100: disk < " in printed


def test_a_shape_of_its_own_flow_sweep_gets_its_figures_from_that_folder(tmp_path):
    """Cows flow only through wide outlets and have their own flow file: a second flow
    folder gives their C and k (their own law's numbers), the first keeps the other shapes',
    and the provenance names both flow sweeps."""
    clog, flow = _studies(tmp_path)
    cows = tmp_path / "cows"
    cows.mkdir()
    rng = np.random.default_rng(3)
    rows = []
    for d in (10.0, 13.0, 16.0, 20.0, 24.0):
        q = 2.2 * (d - 4.0) ** 1.5
        rows.append({"outlet": d, "shape": "cow", "series": "cow",
                     "flow_rate": q * (1 + 0.01 * rng.standard_normal()),
                     "flow_rate_error": 0.01 * q, "excluded": False})
    _write_csv(cows / "aggregate.csv", rows)
    beverloo_report(rows, cows)
    (cows / "provenance.json").write_text(json.dumps(
        {"invocations": [{"command": "spheropoly sweep cows.toml", "wall_seconds": 2.0}]}))
    out = tmp_path / "series"
    assert main(["shape-series", str(clog), str(flow), str(cows), "--out", str(out)]) == 0
    report = json.loads((out / "shape_series.json").read_text())
    cow = report["shapes"]["cow"]["flow"]
    assert abs(cow["C"] - 2.2) < 3 * cow["C_error"] and abs(cow["k"] - 4.0) < 3 * cow["k_error"]
    assert cow["source"] == str(cows)
    assert report["shapes"]["cow"]["clogging"]["outlets"] == []  # no cow in the clogging sweep
    disk = report["shapes"]["disk"]["flow"]
    assert "source" not in disk and abs(disk["C"] - LAWS["disk"][2]) < 3 * disk["C_error"]
    assert report["ordering"]["flow"]["order"][0] == "cow"  # the smallest C
    record = json.loads((out / "provenance.json").read_text())["invocations"][0]
    assert set(record["sources"]) == {"clogging", "flow", "flow (cow)"}
    assert record["command"].endswith(f"{flow} {cows} --out {out}")


def test_a_folder_that_is_not_a_finished_sweep_is_refused_in_one_line(tmp_path, capsys):
    clog, flow = _studies(tmp_path)
    (flow / "beverloo.json").unlink()
    out = tmp_path / "series"
    assert main(["shape-series", str(clog), str(flow), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no beverloo.json" in err and "[flow] sweep" in err
    assert not out.exists()


def _smoke(name, outlets, shapes):
    """An example file with a small silo, a few shapes and outlets and one seed."""
    text = (EXAMPLES / name).read_text()
    text = re.sub(r"silo = \{[^}]*\}", "silo = { width = 10.0, height = 30.0 }", text)
    text = re.sub(r"count = \d+", "count = 150", text)
    head = re.split(r"\n\[\[?grid\]\]?\n", text)[0]
    return head + ('\n[grid]\n"silo.outlet" = ' + str(outlets) + '\n"grains.shape" = '
                   + str(shapes).replace("'", '"') + '\n"run.seed" = [1]\n')


def test_the_shape_series_files_at_smoke_size(tmp_path):
    """examples/shape_series_clogging.toml and shape_series_flow.toml, small: both sweeps
    and the report run end to end; a shape in one study only keeps the half it has; the
    paper files name every shape at equal area."""
    from spheropoly.studies.sweep import load_sweep

    _, _, grid, points = load_sweep(EXAMPLES / "shape_series_clogging.toml")
    assert grid["grains.shape"] == ["disk", "pill2", "pentagon", "square", "cow"]
    _, _, fgrid, _ = load_sweep(EXAMPLES / "shape_series_flow.toml")
    assert set(fgrid["grains.shape"]) <= set(grid["grains.shape"])
    clog_file, flow_file = tmp_path / "clog.toml", tmp_path / "flow.toml"
    clog_file.write_text(_smoke("shape_series_clogging.toml", [2.0, 2.5, 3.0],
                                ["disk", "pill2"]))
    # Mankoc's rule widens the flow silos (and their grain counts) by about 3.5
    flow_file.write_text(re.sub(r"duration = [\d.]+", "duration = 4.0",
                                _smoke("shape_series_flow.toml", [5.0, 6.0, 7.0], ["disk"])))
    assert main(["sweep", str(clog_file), "--out", str(tmp_path / "c"), "--clogs", "2",
                 "--max-time", "40", "--quiet"]) == 0
    assert main(["sweep", str(flow_file), "--out", str(tmp_path / "f"), "--quiet"]) == 0
    out = tmp_path / "series"
    assert main(["shape-series", str(tmp_path / "c"), str(tmp_path / "f"), "--out",
                 str(out)]) == 0
    report = json.loads((out / "shape_series.json").read_text())
    assert list(report["shapes"]) == ["disk", "pill2"]
    disk, pill = report["shapes"]["disk"], report["shapes"]["pill2"]
    for e in (disk, pill):
        assert e["clogging"]["outlets"] == [2.0, 2.5, 3.0]
        assert all(c == 2 for c in e["clogging"]["clogs"])
    assert disk["flow"]["outlets"] == [5.0, 6.0, 7.0]
    assert all(q > 0 for q in disk["flow"]["flow_rate"]) and disk["flow"]["C"] > 0
    assert pill["flow"]["outlets"] == [] and "C" not in pill["flow"]
    assert report["ordering"]["flow"]["order"] == ["disk"]
    assert (out / "shape_series.png").is_file()
