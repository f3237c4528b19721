"""The fitted gradient at surface particles (numerics.surface_fit, docs/method.md M20).

References: exact polynomials. On a one-sided cloud (a jittered half-lattice with a row of
surface points on its edge, as a surface particle of a flat wall sees it) the fit of degree
``FIT_ORDER`` = 3 must reproduce the gradient of any cubic field to round-off (tolerance
1e-9 of the gradient's size: the 9 × 9 system is O(1) after the 1/h scaling, so round-off
is ~1e-13; measured 1e-12), in 2-D and 3-D, while the B-corrected gradient is exact for
linear fields only (its error on a quadratic field is O(h), measured here as > 1 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from rigidsph.numerics.dims import dim_tag
from rigidsph.numerics.kernel import DEFAULT_H_FACTOR
from rigidsph.numerics.neighbours import NeighbourSearch
from rigidsph.numerics.surface_fit import (
    FIT_ORDER,
    fitted_gradient_kernel,
    monomial_exponents,
)

pytestmark = pytest.mark.usefixtures("one_numba_thread")


def _half_cloud(d: int, n: int = 7, seed: int = 3):
    """Fluid particles on a jittered lattice in y > 0 (the last axis is the normal) and
    surface particles on the plane y = 0; the point under test is the surface particle at
    the origin. Returns x (fluid first), nf, the index of the test point, dx, h."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / n
    ax = [np.arange(-n, n + 1) * dx] * (d - 1)
    tang = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, d - 1)
    normal = (np.arange(n) + 0.5) * dx
    fluid = (
        np.concatenate([np.column_stack([tang, np.full(len(tang), y)]) for y in normal])
        + rng.uniform(-0.2, 0.2, (len(tang) * n, d)) * dx
    )
    surf = np.column_stack([tang, np.zeros(len(tang))])
    x = np.concatenate([fluid, surf])
    centre = len(fluid) + int(np.argmin(np.linalg.norm(surf, axis=1)))
    return x, len(fluid), centre, dx, DEFAULT_H_FACTOR * dx


def _cubic(x, d):
    """A 2-component (or 3) field with every monomial up to degree 3, and its gradient."""
    c = np.arange(1, 4)
    u = np.zeros((len(x), d))
    g = np.zeros((len(x), d, d))
    for q in range(d):
        a, b = c[q % 3], c[(q + 1) % 3]
        u[:, q] = (
            a * x[:, 0]
            + x[:, 0] ** 2 * x[:, d - 1]
            - b * x[:, d - 1] ** 3
            + 0.5 * x[:, 0] * x[:, 1]
        )
        g[:, q, 0] = a + 2 * x[:, 0] * x[:, d - 1] + 0.5 * x[:, 1]
        g[:, q, 1] += 0.5 * x[:, 0]
        g[:, q, d - 1] += x[:, 0] ** 2 - 3 * b * x[:, d - 1] ** 2
    return u, g


def _fit(x, nf, lo, hi, h, u, order=FIT_ORDER, with_solid=True):
    d = x.shape[1]
    nl = NeighbourSearch(d, h).build(x)
    gin = np.full((len(x), d, d), np.nan)
    out = np.zeros((hi - lo, d, d))
    flag = np.zeros(hi - lo, dtype=np.int8)
    fitted_gradient_kernel(
        dim_tag(d), lo, hi, nf, nl.start, nl.nbr, nl.dx, h, u, monomial_exponents(d, order),
        with_solid, np.zeros(len(x), np.int32), np.ones(1, np.int8), gin, out, flag,
    )  # fmt: skip
    return out, flag


@pytest.mark.parametrize("d", [2, 3])
def test_fit_exact_for_cubic_fields_on_a_half_support(d):
    x, nf, b, dx, h = _half_cloud(d, n=7 if d == 2 else 5)
    u, g = _cubic(x, d)
    out, flag = _fit(x, nf, b, b + 1, h, u)
    assert flag[0] == 0
    err = np.abs(out[0] - g[b]).max() / np.abs(g[b]).max()
    print(f"d={d}: relative error {err:.1e}")
    assert err < 1e-9


def test_monomials_linear_first():
    for d in (2, 3):
        for order in (1, 2, 3):
            e = monomial_exponents(d, order)
            assert np.array_equal(e[:d, :d], np.eye(d, dtype=int))
            assert len(e) == sum(
                len([1 for k in np.ndindex(*(deg + 1,) * d) if sum(k) == deg])
                for deg in range(1, order + 1)
            )


def test_singular_fit_keeps_the_given_gradient():
    """A point with two neighbours cannot determine 9 coefficients: flagged, gradient kept."""
    x = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]])
    h = 0.05
    u = x.copy()
    d = 2
    nl = NeighbourSearch(d, h).build(x)
    gin = np.full((3, d, d), 7.0)
    out = np.zeros((1, d, d))
    flag = np.zeros(1, dtype=np.int8)
    fitted_gradient_kernel(
        dim_tag(d), 0, 1, 1, nl.start, nl.nbr, nl.dx, h, u, monomial_exponents(d, 3), True,
        np.zeros(3, np.int32), np.ones(1, np.int8), gin, out, flag,
    )  # fmt: skip
    assert flag[0] == 1 and np.all(out[0] == 7.0)


def test_corrected_gradient_is_not_exact_there():
    """The contrast that motivates the fit: on the same one-sided support the B-corrected
    gradient (the solver's ⟨∇u⟩, s5) is off by more than 1 % for the quadratic part of the
    field (its error is O(h)·|H|), while the fit is exact (test above)."""
    from rigidsph import operators

    d = 2
    x, nf, b, dx, h = _half_cloud(d)
    f = x[:, 0] ** 2 + x[:, 1] ** 2 + x[:, 0]  # gradient (2x + 1, 2y) = (1, 0) at the origin
    g = operators.gradient(x, np.full(len(x), dx**d), f, h=h)
    err = np.abs(g[b] - [1.0, 0.0]).max()
    u = np.column_stack([f, f])
    out, _ = _fit(x, nf, b, b + 1, h, u)
    print(f"B-corrected error {err:.2e}, fit error {np.abs(out[0, 0] - [1.0, 0.0]).max():.1e}")
    assert err > 1e-2
    assert np.abs(out[0, 0] - [1.0, 0.0]).max() < 1e-10


@pytest.mark.parametrize("n, m", [(9, 2), (19, 3)])
def test_one_elimination_for_all_components_is_the_one_column_solve(n, m):
    """`_solve_columns` gives every column bit for bit what `_solve_inplace` gives it alone
    (the fit solves its components with one elimination), pivoting included; a singular
    system is refused by both."""
    from rigidsph.numerics.consistent import _solve_inplace
    from rigidsph.numerics.surface_fit import _solve_columns

    rng = np.random.default_rng(n)
    a = rng.standard_normal((n, n)) * 10.0 ** rng.integers(-3, 3, (n, 1))
    a = a @ a.T + 1e-3 * np.eye(n)  # symmetric, graded rows: pivoting swaps rows
    rhs = rng.standard_normal((n, m))
    got = rhs.copy()
    assert _solve_columns(a.copy(), got, n, 0.0)
    for q in range(m):
        col = rhs[:, q].copy()
        assert _solve_inplace(a.copy(), col, n, 0.0)
        assert np.array_equal(got[:, q], col), q
    sing = a.copy()
    sing[1] = sing[0]
    assert not _solve_columns(sing.copy(), rhs.copy(), n, 0.0)
    assert not _solve_inplace(sing.copy(), rhs[:, 0].copy(), n, 0.0)
