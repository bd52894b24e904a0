"""The tests' one window on a Simulation's private kernel arrays.

Users read a simulation through its public API (``positions``, ``velocities``, ``energy()``,
``contact_forces()``, …: read-only views). Tests of the kernels themselves — the neighbour
lists and their springs, a checkpoint's arrays, a probe that puts two bodies where it wants
and asks for the forces — need the arrays the kernels run on. They reach them here, by the
kernels' names (``kernel(sim).f_spring`` is the private ``sim._f_spring``; the map is
``spheropoly.simulation.arrays.PRIVATE``), so a change of the private layout is mended in
one file.
"""

import numpy as np

from spheropoly.kernels.frames import frame_now
from spheropoly.simulation.arrays import PRIVATE


class _KernelArrays:
    __slots__ = ("_sim",)

    def __init__(self, sim):
        object.__setattr__(self, "_sim", sim)

    def __getattr__(self, name):
        if name not in PRIVATE:
            raise AttributeError(f"no kernel array {name!r} (spheropoly.simulation.arrays)")
        return getattr(self._sim, PRIVATE[name])

    def __setattr__(self, name, value):
        if name not in PRIVATE:
            raise AttributeError(f"no kernel array {name!r} (spheropoly.simulation.arrays)")
        setattr(self._sim, PRIVATE[name], value)


def kernel(sim):
    """The kernel arrays of ``sim`` by name, read and written in place (built first)."""
    sim.ensure_built()
    return _KernelArrays(sim)


def world_vertices(sim):
    """Every grain's core vertices in the world frame now [length], rows in the order of the
    kernel array ``wv`` (grain g's from ``gvoff[g]``), worked out as the force kernel works
    them out (kernels/frames.py ``world``: the body-frame vertices turned by the grain's
    frame now — its stored frame ``g_rot`` turned to its angle, ``frame_now`` — and moved to
    its centre, the same sums in the same order, so the same bits). ``wv`` itself holds them
    as of the last list build."""
    k = kernel(sim)
    shape_of = sim.shape_of
    counts = k.packed.counts[shape_of]
    grain = np.repeat(np.arange(len(shape_of)), counts)
    row = np.arange(len(grain)) - np.repeat(k.gvoff, counts)  # vertex index within its grain
    body = k.packed.vertices[k.packed.offsets[shape_of][grain] + row]
    x, y = k.pos[grain, 0], k.pos[grain, 1]
    now = np.array([frame_now(g, k.ang, k.g_rot) for g in range(len(shape_of))])
    c, s = now[grain, 0], now[grain, 1]
    return np.column_stack([x + c * body[:, 0] - s * body[:, 1],
                            y + s * body[:, 0] + c * body[:, 1]])
