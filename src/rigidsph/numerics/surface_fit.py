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


@njit(cache=True, inline="always")
def _fit_basis(y, expo, phi):
    """The monomials y^e of the rows of ``expo`` at the scaled offset y = (r_j − r_b)/h."""
    for k in range(expo.shape[0]):
        v = 1.0
        for a in range(3):
            for _ in range(expo[k, a]):
                v *= y[a]
        phi[k] = v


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
                for c in range(k, n):
                    g[r, c] -= f * g[k, c]
                for q in range(m):
                    rhs[r, q] -= f * rhs[k, q]
    for q in range(m):
        for k in range(n - 1, -1, -1):
            s = rhs[k, q]
            for c in range(k + 1, n):
                s -= g[k, c] * rhs[c, q]
            rhs[k, q] = s / g[k, k]
    return True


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
    nblk = (hi - lo + FIT_BLOCK - 1) // FIT_BLOCK
    for blk in prange(nblk):
        # the work arrays once per block of points, not per point (an allocation costs as
        # much as a small fit)
        m = np.empty((nb, nb))
        rhs = np.empty((nb, ncomp))
        phi = np.empty(nb)
        y = np.zeros(3)
        for b in range(lo + blk * FIT_BLOCK, min(hi, lo + (blk + 1) * FIT_BLOCK)):
            if not fit[owner[b]]:
                flag_out[b - lo] = 0
                for c in range(ncomp):
                    for a in range(d):
                        grad_out[b - lo, c, a] = grad_in[b, c, a]
                continue
            m[:, :] = 0.0
            rhs[:, :] = 0.0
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
                _fit_basis(y, expo, phi)
                for r in range(nb):
                    wr = wgt * phi[r]
                    for c in range(nb):
                        m[r, c] += wr * phi[c]
                    for c in range(ncomp):
                        rhs[r, c] += wr * (u[j, c] - u[b, c])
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
