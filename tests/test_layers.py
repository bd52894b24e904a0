"""Layers import downward only (docs/architecture.md): shapes < kernels < simulation, scenes,
io < analysis, viz < studies (with bench_report) < cli."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "spheropoly"
RANK = {"shapes": 0, "errors": 0, "kernels": 1, "model": 2, "simulation": 2, "scenes": 2,
        "io": 2, "bench": 3, "bench_report": 4, "thread_tuner": 2, "analysis": 3, "viz": 3, "studies": 4, "cli": 5,
        "cli_sim": 5}


def layer_of(module_path):
    rel = module_path.relative_to(PACKAGE)
    return RANK.get(rel.parts[0].removesuffix(".py"))


def imported_layers(path):
    """(top-level part of spheropoly, line) of every import of the package in ``path``:
    relative (``from ..x import``) and absolute (``import spheropoly.x``,
    ``from spheropoly.x import``) alike."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        absolute = []
        if isinstance(node, ast.Import):
            absolute = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            absolute = [node.module] if node.module != "spheropoly" else [
                f"spheropoly.{alias.name}" for alias in node.names]
        for name in absolute:
            parts = name.split(".")
            if parts[0] == "spheropoly" and len(parts) > 1:
                yield parts[1], node.lineno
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


def test_the_import_finder_sees_every_form(tmp_path):
    # the checks below are only as good as this: each form of an upward import is found
    probe = PACKAGE / "kernels" / "_probe_layers.py"
    text = ("import spheropoly.studies.sweep\nfrom spheropoly.viz import figure\n"
            "from spheropoly import cli\nfrom ..analysis import flow\n")
    try:
        probe.write_text(text)
        found = sorted(name for name, _ in imported_layers(probe))
    finally:
        probe.unlink()
    assert found == ["analysis", "cli", "studies", "viz"]


def missing_relative_imports(path):
    """(line, module) of every relative import in ``path`` — lazy ones inside functions
    included — whose module is no file or package of the tree (a module moved to another
    folder keeps its ``from .x import`` lines, and a lazy one fails only when it runs)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level > 0 and node.module:
            base = path.parent
            for _ in range(node.level - 1):
                base = base.parent
            target = base / node.module.replace(".", "/")
            if not (target.with_suffix(".py").is_file() or (target / "__init__.py").is_file()):
                yield node.lineno, "." * node.level + node.module


def test_every_relative_import_names_a_module_that_exists():
    probe = PACKAGE / "studies" / "_probe_imports.py"
    try:  # the check finds a lazy import of a module left behind by a move
        probe.write_text("def f():\n    from .thread_tuner import ThreadTuner\n"
                         "from ..thread_tuner import ThreadTuner\n")
        assert list(missing_relative_imports(probe)) == [(2, ".thread_tuner")]
    finally:
        probe.unlink()
    bad = [f"{path.relative_to(PACKAGE)}:{line} imports {name}"
           for path in PACKAGE.rglob("*.py") for line, name in missing_relative_imports(path)]
    assert not bad, bad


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
        # (collections: the named tuples of the kernels' arguments, kernels/records.py;
        # llvmlite: numba's own code generator, for the team's atomics, kernels/team.py)
        allowed = {"numba", "numpy", "math", "collections", "llvmlite"} | (
            cache_helpers if path.name == "__init__.py" else set())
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


def test_every_module_has_a_layer_and_a_line_in_the_architecture_page():
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    missing, unranked = [], []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] == "shape_library" or path.name == "__main__.py" or (
                path.name == "__init__.py" and rel.parts[0] not in ("kernels", "simulation",
                                                                     "bench_report")):
            continue
        if layer_of(path) is None:
            unranked.append(str(rel))
        if f"`spheropoly/{rel.as_posix()}`" not in page:
            missing.append(str(rel))
    assert not unranked, f"no layer in RANK: {unranked}"
    assert not missing, f"not in docs/architecture.md: {missing}"


def test_rooms_a_reader_can_hold_in_view():
    # no module over 600 lines, no class over 400 (docs/architecture.md): past that, split
    import ast as _ast

    big = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        if text.count("\n") > 600:
            big.append(f"{path.relative_to(PACKAGE)}: {text.count(chr(10))} lines")
        for node in _ast.parse(text).body:
            if isinstance(node, _ast.ClassDef) and node.end_lineno - node.lineno + 1 > 400:
                big.append(f"{path.relative_to(PACKAGE)}: class {node.name}")
    assert not big, big


def test_simulation_keeps_its_kernel_arrays_private():
    """Every array a built Simulation holds is private (a leading underscore) and the views
    users read are read-only: a write through ``positions`` cannot bypass the lists and the
    guards (docs/api.md)."""
    import numpy as np
    import pytest

    import spheropoly as sp

    sim = sp.Simulation(sp.ContactModel(kn=1e4, restitution=0.5), gravity=(0.0, 0.0))
    sim.add_grain(sp.shapes.disk(0.5), (0.0, 0.0))
    sim.add_grain(sp.shapes.load("pill"), (2.0, 0.0))
    sim.add_wall((-3.0, -2.0), (3.0, -2.0))
    sim.ensure_built()
    public = [k for k, v in vars(sim).items() if isinstance(v, np.ndarray) and k[0] != "_"]
    assert public == ["gravity"], public  # a parameter the user set, not a kernel array
    for name in ("positions", "angles", "velocities", "omegas", "masses", "inertias",
                 "active", "exited", "shape_of", "walls", "wall_on"):
        view = getattr(sim, name)
        with pytest.raises(ValueError, match="read-only"):
            view[0] = 0
