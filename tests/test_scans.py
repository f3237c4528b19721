"""The parallel scans of solver/scans.py return exactly what the NumPy expressions they
replace return: the same maxima and the first index on ties, across block boundaries."""

from __future__ import annotations

import numpy as np
import pytest

from rigidsph.solver.scans import (
    SCAN_BLOCK,
    any_within,
    count_flagged,
    in_box,
    in_boxes,
    max_norms,
    scan_fluid,
)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize(
    "n, m",
    [
        (0, 0),
        (1, 5),
        (5, 0),
        (0, 5),
        (SCAN_BLOCK, 3),
        (SCAN_BLOCK + 3, 7),
        (9, 3 * SCAN_BLOCK + 17),
    ],
)
def test_max_norms_are_numpys(dim, n, m):
    """The two largest norms of `max_norms` are NumPy's, bit for bit, over their own ranges
    (rows beyond them ignored), across block boundaries."""
    rng = np.random.default_rng([3, dim, n, m])
    v = rng.normal(size=(max(n, m) + 5, dim))
    a = rng.normal(size=(max(n, m) + 5, dim))
    v[n:] = 1e3
    a[m:] = 1e3

    def ref(u, k):
        return float(np.sqrt((u[:k] ** 2).sum(axis=1).max())) if k else 0.0

    assert max_norms(v, n, a, m) == (ref(v, n), ref(a, m))


def fluid(n, dim, seed):
    rng = np.random.default_rng([5, dim, seed])
    x = rng.uniform(0.0, 1.0, (n, dim))
    v = rng.normal(size=(n, dim))
    rho = 1000.0 * (1.0 + 0.01 * rng.normal(size=n))
    return x, v, rho


def reference(n, v, rho, x, rho0, lower, upper, tol, walled):
    """The NumPy checks that `Simulation.check` made before the scan kernel."""
    bad = ~np.isfinite(v[:n]).all(axis=1) | ~np.isfinite(rho[:n]) | ~np.isfinite(x[:n]).all(1)
    first_bad = int(np.argmax(bad)) if bad.any() else -1
    dev = np.abs(rho[:n] / rho0 - 1.0)
    i = int(np.argmax(dev))
    axis, first = -1, -1
    for a in range(x.shape[1]):
        if not walled[a]:
            continue
        out = (x[:n, a] < lower[a] - tol) | (x[:n, a] > upper[a] + tol)
        if out.any():
            axis, first = a, int(np.argmax(out))
            break
    return first_bad, i, dev[i], axis, first


@pytest.mark.parametrize("dim", [2, 3])
def test_scan_fluid_matches_the_numpy_checks(dim):
    n = 3 * SCAN_BLOCK + 100
    lower, upper, tol = np.zeros(dim), np.ones(dim), 0.01
    walled = np.array([True] * dim)
    walled[0] = False  # a periodic axis: leaving it is not an escape

    def both(x, v, rho):
        got = scan_fluid(n, v, rho, x, 1000.0, lower, upper, tol, walled)
        ref = reference(n, v, rho, x, 1000.0, lower, upper, tol, walled)
        if ref[0] >= 0:  # a non-finite state stops the run: only its first index matters
            assert got[0] == ref[0]
        else:
            assert tuple(got) == ref
        return got

    x, v, rho = fluid(n, dim, 0)
    assert both(x, v, rho)[0] == -1 and both(x, v, rho)[3] == -1  # a healthy state
    # the largest deviation tied in two blocks: the first one is reported
    rho[SCAN_BLOCK + 7] = rho[2 * SCAN_BLOCK + 9] = 1400.0
    assert both(x, v, rho)[1] == SCAN_BLOCK + 7
    # escapes along the periodic axis are ignored; the first walled axis with one wins
    x[10, 0] = 5.0
    x[2 * SCAN_BLOCK + 3, dim - 1] = -0.5
    x[SCAN_BLOCK + 1, dim - 1] = 1.5
    assert both(x, v, rho)[3:] == (dim - 1, SCAN_BLOCK + 1)
    x[3 * SCAN_BLOCK + 50, 1] = 2.0  # in 3-D axis 1 comes first; in 2-D it is axis dim − 1
    expect = (1, 3 * SCAN_BLOCK + 50) if dim == 3 else (1, SCAN_BLOCK + 1)
    assert both(x, v, rho)[3:] == expect
    # non-finite values anywhere (velocity, density, position), first one reported
    v[2 * SCAN_BLOCK + 1, 1] = np.nan
    rho[3 * SCAN_BLOCK + 2] = np.inf
    assert both(x, v, rho)[0] == 2 * SCAN_BLOCK + 1
    x[5, dim - 1] = -np.inf
    assert both(x, v, rho)[0] == 5


def test_scan_fluid_finite_values_whose_sum_overflows_are_not_flagged():
    """The fast path of a block sums each particle's values; finite values too large for
    that sum send the block to the particle-by-particle scan, which finds them finite."""
    n, dim = 2 * SCAN_BLOCK + 5, 2
    x, v, rho = fluid(n, dim, 1)
    lower, upper, walled = np.zeros(dim), np.ones(dim), np.array([False, True])
    v[SCAN_BLOCK + 4] = 1.5e308  # v0 + v1 overflows to inf
    rho[SCAN_BLOCK + 9] = 1300.0
    got = scan_fluid(n, v, rho, x, 1000.0, lower, upper, 0.01, walled)
    assert tuple(got) == reference(n, v, rho, x, 1000.0, lower, upper, 0.01, walled)
    assert got[0] == -1 and got[1] == SCAN_BLOCK + 9


@pytest.mark.parametrize("dim", [2, 3])
def test_in_box_is_numpys_nonzero(dim):
    """The per-body candidates of the clearance safeguard: exactly the indices (in order)
    of the boolean mask |x − c| < reach on every axis, across block boundaries."""
    rng = np.random.default_rng(dim)
    n = 3 * SCAN_BLOCK + 17
    x = rng.uniform(-1.0, 1.0, (n + 50, dim))
    c = rng.uniform(-0.5, 0.5, dim)
    for reach in (0.0, 0.05, 0.3, 5.0):
        want = np.nonzero(np.all(np.abs(x[:n] - c) < reach, axis=1))[0]
        got = in_box(x, n, c, reach)
        assert got.dtype == np.int64 and np.array_equal(got, want)


@pytest.mark.parametrize("dim", [2, 3])
def test_in_boxes_are_in_box_for_each_box(dim):
    """Many boxes at once (the clearance safeguard of many bodies): box k's indices are
    `in_box`'s for that box, in order — boxes of different sizes, some outside the points,
    a point on a box's edge, one box much larger than the others, none."""
    rng = np.random.default_rng(10 + dim)
    n = 2 * SCAN_BLOCK + 5
    x = rng.uniform(0.0, 1.0, (n + 50, dim))
    c = rng.uniform(-0.2, 1.2, (120, dim))
    r = rng.uniform(0.0, 0.06, 120)
    r[7] = 0.4
    c[3] = x[11] + np.r_[0.02, np.zeros(dim - 1)]
    r[3] = 0.02  # x[11] on its edge: not inside (strict, as in_box)
    start, idx = in_boxes(x, n, c, r)
    assert start.shape == (121,) and idx.dtype == np.int64
    found = 0
    for k in range(len(c)):
        want = in_box(x, n, np.ascontiguousarray(c[k]), r[k])
        assert np.array_equal(idx[start[k] : start[k + 1]], want), k
        found += len(want)
    assert found > 500
    start, idx = in_boxes(x, n, np.zeros((0, dim)), np.zeros(0))
    assert start.tolist() == [0] and len(idx) == 0


def test_any_within_is_the_ball_test_of_each_box():
    """Whether a box's candidates reach into the ball of its half-width (the clearance
    safeguard skips the bodies whose candidates do not)."""
    rng = np.random.default_rng(3)
    n = SCAN_BLOCK + 9
    x = rng.uniform(0.0, 1.0, (n, 2))
    c = rng.uniform(0.0, 1.0, (300, 2))
    r = rng.uniform(0.0, 0.02, 300)
    start, idx = in_boxes(x, n, c, r)
    got = any_within(x, start, idx, c, r)
    want = [bool((((x - c[k]) ** 2).sum(1) < r[k] ** 2).any()) for k in range(len(c))]
    assert got.tolist() == want and 0 < sum(want) < len(want)


def test_count_flagged_is_numpys():
    rng = np.random.default_rng(3)
    flag = rng.integers(0, 4, 2 * SCAN_BLOCK + 5).astype(np.int8)
    for mask in (1, 2, 3):
        assert count_flagged(flag, mask) == np.count_nonzero(flag & mask)
