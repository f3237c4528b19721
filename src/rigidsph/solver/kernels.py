"""Fused Numba passes of one rate evaluation (docs/method.md, M7–M11, M15).

A rate evaluation is four passes over the pair list, each writing only its own row:

A. ``velocity_pass_kernel``: ⟨∇V⟩ for every particle and ⟨∇²V⟩ for the fluid, one loop.
B. ``wall_pressure_kernel`` on single-layer surface particles: P_b from the normal momentum
   equation (M11), ρ_b from the equation of state (M8).
C. ``pressure_pass_kernel``: ⟨∇P⟩ and the compact term D_compact of the modified continuity
   equation (M9) in one loop.
D. ``rates_kernel`` on fluid (and ghost) particles: D_wide, ⟨∇·V⟩ and the final rates
   dV/dt = −⟨∇P⟩/ρ + (μ/ρ)⟨∇²V⟩ + g_eff + f,  dρ/dt = −ρ[⟨∇·V⟩ + Δt (D_wide − D_compact)].

(The geometry of the particle shifting (M17) is summed by the neighbour search itself, where
the pair distances are at hand: `numerics.neighbours.NeighbourSearch.build`.)

Particles are ordered [fluid | solid]; ``nf`` is the number of fluid particles.

Pair weights. The neighbour search stores, per pair, ``dx`` = r_ij, F_ij = W'/r and 1/r²
(:mod:`rigidsph.numerics.neighbours`). The volumes ω_j and the correction tensors are frozen
for the whole step (M15), so the first sweep of a step
(`correction_velocity_kernel`) replaces those two per-pair numbers, in place, by the two
weights that every later pass needs:

* ``wf`` = ω_j F_ij, the gradient weight (Σ_j wf (u_j − u_i) r_ij = Σ_j ω_j (u_j − u_i) ∇W);
* ``wl`` = 2 ω_j F_ij (r_ij·B̂_i·r_ij)/r_ij², the Laplacian weight of M6.

The later passes then read them instead of gathering ω_j and contracting B̂_i again, pair
by pair, in each of their four sweeps; the products are formed in the same order, so the
results are bitwise those of the unweighted formulas (tests/test_solver_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..numerics.consistent import (  # noqa: F401  (pair_weights_*: the step fuses them)
    BLOCK,
    apply_B,
    bhat_sym,
    contracted_bhat,
    correction_row,
    correction_row_2d,
    correction_row_3d,
    correction_scratch,
    gradient_term,
    laplacian_term,
    laplacian_weight,
    pair_weights_kernel,
    pair_weights_row,
)
from ..numerics.indexing import as_index, pair_range
from ..numerics.kernel import sigma, w
from ..physics.fluid import eos_density


@njit(cache=True, parallel=True)
def wall_pressure_kernel(
    lo,
    hi,
    nf,
    start,
    nbr,
    dx,
    wf,
    B,
    h,
    lapv,
    rho,
    p,
    normal,
    accel,
    mu,
    geff,
    include_solid,
    rho0,
    p0,
    c2,
    p_out,
    rho_out,
):
    """Single-layer wall pressure (M11; the paper's s12–s13) for surface particles in [lo, hi).

    Solves (Σ_j ω_j (P_j − P_b)/ρ̄_bj B_b·∇W_bj)·n_b = [−a_b + (μ/ρ_b)⟨∇²V⟩_b + g_eff]·n_b
    explicitly for P_b, with ρ̄_bj = (ρ_b + ρ_j)/2 using the previous ρ_b. By default the
    neighbours j are the fluid particles and B_b is rebuilt from them alone (exact for linear
    P, explicit); with ``include_solid`` the full B_b is used and the other solid particles
    enter with their previous pressures (a Jacobi sweep). When the sum of the weights Σ c_j
    is not positive (no fluid on the normal side), P_b keeps its previous value.
    ``wf`` = ω_j W'/r per pair (see the module docstring).
    """
    d = dx.shape[1]
    sig = sigma(h, d)
    lapv_out = lapv
    for i in prange(lo, hi):
        # ⟨∇²V⟩_b: kernel-weighted (Shepard) average of the fluid neighbours' ⟨∇²V⟩. The
        # one-sided B̂ of a surface particle is ill-conditioned (|B̂| ~ 10 on flat walls,
        # up to ~10³ on a disk), so its own Laplacian amplifies noise (docs/method.md, M11).
        wsum = 0.0
        for q in range(d):
            lapv_out[i, q] = 0.0
        for p_ in pair_range(start, i):
            j = as_index(nbr[p_])
            if j >= nf:
                continue
            r2 = dx[p_, 0] * dx[p_, 0]
            for a in range(1, d):
                r2 += dx[p_, a] * dx[p_, a]
            wk = w(math.sqrt(r2), h, sig)
            wsum += wk
            for q in range(d):
                lapv_out[i, q] += wk * lapv[j, q]
        if wsum > 0.0:
            for q in range(d):
                lapv_out[i, q] /= wsum
        # bn = Bᵀ n so that (B·∇W)·n = ∇W·bn. With fluid neighbours only, B is rebuilt from
        # those neighbours (B_F = [Σ_{j∈F} ω_j ∇W_bj ⊗ (r_j − r_b)]⁻¹) so that the rule stays
        # exact for a linear pressure field and needs no other surface pressure.
        m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
        if not include_solid:
            for p_ in pair_range(start, i):
                j = as_index(nbr[p_])
                if j >= nf:
                    continue
                c = -wf[p_]
                x0 = dx[p_, 0]
                x1 = dx[p_, 1] if d > 1 else 0.0
                x2 = dx[p_, 2] if d > 2 else 0.0
                m00 += c * x0 * x0
                m01 += c * x0 * x1
                m02 += c * x0 * x2
                m11 += c * x1 * x1
                m12 += c * x1 * x2
                m22 += c * x2 * x2
            m10 = m01
            m20 = m02
            m21 = m12
            if d == 1:
                m11 = 1.0
                m22 = 1.0
            elif d == 2:
                m22 = 1.0
            det = (
                m00 * (m11 * m22 - m12 * m21)
                - m01 * (m10 * m22 - m12 * m20)
                + m02 * (m10 * m21 - m11 * m20)
            )
            if abs(det) > 1e-12:
                inv = 1.0 / det
                bf00 = (m11 * m22 - m12 * m21) * inv
                bf01 = (m02 * m21 - m01 * m22) * inv
                bf02 = (m01 * m12 - m02 * m11) * inv
                bf11 = (m00 * m22 - m02 * m20) * inv
                bf12 = (m02 * m10 - m00 * m12) * inv
                bf22 = (m00 * m11 - m01 * m10) * inv
            else:
                bf00 = bf11 = bf22 = 1.0
                bf01 = bf02 = bf12 = 0.0
            # B_F is symmetric: bn_b = Σ_a B_F[a, b] n_a
            n0 = normal[i, 0]
            n1 = normal[i, 1] if d > 1 else 0.0
            n2 = normal[i, 2] if d > 2 else 0.0
            bn0 = bf00 * n0 + bf01 * n1 + bf02 * n2
            bn1 = bf01 * n0 + bf11 * n1 + bf12 * n2
            bn2 = bf02 * n0 + bf12 * n1 + bf22 * n2
        else:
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
        for p_ in pair_range(start, i):
            j = as_index(nbr[p_])
            if j >= nf and not include_solid:
                continue
            proj = dx[p_, 0] * bn0
            if d > 1:
                proj += dx[p_, 1] * bn1
            if d > 2:
                proj += dx[p_, 2] * bn2
            cj = wf[p_] * proj / (0.5 * (rb + rho[j]))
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
        rho_out[i] = eos_density(pb, p0, c2, rho0)


@njit(cache=True, inline="always")
def velocity_row(dimt, i, nf, start, nbr, dx, wf, wl, B, v, gradv_out, lapv_out, weigh, vol, Bhat):
    """⟨∇V⟩_i (s5) and, for a fluid particle (i < nf), ⟨∇²V⟩_i (s14) from the same pairs
    while they are in cache (the Laplacian needs ⟨∇V⟩_i itself); ``wf``, ``wl`` are the pair
    weights of the module docstring. With ``weigh`` (the first sweep of a step) they still
    hold F and 1/r² on entry and the gradient loop turns them into the weights as it goes,
    exactly as `pair_weights_row` does (``vol``, ``Bhat``: ω and B̂; unused otherwise)."""
    d = len(dimt)  # compile-time dimension (see numerics.dims)
    vi0 = v[i, 0]
    vi1 = v[i, 1] if d > 1 else 0.0
    vi2 = v[i, 2] if d > 2 else 0.0
    b00 = b01 = b02 = b11 = b12 = b22 = 0.0
    if weigh:
        b00, b01, b02, b11, b12, b22 = bhat_sym(Bhat, i, d)
    g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
    for p_ in pair_range(start, i):
        j = as_index(nbr[p_])
        x0 = dx[p_, 0]
        x1 = dx[p_, 1] if d > 1 else 0.0
        x2 = dx[p_, 2] if d > 2 else 0.0
        if weigh:  # the pair weights of M4 and M6 (consistent.pair_weights_row)
            ebe = contracted_bhat(b00, b01, b02, b11, b12, b22, x0, x1, x2, d)
            c = vol[j] * wf[p_]
            wl[p_] = laplacian_weight(c, wl[p_], ebe)
            wf[p_] = c
        else:
            c = wf[p_]
        dv0 = gradient_term(c, v[j, 0], vi0)
        g00 += dv0 * x0
        if d > 1:
            dv1 = gradient_term(c, v[j, 1], vi1)
            g01 += dv0 * x1
            g10 += dv1 * x0
            g11 += dv1 * x1
        if d > 2:
            dv2 = gradient_term(c, v[j, 2], vi2)
            g02 += dv0 * x2
            g12 += dv1 * x2
            g20 += dv2 * x0
            g21 += dv2 * x1
            g22 += dv2 * x2
    # G[q, a] = Σ_b B[a, b] g[q, b] (M4), kept in registers for the Laplacian loop
    G00, G01, G02 = apply_B(B, i, g00, g01, g02, d)
    G10 = G11 = G12 = G20 = G21 = G22 = 0.0
    if d > 1:
        G10, G11, G12 = apply_B(B, i, g10, g11, g12, d)
    if d > 2:
        G20, G21, G22 = apply_B(B, i, g20, g21, g22, d)
    gradv_out[i, 0, 0] = G00
    if d > 1:
        gradv_out[i, 0, 1] = G01
        gradv_out[i, 1, 0] = G10
        gradv_out[i, 1, 1] = G11
    if d > 2:
        gradv_out[i, 0, 2] = G02
        gradv_out[i, 1, 2] = G12
        gradv_out[i, 2, 0] = G20
        gradv_out[i, 2, 1] = G21
        gradv_out[i, 2, 2] = G22
    if i >= nf:
        return
    l0 = 0.0
    l1 = 0.0
    l2 = 0.0
    for p_ in pair_range(start, i):
        j = as_index(nbr[p_])
        cl = wl[p_]
        x0 = dx[p_, 0]
        if d == 1:
            l0 += laplacian_term(cl, vi0, v[j, 0], x0 * G00)
        elif d == 2:
            x1 = dx[p_, 1]
            l0 += laplacian_term(cl, vi0, v[j, 0], x0 * G00 + x1 * G01)
            l1 += laplacian_term(cl, vi1, v[j, 1], x0 * G10 + x1 * G11)
        else:
            x1 = dx[p_, 1]
            x2 = dx[p_, 2]
            l0 += laplacian_term(cl, vi0, v[j, 0], x0 * G00 + x1 * G01 + x2 * G02)
            l1 += laplacian_term(cl, vi1, v[j, 1], x0 * G10 + x1 * G11 + x2 * G12)
            l2 += laplacian_term(cl, vi2, v[j, 2], x0 * G20 + x1 * G21 + x2 * G22)
    lapv_out[i, 0] = l0
    if d > 1:
        lapv_out[i, 1] = l1
    if d > 2:
        lapv_out[i, 2] = l2


@njit(cache=True, parallel=True)
def velocity_pass_kernel(dimt, lo, hi, nf, start, nbr, dx, wf, wl, B, v, gradv_out, lapv_out):
    """`velocity_row` for every particle in [lo, hi)."""
    for i in prange(lo, hi):
        velocity_row(dimt, i, nf, start, nbr, dx, wf, wl, B, v, gradv_out, lapv_out, False, v, B)


@njit(cache=True, parallel=True)
def correction_velocity_kernel(
    dimt, lo, hi, nf, start, nbr, dx, fw, ir2, vol, tables, B, Bhat, flag, v, gradv_out, lapv_out
):
    """The first sweep of a step, one row at a time while its pairs are in cache: B_i, B̂_i
    (`consistent.correction_row`; ``tables`` = tensors.symmetric_tables(d)), then the first
    stage's `velocity_row`, whose gradient loop also forms the row's pair weights (on return
    ``fw`` holds wf and ``ir2`` holds wl, the values of `pair_weights_row`). In 2-D
    (``dimt``, compile-time) the correction row is `consistent.correction_row_2d`, all in
    registers, so the rows need no per-block scratch and are shared out one by one; in 3-D
    it is `consistent.correction_row_3d`, whose 6×6 system of B̂ is solved in per-block
    scratch (both the same bits as `correction_row`, which calls them)."""
    if len(dimt) == 2:
        for i in prange(lo, hi):
            correction_row_2d(i, start, nbr, dx, fw, ir2, vol, True, B, Bhat, flag)
            velocity_row(
                dimt, i, nf, start, nbr, dx, fw, ir2, B, v, gradv_out, lapv_out, True, vol, Bhat
            )
        return
    if len(dimt) == 3:
        nblk3 = (hi - lo + BLOCK - 1) // BLOCK
        for blk in prange(nblk3):
            g = np.empty((6, 6))
            rhs = np.empty(6)
            for i in range(lo + blk * BLOCK, min(hi, lo + (blk + 1) * BLOCK)):
                correction_row_3d(i, start, nbr, dx, fw, ir2, vol, True, g, rhs, B, Bhat, flag)
                velocity_row(
                    dimt, i, nf, start, nbr, dx, fw, ir2, B, v, gradv_out, lapv_out, True, vol,
                    Bhat,
                )  # fmt: skip
        return
    d = dx.shape[1]
    nblk = (hi - lo + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        scratch = correction_scratch(d, tables)
        for i in range(lo + blk * BLOCK, min(hi, lo + (blk + 1) * BLOCK)):
            correction_row(i, start, nbr, dx, fw, ir2, vol, tables, True, scratch, B, Bhat, flag)
            velocity_row(
                dimt, i, nf, start, nbr, dx, fw, ir2, B, v, gradv_out, lapv_out, True, vol, Bhat
            )


@njit(cache=True, parallel=True)
def pressure_pass_kernel(
    dimt, lo, hi, start, nbr, dx, wf, wl, B, rho, p, gradp_out, dcomp_out, inv_rho_out
):
    """⟨∇P⟩ (s5) and D_compact (s18) for particles in [lo, hi), one loop.

    D_compact,i = B̂_i : Σ_j 2ω_j (e⊗∇W)[(P_i − P_j)/(ρ̄_ij r_ij) − e·⟨∇P⟩_i/ρ_i]; the term
    linear in ⟨∇P⟩_i is accumulated as a vector and contracted once ⟨∇P⟩_i is known.
    ``wf``, ``wl``: the pair weights of the module docstring (wl carries B̂_i). Also
    ``inv_rho_out[i]`` = 1/ρ_i, which `rates_kernel` reads per pair.
    """
    for i in prange(lo, hi):
        inv_rho_out[i] = 1.0 / rho[i]
        d = len(dimt)  # compile-time dimension (see numerics.dims)
        gp0 = 0.0
        gp1 = 0.0
        gp2 = 0.0
        se0 = 0.0
        se1 = 0.0
        se2 = 0.0
        dc = 0.0
        pi = p[i]
        rhoi = rho[i]
        for p_ in pair_range(start, i):
            j = as_index(nbr[p_])
            x0 = dx[p_, 0]
            c = gradient_term(wf[p_], p[j], pi)
            cl = wl[p_]  # 2 ω W' (e·B̂·e) / r
            gp0 += c * x0
            se0 += cl * x0
            if d > 1:
                x1 = dx[p_, 1]
                gp1 += c * x1
                se1 += cl * x1
            if d > 2:
                x2 = dx[p_, 2]
                gp2 += c * x2
                se2 += cl * x2
            dc += cl * (pi - p[j]) / (0.5 * (rhoi + rho[j]))
        dcomp = dc
        s0, s1, s2 = apply_B(B, i, gp0, gp1, gp2, d)  # ⟨∇P⟩_i (M4)
        gradp_out[i, 0, 0] = s0
        if d > 1:
            gradp_out[i, 0, 1] = s1
        if d > 2:
            gradp_out[i, 0, 2] = s2
        dcomp -= se0 * gradp_out[i, 0, 0] / rhoi
        if d > 1:
            dcomp -= se1 * gradp_out[i, 0, 1] / rhoi
        if d > 2:
            dcomp -= se2 * gradp_out[i, 0, 2] / rhoi
        dcomp_out[i] = dcomp


@njit(cache=True, parallel=True)
def rates_kernel(
    dimt,
    lo,
    hi,
    start,
    nbr,
    dx,
    wf,
    B,
    rho,
    inv_rho,
    gradv,
    gradp,
    lapv,
    dcomp,
    mu,
    accel_extra,
    dt_filter,
    modified,
    momentum,
    dvdt,
    drhodt,
):
    """Final rates for particles in [lo, hi) (M7, M9).

    D_wide,i = Σ_j ω_j (⟨∇P⟩_j/ρ_j − ⟨∇P⟩_i/ρ_i) · B_i·∇W_ij (s17);
    dρ/dt = −ρ_i[⟨∇·V⟩_i + Δt (D_wide − D_compact)] when ``modified``, else −ρ_i⟨∇·V⟩_i;
    dV/dt = −⟨∇P⟩/ρ + (μ/ρ)⟨∇²V⟩ + accel_extra (only when ``momentum``; ghosts: False).
    ``inv_rho`` = 1/ρ per particle (one division per particle instead of one per pair);
    ``wf`` = ω_j W'/r per pair (module docstring).
    """
    for i in prange(lo, hi):
        d = len(dimt)  # compile-time dimension (see numerics.dims)
        rhoi = rho[i]
        div = 0.0
        for a in range(d):
            div += gradv[i, a, a]
        dwide = 0.0
        if modified:
            # D_wide = B_i : Σ_j ω_j W'_ij/r_ij (G_j − G_i) ⊗ r_ij with G = ⟨∇P⟩/ρ
            gi0 = gradp[i, 0, 0] / rhoi
            gi1 = gradp[i, 0, 1] / rhoi if d > 1 else 0.0
            gi2 = gradp[i, 0, 2] / rhoi if d > 2 else 0.0
            t00 = t01 = t02 = t10 = t11 = t12 = t20 = t21 = t22 = 0.0
            for p_ in pair_range(start, i):
                x0 = dx[p_, 0]
                j = as_index(nbr[p_])
                c = wf[p_]
                inv_rj = inv_rho[j]  # 1/ρ_j, precomputed per particle
                g0 = c * (gradp[j, 0, 0] * inv_rj - gi0)
                t00 += g0 * x0
                if d > 1:
                    x1 = dx[p_, 1]
                    g1 = c * (gradp[j, 0, 1] * inv_rj - gi1)
                    t01 += g0 * x1
                    t10 += g1 * x0
                    t11 += g1 * x1
                if d > 2:
                    x2 = dx[p_, 2]
                    g2 = c * (gradp[j, 0, 2] * inv_rj - gi2)
                    t02 += g0 * x2
                    t12 += g1 * x2
                    t20 += g2 * x0
                    t21 += g2 * x1
                    t22 += g2 * x2
            dwide = B[i, 0, 0] * t00
            if d > 1:
                dwide += B[i, 0, 1] * t01 + B[i, 1, 0] * t10 + B[i, 1, 1] * t11
            if d > 2:
                dwide += (
                    B[i, 0, 2] * t02
                    + B[i, 1, 2] * t12
                    + B[i, 2, 0] * t20
                    + B[i, 2, 1] * t21
                    + B[i, 2, 2] * t22
                )
        if modified:
            drhodt[i] = -rhoi * (div + dt_filter * (dwide - dcomp[i]))
        else:
            drhodt[i] = -rhoi * div
        if momentum:
            for a in range(d):
                dvdt[i, a] = -gradp[i, 0, a] / rhoi + mu / rhoi * lapv[i, a] + accel_extra[a]
