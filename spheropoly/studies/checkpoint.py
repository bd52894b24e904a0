"""Checkpoints as data: one versioned ``.npz`` file of arrays with a JSON header, no pickle.

A checkpoint holds a run's whole state — the silo with its simulation (positions, velocities,
springs with their keys, lists, the random generator's state, counters), the scene and the
run's progress — so that a run continues bitwise as if uninterrupted. It is written as data:

* every numpy array is a member of the ``.npz`` archive (read with ``allow_pickle=False``:
  no object arrays);
* everything else is described by one JSON document (member ``header``): numbers, strings,
  lists, tuples, dicts, numpy scalars, paths, a numpy random generator (its bit generator's
  name and state), shapely geometries (as their exact WKB bytes), and objects of the classes
  listed in :data:`CLASSES` only — each as its class name and its attributes. Loading creates
  those classes' instances without calling their constructors and sets their attributes (or
  calls their ``__setstate__``); nothing in the file is run, and a class not in the list is
  refused.

Objects and arrays referenced twice are stored once and come back shared (a simulation knows
its unique shapes by identity). Arrays keep their read-only flag (numba compiles one kernel
per array type, and a read-only array is another type).

Loading checks what the kernels will index without bounds checks — the simulation's list
sizes, counts and index ranges (``Simulation.__setstate__``) — and refuses an inconsistent
file in one line, so a crafted file cannot make a kernel write outside its arrays.

The header names the format and its version: an unknown version or a foreign file is refused
in one line. The pickled checkpoints (``checkpoint.pkl``) of earlier versions are not read
implicitly: ``spheropoly checkpoint convert DIR`` converts one (it unpickles it, which runs
whatever the file holds: only for files you made).
"""

import importlib
import io
import json
import zipfile
from pathlib import Path, PurePath

import numpy as np

from .. import __version__
from ..errors import ConfigError
from ..io.run_dir import write_bytes_atomic

__all__ = ["CLASSES", "FORMAT", "LEGACY_NAME", "NAME", "VERSION", "CheckpointError",
           "convert", "dumps", "load", "loads", "save"]

FORMAT = "spheropoly-checkpoint"
VERSION = 1
#: the file name of a checkpoint in a run or campaign folder
NAME = "checkpoint.npz"
#: the pickled checkpoints of earlier versions (converted by ``spheropoly checkpoint convert``)
LEGACY_NAME = "checkpoint.pkl"

#: The classes a checkpoint may hold ("module:qualified name"); any other is refused.
CLASSES = frozenset({
    "spheropoly.simulation:Simulation",
    "spheropoly.thread_tuner:ThreadTuner",
    "spheropoly.thread_tuner:CoreMonitor",
    "spheropoly.model:ContactModel",
    "spheropoly.shapes.shape:Shape",
    "spheropoly.shapes.pack:PackedShapes",
    "spheropoly.scenes.silo:Silo",
    "spheropoly.scenes.silo:SiloGeometry",
    "spheropoly.scenes.silo:GrainMix",
    "spheropoly.studies.campaign:ClogRules",
    "spheropoly.studies.campaign:_Progress",
    "spheropoly.studies.flow:FlowRules",
    "spheropoly.shapes.pipeline:Fidelity",
    "spheropoly.analysis.outlet_profile:OutletProfile",
    "spheropoly.studies.scene_run:_RunState",
})


class CheckpointError(ConfigError):
    """A checkpoint that cannot be read (or an object that cannot be written as one)."""


def _name(cls):
    return f"{cls.__module__}:{cls.__qualname__}"


def _state_of(x):
    """An object's state: its own ``__getstate__`` if it has one, else its attributes
    (``__dict__`` and ``__slots__``)."""
    getstate = getattr(type(x), "__getstate__", None)
    if getstate is not None and getstate is not object.__getstate__:
        return x.__getstate__()
    state = dict(getattr(x, "__dict__", {}))
    for cls in type(x).__mro__:
        slots = getattr(cls, "__slots__", ())
        for slot in (slots,) if isinstance(slots, str) else slots:
            if slot not in ("__dict__", "__weakref__") and hasattr(x, slot):
                state[slot] = getattr(x, slot)
    return state


def _same_arrays(items):
    first = items[0]
    return isinstance(first, np.ndarray) and all(
        type(a) is np.ndarray and a.shape == first.shape and a.dtype == first.dtype
        and a.flags.writeable for a in items)


class _Writer:
    def __init__(self):
        self.arrays = {}
        self.memo = {}  # id → reference number (objects and arrays)
        self.keep = []  # the objects memoised, alive until the end (ids stay unique)

    def encode(self, x):
        if x is None or isinstance(x, (bool, str)):
            return x
        if isinstance(x, (int, float)) and type(x) in (int, float):
            return x
        if isinstance(x, np.ndarray):
            return self._array(x)
        if isinstance(x, np.generic):
            return {"N": x.dtype.str, "v": x.item()}
        if isinstance(x, list):
            if len(x) > 8 and _same_arrays(x):  # rows of one kind: one member, not thousands
                return {"L": self._array(np.stack(x))}
            return [self.encode(v) for v in x]
        if isinstance(x, tuple):
            return {"T": [self.encode(v) for v in x]}
        if isinstance(x, dict):
            return {"D": [[self.encode(k), self.encode(v)] for k, v in x.items()]}
        if isinstance(x, (set, frozenset)):
            return {"S": [self.encode(v) for v in x], "f": isinstance(x, frozenset)}
        if isinstance(x, PurePath):
            return {"P": str(x)}
        if isinstance(x, np.random.Generator):
            bit = x.bit_generator
            return {"G": type(bit).__name__, "s": self.encode(bit.state)}
        if isinstance(x, np.dtype):
            return {"Y": x.str}
        if isinstance(x, bytes):
            return {"B": self._array(np.frombuffer(x, dtype=np.uint8))}
        if type(x).__module__.startswith("shapely."):  # a geometry, as its exact WKB
            import shapely

            return {"W": self._array(np.frombuffer(shapely.to_wkb(x), dtype=np.uint8))}
        name = _name(type(x))
        if name not in CLASSES:
            raise CheckpointError(f"checkpoint: cannot write an object of type {name} (only "
                                  "arrays, plain values and spheropoly's state classes)")
        if id(x) in self.memo:
            return {"R": self.memo[id(x)]}
        ref = len(self.memo)
        self.memo[id(x)] = ref
        self.keep.append(x)
        return {"O": name, "id": ref, "s": self.encode(_state_of(x))}

    def _array(self, a):
        if a.dtype.hasobject:
            raise CheckpointError("checkpoint: cannot write an array of Python objects")
        if id(a) in self.memo:
            return {"R": self.memo[id(a)]}
        ref = len(self.memo)
        self.memo[id(a)] = ref
        self.keep.append(a)
        key = f"a{len(self.arrays)}"
        self.arrays[key] = a
        return {"A": key, "id": ref, "w": bool(a.flags.writeable)}


class _Reader:
    def __init__(self, archive, source):
        self.archive = archive
        self.source = source
        self.memo = {}

    def fail(self, what):
        raise CheckpointError(f"{self.source}: {what}; this checkpoint cannot be read (delete "
                              "it to start afresh)")

    def decode(self, x):
        if x is None or isinstance(x, (bool, int, float, str)):
            return x
        if isinstance(x, list):
            return [self.decode(v) for v in x]
        if not isinstance(x, dict) or len(x) == 0:
            self.fail(f"unexpected entry {str(x)[:60]!r}")
        if "A" in x:
            if x["A"] not in self.archive.files:
                self.fail(f"array {x['A']} missing")
            a = self.archive[x["A"]]
            if not x.get("w", True):
                a.flags.writeable = False
            self.memo[x["id"]] = a
            return a
        if "R" in x:
            if x["R"] not in self.memo:
                self.fail(f"reference {x['R']} before its object")
            return self.memo[x["R"]]
        if "L" in x:
            return list(self.decode(x["L"]))
        if "T" in x:
            return tuple(self.decode(v) for v in x["T"])
        if "D" in x:
            return {self._key(k): self.decode(v) for k, v in x["D"]}
        if "S" in x:
            items = [self._key(v) for v in x["S"]]
            return frozenset(items) if x.get("f") else set(items)
        if "N" in x:
            return np.dtype(x["N"]).type(x["v"])
        if "P" in x:
            return Path(x["P"])
        if "Y" in x:
            return np.dtype(x["Y"])
        if "B" in x:
            return self.decode(x["B"]).tobytes()
        if "W" in x:
            import shapely

            return shapely.from_wkb(self.decode(x["W"]).tobytes())
        if "G" in x:
            bit = getattr(np.random, x["G"], None)
            if not (isinstance(bit, type) and issubclass(bit, np.random.BitGenerator)):
                self.fail(f"unknown random bit generator {x['G']!r}")
            gen = np.random.Generator(bit())
            gen.bit_generator.state = self.decode(x["s"])
            return gen
        if "O" in x:
            return self._object(x)
        self.fail(f"unexpected entry {str(x)[:60]!r}")

    def _key(self, k):
        k = self.decode(k)
        if isinstance(k, list):  # a list cannot be a key: it was a tuple
            self.fail("a list as a dict key")
        return k

    def _object(self, x):
        name = x["O"]
        if name not in CLASSES:
            self.fail(f"holds an object of type {name}, which a checkpoint may not hold")
        module, _, qualname = name.partition(":")
        cls = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part, None)
        if not isinstance(cls, type):
            self.fail(f"type {name} does not exist in this version of spheropoly")
        obj = cls.__new__(cls)
        self.memo[x["id"]] = obj
        state = self.decode(x["s"])
        if hasattr(obj, "__setstate__"):
            obj.__setstate__(state)
        elif not isinstance(state, dict):
            self.fail(f"the state of a {name} is not a table of attributes")
        else:
            for key, value in state.items():  # frozen dataclasses and __slots__ alike
                object.__setattr__(obj, key, value)
        return obj


def dumps(blob, kind):
    """The bytes of a checkpoint of ``blob`` (a dict) of the given ``kind`` ("silo run",
    "campaign", …)."""
    writer = _Writer()
    header = {"format": FORMAT, "version": VERSION, "kind": kind,
              "spheropoly_version": __version__, "root": writer.encode(blob)}
    buffer = io.BytesIO()
    np.savez(buffer, header=np.array(json.dumps(header)), **writer.arrays)
    return buffer.getvalue()


def save(path, blob, kind, resume=None):
    """Write a checkpoint atomically (the previous one stays if there is no room)."""
    write_bytes_atomic(Path(path), dumps(blob, kind), resume=resume)


def loads(data, kind, source="checkpoint"):
    """The blob of a checkpoint's bytes; ``kind`` must match. Raises :class:`CheckpointError`
    with one line for a foreign, truncated or unknown-version file."""
    try:
        archive = np.load(io.BytesIO(data), allow_pickle=False)
        header = json.loads(str(archive["header"][()]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError,
            RecursionError) as exc:
        raise CheckpointError(f"{source}: not a spheropoly checkpoint ({type(exc).__name__}); "
                              "delete it to start afresh") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{source}: not a spheropoly checkpoint (no {FORMAT} header)")
    if header.get("version") != VERSION:
        raise CheckpointError(f"{source}: checkpoint format version {header.get('version')!r}, "
                              f"this spheropoly reads version {VERSION}; continue it with the "
                              f"spheropoly that wrote it ({header.get('spheropoly_version')})")
    if header.get("kind") != kind:
        raise CheckpointError(f"{source}: a {header.get('kind')!r} checkpoint, not a {kind!r} one")
    with archive:
        try:
            return _Reader(archive, source).decode(header["root"])
        except CheckpointError:
            raise
        except ConfigError as exc:  # a state's own check (Simulation: sizes, index ranges)
            raise CheckpointError(f"{source}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 — a malformed or crafted file: one line
            raise CheckpointError(f"{source}: not a readable spheropoly checkpoint (its "
                                  f"content is malformed: {type(exc).__name__}); delete it "
                                  "to start afresh") from None


def load(path, kind):
    """The blob of the checkpoint file ``path`` (see :func:`loads`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read it ({exc.strerror})") from None
    return loads(data, kind, source=str(path))


def legacy_hint(folder):
    """The one line for a folder that holds only a pickled checkpoint of an earlier version."""
    return (f"{Path(folder) / LEGACY_NAME}: a pickled checkpoint of an earlier spheropoly; "
            f"convert it with `spheropoly checkpoint convert {folder}` (this unpickles it: "
            "only for files you made), then continue")


#: modules renamed since pickled checkpoints were written: old name → new name
RENAMED = {"spheropoly.silo_job": "spheropoly.studies.scene_run",
           "spheropoly.studies.silo_comparison": "spheropoly.studies.shape_comparison",
           "spheropoly.analysis.flow": "spheropoly.analysis.flow_rate"}


def _renamed_unpickler():
    import pickle

    class Renamed(pickle.Unpickler):
        def find_class(self, module, name):
            return super().find_class(RENAMED.get(module, module), name)

    return Renamed


def convert(folder):
    """Convert the pickled checkpoint of ``folder`` (``checkpoint.pkl``) to ``checkpoint.npz``;
    returns the new file's path. The pickle is kept (renamed ``checkpoint.pkl.converted``)."""
    folder = Path(folder)
    old = folder / LEGACY_NAME
    if not old.is_file():
        raise CheckpointError(f"{folder}: no {LEGACY_NAME} to convert")
    if (folder / NAME).exists():
        raise CheckpointError(f"{folder}: holds both {LEGACY_NAME} and {NAME}; the {NAME} is "
                              f"the newer state — delete the {LEGACY_NAME}")
    try:
        with open(old, "rb") as f:
            # explicit: the user asked to convert their own file
            blob = _renamed_unpickler()(f).load()
    except Exception as exc:  # noqa: BLE001 — a truncated or foreign file: one clear line
        raise CheckpointError(f"{old}: not a readable pickled checkpoint "
                              f"({type(exc).__name__})") from None
    if not isinstance(blob, dict) or "silo" not in blob:
        raise CheckpointError(f"{old}: not a spheropoly checkpoint")
    kind = blob.pop("kind", "campaign")
    new = folder / NAME
    save(new, blob, kind)
    load(new, kind)  # readable before the pickle is put aside
    old.rename(old.with_name(LEGACY_NAME + ".converted"))
    return new
