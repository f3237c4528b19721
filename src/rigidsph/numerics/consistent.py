"""Consistent SPH derivative operators (docs/method.md, M3–M6) as Numba kernels.

All kernels act on the CSR pair list of :mod:`rigidsph.numerics.neighbours` (pair p of
particle i holds r_ij = r_i − r_j, F_ij = W'(r_ij)/r_ij and 1/r_ij²; with e = r_ij/r_ij every
moment below is a polynomial in the components of r_ij times F or F/r², so no kernel
divides or takes a root per pair), loop over particles i in
[lo, hi) in parallel, and write only to row i of their outputs (no atomics), so that they
translate one-to-one to GPU threads.

* B_i = [Σ_j ω_j ∇W_ij ⊗ (r_j − r_i)]⁻¹                         (s5, s6)
* ⟨∇u⟩_i = B_i · Σ_j ω_j (u_j − u_i) ∇W_ij                       (s5)
* B̂_i solves B̂_i : A_i = −I,                                    (s14, s15)
  A_abcd = Σ_j ω_j W'_ij r_ij e_a e_b e_c e_d + [Σ_j ω_j W'_ij e_a e_b e_e] B_ef [Σ_k ω_k W'_ik r_ik² e_f e_c e_d]
* ⟨∇²u⟩_i = B̂_i : Σ_j 2 ω_j (e_ij ⊗ ∇W_ij) [(u_i − u_j)/r_ij − e_ij · ⟨∇u⟩_i]

A particle whose moment matrix (for B) or A-system (for B̂) is singular gets the identity and
a flag (bit 1: B, bit 2: B̂); callers decide whether that is an error.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .indexing import as_index, pair_range

BLOCK = 256  # particles per parallel work item (scratch arrays are allocated per block)
FLAG_B = 1
FLAG_BHAT = 2
SINGULAR_DET = 1e-8  # |det M| below this (M ≈ I in a full support) marks B as undetermined
SINGULAR_PIVOT = 1e-10  # relative pivot below this marks the B̂ system as undetermined


@njit(cache=True, inline="always")
def _invert_sym(m, out, d):
    """Invert the symmetric d×d matrix m (d = 1, 2, 3) into out; return its determinant."""
    if d == 1:
        det = m[0, 0]
        if det != 0.0:
            out[0, 0] = 1.0 / det
        return det
    if d == 2:
        det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
        if det != 0.0:
            inv = 1.0 / det
            out[0, 0] = m[1, 1] * inv
            out[1, 1] = m[0, 0] * inv
            out[0, 1] = -m[0, 1] * inv
            out[1, 0] = -m[1, 0] * inv
        return det
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    if det != 0.0:
        inv = 1.0 / det
        out[0, 0] = c00 * inv
        out[1, 0] = c01 * inv
        out[2, 0] = c02 * inv
        out[0, 1] = (m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) * inv
        out[1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) * inv
        out[2, 1] = (m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) * inv
        out[0, 2] = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) * inv
        out[1, 2] = (m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) * inv
        out[2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) * inv
    return det


@njit(cache=True, inline="always")
def _solve_inplace(g, rhs, n, ref):
    """Gaussian elimination with partial pivoting on the n×n system g x = rhs (x → rhs).
    Returns False when a pivot is negligible relative to the larger of the largest entry and
    ``ref``, the natural size of the entries: a system that vanishes identically (e.g. B̂ with
    two neighbours in 2-D, where the two terms of A cancel) has round-off entries only, and
    relative to its own largest entry it would look regular."""
    scale = ref if ref > 0.0 else 0.0
    for r in range(n):
        for c in range(n):
            v = abs(g[r, c])
            if v > scale:
                scale = v
    if scale == 0.0:
        return False
    for k in range(n):
        piv = k
        best = abs(g[k, k])
        for r in range(k + 1, n):
            v = abs(g[r, k])
            if v > best:
                best = v
                piv = r
        if best < SINGULAR_PIVOT * scale:
            return False
        if piv != k:
            for c in range(n):
                t = g[k, c]
                g[k, c] = g[piv, c]
                g[piv, c] = t
            t = rhs[k]
            rhs[k] = rhs[piv]
            rhs[piv] = t
        inv = 1.0 / g[k, k]
        for r in range(k + 1, n):
            f = g[r, k] * inv
            if f != 0.0:
                for c in range(k, n):
                    g[r, c] -= f * g[k, c]
                rhs[r] -= f * rhs[k]
    for k in range(n - 1, -1, -1):
        s = rhs[k]
        for c in range(k + 1, n):
            s -= g[k, c] * rhs[c]
        rhs[k] = s / g[k, k]
    return True


@njit(cache=True, inline="always")
def _eliminate(rk, rr, inv):
    """Row rr of an augmented 3×3 system minus (rr[k]/rk[k]) rk, from column k on
    (``inv`` = 1/rk[k]); the columns before k are not read again and are left as they are."""
    f = rr[0] * inv
    if f == 0.0:
        return rr
    return (rr[0] - f * rk[0], rr[1] - f * rk[1], rr[2] - f * rk[2], rr[3] - f * rk[3])


@njit(cache=True, inline="always")
def _solve3(r0, r1, r2, ref):
    """`_solve_inplace` for n = 3, on the augmented rows (g_r0, g_r1, g_r2, rhs_r) held in
    registers: the same pivots, tolerance and operations in the same order, so the same
    bits. Returns (ok, x0, x1, x2)."""
    scale = ref if ref > 0.0 else 0.0
    for v in (r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2]):
        if abs(v) > scale:
            scale = abs(v)
    if scale == 0.0:
        return False, 0.0, 0.0, 0.0
    tol = SINGULAR_PIVOT * scale
    # column 0: the first row with the largest |entry| is the pivot
    best = abs(r0[0])
    if abs(r1[0]) > best and abs(r1[0]) >= abs(r2[0]):
        best = abs(r1[0])
        r0, r1 = r1, r0
    elif abs(r2[0]) > best:
        best = abs(r2[0])
        r0, r2 = r2, r0
    if best < tol:
        return False, 0.0, 0.0, 0.0
    inv = 1.0 / r0[0]
    r1 = _eliminate(r0, r1, inv)
    r2 = _eliminate(r0, r2, inv)
    # column 1 (the rotated rows put the entry of column 1 first for `_eliminate`)
    best = abs(r1[1])
    if abs(r2[1]) > best:
        best = abs(r2[1])
        r1, r2 = r2, r1
    if best < tol:
        return False, 0.0, 0.0, 0.0
    inv = 1.0 / r1[1]
    s1 = _eliminate((r1[1], r1[2], r1[3], 0.0), (r2[1], r2[2], r2[3], 0.0), inv)
    r2 = (r2[0], s1[0], s1[1], s1[2])
    if abs(r2[2]) < tol:
        return False, 0.0, 0.0, 0.0
    x2 = r2[3] / r2[2]
    x1 = (r1[3] - r1[2] * x2) / r1[1]
    x0 = ((r0[3] - r0[1] * x1) - r0[2] * x2) / r0[0]
    return True, x0, x1, x2


@njit(cache=True, inline="always")
def correction_row_2d(i, start, nbr, dx, fw, ir2, vol, want_bhat, B, Bhat, flag):
    """`correction_row` in 2-D with every moment, B_i and the 3×3 system of B̂_i in
    registers. With F = W'/r and x = r e the moments are M = −Σ ωF xx, Q = Σ ωF/r² xxx,
    T = Σ ωF xxx, A1 = Σ ωF/r² xxxx (component order of tensors.symmetric_tables(2)); the
    system Σ_s mult_s A_(s, row) X_s = −δ is that of the table-driven loop, written out."""
    m00 = m01 = m11 = 0.0
    q0 = q1 = q2 = q3 = 0.0
    t0 = t1 = t2 = t3 = 0.0
    a0 = a1 = a2 = a3 = a4 = 0.0
    for p in pair_range(start, i):
        x = dx[p, 0]
        y = dx[p, 1]
        c = vol[as_index(nbr[p])] * fw[p]
        xx = x * x
        xy = x * y
        yy = y * y
        m00 -= c * xx
        m01 -= c * xy
        m11 -= c * yy
        if want_bhat:
            ci = c * ir2[p]
            xxx = xx * x
            xxy = xx * y
            xyy = x * yy
            yyy = yy * y
            q0 += ci * xxx
            q1 += ci * xxy
            q2 += ci * xyy
            q3 += ci * yyy
            t0 += c * xxx
            t1 += c * xxy
            t2 += c * xyy
            t3 += c * yyy
            a0 += ci * xx * xx
            a1 += ci * xx * xy
            a2 += ci * xx * yy
            a3 += ci * xy * yy
            a4 += ci * yy * yy
    det = m00 * m11 - m01 * m01
    f = 0
    if abs(det) > SINGULAR_DET:
        inv = 1.0 / det
        b00 = m11 * inv
        b01 = -m01 * inv
        b10 = -m01 * inv
        b11 = m00 * inv
    else:
        f |= FLAG_B
        b00 = b11 = 1.0
        b01 = b10 = 0.0
    B[i, 0, 0] = b00
    B[i, 0, 1] = b01
    B[i, 1, 0] = b10
    B[i, 1, 1] = b11
    if want_bhat:
        # v[s, f] = Σ_e Q_(s e) B_(e f); rows (0,0), (0,1), (1,1) of T(f, row) are
        # (t0, t1), (t1, t2), (t2, t3); A1(s, row) by the number of indices equal to 1
        v00 = q0 * b00 + q1 * b10
        v01 = q0 * b01 + q1 * b11
        v10 = q1 * b00 + q2 * b10
        v11 = q1 * b01 + q2 * b11
        v20 = q2 * b00 + q3 * b10
        v21 = q2 * b01 + q3 * b11
        r0 = (a0 + v00 * t0 + v01 * t1, 2.0 * (a1 + v10 * t0 + v11 * t1), a2 + v20 * t0 + v21 * t1, -1.0)  # fmt: skip
        r1 = (a1 + v00 * t1 + v01 * t2, 2.0 * (a2 + v10 * t1 + v11 * t2), a3 + v20 * t1 + v21 * t2, 0.0)  # fmt: skip
        r2 = (a2 + v00 * t2 + v01 * t3, 2.0 * (a3 + v10 * t2 + v11 * t3), a4 + v20 * t2 + v21 * t3, -1.0)  # fmt: skip
        # |A_abcd| ≤ Σ ω |W'| r = tr M: the size A has when nothing cancels
        ok, x0, x1, x2 = _solve3(r0, r1, r2, m00 + m11)
        if not ok:
            f |= FLAG_BHAT
            x0, x1, x2 = 1.0, 0.0, 1.0
        Bhat[i, 0, 0] = x0
        Bhat[i, 0, 1] = x1
        Bhat[i, 1, 0] = x1
        Bhat[i, 1, 1] = x2
    flag[i] = f


@njit(cache=True, inline="always")
def correction_row_3d(i, start, nbr, dx, fw, ir2, vol, want_bhat, g, rhs, B, Bhat, flag):
    """`correction_row` in 3-D with every moment and B_i in registers; the 6×6 system of
    B̂_i is assembled in ``g``, ``rhs`` (6×6 and 6, per-block scratch) and solved by
    `_solve_inplace`. The moments M = −Σ ωF xx (6), Q = Σ ωF/r² xxx and T = Σ ωF xxx (10
    each), A1 = Σ ωF/r² xxxx (15; component order of tensors.symmetric_tables(3)) are
    formed as products of the same factors in the same order as the table-driven loop, each
    monomial from the one of its leading indices (ω F x, then ω F x x, ...), and the system
    is that loop's, written out: the same bits as `correction_row_tables`
    (tests/test_kernels3d.py)."""
    m00 = m01 = m02 = m11 = m12 = m22 = 0.0
    qxxx = qxxy = qxxz = qxyy = qxyz = qxzz = qyyy = qyyz = qyzz = qzzz = 0.0
    txxx = txxy = txxz = txyy = txyz = txzz = tyyy = tyyz = tyzz = tzzz = 0.0
    axxxx = axxxy = axxxz = axxyy = axxyz = axxzz = axyyy = axyyz = axyzz = axzzz = 0.0
    ayyyy = ayyyz = ayyzz = ayzzz = azzzz = 0.0
    for p in pair_range(start, i):
        x = dx[p, 0]
        y = dx[p, 1]
        z = dx[p, 2]
        c = vol[as_index(nbr[p])] * fw[p]
        cx = c * x
        cy = c * y
        cz = c * z
        m00 -= cx * x
        m01 -= cx * y
        m02 -= cx * z
        m11 -= cy * y
        m12 -= cy * z
        m22 -= cz * z
        if want_bhat:
            ci = c * ir2[p]
            xx = x * x
            xy = x * y
            xz = x * z
            yy = y * y
            yz = y * z
            zz = z * z
            k = xx * x
            qxxx += ci * k
            txxx += c * k
            k = xx * y
            qxxy += ci * k
            txxy += c * k
            k = xx * z
            qxxz += ci * k
            txxz += c * k
            k = xy * y
            qxyy += ci * k
            txyy += c * k
            k = xy * z
            qxyz += ci * k
            txyz += c * k
            k = xz * z
            qxzz += ci * k
            txzz += c * k
            k = yy * y
            qyyy += ci * k
            tyyy += c * k
            k = yy * z
            qyyz += ci * k
            tyyz += c * k
            k = yz * z
            qyzz += ci * k
            tyzz += c * k
            k = zz * z
            qzzz += ci * k
            tzzz += c * k
            ux = ci * x
            uy = ci * y
            uz = ci * z
            uxx = ux * x
            uxy = ux * y
            uxz = ux * z
            uyy = uy * y
            uyz = uy * z
            uzz = uz * z
            uxxx = uxx * x
            uxxy = uxx * y
            uxxz = uxx * z
            uxyy = uxy * y
            uxyz = uxy * z
            uxzz = uxz * z
            uyyy = uyy * y
            uyyz = uyy * z
            uyzz = uyz * z
            uzzz = uzz * z
            axxxx += uxxx * x
            axxxy += uxxx * y
            axxxz += uxxx * z
            axxyy += uxxy * y
            axxyz += uxxy * z
            axxzz += uxxz * z
            axyyy += uxyy * y
            axyyz += uxyy * z
            axyzz += uxyz * z
            axzzz += uxzz * z
            ayyyy += uyyy * y
            ayyyz += uyyy * z
            ayyzz += uyyz * z
            ayzzz += uyzz * z
            azzzz += uzzz * z
    # B_i = M⁻¹ (`_invert_sym`, d = 3, with M symmetric)
    c00 = m11 * m22 - m12 * m12
    c01 = m12 * m02 - m01 * m22
    c02 = m01 * m12 - m11 * m02
    det = m00 * c00 + m01 * c01 + m02 * c02
    f = 0
    if abs(det) > SINGULAR_DET:
        inv = 1.0 / det
        b00 = c00 * inv
        b10 = c01 * inv
        b20 = c02 * inv
        b01 = (m02 * m12 - m01 * m22) * inv
        b11 = (m00 * m22 - m02 * m02) * inv
        b21 = (m01 * m02 - m00 * m12) * inv
        b02 = (m01 * m12 - m02 * m11) * inv
        b12 = (m02 * m01 - m00 * m12) * inv
        b22 = (m00 * m11 - m01 * m01) * inv
    else:
        f |= FLAG_B
        b00 = b11 = b22 = 1.0
        b01 = b02 = b10 = b12 = b20 = b21 = 0.0
    B[i, 0, 0] = b00
    B[i, 0, 1] = b01
    B[i, 0, 2] = b02
    B[i, 1, 0] = b10
    B[i, 1, 1] = b11
    B[i, 1, 2] = b12
    B[i, 2, 0] = b20
    B[i, 2, 1] = b21
    B[i, 2, 2] = b22
    if want_bhat:
        # v[s, f] = Σ_e Q_(s e) B_(e f) for s = (0,0), (0,1), (0,2), (1,1), (1,2), (2,2)
        v00 = 0.0 + qxxx * b00 + qxxy * b10 + qxxz * b20
        v01 = 0.0 + qxxx * b01 + qxxy * b11 + qxxz * b21
        v02 = 0.0 + qxxx * b02 + qxxy * b12 + qxxz * b22
        v10 = 0.0 + qxxy * b00 + qxyy * b10 + qxyz * b20
        v11 = 0.0 + qxxy * b01 + qxyy * b11 + qxyz * b21
        v12 = 0.0 + qxxy * b02 + qxyy * b12 + qxyz * b22
        v20 = 0.0 + qxxz * b00 + qxyz * b10 + qxzz * b20
        v21 = 0.0 + qxxz * b01 + qxyz * b11 + qxzz * b21
        v22 = 0.0 + qxxz * b02 + qxyz * b12 + qxzz * b22
        v30 = 0.0 + qxyy * b00 + qyyy * b10 + qyyz * b20
        v31 = 0.0 + qxyy * b01 + qyyy * b11 + qyyz * b21
        v32 = 0.0 + qxyy * b02 + qyyy * b12 + qyyz * b22
        v40 = 0.0 + qxyz * b00 + qyyz * b10 + qyzz * b20
        v41 = 0.0 + qxyz * b01 + qyyz * b11 + qyzz * b21
        v42 = 0.0 + qxyz * b02 + qyyz * b12 + qyzz * b22
        v50 = 0.0 + qxzz * b00 + qyzz * b10 + qzzz * b20
        v51 = 0.0 + qxzz * b01 + qyzz * b11 + qzzz * b21
        v52 = 0.0 + qxzz * b02 + qyzz * b12 + qzzz * b22
        # row (c, d), column s = (a, b): mult_s (A1_(ab cd) + Σ_f v[s, f] T_(f cd)); rhs −δ_cd
        g[0, 0] = axxxx + v00 * txxx + v01 * txxy + v02 * txxz
        g[0, 1] = 2.0 * (axxxy + v10 * txxx + v11 * txxy + v12 * txxz)
        g[0, 2] = 2.0 * (axxxz + v20 * txxx + v21 * txxy + v22 * txxz)
        g[0, 3] = axxyy + v30 * txxx + v31 * txxy + v32 * txxz
        g[0, 4] = 2.0 * (axxyz + v40 * txxx + v41 * txxy + v42 * txxz)
        g[0, 5] = axxzz + v50 * txxx + v51 * txxy + v52 * txxz
        rhs[0] = -1.0
        g[1, 0] = axxxy + v00 * txxy + v01 * txyy + v02 * txyz
        g[1, 1] = 2.0 * (axxyy + v10 * txxy + v11 * txyy + v12 * txyz)
        g[1, 2] = 2.0 * (axxyz + v20 * txxy + v21 * txyy + v22 * txyz)
        g[1, 3] = axyyy + v30 * txxy + v31 * txyy + v32 * txyz
        g[1, 4] = 2.0 * (axyyz + v40 * txxy + v41 * txyy + v42 * txyz)
        g[1, 5] = axyzz + v50 * txxy + v51 * txyy + v52 * txyz
        rhs[1] = 0.0
        g[2, 0] = axxxz + v00 * txxz + v01 * txyz + v02 * txzz
        g[2, 1] = 2.0 * (axxyz + v10 * txxz + v11 * txyz + v12 * txzz)
        g[2, 2] = 2.0 * (axxzz + v20 * txxz + v21 * txyz + v22 * txzz)
        g[2, 3] = axyyz + v30 * txxz + v31 * txyz + v32 * txzz
        g[2, 4] = 2.0 * (axyzz + v40 * txxz + v41 * txyz + v42 * txzz)
        g[2, 5] = axzzz + v50 * txxz + v51 * txyz + v52 * txzz
        rhs[2] = 0.0
        g[3, 0] = axxyy + v00 * txyy + v01 * tyyy + v02 * tyyz
        g[3, 1] = 2.0 * (axyyy + v10 * txyy + v11 * tyyy + v12 * tyyz)
        g[3, 2] = 2.0 * (axyyz + v20 * txyy + v21 * tyyy + v22 * tyyz)
        g[3, 3] = ayyyy + v30 * txyy + v31 * tyyy + v32 * tyyz
        g[3, 4] = 2.0 * (ayyyz + v40 * txyy + v41 * tyyy + v42 * tyyz)
        g[3, 5] = ayyzz + v50 * txyy + v51 * tyyy + v52 * tyyz
        rhs[3] = -1.0
        g[4, 0] = axxyz + v00 * txyz + v01 * tyyz + v02 * tyzz
        g[4, 1] = 2.0 * (axyyz + v10 * txyz + v11 * tyyz + v12 * tyzz)
        g[4, 2] = 2.0 * (axyzz + v20 * txyz + v21 * tyyz + v22 * tyzz)
        g[4, 3] = ayyyz + v30 * txyz + v31 * tyyz + v32 * tyzz
        g[4, 4] = 2.0 * (ayyzz + v40 * txyz + v41 * tyyz + v42 * tyzz)
        g[4, 5] = ayzzz + v50 * txyz + v51 * tyyz + v52 * tyzz
        rhs[4] = 0.0
        g[5, 0] = axxzz + v00 * txzz + v01 * tyzz + v02 * tzzz
        g[5, 1] = 2.0 * (axyzz + v10 * txzz + v11 * tyzz + v12 * tzzz)
        g[5, 2] = 2.0 * (axzzz + v20 * txzz + v21 * tyzz + v22 * tzzz)
        g[5, 3] = ayyzz + v30 * txzz + v31 * tyzz + v32 * tzzz
        g[5, 4] = 2.0 * (ayzzz + v40 * txzz + v41 * tyzz + v42 * tzzz)
        g[5, 5] = azzzz + v50 * txzz + v51 * tyzz + v52 * tzzz
        rhs[5] = -1.0
        # |A_abcd| ≤ Σ ω |W'| r = tr M: the size A has when nothing cancels
        if _solve_inplace(g, rhs, 6, 0.0 + m00 + m11 + m22):
            x00 = rhs[0]
            x01 = rhs[1]
            x02 = rhs[2]
            x11 = rhs[3]
            x12 = rhs[4]
            x22 = rhs[5]
        else:
            f |= FLAG_BHAT
            x00 = x11 = x22 = 1.0
            x01 = x02 = x12 = 0.0
        Bhat[i, 0, 0] = x00
        Bhat[i, 0, 1] = x01
        Bhat[i, 0, 2] = x02
        Bhat[i, 1, 0] = x01
        Bhat[i, 1, 1] = x11
        Bhat[i, 1, 2] = x12
        Bhat[i, 2, 0] = x02
        Bhat[i, 2, 1] = x12
        Bhat[i, 2, 2] = x22
    flag[i] = f


@njit(cache=True, inline="always")
def _accumulate_generic(i, start, nbr, dx, fw, ir2, vol, want_bhat, idx3, idx4, e, m, q3, t3, a4):
    """Moments of particle i's pairs in any dimension (table-driven; used for 3-D)."""
    d = dx.shape[1]
    m[:, :] = 0.0
    q3[:] = 0.0
    t3[:] = 0.0
    a4[:] = 0.0
    for p in pair_range(start, i):
        for a in range(d):
            e[a] = dx[p, a]
        c = vol[as_index(nbr[p])] * fw[p]
        ci = c * ir2[p]
        for a in range(d):
            for b in range(a, d):
                m[a, b] -= c * e[a] * e[b]
        if want_bhat:
            for k in range(idx3.shape[0]):
                mono = e[idx3[k, 0]] * e[idx3[k, 1]] * e[idx3[k, 2]]
                q3[k] += ci * mono
                t3[k] += c * mono
            for k in range(idx4.shape[0]):
                a4[k] += ci * e[idx4[k, 0]] * e[idx4[k, 1]] * e[idx4[k, 2]] * e[idx4[k, 3]]
    for a in range(d):
        for b in range(a):
            m[a, b] = m[b, a]


@njit(cache=True, inline="always")
def correction_scratch(d, tables):
    """Per-work-item scratch arrays of `correction_row` (allocated once per block)."""
    n2 = tables[0].shape[0]
    n3 = tables[3].shape[0]
    n4 = tables[5].shape[0]
    return (
        np.empty((d, d)),
        np.empty((d, d)),
        np.empty(d),
        np.empty(n3),
        np.empty(n3),
        np.empty(n4),
        np.empty((n2, d)),
        np.empty((n2, n2)),
        np.empty(n2),
    )


@njit(cache=True, inline="always")
def correction_row(i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag):
    """B_i and (if want_bhat) B̂_i of one particle from one neighbour loop (M3, M5);
    ``tables`` = tensors.symmetric_tables(d) as one tuple. In 2-D and 3-D the moments are
    summed in registers by `correction_row_2d` and `correction_row_3d` (same bits); 1-D uses
    the tables. ``scratch``: `correction_scratch`, per block."""
    if dx.shape[1] == 2:
        correction_row_2d(i, start, nbr, dx, fw, ir2, vol, want_bhat, B, Bhat, flag)
    elif dx.shape[1] == 3:
        correction_row_3d(i, start, nbr, dx, fw, ir2, vol, want_bhat, scratch[7], scratch[8], B, Bhat, flag)  # fmt: skip
    else:
        correction_row_tables(i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag)  # fmt: skip


@njit(cache=True, inline="always")
def correction_row_tables(i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag):  # fmt: skip
    """`correction_row` in any dimension, driven by the index ``tables`` with the per-block
    ``scratch`` arrays (used for 1-D; in 2-D and 3-D it is the reference that
    `correction_row_2d` and `correction_row_3d` are tested against)."""
    idx2, map2, mult2, idx3, map3, idx4, map4 = tables
    d = dx.shape[1]
    n2 = idx2.shape[0]
    m, binv, e, q3, t3, a4, v, g, rhs = scratch
    _accumulate_generic(i, start, nbr, dx, fw, ir2, vol, want_bhat, idx3, idx4, e, m, q3, t3, a4)
    det = _invert_sym(m, binv, d)
    f = 0
    if not (abs(det) > SINGULAR_DET):
        f |= 1
        binv[:, :] = 0.0
        for a in range(d):
            binv[a, a] = 1.0
    for a in range(d):
        for b in range(d):
            B[i, a, b] = binv[a, b]
    if want_bhat:
        # v[s, f] = Σ_e Q_{ab e} B_{e f} for s = (a, b)
        for s in range(n2):
            a = idx2[s, 0]
            b = idx2[s, 1]
            for ff in range(d):
                acc = 0.0
                for ee in range(d):
                    acc += q3[map3[a, b, ee]] * binv[ee, ff]
                v[s, ff] = acc
        # row ρ = (c, dd) symmetric pair, column s = (a, b):  Σ_s mult_s A_{ab c dd} X_s = −δ_{c dd}
        for row in range(n2):
            c = idx2[row, 0]
            dd = idx2[row, 1]
            for s in range(n2):
                a = idx2[s, 0]
                b = idx2[s, 1]
                acc = a4[map4[a, b, c, dd]]
                for ff in range(d):
                    acc += v[s, ff] * t3[map3[ff, c, dd]]
                g[row, s] = mult2[s] * acc
            rhs[row] = -1.0 if c == dd else 0.0
    if want_bhat:
        # |A_abcd| ≤ Σ ω |W'| r = tr M: the size A has when nothing cancels
        trm = 0.0
        for a in range(d):
            trm += m[a, a]
        ok = _solve_inplace(g, rhs, n2, trm)
        if not ok:
            f |= 2
            for a in range(d):
                for b in range(d):
                    Bhat[i, a, b] = 1.0 if a == b else 0.0
        else:
            for a in range(d):
                for b in range(d):
                    Bhat[i, a, b] = rhs[map2[a, b]]
    flag[i] = f


@njit(cache=True, parallel=True)
def correction_kernel(
    lo,
    hi,
    start,
    nbr,
    dx,
    fw,
    ir2,
    vol,
    idx2,
    map2,
    mult2,
    idx3,
    map3,
    idx4,
    map4,
    want_bhat,
    B,
    Bhat,
    flag,
):
    """B_i and (if want_bhat) B̂_i for i in [lo, hi) (`correction_row`, M3, M5)."""
    d = dx.shape[1]
    tables = (idx2, map2, mult2, idx3, map3, idx4, map4)
    nblk = (hi - lo + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        scratch = correction_scratch(d, tables)
        for i in range(lo + blk * BLOCK, min(hi, lo + (blk + 1) * BLOCK)):
            correction_row(
                i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag
            )


# ------------------------------------------------------------------------------------------------
# The operators' equations, one function each; the public rows below and the solver's fused
# passes (solver/kernels.py) are written with them.
# ------------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def gradient_term(c, fj, fi):
    """One pair's weighted difference in M4: c (f_j − f_i), c = ω_j F_ij; Σ_j of it times r_ij
    is the uncorrected gradient sum g."""
    return c * (fj - fi)


@njit(cache=True, inline="always")
def apply_B(B, i, g0, g1, g2, d):
    """⟨∇f⟩_i = B_i · g (M4) from the sums g = Σ_j ω_j (f_j − f_i) F_ij r_ij; the d components
    (0 beyond d)."""
    s0 = B[i, 0, 0] * g0
    if d > 1:
        s0 += B[i, 0, 1] * g1
    if d > 2:
        s0 += B[i, 0, 2] * g2
    s1 = 0.0
    s2 = 0.0
    if d > 1:
        s1 = B[i, 1, 0] * g0
        s1 += B[i, 1, 1] * g1
        if d > 2:
            s1 += B[i, 1, 2] * g2
    if d > 2:
        s2 = B[i, 2, 0] * g0
        s2 += B[i, 2, 1] * g1
        s2 += B[i, 2, 2] * g2
    return s0, s1, s2


@njit(cache=True, inline="always")
def bhat_sym(Bhat, i, d):
    """Symmetric-contracted components of B̂_i: e·B̂·e = b00 x² + x y b01 + ... ."""
    b00 = Bhat[i, 0, 0]
    b01 = b02 = b11 = b12 = b22 = 0.0
    if d > 1:
        b01 = Bhat[i, 0, 1] + Bhat[i, 1, 0]
        b11 = Bhat[i, 1, 1]
    if d > 2:
        b02 = Bhat[i, 0, 2] + Bhat[i, 2, 0]
        b12 = Bhat[i, 1, 2] + Bhat[i, 2, 1]
        b22 = Bhat[i, 2, 2]
    return b00, b01, b02, b11, b12, b22


@njit(cache=True, inline="always")
def contracted_bhat(b00, b01, b02, b11, b12, b22, x0, x1, x2, d):
    """r·B̂_i·r for a pair's r = (x0, x1, x2), from `bhat_sym`'s components."""
    ebe = b00 * x0 * x0
    if d > 1:
        ebe += x1 * (b01 * x0 + b11 * x1)
    if d > 2:
        ebe += x2 * (b02 * x0 + b12 * x1 + b22 * x2)
    return ebe


@njit(cache=True, inline="always")
def laplacian_weight(c, ir2, ebe):
    """The pair weight of M6: w_ij = 2 ω_j F_ij (r·B̂_i·r)/r², with c = ω_j F_ij, ir2 = 1/r²
    and ebe = r·B̂_i·r."""
    return 2.0 * c * ir2 * ebe


@njit(cache=True, inline="always")
def laplacian_term(wl, fi, fj, rg):
    """One pair's part of ⟨∇²f⟩_i (M6): w_ij [(f_i − f_j) − r_ij·⟨∇f⟩_i], rg = r_ij·⟨∇f⟩_i."""
    return wl * ((fi - fj) - rg)


@njit(cache=True, inline="always")
def pair_weights_row(dimt, i, start, nbr, dx, fw, ir2, vol, Bhat):
    """Turn row i's pair data into its weights, in place: ``fw`` → wf = ω_j F_ij and ``ir2`` →
    wl = `laplacian_weight` (M6). Each pair belongs to one row, so rows may be converted in
    parallel. (The solver forms them inside its first sweep, solver.kernels.velocity_row.)"""
    d = len(dimt)  # compile-time dimension (see numerics.dims)
    b00, b01, b02, b11, b12, b22 = bhat_sym(Bhat, i, d)
    for p_ in pair_range(start, i):
        x1 = dx[p_, 1] if d > 1 else 0.0
        x2 = dx[p_, 2] if d > 2 else 0.0
        ebe = contracted_bhat(b00, b01, b02, b11, b12, b22, dx[p_, 0], x1, x2, d)
        c = vol[as_index(nbr[p_])] * fw[p_]
        ir2[p_] = laplacian_weight(c, ir2[p_], ebe)
        fw[p_] = c


@njit(cache=True, parallel=True)
def pair_weights_kernel(dimt, lo, hi, start, nbr, dx, fw, ir2, vol, Bhat):
    """`pair_weights_row` for every particle in [lo, hi)."""
    for i in prange(lo, hi):
        pair_weights_row(dimt, i, start, nbr, dx, fw, ir2, vol, Bhat)


@njit(cache=True, inline="always")
def gradient_row(dimt, i, q, start, nbr, dx, fw, vol, B, f, out):
    """⟨∇f⟩_i = B_i · Σ_j ω_j (f_j − f_i) F_ij r_ij (M4) for component q of f (N, k) →
    out[i, q]."""
    d = len(dimt)  # compile-time dimension (see numerics.dims)
    fi = f[i, q]
    g0 = g1 = g2 = 0.0
    for p in pair_range(start, i):
        c = gradient_term(vol[as_index(nbr[p])] * fw[p], f[as_index(nbr[p]), q], fi)
        g0 += c * dx[p, 0]
        if d > 1:
            g1 += c * dx[p, 1]
        if d > 2:
            g2 += c * dx[p, 2]
    s0, s1, s2 = apply_B(B, i, g0, g1, g2, d)
    out[i, q, 0] = s0
    if d > 1:
        out[i, q, 1] = s1
    if d > 2:
        out[i, q, 2] = s2


@njit(cache=True, parallel=True)
def gradient_kernel(dimt, lo, hi, start, nbr, dx, fw, ir2, vol, B, f, out):
    """⟨∇f⟩_i (`gradient_row`) for fields f (N, k) → out (N, k, d), i in [lo, hi)."""
    for i in prange(lo, hi):
        for q in range(f.shape[1]):
            gradient_row(dimt, i, q, start, nbr, dx, fw, vol, B, f, out)


@njit(cache=True, inline="always")
def laplacian_row(dimt, i, q, start, nbr, dx, fw, ir2, vol, Bhat, f, gradf, out):
    """⟨∇²f⟩_i = Σ_j w_ij [(f_i − f_j) − r_ij·⟨∇f⟩_i] (M6) for component q, with the pair
    weight w_ij of `laplacian_weight` formed from the raw pair data."""
    d = len(dimt)  # compile-time dimension (see numerics.dims)
    b00, b01, b02, b11, b12, b22 = bhat_sym(Bhat, i, d)
    fi = f[i, q]
    g0 = gradf[i, q, 0]
    g1 = gradf[i, q, 1] if d > 1 else 0.0
    g2 = gradf[i, q, 2] if d > 2 else 0.0
    acc = 0.0
    for p in pair_range(start, i):
        j = as_index(nbr[p])
        x0 = dx[p, 0]
        x1 = dx[p, 1] if d > 1 else 0.0
        x2 = dx[p, 2] if d > 2 else 0.0
        eg = x0 * g0
        if d > 1:
            eg += x1 * g1
        if d > 2:
            eg += x2 * g2
        ebe = contracted_bhat(b00, b01, b02, b11, b12, b22, x0, x1, x2, d)
        wl = laplacian_weight(vol[j] * fw[p], ir2[p], ebe)
        acc += laplacian_term(wl, fi, f[j, q], eg)
    out[i, q] = acc


@njit(cache=True, parallel=True)
def laplacian_kernel(dimt, lo, hi, start, nbr, dx, fw, ir2, vol, Bhat, f, gradf, out):
    """⟨∇²f⟩_i (`laplacian_row`) for fields f (N, k) with their gradients → out (N, k)."""
    for i in prange(lo, hi):
        for q in range(f.shape[1]):
            laplacian_row(dimt, i, q, start, nbr, dx, fw, ir2, vol, Bhat, f, gradf, out)


@njit(cache=True, parallel=True)
def derivatives_kernel(
    dimt, lo, hi, start, nbr, dx, fw, ir2, vol, tables, B, Bhat, flag, f, grad_out, lap_out
):
    """B_i, B̂_i, ⟨∇f⟩_i and ⟨∇²f⟩_i of every particle in [lo, hi) in one sweep over the
    pairs (each needs only row i of the ones before it), for fields f (N, k);
    ``tables`` = tensors.symmetric_tables(d) as one tuple."""
    d = dx.shape[1]
    nblk = (hi - lo + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        scratch = correction_scratch(d, tables)
        for i in range(lo + blk * BLOCK, min(hi, lo + (blk + 1) * BLOCK)):
            correction_row(i, start, nbr, dx, fw, ir2, vol, tables, True, scratch, B, Bhat, flag)
            for q in range(f.shape[1]):
                gradient_row(dimt, i, q, start, nbr, dx, fw, vol, B, f, grad_out)
                laplacian_row(dimt, i, q, start, nbr, dx, fw, ir2, vol, Bhat, f, grad_out, lap_out)
