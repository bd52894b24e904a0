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
    # the package file also keeps numba's compile cache in order (a locator, a file lock)
    cache_helpers = {"contextlib", "fcntl", "hashlib", "os", "pathlib", "tempfile"}
    for path in (PACKAGE / "kernels").glob("*.py"):
        allowed = {"numba", "numpy", "math"} | (cache_helpers if path.name == "__init__.py"
                                                else set())
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:  # from x import …
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, (path.name, node.lineno, name)
