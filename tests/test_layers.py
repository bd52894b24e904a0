"""Layers import downward only (docs/architecture.md): shapes < kernels < simulation, scenes,
io < analysis, viz, silo jobs < studies < cli."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "spheropoly"
RANK = {"shapes": 0, "errors": 0, "kernels": 1, "model": 2, "simulation": 2, "scenes": 2,
        "io": 2, "bench": 3, "bench_report": 4, "thread_tuner": 2, "analysis": 3, "viz": 3, "silo_job": 3, "studies": 4, "cli": 5,
        "cli_sim": 5}


def layer_of(module_path):
    rel = module_path.relative_to(PACKAGE)
    return RANK.get(rel.parts[0].removesuffix(".py"))


def imported_layers(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = path.parent
            for _ in range(node.level - 1):
                base = base.parent
            target = (base / (node.module or "").replace(".", "/")).resolve()
            try:
                rel = target.relative_to(PACKAGE)
            except ValueError:
                continue
            if rel.parts:
                yield rel.parts[0], node.lineno


def test_no_module_imports_upward():
    bad = []
    for path in PACKAGE.rglob("*.py"):
        mine = layer_of(path)
        if mine is None:
            continue
        for name, line in imported_layers(path):
            theirs = RANK.get(name)
            if theirs is not None and theirs > mine:
                bad.append(f"{path.relative_to(PACKAGE)}:{line} imports {name}")
    assert not bad, bad


def test_kernels_use_only_numba_and_numpy():
    for path in (PACKAGE / "kernels").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    assert alias.name.split(".")[0] in {"numba", "numpy", "math", "hashlib",
                                                        "pathlib"}, (path, alias.name)
