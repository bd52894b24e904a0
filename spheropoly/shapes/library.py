"""The shape library (the repo's ``shapes/`` folder) and :func:`load` by name or path.

Library files are ordinary outline files. A JSON file may also carry

* ``"radius_fraction"`` — the default sweep radius as a fraction of the size, and
* ``"core"`` + ``"radius"`` — a spheropolygon given directly (core vertices and sweep radius),
  used for shapes like the pill whose outline erodes to a segment.
"""

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import OutlineFileError
from .outline import OUTLINE_SUFFIXES
from .pipeline import from_outline
from .shape import disk, from_vertices

__all__ = ["load", "library_dir", "library_names", "DEFAULT_RADIUS_FRACTION"]

#: Sweep radius used when none is given, as a fraction of the area-equivalent diameter.
DEFAULT_RADIUS_FRACTION = 0.05


def library_dir():
    """Folder holding the library's outline files."""
    repo = Path(__file__).resolve().parents[2] / "shapes"
    if repo.is_dir():
        return repo
    from importlib.resources import files

    return Path(str(files("spheropoly.shape_library")))


def library_names():
    """Names loadable with :func:`load` (``disk`` plus every outline file in the library)."""
    found = {p.stem for p in library_dir().iterdir() if p.suffix.lower() in OUTLINE_SUFFIXES}
    return sorted(found | {"disk"})


def _resolve(name_or_path):
    """(path or None for the built-in disk, is_library)."""
    text = str(name_or_path)
    if text == "disk":
        return None, True
    path = Path(text)
    if path.is_file():
        return path, False
    if path.suffix == "" and "/" not in text:
        matches = [p for p in library_dir().iterdir()
                   if p.stem == text and p.suffix.lower() in OUTLINE_SUFFIXES]
        if matches:
            return matches[0], True
        raise OutlineFileError(f"{text}: no such library shape or file; library shapes: "
                               + ", ".join(library_names()))
    raise OutlineFileError(f"{text}: no such file; check the path, or use a library name ("
                           + ", ".join(library_names()) + ")")


def _json_meta(path):
    if path.suffix.lower() != ".json":
        return {}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise OutlineFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return data if isinstance(data, dict) else {}


def _from_core_spec(meta, path, radius, size):
    """A spheropolygon given as core + radius; ``size`` rescales core and radius together."""
    if "radius" not in meta and radius is None:
        raise OutlineFileError(f"{path} [radius]: a \"core\" file must give the sweep radius")
    r = float(meta["radius"]) if radius is None else float(radius)
    shape = from_vertices(np.asarray(meta["core"], dtype=float), r, name=path.stem,
                          source=str(path))
    if size is None:
        return shape
    factor = size / shape.equivalent_diameter
    return from_vertices(shape.vertices * factor, r * factor, name=path.stem, source=str(path))


@lru_cache(maxsize=64)
def _load_cached(name_or_path, radius, size, tolerance, max_vertices):
    path, is_library = _resolve(name_or_path)
    if is_library and size is None:
        size = 1.0
    if path is None:  # the built-in disk: size is its diameter
        return disk(0.5 * size if radius is None else radius)
    meta = _json_meta(path)
    if "core" in meta:
        return _from_core_spec(meta, path, radius, size)
    if radius is None:
        fraction = float(meta.get("radius_fraction", DEFAULT_RADIUS_FRACTION))
        if size is None:
            from .outline import read_outline

            size_now = math.sqrt(4 * read_outline(path).area / math.pi)
        else:
            size_now = size
        radius = fraction * size_now
    return from_outline(path, radius, size=size, tolerance=tolerance, max_vertices=max_vertices)


def load(name_or_path, radius=None, size=None, tolerance=None, max_vertices=None):
    """A shape from the library by name (``"cow"``, ``"pill"``, ``"disk"``, …) or from a file.

    Args:
      name_or_path: a library name (see :func:`library_names`) or an outline file path.
      radius: sweep radius [length]; default ``radius_fraction × size`` (the file's own
        fraction, else 5 %).
      size: area-equivalent diameter √(4A/π) of the target [length]; library shapes default
        to 1, files to their own units.
      tolerance, max_vertices: passed to :func:`from_outline`.

    Returns:
      :class:`Shape` (cached: the same arguments give the same immutable object).
    """
    key = str(name_or_path)
    return _load_cached(key, None if radius is None else float(radius),
                        None if size is None else float(size),
                        None if tolerance is None else float(tolerance),
                        None if max_vertices is None else int(max_vertices))
