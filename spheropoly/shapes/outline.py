"""Read a target outline (a closed curve) from a file, a geometry or a list of points.

Formats, each through the library that already reads it:
  * ``.csv``, ``.txt``, ``.xy``, ``.dat`` — one ``x y`` (or ``x,y``) pair per line, ``#`` comments
    (numpy.loadtxt);
  * ``.json`` — a list of ``[x, y]`` points, or ``{"outline": [[x, y], ...], ...}``, or a GeoJSON
    object;
  * ``.geojson`` and ``.wkt`` — shapely;
  * ``.svg`` and ``.dxf`` — trimesh.path (SVG's y axis, which points down, is flipped so that
    the picture is upright);
  * ``.stl``, ``.obj``, ``.ply``, ``.off`` — a mesh (trimesh): its silhouette seen along
    ``mesh_normal`` (default) or its planar section through the mesh centroid.

A point file may start with a header line of column names (``x,y``). A file must hold one
grain: several closed outlines of comparable size are refused (which one is meant?); specks
below 1 % of the largest area are dropped as export debris. Everything returns a valid shapely
``Polygon`` without holes, in the file's own units [length].
"""

import json
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
import shapely.errors
import shapely.geometry

from ..errors import OutlineFileError, where
from .shape import _clean_vertices

__all__ = ["read_outline", "OUTLINE_SUFFIXES"]

POINT_SUFFIXES = (".csv", ".txt", ".xy", ".dat")
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off")
OUTLINE_SUFFIXES = POINT_SUFFIXES + (".json", ".geojson", ".wkt", ".svg", ".dxf") + MESH_SUFFIXES


def _polygon_from_points(points, source):
    pts = np.asarray(points, dtype=float) if len(points) else np.zeros((0, 2))
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise OutlineFileError(f"{where(source)}expected x, y pairs (2 columns), got an array of "
                               f"shape {pts.shape}; write one 'x y' pair per line")
    closed = len(pts) >= 2 and np.array_equal(pts[0], pts[-1])
    if len(pts) - closed < 3:
        raise OutlineFileError(f"{where(source)}an outline needs at least 3 distinct points, got "
                               f"{len(pts) - closed}; for a disk or a pill use disk()/pill()")
    return shapely.Polygon(_clean_vertices(pts, source))


def _single_polygon(geom, source, what="geometry"):
    """The largest polygon of a geometry; reject empty, invalid or holed outlines."""
    if geom is None or geom.is_empty:
        raise OutlineFileError(f"{where(source)}the {what} holds no closed outline; "
                               "draw the grain as one closed path (polygon)")
    if isinstance(geom, shapely.LinearRing):
        geom = shapely.Polygon(geom)
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, shapely.Polygon)]
    if not polys:
        raise OutlineFileError(f"{where(source)}the {what} is a {geom.geom_type}, not a closed "
                               "outline; give a Polygon (closed ring of points)")
    poly = _largest(polys, source, what)
    if not poly.is_valid:
        raise OutlineFileError(f"{where(source)}the outline is not a valid polygon "
                               f"({shapely.is_valid_reason(poly)}); fix the self-intersection")
    if poly.area <= 0:
        raise OutlineFileError(f"{where(source)}the outline has zero area; give a closed curve")
    if len(poly.interiors):
        raise OutlineFileError(f"{where(source)}the outline has {len(poly.interiors)} hole(s); "
                               "grain cores must be simply connected: remove the holes")
    return shapely.Polygon(_clean_vertices(np.asarray(poly.exterior.coords), source))


def _is_header(line, delimiter):
    """A first line of names (``x,y``, ``"X","Y"``), as most tools write, not of numbers."""
    tokens = [t.strip().strip('"').strip("'") for t in line.split(delimiter) if t.strip()]
    if not tokens:
        return False
    try:
        [float(t) for t in tokens]
    except ValueError:
        return all(t.replace("_", "").replace(" ", "").isalnum() and not t[0].isdigit()
                   for t in tokens)
    return False


def _read_points_text(path):
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise OutlineFileError(f"{path}: not a text file; write one 'x y' or 'x,y' pair per "
                               "line") from None
    data_lines = [ln for ln in text.splitlines()
                  if ln.strip() and not ln.lstrip().startswith("#")]
    delimiter = "," if any("," in ln for ln in data_lines) else None
    header = bool(data_lines) and _is_header(data_lines[0], delimiter)
    if header:
        data_lines = data_lines[1:]
    if not data_lines:
        raise OutlineFileError(f"{path}: holds no points; write one 'x y' or 'x,y' pair per "
                               "line")
    try:
        pts = np.loadtxt(data_lines, delimiter=delimiter, comments="#", ndmin=2)
    except ValueError as exc:
        raise OutlineFileError(f"{path}: cannot read numbers ({exc}); "
                               "write one 'x y' or 'x,y' pair per line") from None
    return _polygon_from_points(pts, path)


def _largest(polys, source, what):
    """The one outline of a file: refuse several of comparable size (which grain is meant?);
    specks below 1 % of the largest area (export debris) are dropped."""
    polys = sorted(polys, key=lambda p: p.area, reverse=True)
    if len(polys) > 1 and polys[1].area >= 0.01 * polys[0].area:
        areas = ", ".join(f"{p.area:.3g}" for p in polys[:4])
        raise OutlineFileError(f"{where(source)}the {what} holds {len(polys)} separate outlines "
                               f"(areas {areas}{', …' if len(polys) > 4 else ''}); keep the "
                               "one grain you mean and delete the others")
    return polys[0]


def _read_json(path):
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise OutlineFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if isinstance(data, dict) and "type" in data:
        return _read_geojson_obj(data, path)
    if isinstance(data, dict):
        if "outline" not in data:
            raise OutlineFileError(f"{path} [outline]: missing; give \"outline\": [[x, y], ...] "
                                   "(or a spheropolygon as \"core\" + \"radius\", read by load())")
        data = data["outline"]
    try:
        pts = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise OutlineFileError(f"{path} [outline]: expected a list of [x, y] number "
                               "pairs") from None
    return _polygon_from_points(pts, path)


def _read_geojson_obj(obj, source):
    if obj.get("type") == "FeatureCollection":
        geoms = [shapely.geometry.shape(f["geometry"]) for f in obj.get("features", [])]
        geom = shapely.GeometryCollection(geoms)
    elif obj.get("type") == "Feature":
        geom = shapely.geometry.shape(obj["geometry"])
    else:
        geom = shapely.geometry.shape(obj)
    return _single_polygon(geom, source, "GeoJSON")


def _read_path_file(path):
    import trimesh

    try:
        loaded = trimesh.load_path(str(path))
    except Exception as exc:  # trimesh raises many kinds on broken files
        raise OutlineFileError(f"{path}: trimesh cannot read it ({type(exc).__name__}: {exc})") \
            from None
    polys = list(loaded.polygons_full) if loaded is not None else []
    if not polys:
        raise OutlineFileError(f"{path}: no closed path found; draw the grain as one closed path "
                               "(in SVG: a <path> ending in 'Z', a <polygon> or a <rect>)")
    poly = _largest(polys, path, "drawing")
    if path.suffix.lower() == ".svg":
        poly = shapely.affinity.scale(poly, 1.0, -1.0, origin=(0, 0))  # SVG y points down
    return _single_polygon(poly, path, "drawing")


def _read_mesh(path, mesh_mode, mesh_normal):
    import trimesh

    try:
        mesh = trimesh.load_mesh(str(path), force="mesh")
    except Exception as exc:
        raise OutlineFileError(f"{path}: trimesh cannot read the mesh "
                               f"({type(exc).__name__}: {exc})") from None
    normal = np.asarray(mesh_normal, dtype=float)
    if mesh_mode == "silhouette":
        import trimesh.path.polygons as tpoly

        geom = tpoly.projected(mesh, normal=normal, rpad=0.0, apad=0.0)
    elif mesh_mode == "section":
        # through the centre of mass of the solid (of the surface if the mesh is not closed)
        origin = mesh.center_mass if mesh.is_volume else mesh.centroid
        section = mesh.section(plane_normal=normal, plane_origin=origin)
        if section is None:
            raise OutlineFileError(f"{path}: the plane through the centroid with normal "
                                   f"{normal.tolist()} does not cut the mesh; pick another normal")
        planar, _ = section.to_2D()
        geom = shapely.MultiPolygon(list(planar.polygons_full)) if planar.polygons_full else None
    else:
        raise OutlineFileError(f"{path} [mesh_mode]: unknown mode {mesh_mode!r}; "
                               "use 'silhouette' or 'section'")
    return _single_polygon(geom, path, f"mesh {mesh_mode}")


def read_outline(source, *, mesh_mode="silhouette", mesh_normal=(0.0, 0.0, 1.0)):
    """The target outline of a grain as a shapely Polygon [file units].

    Args:
      source: a path (str or Path) to an outline file (see module docstring for formats), a
        shapely geometry, or an array-like of shape ``[n, 2]`` of outline points.
      mesh_mode: for mesh files, ``"silhouette"`` (projection along ``mesh_normal``) or
        ``"section"`` (cut through the centroid, normal ``mesh_normal``).
      mesh_normal: 3-vector, the viewing direction or the section plane's normal.

    Raises:
      OutlineFileError: missing file, unknown format, no closed outline, holes, bad points.
    """
    if isinstance(source, shapely.Geometry):
        return _single_polygon(source, "outline geometry")
    if not isinstance(source, (str, Path)):
        return _polygon_from_points(np.asarray(source, dtype=float), "outline points")
    path = Path(source)
    if not path.is_file():
        raise OutlineFileError(f"{path}: no such file; check the path (library shapes load by "
                               "name, e.g. load('cow'))")
    suffix = path.suffix.lower()
    if suffix in POINT_SUFFIXES:
        return _read_points_text(path)
    if suffix == ".json":
        return _read_json(path)
    if suffix in (".geojson", ".wkt"):
        text = path.read_text()
        try:
            geom = shapely.from_wkt(text) if suffix == ".wkt" else shapely.from_geojson(text)
        except shapely.errors.GEOSException as exc:
            raise OutlineFileError(f"{path}: cannot parse {suffix[1:].upper()} ({exc})") from None
        return _single_polygon(geom, path, suffix[1:].upper())
    if suffix in (".svg", ".dxf"):
        return _read_path_file(path)
    if suffix in MESH_SUFFIXES:
        return _read_mesh(path, mesh_mode, mesh_normal)
    raise OutlineFileError(f"{path}: unknown outline format {suffix or '(no suffix)'!r}; "
                           "use one of "
                           + ", ".join(OUTLINE_SUFFIXES))
