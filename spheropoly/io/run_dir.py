"""A run directory: resolved config, trajectory (HDF5), exit events (CSV), summary (JSON).

Everything is written as it goes and flushed: a killed run keeps its config, every saved
frame and every exit recorded so far. An existing non-empty directory is never overwritten
unless asked (``overwrite=True``).

Layout::

    DIR/config.toml      the scene as run, with all defaults filled in
    DIR/trajectory.h5    /time [F], /positions [F, N, 2], /angles [F, N], /active [F, N];
                         /shapes/k/vertices, attrs radius, name; /grain_shape [N]; units in attrs
    DIR/exits.csv        time,grain,shape,vx,vy  (time since the gate opened)
    DIR/summary.json     version, seed, model, dt, kernel choice, timings, accounting, results
    DIR/checkpoint.pkl   the state to continue from (``spheropoly run --resume DIR``)

A frame is complete when its time is written (time is written last, its fill value is NaN):
a run killed in the middle of a frame leaves that frame's time NaN and every earlier frame
readable (:func:`complete_frames`).
"""

import csv
import json
import os
from pathlib import Path

import h5py
import numpy as np

from ..errors import ConfigError

__all__ = ["RunDirectory", "write_csv_atomic", "write_text_atomic", "complete_frames"]

FRAME_DATASETS = ("positions", "angles", "active")  # written before "time"


def complete_frames(h5):
    """Number of complete frames in an open trajectory file."""
    t = h5["time"][:]
    bad = np.flatnonzero(~np.isfinite(t))
    return int(bad[0]) if len(bad) else len(t)


class RunDirectory:
    """Writer for one run's outputs (see module docstring)."""

    def __init__(self, path, overwrite=False):
        self.path = self.check_free(path, overwrite)
        self.path.mkdir(parents=True, exist_ok=True)
        self._h5 = None
        self._exits = None

    @staticmethod
    def check_free(path, overwrite=False):
        """Raise unless ``path`` may become a run directory (absent, empty, or ``overwrite``);
        creates nothing. Returns the Path."""
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise ConfigError(f"--out {path}: exists and is not a folder; pick another path")
        if path.is_dir() and any(path.iterdir()) and not overwrite:
            raise ConfigError(f"--out {path}: folder exists and is not empty; nothing was "
                              "written — pick a new folder or pass --overwrite")
        return path

    def write_text(self, name, text):
        write_text_atomic(self.path / name, text)

    def write_summary(self, summary):
        self.write_text("summary.json", json.dumps(summary, indent=2, default=_jsonable))

    def open_trajectory(self, shapes, grain_shape, labels):
        """Create trajectory.h5 for N grains of the given unique shapes."""
        # no file lock: a reader (a plot, a movie, a check) may look at a running trajectory
        f = h5py.File(self.path / "trajectory.h5", "w", locking=False)
        n = len(grain_shape)
        f.attrs["description"] = "spheropoly trajectory: one frame every save_every steps"
        f.attrs["units"] = "lengths [length], angles [rad], time [time]"
        for name, shape in (("positions", (0, n, 2)), ("angles", (0, n))):
            f.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:], dtype="f8",
                             chunks=(1,) + shape[1:])
        f.create_dataset("active", shape=(0, n), maxshape=(None, n), dtype="u1", chunks=(1, n))
        f.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,),
                         fillvalue=np.nan)
        f["time"].attrs["meaning"] = "simulation time; the gate opened at attrs['t_open']"
        group = f.create_group("shapes")
        for k, s in enumerate(shapes):
            g = group.create_group(str(k))
            g.create_dataset("vertices", data=s.vertices)
            g.attrs["radius"] = s.radius
            g.attrs["name"] = s.name
        f.create_dataset("grain_shape", data=np.asarray(grain_shape, dtype=np.int64))
        f.create_dataset("grain_label", data=np.array(labels, dtype=h5py.string_dtype()))
        f.flush()
        self._h5 = f
        return f

    def save_frame(self, time, positions, angles, active):
        f = self._h5
        k = f["time"].shape[0]
        for name, value in (("positions", positions), ("angles", angles), ("active", active),
                            ("time", time)):  # time last: it marks the frame complete
            ds = f[name]
            ds.resize(k + 1, axis=0)
            ds[k] = value
        f.flush()

    @classmethod
    def reopen(cls, path, frames, exits):
        """Open an existing run directory to continue it: trajectory.h5 cut back to
        ``frames`` frames, exits.csv to ``exits`` rows; later writes append."""
        self = cls.__new__(cls)
        self.path = Path(path)
        try:
            f = h5py.File(self.path / "trajectory.h5", "a", locking=False)
        except OSError as exc:
            raise ConfigError(f"{self.path / 'trajectory.h5'}: cannot be opened to continue "
                              f"({exc}); run the scene again") from None
        if f["time"].shape[0] < frames:
            f.close()
            raise ConfigError(f"{self.path / 'trajectory.h5'}: has fewer frames than its "
                              "checkpoint; the run directory was changed — run the scene again")
        for name in (*FRAME_DATASETS, "time"):
            f[name].resize(frames, axis=0)
        f.flush()
        self._h5 = f
        csv_path = self.path / "exits.csv"
        lines = (csv_path.read_text().splitlines(keepends=True) if csv_path.is_file()
                 else ["time,grain,shape,vx,vy\r\n"])
        if len(lines) < 1 + exits:
            raise ConfigError(f"{csv_path}: has fewer exits than its checkpoint; the run "
                              "directory was changed — run the scene again")
        write_text_atomic(csv_path, "".join(lines[:1 + exits]))
        self._exits = open(self.path / "exits.csv", "a", newline="")
        self._writer = csv.writer(self._exits)
        return self

    def set_attr(self, key, value):
        if self._h5 is not None:
            self._h5.attrs[key] = value
            self._h5.flush()

    def append_exits(self, times, grains, labels, vx, vy):
        new = self._exits is None
        if new:
            self._exits = open(self.path / "exits.csv", "w", newline="")
            self._writer = csv.writer(self._exits)
            self._writer.writerow(["time", "grain", "shape", "vx", "vy"])
        for row in zip(times, grains, labels, vx, vy):
            self._writer.writerow([f"{row[0]:.9g}", int(row[1]), row[2], f"{row[3]:.6g}",
                                   f"{row[4]:.6g}"])
        self._exits.flush()

    def close(self):
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
        if self._exits is None:
            self.append_exits([], [], [], [], [])
        self._exits.close()


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def write_csv_atomic(path, rows, fields):
    """Write dict rows as CSV to ``path`` through a temporary file: a reader (or a killed
    writer) never sees half a table."""
    import io as _io

    path = Path(path)
    buf = _io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buf.getvalue())


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
