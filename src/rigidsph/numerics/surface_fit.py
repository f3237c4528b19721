"""Velocity gradient at a boundary point exact for cubic fields (docs/method.md, M20).

The corrected gradient of a surface particle (B-corrected, one-sided support) is exact for
linear fields only: for a quadratic field its error is B·Σ_j ω_j ½(r_bj·H·r_bj)∇W_bj, which
does not vanish on a half support and is O(h)·|H|. The viscous traction μ(∇V + ∇Vᵀ)·n and so
the force and torque on a body then converge at first order, although the velocity field
converges at second (docs/method.md, M20 and the table before it).

`fitted_gradient_kernel` fits instead, at each boundary point b, the Taylor polynomial of
degree ``FIT_ORDER`` = 3,

    u_j − u_b = Σ_{1 ≤ |k| ≤ 3} c_k (r_j − r_b)^k,

to its neighbours j by kernel-weighted least squares (weights W(r_bj)): 9 unknowns per
component in 2-D, 19 in 3-D, one symmetric system per point, solved by Gaussian elimination
with partial pivoting. The linear coefficients, the gradient, are then exact for any cubic
field (degree 2 was measured too; docs/method.md gives both). The neighbours are the fluid
particles and the other surface particles (whose velocity is the no-slip value of the fluid
at the boundary, so they are samples of the same field); static ghosts (inside a solid) are
not. The coordinates are scaled by 1/h
so that the system is O(1).

The normal matrix Σ_j w_j φ(y_j) φ(y_j)ᵀ is accumulated in its upper triangle only, with the
right-hand sides, four pairs at a time, and mirrored: an upper entry is the sum, in pair
order, of the (w_j φ_r)·φ_c of the full accumulation bit for bit, its mirror replaces the
(w_j φ_c)·φ_r that the full matrix had below the diagonal, which may differ in the last bit,
so that the gradient differs from the full accumulation's at round-off (≈ 1e-12 relative;
benchmarks/surface_fit.py measures it and the speed-up, docs/performance.md). The cubic
monomials are unrolled (`_cubic_basis_2d`, `_cubic_basis_3d`) with the same values as the
general loop.

A point whose system is singular (too few or collinear neighbours: a relative pivot below
`numerics.consistent.SINGULAR_PIVOT`, the elimination of B̂) keeps the corrected gradient it
was given and is flagged.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit, prange

from .consistent import SINGULAR_PIVOT
from .indexing import as_index, pair_range

FIT_ORDER = 3  # degree of the Taylor polynomial fitted at surface particles (docs/method.md)
FIT_BLOCK = 64  # points per parallel work item of the fit


def monomial_exponents(d: int, order: int) -> np.ndarray:
    """Exponents (nb, 3) of the monomials of degree 1..``order`` in d variables, the d linear
    ones first (so that the first d coefficients of a fit are the gradient), then by degree."""
    rows = []
    for deg in range(1, order + 1):
        for e in itertools.product(range(deg + 1), repeat=d):
            if sum(e) == deg:
                rows.append(tuple(reversed(e)) + (0,) * (3 - d))
    return np.asarray(rows, dtype=np.int64)


# the tables of ``monomial_exponents(d, 3)``, for which the kernel has unrolled monomials
_CUBIC_2D = monomial_exponents(2, 3)
_CUBIC_3D = monomial_exponents(3, 3)


@njit(cache=True, inline="always")
def _fit_basis(y, expo, phi):
    """The monomials y^e of the rows of ``expo`` at the scaled offset y = (r_j − r_b)/h: for
    each, the product of its factors taken axis by axis, left to right (y0·y0·y1 is
    (y0·y0)·y1)."""
    for k in range(expo.shape[0]):
        v = 1.0
        for a in range(3):
            for _ in range(expo[k, a]):
                v *= y[a]
        phi[k] = v


@njit(cache=True, inline="always")
def _cubic_basis_2d(y, phi):
    """`_fit_basis` for the table ``monomial_exponents(2, 3)``, each monomial the product of
    a lower one and one factor, in the same order of the factors, so bit for bit its values
    (1·y0 = y0 exactly)."""
    x = y[0]
    z = y[1]
    xx = x * x
    xz = x * z
    zz = z * z
    phi[0] = x
    phi[1] = z
    phi[2] = xx
    phi[3] = xz
    phi[4] = zz
    phi[5] = xx * x
    phi[6] = xx * z
    phi[7] = xz * z
    phi[8] = zz * z


@njit(cache=True, inline="always")
def _cubic_basis_3d(y, phi):
    """`_cubic_basis_2d` for ``monomial_exponents(3, 3)``."""
    x = y[0]
    v = y[1]
    z = y[2]
    xx = x * x
    xv = x * v
    vv = v * v
    xz = x * z
    vz = v * z
    zz = z * z
    phi[0] = x
    phi[1] = v
    phi[2] = z
    phi[3] = xx
    phi[4] = xv
    phi[5] = vv
    phi[6] = xz
    phi[7] = vz
    phi[8] = zz
    phi[9] = xx * x
    phi[10] = xx * v
    phi[11] = xv * v
    phi[12] = vv * v
    phi[13] = xx * z
    phi[14] = xv * z
    phi[15] = vv * z
    phi[16] = xz * z
    phi[17] = vz * z
    phi[18] = zz * z


@njit(cache=True)
def _same_table(expo, table):
    """Whether ``expo`` is ``table`` row for row."""
    if expo.shape[0] != table.shape[0]:
        return False
    for k in range(table.shape[0]):
        for a in range(3):
            if expo[k, a] != table[k, a]:
                return False
    return True


@njit(cache=True)
def _solve_columns(g, rhs, n, ref):
    """`numerics.consistent._solve_inplace` for the columns of ``rhs`` (n, m) at once: the
    same elimination of g (its pivots and factors do not depend on the right-hand side), each
    column updated and back-substituted as that function does one, so that every column's
    solution is bit for bit the one-column solve's, for one elimination instead of m."""
    m = rhs.shape[1]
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
            for q in range(m):
                t = rhs[k, q]
                rhs[k, q] = rhs[piv, q]
                rhs[piv, q] = t
        inv = 1.0 / g[k, k]
        for r in range(k + 1, n):
            f = g[r, k] * inv
            if f != 0.0:
                # unsigned bounds: Numba's wraparound test on a signed start kept LLVM from
                # vectorising this loop (the same operations, element by element)
                for c in range(np.uint64(k), np.uint64(n)):
                    g[r, c] -= f * g[k, c]
                for q in range(m):
                    rhs[r, q] -= f * rhs[k, q]
    if m == 2 or m == 3:
        # the velocity's 2 or 3 components back-substituted side by side: each column's
        # operations and their order as in the loop below, the sums in registers
        for k in range(n - 1, -1, -1):
            s0 = rhs[k, 0]
            s1 = rhs[k, 1]
            s2 = rhs[k, 2] if m == 3 else 0.0
            for c in range(k + 1, n):
                gkc = g[k, c]
                s0 -= gkc * rhs[c, 0]
                s1 -= gkc * rhs[c, 1]
                if m == 3:
                    s2 -= gkc * rhs[c, 2]
            rhs[k, 0] = s0 / g[k, k]
            rhs[k, 1] = s1 / g[k, k]
            if m == 3:
                rhs[k, 2] = s2 / g[k, k]
        return True
    for q in range(m):
        for k in range(n - 1, -1, -1):
            s = rhs[k, q]
            for c in range(k + 1, n):
                s -= g[k, c] * rhs[c, q]
            rhs[k, q] = s / g[k, k]
    return True


@njit(cache=True, inline="always")
def _add_four(m, pb, wb, nb, width):
    """m[r, c] += (w·φ_r)·φ_c for the four pairs buffered in ``pb`` (4, width), ``wb``, in
    their order, for r < nb and c ≥ r: each entry loaded and stored once for the four, its
    sum the same sequence of roundings as four single updates (`_add_one`). The columns
    start at the multiple of 4 at or below the diagonal (whole vectors; the entries left of
    the diagonal are overwritten by the mirror) and run to ``width``: past the monomials
    (and their zero padding) ``pb`` holds the pair's u_j − u_b, so that the same update
    sums the right-hand sides (w·φ_r)·(u_j − u_b)."""
    w0 = wb[0]
    w1 = wb[1]
    w2 = wb[2]
    w3 = wb[3]
    for r in range(nb):
        a0 = w0 * pb[0, r]
        a1 = w1 * pb[1, r]
        a2 = w2 * pb[2, r]
        a3 = w3 * pb[3, r]
        # unsigned bounds, so that LLVM vectorises the loop (numerics.indexing)
        for c in range(np.uint64(r // 4 * 4), np.uint64(width)):
            m[r, c] = (((m[r, c] + a0 * pb[0, c]) + a1 * pb[1, c]) + a2 * pb[2, c]) + a3 * pb[3, c]


@njit(cache=True, inline="always")
def _add_one(m, pb, s, w, nb, width):
    """`_add_four` for the one pair in row s of ``pb``, weight w."""
    for r in range(nb):
        a = w * pb[s, r]
        for c in range(np.uint64(r // 4 * 4), np.uint64(width)):
            m[r, c] += a * pb[s, c]


@njit(cache=True, parallel=True)
def fitted_gradient_kernel(
    dimt,
    lo,
    hi,
    nf,
    start,
    nbr,
    dx,
    h,
    u,
    expo,
    with_solid,
    owner,
    fit,
    grad_in,
    grad_out,
    flag_out,
):
    """∇u at every particle b in [lo, hi) from the least-squares Taylor fit of the module
    docstring (M20), with the monomials ``expo`` (`monomial_exponents`):
    ``grad_out[b − lo, q, a]`` = ∂u_q/∂x_a. ``u`` (N, m) may have any number of components.
    Neighbours j ≥ nf (solid particles) enter only ``with_solid``. Where the fit is
    singular, ``grad_out[b − lo]`` = ``grad_in[b]`` and ``flag_out[b − lo]`` = 1 (else 0).
    Only particles b with ``fit[owner[b]]`` are fitted (``owner``: the solid of each
    particle; the solver fits the bodies, whose forces it uses, not the walls); the others
    get ``grad_in[b]`` and flag 0. The pair list's ``dx`` is r_b − r_j
    (numerics.neighbours)."""
    d = len(dimt)
    nb = expo.shape[0]
    ncomp = u.shape[1]
    inv_h = 1.0 / h
    # the cubic tables' monomials unrolled (`_cubic_basis_2d`, the same values)
    cubic = _same_table(expo, _CUBIC_3D) if d == 3 else d == 2 and _same_table(expo, _CUBIC_2D)
    # the normal matrix's rows padded to whole 4-vectors, then the right-hand sides' columns
    nbp = (nb + 3) // 4 * 4
    width = nbp + (ncomp + 3) // 4 * 4
    nblk = (hi - lo + FIT_BLOCK - 1) // FIT_BLOCK
    for blk in prange(nblk):
        # the work arrays once per block of points, not per point (an allocation costs as
        # much as a small fit)
        m = np.empty((nbp, width))  # [normal matrix | right-hand sides]
        rhs = np.empty((nb, ncomp))
        pb = np.zeros((4, width))  # four pairs' [monomials | u_j − u_b] (the padding stays 0)
        wb = np.empty(4)
        y = np.zeros(3)
        for b in range(lo + blk * FIT_BLOCK, min(hi, lo + (blk + 1) * FIT_BLOCK)):
            if not fit[owner[b]]:
                flag_out[b - lo] = 0
                for c in range(ncomp):
                    for a in range(d):
                        grad_out[b - lo, c, a] = grad_in[b, c, a]
                continue
            m[:, :] = 0.0
            ns = 0  # pairs buffered in pb
            for p_ in pair_range(start, b):
                j = as_index(nbr[p_])
                if j >= nf and not with_solid:
                    continue
                r2 = 0.0
                for a in range(d):
                    y[a] = -dx[p_, a] * inv_h
                    r2 += y[a] * y[a]
                q = math.sqrt(r2)
                if q >= 1.0:
                    continue
                om = 1.0 - q
                wgt = om * om * om * om * (1.0 + 4.0 * q)  # Wendland C2 shape (σ cancels)
                phi = pb[ns]
                if cubic and d == 3:
                    _cubic_basis_3d(y, phi)
                elif cubic and d == 2:
                    _cubic_basis_2d(y, phi)
                else:
                    _fit_basis(y, expo, phi)
                for c in range(ncomp):
                    phi[nbp + c] = u[j, c] - u[b, c]
                # the normal matrix's upper triangle and the right-hand sides, four pairs at
                # a time
                wb[ns] = wgt
                ns += 1
                if ns == 4:
                    _add_four(m, pb, wb, nb, width)
                    ns = 0
            for s_ in range(ns):
                _add_one(m, pb, s_, wb[s_], nb, width)
            for r in range(nb):
                for c in range(ncomp):
                    rhs[r, c] = m[r, nbp + c]
            for r in range(1, nb):  # the lower triangle mirrored from the upper
                for c in range(r):
                    m[r, c] = m[c, r]
            ok = _solve_columns(m, rhs, nb, 0.0)  # one elimination for all the components
            if ok:
                for c in range(ncomp):
                    for a in range(d):
                        grad_out[b - lo, c, a] = rhs[a, c] * inv_h
            flag_out[b - lo] = 0 if ok else 1
            if not ok:
                for c in range(ncomp):
                    for a in range(d):
                        grad_out[b - lo, c, a] = grad_in[b, c, a]
