"""The state updates of a step, one parallel pass each: the predictor, the corrector with
the move, and the shifting with its Taylor correction (docs/method.md, M15, M17, M18). Each also
applies the equation of state (`physics.fluid.eos_pressure`) to the densities it writes."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..numerics.indexing import as_index, pair_range
from ..physics.bodies import WALL
from ..physics.fluid import eos_pressure
from .scans import norm2


@njit(cache=True, parallel=True)
def predict_kernel(lo, hi, v0, rho0, dvdt, drhodt, dt, v, rho, momentum_hi, eos, p):
    """v = v0 + dt·dvdt for i < momentum_hi, ρ = ρ0 + dt·dρ/dt for i in [lo, hi), and
    the pressure of the equation of state (s4) from the new ρ, ``eos`` = (P0, c², ρ0) (the
    values of `ParticleSystem.eos`, in the same pass)."""
    d = v.shape[1]
    p0, c2, rho_ref = eos
    for i in prange(lo, hi):
        rho[i] = rho0[i] + dt * drhodt[i]
        p[i] = eos_pressure(rho[i], p0, c2, rho_ref)
        if i < momentum_hi:
            for a in range(d):
                v[i, a] = v0[i, a] + dt * dvdt[i, a]


@njit(cache=True, parallel=True)
def correct_move_kernel(nf, nrho, v0, rho0, dv1, dv2, dr1, dr2, dt, v, rho, x, box):
    """Corrector: V^(n+1) = V^n + Δt (a* + a**)/2 (= (V* + V**)/2), ρ likewise; r += Δt V.
    Returns max_i<nf |V_i^(n+1)| (the largest speed, for the shifting)."""
    d = v.shape[1]
    m = 0.0
    for i in prange(nrho):
        rho[i] = rho0[i] + 0.5 * dt * (dr1[i] + dr2[i])
        if i < nf:
            for a in range(d):
                v[i, a] = v0[i, a] + 0.5 * dt * (dv1[i, a] + dv2[i, a])
                xa = x[i, a] + dt * v[i, a]
                if box[a] > 0.0:
                    xa -= box[a] * np.floor(xa / box[a])
                x[i, a] = xa
            m = max(m, norm2(v, i))
    return np.sqrt(m)


@njit(cache=True, inline="always")
def wall_side_shift(i, nf, start, nbr, normal, solid, kind, d, s0, s1, s2):
    """The shifting displacement (s0, s1, s2) of fluid particle i without its parts towards
    the walls beside it (M17, `numerics.shifting_walls = "tangential"`): for each neighbour j
    of a wall (``kind[solid[j]]`` = WALL: box walls and fixed surfaces, not bodies) in pair order,
    with n_j its normal into the fluid, δr ← δr − min(δr·n_j, 0) n_j. Where the normals are
    orthogonal (the faces, edges and corners of a box) one sweep leaves δr·n_j ≥ 0 for every
    such j; a particle without wall neighbours keeps δr."""
    for q in pair_range(start, i):
        j = as_index(nbr[q])
        if j >= nf and kind[solid[j]] == WALL:
            n0 = normal[j, 0]
            n1 = normal[j, 1] if d > 1 else 0.0
            n2 = normal[j, 2] if d > 2 else 0.0
            dot = s0 * n0 + s1 * n1 + s2 * n2
            if dot < 0.0:
                s0 -= dot * n0
                s1 -= dot * n1
                s2 -= dot * n2
    return s0, s1, s2


@njit(cache=True, parallel=True)
def shift_kernel(
    dimt, nf, coef, shift, gradv, gradp, c2, x, v, rho, box, eos, p, mass, vol, tangential,
    start, nbr, normal, solid, kind,
):  # fmt: skip
    """Particle shifting (M17, M18): δr_i = coef · r̄_i² Σ_j r_ij/r_ij³ (the geometric
    part is ``shift`` on entry, from the step's neighbour search; on return it holds δr_i),
    r̄_i the mean neighbour distance, coef = β V_max Δt; with ``tangential`` a particle with
    wall neighbours loses the part of δr_i towards the walls (`wall_side_shift`, M17); then
    φ_i += δr_i·⟨∇φ⟩_i for V and ρ (∇ρ = ∇P/c²). Then, in the same pass, P and ω = m/ρ from
    the shifted ρ (s4, ``eos`` = (P0, c², ρ0): the values of `ParticleSystem.eos` with
    ``volume``)."""
    p0, c2_eos, rho_ref = eos
    for i in prange(nf):
        d = len(dimt)  # compile-time dimension (see numerics.dims)
        s0 = shift[i, 0] * coef
        s1 = shift[i, 1] * coef if d > 1 else 0.0
        s2 = shift[i, 2] * coef if d > 2 else 0.0
        if tangential:
            s0, s1, s2 = wall_side_shift(i, nf, start, nbr, normal, solid, kind, d, s0, s1, s2)
        sh = (s0, s1, s2)
        for a in range(d):
            shift[i, a] = sh[a]
        # Taylor correction
        drho = 0.0
        for a in range(d):
            drho += sh[a] * gradp[i, 0, a]
        rho[i] += drho / c2
        for q in range(d):
            dv = 0.0
            for a in range(d):
                dv += sh[a] * gradv[i, q, a]
            v[i, q] += dv
        for a in range(d):
            xa = x[i, a] + sh[a]
            if box[a] > 0.0:
                xa -= box[a] * np.floor(xa / box[a])
            x[i, a] = xa
        p[i] = eos_pressure(rho[i], p0, c2_eos, rho_ref)
        vol[i] = mass[i] / rho[i]


# a rescaling closer to 1 than this is below the round-off of the volume sum and not applied
VOLUME_TOL = 1e-13


@njit(cache=True)
def fluid_volume(nf, mass, rho):
    """Σ_i<nf m_i/ρ_i, summed in index order (deterministic)."""
    total = 0.0
    for i in range(nf):
        total += mass[i] / rho[i]
    return total


@njit(cache=True, parallel=True)
def volume_kernel(nf, target, mass, rho, eos, p, vol):
    """The fluid's volume constraint (M26): ρ_i ← k ρ_i with k = (Σ m_i/ρ_i)/V_F, so that the
    volumes m/ρ fill the fluid region; then P and ω = m/ρ from the new ρ (M8). Returns k − 1,
    or 0 without touching anything where |k − 1| ≤ VOLUME_TOL (the sum's round-off, which
    changes with the particles' order: a fluid at rest stays exactly at rest)."""
    k = fluid_volume(nf, mass, rho) / target
    if abs(k - 1.0) <= VOLUME_TOL:
        return 0.0
    p0, c2, rho_ref = eos
    for i in prange(nf):
        rho[i] *= k
        p[i] = eos_pressure(rho[i], p0, c2, rho_ref)
        vol[i] = mass[i] / rho[i]
    return k - 1.0
