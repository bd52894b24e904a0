"""Contact force laws: small numba functions with one signature each, plus their dispatch.

Notation (one contact): overlap δ ≥ 0 [length], overlap rate δ̇ = −v_rel·N [length/time],
tangential relative velocity v_t = v_rel·T [length/time], reduced mass m* [mass].
The scene's law ids are chosen in Python (``spheropoly.simulation``); the kernels call the
``normal_force_damped`` / ``tangential_force`` dispatchers with an integer id (and the pair's
``damping_coefficient``, computed once per pair), so no string is ever compared in a hot loop
and every law is inlined by LLVM.

Normal laws (F_n ≥ 0: a contact never pulls):
  N.1 spring–dashpot  F_n = max(0, k_n δ + γ_n δ̇), γ_n given, or γ_n = 2ζ√(m* k_n) from a
      restitution coefficient (ζ(e) from the exact repulsive-only relation, see
      :func:`spheropoly.model.damping_ratio_for_restitution`).
  N.2 spring          F_n = k_n δ.
Tangential laws (F_t along T = N rotated by +90°):
  T.1 Cundall–Strack  ξ ← ξ + v_t Δt, F_t = −k_t ξ, limited to |F_t| ≤ μ F_n; at the limit the
      spring is rescaled, ξ = −F_t / k_t (Cundall & Strack, Géotechnique 29 (1979) 47).
  T.2 Coulomb         F_t = −μ F_n sgn(v_t).
  T.3 viscous         F_t = −k_t δ v_t (Alonso-Marroquín, EPL 83 (2008) 14001), optionally
      capped at μ F_n.
  none                F_t = 0.

Parameters arrive as one float64 vector ``law`` [see the ``P_*`` indices].
"""

import math

import numba as nb
import numpy as np

from .options import HOT

# integer law ids
NORMAL_SPRING_DASHPOT = 0
NORMAL_SPRING = 1
TANGENTIAL_NONE = 0
TANGENTIAL_CUNDALL_STRACK = 1
TANGENTIAL_COULOMB = 2
TANGENTIAL_VISCOUS = 3

# indices into the parameter vector of one interaction (grain–grain or grain–wall)
P_KN = 0  # normal stiffness k_n [force/length]
P_GAMMA = 1  # normal damping γ_n [force·time/length], used when P_ZETA < 0
P_ZETA = 2  # damping ratio ζ ≥ 0 (γ_n = 2ζ√(m* k_n)); < 0 means "use P_GAMMA"
P_KT = 3  # tangential stiffness k_t [force/length] (T.1) or coefficient [force·time/length²] (T.3)
P_MU = 4  # friction coefficient μ [-]
P_CAP = 5  # 1: cap T.3 at μ F_n, 0: no cap
N_PARAMS = 6


@nb.njit(inline="always", **HOT)
def damping_coefficient(law, reduced_mass):
    """γ_n of N.1 [force·time/length]: 2ζ√(m* k_n) from a restitution coefficient, or the
    γ_n given. One value per pair of bodies: a pair computes it once for all its contacts."""
    zeta = law[P_ZETA]
    return 2.0 * zeta * math.sqrt(reduced_mass * law[P_KN]) if zeta >= 0.0 else law[P_GAMMA]


@nb.njit(inline="always", **HOT)
def normal_force_damped(law_id, law, delta, delta_rate, gamma, dt):
    """F_n ≥ 0 [force] for overlap ``delta`` [length], its rate [length/time] and the pair's
    damping coefficient ``gamma`` (:func:`damping_coefficient`) [force·time/length].

    Contact onset: the dashpot force jumps from 0 to γδ̇ at first touch, which a time-stepper
    sees at a random phase of the step — an O(Δt) error in the impulse. In the first step of
    a contact (δ < δ̇Δt: it began τ = δ/δ̇ ago) the dashpot term is weighted by (τ + Δt/2)/Δt,
    the in-contact share of the velocity-Verlet kick window, which makes the onset impulse
    exact to O(Δt²). Later steps are unweighted.
    """
    kn = law[P_KN]
    if law_id == NORMAL_SPRING:
        return kn * delta
    if delta_rate > 0.0 and delta < delta_rate * dt:
        gamma *= delta / (delta_rate * dt) + 0.5
    f = kn * delta + gamma * delta_rate
    return f if f > 0.0 else 0.0


@nb.njit(inline="always", **HOT)
def tangential_force(law_id, law, fn, delta, vt, spring, dt):
    """(F_t [force], updated spring ξ [length]) for one contact.

    ``spring`` is the contact's stored tangential displacement (T.1 only; the others return 0).
    """
    if law_id == TANGENTIAL_NONE:
        return 0.0, 0.0
    mu = law[P_MU]
    limit = mu * fn
    if law_id == TANGENTIAL_CUNDALL_STRACK:
        kt = law[P_KT]
        xi = spring + vt * dt
        ft = -kt * xi
        if abs(ft) > limit:
            ft = -limit if xi > 0.0 else limit
            xi = -ft / kt if kt > 0.0 else 0.0
        return ft, xi
    if law_id == TANGENTIAL_COULOMB:
        if vt > 0.0:
            return -limit, 0.0
        if vt < 0.0:
            return limit, 0.0
        return 0.0, 0.0
    # viscous, T.3
    ft = -law[P_KT] * delta * vt
    if law[P_CAP] > 0.0 and abs(ft) > limit:
        ft = limit if ft > 0.0 else -limit
    return ft, 0.0


@nb.njit(inline="always", **HOT)
def stored_energy(normal_id, tangential_id, law, delta, spring):
    """Elastic energy held in one contact's springs [energy]: ½k_nδ² (+ ½k_tξ² for T.1)."""
    e = 0.5 * law[P_KN] * delta * delta
    if tangential_id == TANGENTIAL_CUNDALL_STRACK:
        e += 0.5 * law[P_KT] * spring * spring
    return e


@nb.njit(inline="always", **HOT)
def dissipated_energy(tangential_id, law, fn, delta, delta_rate, ft, vt, spring_old, spring_new,
                      dt):
    """Energy one contact dissipates in one step [energy].

    The bodies do work F_n δ̇ − F_t v_t on the contact; what the springs do not store is lost:
    normal (F_n − k_nδ)δ̇ (= γδ̇² while the dashpot pushes; −k_nδδ̇ ≥ 0 while the clipped force
    is zero and the spring unloads for free), tangential −F_t v_t minus the change of ½k_tξ²
    (zero while a Cundall–Strack spring sticks, the slip work at the Coulomb limit).
    """
    e = ((fn - law[P_KN] * delta) * delta_rate - ft * vt) * dt
    if tangential_id == TANGENTIAL_CUNDALL_STRACK:
        e -= 0.5 * law[P_KT] * (spring_new * spring_new - spring_old * spring_old)
    return e


def empty_params():
    return np.zeros(N_PARAMS)
