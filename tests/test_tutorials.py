"""Every `spheropoly …` command of the tutorials runs, at smoke size, and the docs build with
MkDocs in strict mode (no broken link, no warning)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from spheropoly.cli import main

ROOT = Path(__file__).parents[1]
TUTORIALS = ["docs/tutorial.md", "docs/tutorial-jamming.md", "docs/tutorial-flow.md"]
SMOKE_SWEEP = "--clogs 1 --max-time 20"
# the command as the tutorial writes it → what this test runs (smaller, same code path), or
# None with the test that covers it instead
SMOKE = {
    "spheropoly shape info my_grain.svg --size 1 --radius 0.03": "same",
    "spheropoly shape show my_grain.svg --size 1 --radius 0.03 --out my_grain.png": "same",
    "spheropoly silo --shape disk --shape my_grain.svg":
        "spheropoly silo --shape disk --shape my_grain.svg --count 60 --width 8 --outlet 3.0 "
        "--clogs 1 --out silo-report --quiet",
    "spheropoly run examples/silo_disks.toml --out runs/d": "spheropoly run smoke.toml --out "
                                                           "runs/d --quiet",
    "spheropoly run --resume runs/d": None,  # tests/test_run_resume.py
    "spheropoly silo": None,  # tests/test_silo.py runs the main job at smoke size
    "spheropoly render runs/d --chains": "spheropoly render runs/d --chains --quiet",
    "spheropoly export runs/d --format xyz --out runs/d/frames.xyz": "same",
    "spheropoly export runs/d --format vtk --out runs/d/paraview": "same",
    "spheropoly sweep examples/jamming_sweep.toml --out jamming":
        f"spheropoly sweep smoke_sweep.toml --out jamming {SMOKE_SWEEP} --quiet",
    "spheropoly sweep examples/jamming_sweep.toml --out jamming --workers 4": None,  # ditto
    "spheropoly janssen examples/janssen_column.toml --out janssen": None,  # test_janssen.py
    "spheropoly sweep examples/beverloo_sweep.toml --out beverloo":
        "spheropoly sweep smoke_flow.toml --out beverloo --quiet",
    "spheropoly sweep examples/beverloo_disks.toml --out beverloo-disks --workers 2": None,
    # ^ tests/test_beverloo_study.py runs this file at smoke size
    "spheropoly sweep examples/beverloo_quick.toml --out beverloo-quick --workers 2": None,
    # ^ tests/test_beverloo_study.py holds it to the paper-size file's protocol
    "spheropoly sweep examples/beverloo_friction.toml --out beverloo-friction --workers 2": None,
    "spheropoly sweep examples/beverloo_cows.toml --out beverloo-cows --workers 2": None,
    # ^ both: tests/test_beverloo_study.py holds them to the quick file's protocol (which
    # that file runs at smoke size through the paper-size file it copies)
    "spheropoly sweep examples/clogging_disks.toml --out clogging-disks --workers 2": None,
    "spheropoly sweep examples/shape_series_clogging.toml --out shape-series-clogging "
    "--workers 2 --clogs 15": None,
    "spheropoly sweep examples/shape_series_flow.toml --out shape-series-flow --workers 2": None,
    "spheropoly shape-series shape-series-clogging shape-series-flow beverloo-cows --out "
    "shape-series": None,
    # ^ all three: tests/test_shape_series.py runs both files at smoke size and the report,
    # and the report with a cow flow folder of its own
    "spheropoly shape-series": None,  # named in the prose: the same command
    # ^ tests/test_sweep.py runs this file at smoke size
    "spheropoly results collect beverloo-disks --as beverloo-disks": None,
    "spheropoly results render": None,  # both: tests/test_results_docs.py
    "spheropoly sweep study.toml --out /shared/study --scheduler tcp://head:8786": None,
    # ^ tests/test_sweep.py starts a scheduler and two workers and runs a sweep on them
}
GRAIN_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10">'
             '<path d="M 0 0 L 8 0 L 8 3 L 4 5 L 0 3 Z"/></svg>')
SMOKE_SCENE = ('silo = { width = 10.0, height = 20.0, outlet = 4.0 }\ngrains = { count = 40 }\n'
               'run = { duration = 0.4, save_every = 1000 }\n')
SMOKE_FLOW_FILE = ('[base]\nsilo = { width = 8.0, height = 20.0 }\ngrains = { count = 50 }\n'
                   '[flow]\nduration = 1.0\n[grid]\n"silo.outlet" = [3.0, 4.0, 5.0]\n')
SMOKE_SWEEP_FILE = ('[base]\nsilo = { width = 8.0, height = 20.0 }\ngrains = { count = 60 }\n'
                    '[campaign]\nclogs = 1\n[grid]\n"silo.outlet" = [2.5]\n')


def tutorial_commands():
    """`spheropoly …` commands of the tutorials: in code blocks and in inline code."""
    found = []
    for name in TUTORIALS:
        # generated results blocks quote the commands that made them (with their folders):
        # records, not instructions
        text = re.sub(r"<!-- results: .*?<!-- /results -->", "",
                      (ROOT / name).read_text(), flags=re.S)
        for line in text.splitlines():
            line = line.strip()
            if line.startswith("spheropoly "):
                found.append(line.split("  #")[0].strip())
        found += [m for m in re.findall(r"`(spheropoly [^`]+)`", text)]
    return list(dict.fromkeys(found))


def test_every_tutorial_command_has_a_smoke_run():
    commands = tutorial_commands()
    assert len(commands) >= 8
    missing = [c for c in commands if c not in SMOKE]
    assert not missing, f"add a smoke version of these tutorial commands: {missing}"


def test_tutorial_commands_run_at_smoke_size(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_grain.svg").write_text(GRAIN_SVG)
    (tmp_path / "smoke.toml").write_text(SMOKE_SCENE)
    (tmp_path / "smoke_sweep.toml").write_text(SMOKE_SWEEP_FILE)
    (tmp_path / "smoke_flow.toml").write_text(SMOKE_FLOW_FILE)
    for command in tutorial_commands():  # in the tutorials' order: later ones use earlier runs
        smoke = SMOKE[command]
        if smoke is None:
            continue
        argv = (command if smoke == "same" else smoke).split()[1:]
        assert main(argv) == 0, command
    from spheropoly.io.trajectory import Trajectory

    with Trajectory(tmp_path / "runs/d/trajectory.h5") as t:
        frames = len(t)
    assert (tmp_path / "runs/d/movie.mp4").stat().st_size > 10_000
    xyz = (tmp_path / "runs/d/frames.xyz").read_text()
    assert xyz.count("Lattice=") == frames  # one block per frame
    assert (tmp_path / "runs/d/paraview/run.pvd").read_text().count('part="0"') == frames
    table = (tmp_path / "silo-report/table.md").read_text()
    assert table.count("| disk | 3 |") == 1 and table.count("| my_grain | 3 |") == 1


def test_docs_build_with_mkdocs_strict(tmp_path):
    pytest.importorskip("mkdocs")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-d", str(tmp_path / "site")], check=False, cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "site" / "reference" / "index.html").is_file()
