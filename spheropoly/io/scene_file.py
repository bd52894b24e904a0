"""Scene files (TOML): read, validate field by field, resolve defaults, write back.

Every bad field gets one line: ``scene.toml [silo.outlet]: must be a number > 0, got -1``.
The schema below is the documentation of record (docs/scene-files.md shows an example).
"""

import math
import tomllib
from pathlib import Path

from ..errors import ConfigError

__all__ = ["SCHEMA", "dump_scene", "load_scene", "read_toml", "resolve_scene"]

_NUM = (int, float)

# section -> key -> (types, default, check, description); default None = optional, no value
SCHEMA = {
    "silo": {
        "width": (_NUM, 20.0, "positive", "inner width W [length]"),
        "height": (_NUM, 40.0, "positive", "wall height H [length]"),
        "outlet": (_NUM, 5.0, "positive", "outlet width D [length]"),
        "outlet_offset": (_NUM, 0.0, None, "outlet centre minus silo centre [length]"),
        "hopper_angle": (_NUM, None, "positive", "bottom angle from horizontal [deg]; omit: flat"),
        "wall_radius": (_NUM, 0.0, "nonnegative", "sweep radius of the walls [length]"),
    },
    "grains": {
        "count": (int, 400, "positive", "number of grains"),
        "diameter": (_NUM, 1.0, "positive", "mean area-equivalent diameter d [length]"),
        "dispersion": (_NUM, 0.0, "nonnegative", "sizes uniform in d·(1 ± dispersion)"),
        "density": (_NUM, 1.0, "positive", "areal density [mass/length²]"),
        "shape": ((str, list), "disk", None,
                  "library name or file, or a list of {name, fraction, radius}"),
    },
    "model": {
        "normal": (str, "spring-dashpot", None, "spring-dashpot | spring"),
        "tangential": (str, "cundall-strack", None, "cundall-strack | coulomb | viscous | none"),
        "kn": ((str, *_NUM), 5e5, "positive", ("normal stiffness [force/length], or 'auto': "
               "from the silo's static load and [overlap]")),
        "overlap": (_NUM, None, "positive", ("with kn = 'auto': the largest overlap wanted, "
                    "as a fraction of the mean diameter (default 0.005)")),
        "restitution": (_NUM, 0.5, "positive", "coefficient of restitution (spring-dashpot)"),
        "gamma_n": (_NUM, None, "nonnegative", "normal damping instead of restitution"),
        "kt": (_NUM, None, "positive", "tangential stiffness (default k_n for cundall-strack)"),
        "mu": (_NUM, 0.5, "nonnegative", "friction coefficient"),
    },
    "wall_model": {},  # same keys as [model]; missing keys fall back to [model]
    "run": {
        "dt": ((str, *_NUM), "auto", None, "'auto' or the time step [time]"),
        "dt_factor": (_NUM, None, "positive", ("multiplies the automatic time step (≤ 2.2; "
                      "default 1)")),
        "duration": (_NUM, 10.0, "positive", "discharge time after the gate opens [time]"),
        "save_every": (int, 500, "positive", ("steps between saved frames (saving changes "
                       "nothing else)")),
        "checkpoint_every": (int, 20000, "positive",
                             "steps between checkpoints (checkpoint.npz, for --resume)"),
        "seed": (int, 1, "nonnegative", "random seed (filling, sizes, shapes)"),
        "reinject": (bool, False, None, "put exited grains back at the top"),
        "integrator": (str, "verlet", None, "verlet | gear5 | euler"),
        "gravity": (_NUM, 9.81, "positive", "gravity [length/time²]"),
        "threads": ((str, int), None, None, ("numba threads per kernel call: a whole number "
                    "turns the tuning off (default 'auto': tuned, at most the usable cores)")),
    },
    "clogs": {
        "tau": (_NUM, 1.0, "positive", "gap without exits that counts as a clog [time]"),
        "permanent_after": (_NUM, 5.0, "positive",
                            "no exit for this long = permanent clog, ends the run [time]"),
        "check_every": (_NUM, 0.05, "positive", ("how often exits are counted, grains "
                        "recycled and the clog rules checked [time]")),
    },
}
SCHEMA["wall_model"] = {k: (t, None, c, d) for k, (t, _, c, d) in SCHEMA["model"].items()}
_SHAPE_KEYS = {"name": str, "fraction": _NUM, "radius": _NUM, "max_vertices": int}


def _type_name(types):
    types = types if isinstance(types, tuple) else (types,)
    if float in types:  # an integer is a number too
        types = tuple(t for t in types if t is not int)
    names = {int: "integer", float: "number", str: "string", bool: "true/false", list: "list"}
    return " or ".join(dict.fromkeys(names[t] for t in types))


def _check_value(where, value, types, check):
    types_t = types if isinstance(types, tuple) else (types,)
    ok_type = isinstance(value, types_t) and not (isinstance(value, bool) and bool not in types_t)
    if not ok_type:
        raise ConfigError(f"{where}: expected {_type_name(types)}, got {value!r}")
    if isinstance(value, _NUM) and not isinstance(value, bool):
        if not math.isfinite(value):  # TOML has inf and nan; no field of a scene takes them
            raise ConfigError(f"{where}: must be a finite number, got {value!r}")
        if check == "positive" and not value > 0:
            raise ConfigError(f"{where}: must be > 0, got {value!r}")
        if check == "nonnegative" and not value >= 0:
            raise ConfigError(f"{where}: must be ≥ 0, got {value!r}")


def _check_shapes(source, value):
    entries = [{"name": value}] if isinstance(value, str) else value
    if not entries:
        raise ConfigError(f"{source} [grains.shape]: give at least one shape")
    for k, entry in enumerate(entries):
        where = f"{source} [grains.shape.{k}]"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a table {{name = ..., fraction = ...}}, got "
                              f"{entry!r}")
        unknown = set(entry) - set(_SHAPE_KEYS)
        if unknown:
            raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r}; allowed: "
                              + ", ".join(_SHAPE_KEYS))
        if "name" not in entry:
            raise ConfigError(f"{where}: missing 'name' (a library shape or an outline file)")
        for key, types in _SHAPE_KEYS.items():
            if entry.get(key) is not None:
                _check_value(f"{where}.{key}", entry[key], types,
                             "positive" if key != "name" else None)
        if entry.get("max_vertices") is not None and entry["max_vertices"] < 3:
            raise ConfigError(f"{where}.max_vertices: {entry['max_vertices']} cannot outline a "
                              "grain; give at least 3 (or leave it out: the outline's own)")
    # max_vertices only where given: resolved scenes (and the run hashes of sweeps made
    # before it existed) stay as they were
    return [{"name": e["name"], "fraction": float(e.get("fraction", 1.0)),
             "radius": e.get("radius"),
             **({"max_vertices": e["max_vertices"]} if e.get("max_vertices") is not None
                else {})} for e in entries]


def _check_models(source, out):
    """The contact laws of [model] and [wall_model] built once, so that a combination the
    model refuses (Cundall–Strack without friction, restitution with the spring law…) is
    refused here, with the file's name, before any run starts."""
    import re

    from ..model import model_from_section

    for section in ("model", "wall_model"):
        if section == "wall_model" and not any(v is not None for v in out[section].values()):
            continue
        try:  # kn = "auto" depends on the silo: any stiffness checks the rest
            model_from_section(out[section], fallback=out["model"] if section == "wall_model"
                               else None, auto_kn=lambda overlap: 1.0)
        except ConfigError as exc:
            text = re.sub(r"^ContactModel \[(\w+)\]", rf"{source} [{section}.\1]", str(exc))
            raise ConfigError(text) from None


def resolve_scene(data, source="scene"):
    """Check a scene dict against SCHEMA and fill defaults; returns a new dict."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected TOML tables [silo], [grains], ...")
    unknown = set(data) - set(SCHEMA)
    if unknown:
        raise ConfigError(f"{source}: unknown section [{sorted(unknown)[0]}]; allowed: "
                          + ", ".join(f"[{s}]" for s in SCHEMA))
    out = {}
    for section, keys in SCHEMA.items():
        given = data.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{source} [{section}]: expected a table, got {given!r}")
        bad = set(given) - set(keys)
        if bad:
            raise ConfigError(f"{source} [{section}.{sorted(bad)[0]}]: unknown key; allowed: "
                              + ", ".join(keys))
        resolved = {}
        for key, (types, default, check, _) in keys.items():
            if key in given:
                _check_value(f"{source} [{section}.{key}]", given[key], types, check)
                resolved[key] = given[key]
            elif default is not None:
                resolved[key] = default
        out[section] = resolved
    out["grains"]["shape"] = _check_shapes(source, out["grains"]["shape"])
    if "gamma_n" in data.get("model", {}):
        out["model"].pop("restitution", None)
    if out["model"]["normal"] == "spring":
        out["model"].pop("restitution", None)
    for section in ("model", "wall_model"):
        kn = out[section].get("kn")
        if isinstance(kn, str) and kn != "auto":
            raise ConfigError(f"{source} [{section}.kn]: must be 'auto' or a number > 0, got "
                              f"{kn!r}")
        overlap = out[section].get("overlap")
        if overlap is not None and not overlap < 0.1:
            raise ConfigError(f"{source} [{section}.overlap]: {overlap} is not a small fraction "
                              "of the diameter; give e.g. 0.005 (half a per cent)")
    _check_models(source, out)
    factor = out["run"].get("dt_factor")
    if factor is not None and not factor <= 2.2:
        raise ConfigError(f"{source} [run.dt_factor]: {factor} exceeds 2.2 (a collision would "
                          "get fewer than 10 steps); give at most 2.2")
    threads = out["run"].get("threads")
    if threads is not None and not (threads == "auto" or (isinstance(threads, int)
                                                           and not isinstance(threads, bool)
                                                           and threads >= 1)):
        raise ConfigError(f"{source} [run.threads]: must be 'auto' or a whole number ≥ 1, got "
                          f"{threads!r}")
    dt = out["run"]["dt"]
    if isinstance(dt, str) and dt != "auto":
        raise ConfigError(f"{source} [run.dt]: must be 'auto' or a number > 0, got {dt!r}")
    if not isinstance(dt, str) and not dt > 0:
        raise ConfigError(f"{source} [run.dt]: must be > 0, got {dt!r}")
    silo = out["silo"]
    if silo["outlet"] >= silo["width"]:
        raise ConfigError(f"{source} [silo.outlet]: {silo['outlet']} is not narrower than the "
                          f"silo (width {silo['width']}); give outlet < width")
    return out


def read_toml(path, what):
    """The TOML file at ``path`` as a dict; one-line ConfigError if missing or invalid.
    ``what`` names the kind of file in the message ("scene", "sweep")."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such {what} file")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def load_scene(path):
    """Read and validate a scene TOML file; shape file names become paths relative to it."""
    path = Path(path)
    scene = resolve_scene(read_toml(path, "scene"), source=str(path))
    for entry in scene["grains"]["shape"]:
        candidate = path.parent / entry["name"]
        if candidate.suffix and candidate.is_file():
            entry["name"] = str(candidate)
        elif Path(entry["name"]).suffix and not Path(entry["name"]).is_file():
            raise ConfigError(f"{path} [grains.shape]: shape file {entry['name']!r} not found "
                              f"(looked in {path.parent} and the working folder)")
    return scene


def dump_scene(scene):
    """The resolved scene as TOML text (for the run directory)."""
    import tomli_w

    clean = {s: {k: v for k, v in t.items() if v is not None} for s, t in scene.items()}
    clean["grains"]["shape"] = [{k: v for k, v in e.items() if v is not None}
                                for e in scene["grains"]["shape"]]
    return tomli_w.dumps(clean)
