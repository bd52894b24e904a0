"""A saved state checked before a kernel sees it (part of :class:`Simulation`).

The kernels index their arrays without bounds checks. A state read from a checkpoint file
(spheropoly.studies.checkpoint) is data someone else may have written: before it is used,
every array the kernels index must have the length the others imply and every index in it
must lie in range — otherwise a crafted or damaged file could make a kernel read or write
outside its arrays. One line names the first array that fails.
"""

import numba
import numpy as np

from ..errors import ConfigError
from .arrays import PRIVATE


def _private(name):
    """The attribute that holds the kernel array ``name`` (messages use the plain name)."""
    return PRIVATE[name]


def _fail(what):
    raise ConfigError(f"checkpoint: the simulation state is inconsistent ({what}); the file is "
                      "damaged or was not written by spheropoly")


def _length(name, a, n):
    if not isinstance(a, np.ndarray) or len(a) != n:
        _fail(f"{name} has {len(a) if hasattr(a, '__len__') else '?'} rows, {n} expected")


def _within(name, a, lo, hi):
    """Every value of ``a`` in [lo, hi)."""
    a = np.asarray(a)
    if a.size and (a.min() < lo or a.max() >= hi):
        _fail(f"{name} holds values outside [{lo}, {hi})")


def _rows(name, a, row):
    """``a`` has rows of shape ``row`` (its trailing dimensions)."""
    if not isinstance(a, np.ndarray) or a.shape[1:] != row:
        _fail(f"{name} has rows of shape {getattr(a, 'shape', '?')[1:]}, {row} expected")


#: trailing shapes of the kernels' arrays (a row of another width is read past its end)
ROWS = {"pos": (2,), "vel": (2,), "acc": (2,), "pos_ref": (2,), "g_rot": (3,),
        "g_energy": (2,), "gear": (6, 3), "f_spring": (2,), "old_spring": (2,),
        "pair_out": (8,), "wv": (2,), "ev_vel": (2,), "walls": (5,), "wall_a": (2,),
        "wall_b": (2,)}
#: the kernels' small fixed-size arrays and their sizes
FIXED = {"counts": 3, "diag": 4, "ledger": 3, "ev_count": 1, "skin_rule": 3, "domain": 5}


class LoadedStateCheck:
    """``_check_loaded_state``: sizes and index ranges of a built state's kernel arrays."""

    def _check_loaded_state(self):
        if not getattr(self, "_built", False):
            return
        for name, row in ROWS.items():
            _rows(name, getattr(self, _private(name), None), row)
        for name, size in FIXED.items():
            _length(name, getattr(self, _private(name), None), size)
        n = len(self._pos)
        for name in ("ang", "vel", "omg", "acc", "alp", "inv_mass", "inv_inertia", "active",
                     "shape_of", "gvoff", "g_rot", "g_skin", "g_disp", "g_cross", "pos_ref",
                     "ang_ref", "g_flag", "g_energy", "exited", "cell_next", "gear", "mass",
                     "inertia"):
            _length(name, getattr(self, _private(name), None), n)
        packed = self._packed
        shapes, vertices = len(packed.counts), len(packed.vertices)
        _length("packed offsets", packed.offsets, shapes)
        _within("packed offsets + counts", packed.offsets + packed.counts, 1, vertices + 1)
        _length("edge lengths", self._edge_inv_len2, vertices)
        _within("shape_of", self._shape_of, 0, shapes)
        _within("world vertices of the grains", self._gvoff + packed.counts[self._shape_of], 1,
                len(self._wv) + 1)
        _within("gvoff", self._gvoff, 0, len(self._wv))
        # each grain's sweep radius, derived (never read from the file)
        self._g_rad = packed.radii[self._shape_of]
        walls = len(self._wall_r)
        for name in ("wall_a", "wall_b", "walls", "wall_on"):
            _length(name, getattr(self, _private(name)), walls)
        pairs, features = len(self._pair_i), len(self._f_side)
        for name in ("pair_j", "pair_kind", "pair_out", "pair_gamma"):
            _length(name, getattr(self, _private(name)), pairs)
        _length("f_start", self._f_start, pairs + 1)
        for name in ("f_v", "f_e", "f_key", "f_gap", "f_spring", "old_key", "old_spring"):
            _length(name, getattr(self, _private(name)), features)
        n_pairs, n_features = int(self._counts[0]), int(self._counts[1])
        if not (0 <= n_pairs <= pairs and 0 <= n_features <= features):
            _fail("the pair or feature count exceeds its list")
        kind = self._pair_kind[:n_pairs]
        _within("pair_kind", kind, 0, 2)
        _within("pair_i", self._pair_i[:n_pairs], 0, n)
        _within("pair_j of grain pairs", self._pair_j[:n_pairs][kind == 0], 0, n)
        _within("pair_j of wall pairs", self._pair_j[:n_pairs][kind == 1], 0, max(walls, 1))
        starts = self._f_start[:n_pairs + 1]
        if np.any(np.diff(starts) < 0) or (len(starts) and (starts[0] < 0
                                                             or starts[-1] > n_features)):
            _fail("f_start is not an increasing list of feature offsets")
        most = int(packed.counts.max())
        _within("f_v", self._f_v[:n_features], 0, max(most, 2))
        _within("f_e", self._f_e[:n_features], -1, max(most, 2))
        _within("f_side", self._f_side[:n_features], 0, 2)
        _length("g_pstart", self._g_pstart, n + 1)
        if np.any(np.diff(self._g_pstart) < 0) or self._g_pstart[0] < 0 \
                or self._g_pstart[-1] > len(self._g_plist):
            _fail("g_pstart is not an increasing list of offsets into g_plist")
        _within("g_plist", self._g_plist[:self._g_pstart[-1]], -n_pairs, max(n_pairs, 1))
        _within("cell_next", self._cell_next, -1, n)
        _within("cell_head", self._cell_head, -1, n)
        if self._g_count.shape != (7, n + 1) or self._scratch.ndim != 2 \
                or self._scratch.shape[1] < 2 * packed.max_vertices + n:
            _fail("the rebuild's work arrays do not match the grains")
        if len(self._scratch) < numba.config.NUMBA_NUM_THREADS:
            # one row per thread of *this* machine (a state saved where numba had fewer
            # threads would be written past its end): a work array, its contents do not matter
            self._scratch = np.zeros((numba.config.NUMBA_NUM_THREADS, self._scratch.shape[1]),
                                    dtype=np.int64)
        if len(self._staging) != 9 or any(len(a) != (pairs if k < 4 else features)
                                         for k, a in enumerate(self._staging)):
            _fail("the rebuild's staging lists do not match the lists")
        meta, start, cells, edges = self._edge_grid
        _rows("edge grid meta", meta, (5,))
        if len(meta) != 2 * shapes or len(start) != len(meta):
            _fail("the edge grids do not match the shapes (two per shape)")
        _within("edge grid cells", cells, 0, len(edges) + 1)
        _within("edge grid edges", edges, 0, max(most, 1))
        # a grid of G × G cells from its start, and the cell after its last
        _within("edge grid extents", start + meta[:, 3].astype(np.int64) ** 2, 0, len(cells))
        events = int(self._ev_count[0])
        if not 0 <= events <= len(self._ev_time) or len(self._ev_grain) != len(self._ev_time):
            _fail("the exit event count exceeds its list")
        _within("exit grains", self._ev_grain[:events], 0, n)
