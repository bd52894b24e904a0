"""Grain frames and world vertices.

A polygon's or pill's core vertices are kept in its body frame (the packed shapes'
``vertices``); each grain carries a stored frame (cos θ_f, sin θ_f, θ_f) of an angle θ_f it
had recently (a disk's one vertex is its centre, its frame unused). What needs the frame
now turns the stored one by θ − θ_f (:func:`frame_now`, a short Taylor series, no store):
the force kernel, for the pairs whose features may touch, and the list build. Only the
per-grain pass stores a new frame (:func:`rotation`), once a grain has turned ``REFRESH``
from the stored one: when lists are built does not change a frame, so the trajectory does
not depend on the skin (tests/test_broadphase.py). Turning every frame every step had 40 %
of the samples of the per-grain pass of benchmarks/peers' hexagon gas, where almost no pair
touches; without it the gas's step on one thread took 0.970 of the time (docs/architecture.md,
"Frames where they are used").

The force kernel works out the world vertices its listed features touch (:func:`world`);
the list build writes every grain's into ``wv`` for its own search
(:func:`write_world_vertices`), from the same frames now, so the two agree to the bit.
Writing and re-reading every vertex of every grain each step was two thirds of a settled
cow pile's per-grain passes (docs/architecture.md, "World vertices where they are used").
"""

import math

import numba as nb

from .options import INNER

# 1/k! for the Taylor series of cos and sin in rotation
_INV_FACT3 = 1.0 / 6.0
_INV_FACT4 = 1.0 / 24.0
_INV_FACT5 = 1.0 / 120.0
_INV_FACT6 = 1.0 / 720.0
_INV_FACT7 = 1.0 / 5040.0

# the Taylor series below is exact to rounding for turns below 0.03 rad (remainders below
# 2e-17); the per-grain pass stores a new frame once a grain has turned REFRESH from its
# stored one, so that frame_now stays on the series for turns of up to 0.01 rad per step
REFRESH = 0.02
TAYLOR_TURN = 0.03


@nb.njit(cache=True, inline="always")
def _turned(c0, s0, d):
    """(cos, sin) of θ_f + d from (cos θ_f, sin θ_f), |d| < TAYLOR_TURN: cos d and sin d
    from their Taylor series (remainders below 2e-17)."""
    d2 = d * d
    # Horner with the reciprocal factorials as constants: LLVM keeps a division by 12.0
    # a division (it is not exact)
    cd = 1.0 - d2 * (0.5 - d2 * (_INV_FACT4 - d2 * _INV_FACT6))
    sd = d * (1.0 - d2 * (_INV_FACT3 - d2 * (_INV_FACT5 - d2 * _INV_FACT7)))
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


@nb.njit(cache=True, inline="always")
def frame_now(g, ang, g_rot):
    """(cos θ, sin θ) of grain g at its angle now, from its stored frame ``g_rot[g]`` =
    (cos θ_f, sin θ_f, θ_f), not stored: the stored frame itself when θ = θ_f (just after it
    was stored, and for a grain that does not turn), else turned by θ − θ_f (for turns below
    TAYLOR_TURN, the series of :func:`_turned`; beyond, cos θ and sin θ directly). The same
    bits wherever it is called on the same arrays (the force kernel and the list build)."""
    d = ang[g] - g_rot[g, 2]
    if d == 0.0:
        return g_rot[g, 0], g_rot[g, 1]
    if abs(d) < TAYLOR_TURN:
        return _turned(g_rot[g, 0], g_rot[g, 1], d)
    return math.cos(ang[g]), math.sin(ang[g])


@nb.njit(cache=True, inline="always")
def rotation(g, ang, g_rot, exact):
    """(cos θ, sin θ) of grain g at its angle now, stored: ``g_rot[g]`` = (cos θ, sin θ, θ).

    The stored frame is turned by the rotation since, Δθ = θ − θ_f: for |Δθ| < TAYLOR_TURN
    by :func:`_turned`, then brought back to unit length by one Newton step — no libm sincos
    (settled pile of 2000 hexagons, when every frame was turned every step: 212 → 197 µs per
    step). Larger turns and ``exact`` take cos θ and sin θ directly. Rounding moves the
    frame off θ by ~1e-16 rad per store, below the rounding of θ itself (ulp(θ) ≥ 1e-16 for
    |θ| ≥ 1). Called by the per-grain pass once a grain has turned REFRESH, and for a scene
    that changed (``exact``).
    """
    d = ang[g] - g_rot[g, 2]
    if exact:
        c = math.cos(ang[g])
        s = math.sin(ang[g])
    elif d == 0.0:
        return g_rot[g, 0], g_rot[g, 1]
    else:
        c, s = frame_now(g, ang, g_rot)
        if abs(d) < TAYLOR_TURN:  # turned by the series: back to unit length
            k = 1.5 - 0.5 * (c * c + s * s)  # 1/√(c² + s²) to O((c² + s² − 1)²)
            c *= k
            s *= k
    g_rot[g, 0] = c
    g_rot[g, 1] = s
    g_rot[g, 2] = ang[g]
    return c, s


@nb.njit(**INNER)
def world(sv, frame, k):
    """Core vertex k of a body in the world frame [length], from its body-frame vertex in
    ``sv`` and ``frame`` = (first row of the body's shape in ``sv``, x, y [length], cos θ,
    sin θ): the force kernel turns only the vertices its features touch
    (docs/architecture.md, "World vertices where they are used")."""
    base, x, y, c, s = frame
    bx = sv[base + k, 0]
    by = sv[base + k, 1]
    return x + c * bx - s * by, y + s * bx + c * by


@nb.njit(cache=True, inline="always")
def write_world_vertices(sv, frame, n, wv, out):
    """A body's ``n`` core vertices in the world frame (:func:`world`; a disk's one vertex
    is its centre) into rows ``out`` … ``out + n − 1`` of ``wv`` [length]: the list build's
    copy of every grain's."""
    if n == 1:
        wv[out, 0] = frame[1]
        wv[out, 1] = frame[2]
        return
    for k in range(n):
        wv[out + k, 0], wv[out + k, 1] = world(sv, frame, k)


@nb.njit(cache=True, inline="always")
def world_vertices(g, pos, ang, g_rot, exact, shape_of, gvoff, sv, s_off, s_cnt, wv):
    """Grain g's core vertices in the world frame into ``wv`` [length], its frame first
    (:func:`rotation`): for a scene that changed (a step keeps only the frames; the list
    build writes ``wv``: :func:`write_world_vertices`)."""
    s = shape_of[g]
    # a disk's one vertex is its centre: no frame to compute (write_world_vertices)
    c, sn = (1.0, 0.0) if s_cnt[s] == 1 else rotation(g, ang, g_rot, exact)
    write_world_vertices(sv, (s_off[s], pos[g, 0], pos[g, 1], c, sn), s_cnt[s], wv, gvoff[g])
