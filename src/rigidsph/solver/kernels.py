"""Fused Numba passes of one rate evaluation (METHOD.md §4–6, §8).

A rate evaluation is four passes over the pair list, each writing only its own row:

A. ``gradient_kernel`` (numerics.consistent) on V for every particle → ⟨∇V⟩.
B. ``wall_pressure_kernel`` on single-layer surface particles: ⟨∇²V⟩_b and P_b from the
   normal momentum equation (§6.1), ρ_b from the equation of state.
C. ``fluid_pass_kernel`` on fluid particles: ⟨∇P⟩, ⟨∇²V⟩ and the compact term D_compact of
   the modified continuity equation (§5) in one loop; ⟨∇P⟩ of solid particles comes from
   ``gradient_kernel``.
D. ``rates_kernel`` on fluid (and ghost) particles: D_wide, ⟨∇·V⟩ and the final rates
   dV/dt = −⟨∇P⟩/ρ + (μ/ρ)⟨∇²V⟩ + g_eff + f,  dρ/dt = −ρ[⟨∇·V⟩ + Δt (D_wide − D_compact)],
   and, when asked, the particle-shifting displacement of §8 (Xu et al. 2009).

Particles are ordered [fluid | solid]; ``nf`` is the number of fluid particles.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def wall_pressure_kernel(lo, hi, nf, start, nbr, dx, r, dw, vol, B, Bhat, v, gradv, rho, p,
                         normal, accel, mu, geff, include_solid, rho0, p0, c2, p_out, rho_out,
                         lapv_out):
    """Single-layer wall pressure (METHOD §6.1, s12–s13) for surface particles in [lo, hi).

    Solves (Σ_j ω_j (P_j − P_b)/ρ̄_bj B_b·∇W_bj)·n_b = [−a_b + (μ/ρ_b)⟨∇²V⟩_b + g_eff]·n_b
    explicitly for P_b, with ρ̄_bj = (ρ_b + ρ_j)/2 using the previous ρ_b. Neighbours j are
    the fluid particles, plus (include_solid) the other solid particles with their previous
    pressures. When the sum of the weights Σ c_j is not positive (no fluid on the normal
    side), P_b is the previous value.
    """
    d = dx.shape[1]
    for i in prange(lo, hi):
        # Laplacian of every velocity component at the surface particle
        for q in range(d):
            acc = 0.0
            for p_ in range(start[i], start[i + 1]):
                j = nbr[p_]
                inv_r = 1.0 / r[p_]
                eg = 0.0
                ebe = 0.0
                for a in range(d):
                    eg += dx[p_, a] * gradv[i, q, a]
                    s = 0.0
                    for b in range(d):
                        s += Bhat[i, a, b] * dx[p_, b]
                    ebe += dx[p_, a] * s
                acc += vol[j] * dw[p_] * ebe * inv_r * inv_r * inv_r * ((v[i, q] - v[j, q]) - eg)
            lapv_out[i, q] = 2.0 * acc
        # bn = Bᵀ n so that (B·∇W)·n = ∇W·bn
        bn0 = 0.0
        bn1 = 0.0
        bn2 = 0.0
        for a in range(d):
            bn0 += B[i, a, 0] * normal[i, a]
            if d > 1:
                bn1 += B[i, a, 1] * normal[i, a]
            if d > 2:
                bn2 += B[i, a, 2] * normal[i, a]
        sc = 0.0
        scp = 0.0
        rb = rho[i]
        for p_ in range(start[i], start[i + 1]):
            j = nbr[p_]
            if j >= nf and not include_solid:
                continue
            proj = dx[p_, 0] * bn0
            if d > 1:
                proj += dx[p_, 1] * bn1
            if d > 2:
                proj += dx[p_, 2] * bn2
            cj = vol[j] * dw[p_] / r[p_] * proj / (0.5 * (rb + rho[j]))
            sc += cj
            scp += cj * p[j]
        rhs = 0.0
        for a in range(d):
            rhs += (-accel[i, a] + mu / rb * lapv_out[i, a] + geff[a]) * normal[i, a]
        if sc > 0.0:
            pb = (scp - rhs) / sc
        else:
            pb = p[i]
        p_out[i] = pb
        rho_out[i] = rho0 + (pb - p0) / c2


@njit(cache=True, parallel=True)
def fluid_pass_kernel(lo, hi, start, nbr, dx, r, dw, vol, B, Bhat, v, gradv, rho, p,
                      gradp_out, lapv_out, dcomp_out):
    """⟨∇P⟩ (s5), ⟨∇²V⟩ (s14) and D_compact (s18) for particles in [lo, hi), one loop.

    D_compact,i = B̂_i : Σ_j 2ω_j (e⊗∇W)[(P_i − P_j)/(ρ̄_ij r_ij) − e·⟨∇P⟩_i/ρ_i]; the term
    linear in ⟨∇P⟩_i is accumulated as a vector and contracted once ⟨∇P⟩_i is known.
    """
    d = dx.shape[1]
    for i in prange(lo, hi):
        gp0 = 0.0
        gp1 = 0.0
        gp2 = 0.0
        se0 = 0.0
        se1 = 0.0
        se2 = 0.0
        dc = 0.0
        l0 = 0.0
        l1 = 0.0
        l2 = 0.0
        pi = p[i]
        rhoi = rho[i]
        b00 = Bhat[i, 0, 0]
        b01 = b02 = b11 = b12 = b22 = 0.0
        if d > 1:
            b01 = Bhat[i, 0, 1] + Bhat[i, 1, 0]
            b11 = Bhat[i, 1, 1]
        if d > 2:
            b02 = Bhat[i, 0, 2] + Bhat[i, 2, 0]
            b12 = Bhat[i, 1, 2] + Bhat[i, 2, 1]
            b22 = Bhat[i, 2, 2]
        for p_ in range(start[i], start[i + 1]):
            j = nbr[p_]
            x0 = dx[p_, 0]
            x1 = dx[p_, 1] if d > 1 else 0.0
            x2 = dx[p_, 2] if d > 2 else 0.0
            inv_r = 1.0 / r[p_]
            wv = vol[j] * dw[p_]
            # gradient of P: Σ ω (P_j − P_i) W' e
            c = wv * inv_r * (p[j] - pi)
            gp0 += c * x0
            gp1 += c * x1
            gp2 += c * x2
            ebe = b00 * x0 * x0 + x1 * (b01 * x0 + b11 * x1) + x2 * (b02 * x0 + b12 * x1 + b22 * x2)
            cl = 2.0 * wv * ebe * inv_r * inv_r * inv_r  # 2 ω W' (e·B̂·e) / r
            # Laplacian of each velocity component: cl·[(v_i − v_j) − r·⟨∇v⟩_i]
            l0 += cl * ((v[i, 0] - v[j, 0])
                        - (x0 * gradv[i, 0, 0] + (x1 * gradv[i, 0, 1] if d > 1 else 0.0)
                           + (x2 * gradv[i, 0, 2] if d > 2 else 0.0)))
            if d > 1:
                l1 += cl * ((v[i, 1] - v[j, 1])
                            - (x0 * gradv[i, 1, 0] + x1 * gradv[i, 1, 1]
                               + (x2 * gradv[i, 1, 2] if d > 2 else 0.0)))
            if d > 2:
                l2 += cl * ((v[i, 2] - v[j, 2])
                            - (x0 * gradv[i, 2, 0] + x1 * gradv[i, 2, 1] + x2 * gradv[i, 2, 2]))
            # compact second derivative of P/ρ
            dc += cl * (pi - p[j]) / (0.5 * (rhoi + rho[j]))
            se0 += cl * x0
            se1 += cl * x1
            se2 += cl * x2
        g = (gp0, gp1, gp2)
        for a in range(d):
            s = B[i, a, 0] * g[0]
            if d > 1:
                s += B[i, a, 1] * g[1]
            if d > 2:
                s += B[i, a, 2] * g[2]
            gradp_out[i, 0, a] = s
        dcomp = dc
        dcomp -= (se0 * gradp_out[i, 0, 0]) / rhoi
        if d > 1:
            dcomp -= (se1 * gradp_out[i, 0, 1]) / rhoi
        if d > 2:
            dcomp -= (se2 * gradp_out[i, 0, 2]) / rhoi
        dcomp_out[i] = dcomp
        lapv_out[i, 0] = l0
        if d > 1:
            lapv_out[i, 1] = l1
        if d > 2:
            lapv_out[i, 2] = l2


@njit(cache=True, parallel=True)
def rates_kernel(lo, hi, nf, start, nbr, dx, r, dw, vol, B, rho, gradv, gradp, lapv, dcomp,
                 mu, accel_extra, dt_filter, modified, momentum, dvdt, drhodt):
    """Final rates for particles in [lo, hi) (METHOD §4, §5).

    D_wide,i = Σ_j ω_j (⟨∇P⟩_j/ρ_j − ⟨∇P⟩_i/ρ_i) · B_i·∇W_ij (s17);
    dρ/dt = −ρ_i[⟨∇·V⟩_i + Δt (D_wide − D_compact)] when ``modified``, else −ρ_i⟨∇·V⟩_i;
    dV/dt = −⟨∇P⟩/ρ + (μ/ρ)⟨∇²V⟩ + accel_extra (only when ``momentum``; ghosts: False).
    """
    d = dx.shape[1]
    for i in prange(lo, hi):
        rhoi = rho[i]
        div = 0.0
        for a in range(d):
            div += gradv[i, a, a]
        dwide = 0.0
        if modified:
            gi0 = gradp[i, 0, 0] / rhoi
            gi1 = gradp[i, 0, 1] / rhoi if d > 1 else 0.0
            gi2 = gradp[i, 0, 2] / rhoi if d > 2 else 0.0
            for p_ in range(start[i], start[i + 1]):
                j = nbr[p_]
                c = vol[j] * dw[p_] / r[p_] / rho[j]
                ci = vol[j] * dw[p_] / r[p_]
                for a in range(d):
                    s = 0.0
                    for b in range(d):
                        s += B[i, a, b] * dx[p_, b]
                    gia = gi0 if a == 0 else (gi1 if a == 1 else gi2)
                    dwide += (c * gradp[j, 0, a] - ci * gia) * s
        if modified:
            drhodt[i] = -rhoi * (div + dt_filter * (dwide - dcomp[i]))
        else:
            drhodt[i] = -rhoi * div
        if momentum:
            for a in range(d):
                dvdt[i, a] = -gradp[i, 0, a] / rhoi + mu / rhoi * lapv[i, a] + accel_extra[a]
