"""A run directory: resolved config, trajectory (HDF5), exit events (CSV), summary (JSON).

Everything is written as it goes and flushed: a killed run keeps its config, every saved
frame and every exit recorded so far. An existing non-empty directory is never overwritten
unless asked (``overwrite=True``).

Layout::

    DIR/config.toml      the scene as run, with all defaults filled in
    DIR/trajectory.h5    frames of positions, angles, velocities, spins, active flags, walls
                         on/off and the contact forces; the shapes (spheropoly.io.trajectory)
    DIR/exits.csv        time,grain,shape,vx,vy  (time since the gate opened)
    DIR/summary.json     version, seed, model, dt, kernel choice, timings, accounting, results
    DIR/checkpoint.npz   the state to continue from (``spheropoly run --resume DIR``; data,
                         not a pickle: spheropoly.studies.checkpoint)

A frame is complete when its time is written (time is written last, its fill value is NaN):
a run killed in the middle of a frame leaves that frame's time NaN and every earlier frame
readable (spheropoly.io.trajectory.complete_frames).
"""

import csv
import json
import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .room import RESUME, ensure_room, full_error, is_full
from .trajectory import TrajectoryWriter

__all__ = ["RunDirectory", "write_csv_atomic", "write_text_atomic", "write_bytes_atomic",
           "RESUME"]


# the first line of exits.csv
EXITS_HEADER = "time,grain,shape,vx,vy\n"

class RunDirectory:
    """Writer for one run's outputs (see module docstring)."""

    def __init__(self, path, overwrite=False):
        self.path = self.check_free(path, overwrite)
        self.path.mkdir(parents=True, exist_ok=True)
        # an overwritten folder keeps no pickled checkpoint of an earlier version: a later
        # `spheropoly checkpoint convert` must not bring its old state back
        (self.path / "checkpoint.pkl").unlink(missing_ok=True)
        self._h5 = None
        self._exits = None
        self.resume = f"`spheropoly run --resume {self.path}`"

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
        write_text_atomic(self.path / name, text, self.resume)

    def write_summary(self, summary):
        self.write_text("summary.json", json.dumps(summary, indent=2, default=_jsonable))

    def open_trajectory(self, sim, labels, attrs=None):
        """Create trajectory.h5 for the grains and walls of ``sim`` (spheropoly.io.trajectory)."""
        self._h5 = TrajectoryWriter(self.path / "trajectory.h5", sim, labels, attrs,
                                    resume=self.resume)
        return self._h5

    def save_frame(self, sim, wall_loads=None):
        return self._h5.save(sim, wall_loads)

    @classmethod
    def reopen(cls, path, frames, exits):
        """Open an existing run directory to continue it: trajectory.h5 cut back to
        ``frames`` frames, exits.csv to ``exits`` rows; later writes append."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self.resume = f"`spheropoly run --resume {self.path}`"
        self._h5 = TrajectoryWriter.reopen(self.path / "trajectory.h5", frames, self.resume)
        csv_path = self.path / "exits.csv"
        lines = (csv_path.read_text().splitlines(keepends=True) if csv_path.is_file()
                 else [EXITS_HEADER])
        if len(lines) < 1 + exits:
            raise ConfigError(f"{csv_path}: has fewer exits than its checkpoint; the run "
                              "directory was changed — run the scene again")
        write_text_atomic(csv_path, "".join(lines[:1 + exits]), self.resume)
        self._exits = open(self.path / "exits.csv", "a", newline="")
        self._writer = csv.writer(self._exits, lineterminator="\n")
        return self

    def set_attr(self, key, value):
        if self._h5 is not None:
            self._h5.set_attr(key, value)

    def append_exits(self, times, grains, labels, vx, vy):
        new = self._exits is None
        if new:
            self._exits = open(self.path / "exits.csv", "w", newline="")
            # one line ending for the rows written now and the rows a resume keeps (read back
            # with universal newlines): a resumed exits.csv is byte-identical to a straight one
            self._writer = csv.writer(self._exits, lineterminator="\n")
            self._exits.write(EXITS_HEADER)
        # a row is under 80 bytes: a row that does not fit is not started
        ensure_room(self.path / "exits.csv", 80 * len(times), self.resume)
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


def write_text_atomic(path, text, resume=RESUME):
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename;
    with no room for it, :class:`~spheropoly.errors.OutputFullError` and ``path`` as it was
    (``resume``: what the message tells the user to run once there is room)."""
    write_bytes_atomic(path, text.encode(), resume)


def write_bytes_atomic(path, data, resume=RESUME):
    """:func:`write_text_atomic` for bytes (a checkpoint)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    ensure_room(tmp, len(data), resume)
    try:
        tmp.write_bytes(data)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if is_full(exc):
            raise full_error(tmp, exc.strerror or str(exc), resume) from None
        raise
    os.replace(tmp, path)
