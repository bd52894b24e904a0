"""Coarse-grained stress of a saved frame (Goldhirsch, Granular Matter 12 (2010) 239;
Weinhart, Thornton, Luding & Bokhove, Granular Matter 14 (2012) 289).

With a normalised kernel φ of width w (``gaussian``: e^{−r²/2w²}/(2π w²); ``lucy``:
5/(π c²) (1 + 3r/c)(1 − r/c)³ for r < c, c = 2w) the fields at a point r are

    ρ(r) = Σ_i m_i φ(r − x_i)                                        [mass/length²]
    σ(r) = Σ_c f_c ⊗ l_c ∫₀¹ φ(r − x_i − s l_c) ds + Σ_i m_i v′_i ⊗ v′_i φ(r − x_i)

compression positive [force/length]. Over the contacts c: for a grain pair (i, j), f_c is the
force on j from i and l_c = x_j − x_i the branch vector; for a grain i on a wall, f_c is the
force on the wall and l_c runs from x_i to the contact point, taken as the point of the wall
segment nearest x_i (exact for disks). v′_i = v_i − V(x_i) with V = momentum density / ρ. The
integral of the contact part over the plane is Σ_c f_c ⊗ l_c, the frame's contact virial, and a
horizontal cut of a packing at rest carries the weight above it (tests/test_stress.py).

The s-integral is a 12-point Gauss–Legendre rule (exact to ~1e-10 for |l| ≲ 2w). Lengths in
the grains' unit.
"""

import numpy as np

__all__ = ["contact_branches", "coarse_grained", "KERNELS"]

KERNELS = ("gaussian", "lucy")
_S, _W = np.polynomial.legendre.leggauss(12)
_S, _W = 0.5 * (_S + 1.0), 0.5 * _W  # on [0, 1]


def _phi(d2, width, kernel):
    if kernel == "gaussian":
        return np.exp(-0.5 * d2 / width ** 2) / (2 * np.pi * width ** 2)
    c = 2.0 * width
    r = np.sqrt(d2) / c
    return np.where(r < 1, 5 / (np.pi * c ** 2) * (1 + 3 * r) * (1 - r) ** 3, 0.0)


def _smooth(targets, sources, values, width, kernel, chunk):
    """Σ_s values_s φ(t − x_s) at every target t, ``chunk`` targets at a time [targets, …]."""
    out = np.zeros((len(targets),) + values.shape[1:])
    for lo in range(0, len(targets), chunk):
        d2 = ((targets[lo:lo + chunk, None, :] - sources[None, :, :]) ** 2).sum(-1)
        out[lo:lo + chunk] = np.tensordot(_phi(d2, width, kernel), values, axes=1)
    return out


def contact_branches(frame, walls):
    """(start points x_i [k, 2], branch vectors l [k, 2], forces f [k, 2]) of a frame's
    contacts, with the conventions of the module docstring."""
    pos = frame["positions"]
    pair, force, wall = frame["contact_pair"], frame["contact_force"], frame["contact_wall"]
    i, j = pair[:, 0], pair[:, 1]
    start = pos[i]
    branch = np.zeros_like(start)
    f = -force  # the force on i from j (or from the wall) → on j (or on the wall) from i
    g = ~wall
    branch[g] = pos[j[g]] - pos[i[g]]
    if wall.any():
        a, b = walls[j[wall], 0:2], walls[j[wall], 2:4]
        ab = b - a
        t = np.clip(((start[wall] - a) * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
        branch[wall] = a + t[:, None] * ab - start[wall]
    return start, branch, f


def coarse_grained(frame, masses, walls, points, width, kernel="gaussian", chunk=4096):
    """Density ρ [P], momentum density [P, 2], contact stress [P, 2, 2] and kinetic stress
    [P, 2, 2] at ``points`` [P, 2] from a trajectory frame (spheropoly.io.trajectory)."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel {kernel!r}: use one of {KERNELS}")
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    act = frame["active"]
    x, m, v = frame["positions"][act], masses[act], frame["velocities"][act]
    start, branch, f = contact_branches(frame, walls)
    fl = f[:, :, None] * branch[:, None, :]  # f ⊗ l [k, 2, 2]
    # v′ of each grain: its velocity less the mean velocity field at its centre
    v_mean = (_smooth(x, x, m[:, None] * v, width, kernel, chunk)
              / np.maximum(_smooth(x, x, m, width, kernel, chunk), 1e-300)[:, None])
    dv = v - v_mean
    rho = _smooth(points, x, m, width, kernel, chunk)
    mom = _smooth(points, x, m[:, None] * v, width, kernel, chunk)
    kinetic = _smooth(points, x, m[:, None, None] * dv[:, :, None] * dv[:, None, :], width,
                      kernel, chunk)
    contact = np.zeros((len(points), 2, 2))
    for lo in range(0, len(points), chunk):
        p = points[lo:lo + chunk]
        weight = np.zeros((len(p), len(start)))
        for s, w in zip(_S, _W):
            q = start + s * branch
            weight += w * _phi(((p[:, None, :] - q[None, :, :]) ** 2).sum(-1), width, kernel)
        contact[lo:lo + chunk] = np.einsum("pk,kab->pab", weight, fl)
    return {"density": rho, "momentum": mom, "contact_stress": contact,
            "kinetic_stress": kinetic, "stress": contact + kinetic}
