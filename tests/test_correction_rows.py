"""The 2-D correction row in registers is the table-driven row of M3 and M5 (docs/method.md).

`numerics.consistent.correction_row` computes B_i and B̂_i in 2-D with every moment and the
3×3 system of B̂ held in registers (`correction_row_2d`, `_solve3`); 1-D uses the index
tables (`correction_row_tables`), and 3-D its own register row (tests/test_kernels3d.py).
These tests pin the 2-D register path to the table path, and its elimination to the general
one, including the rows that are flagged singular.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numba import njit

from rigidsph.numerics.consistent import (
    FLAG_B,
    FLAG_BHAT,
    _solve3,
    _solve_inplace,
    correction_kernel,
    correction_row_tables,
    correction_scratch,
)
from rigidsph.numerics.neighbours import find_neighbours
from rigidsph.numerics.tensors import symmetric_tables

pytestmark = pytest.mark.usefixtures("one_numba_thread")


@njit(cache=True)
def _tables_rows(n, start, nbr, dx, fw, ir2, vol, tables, want_bhat, B, Bhat, flag):
    scratch = correction_scratch(dx.shape[1], tables)
    for i in range(n):
        correction_row_tables(
            i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag
        )


@njit(cache=True)
def _solve3_of(g, rhs, ref):
    return _solve3(
        (g[0, 0], g[0, 1], g[0, 2], rhs[0]),
        (g[1, 0], g[1, 1], g[1, 2], rhs[1]),
        (g[2, 0], g[2, 1], g[2, 2], rhs[2]),
        ref,
    )


def _systems():
    """3×3 systems that take every pivot path: random ones under all six row orders, ties in
    a pivot column, zero entries below a pivot, and singular ones (rank 2, zero, negligible
    against ``ref``)."""
    rng = np.random.default_rng(7)
    out = []
    for _ in range(40):
        g = rng.normal(size=(3, 3))
        rhs = rng.normal(size=3)
        for perm in itertools.permutations(range(3)):
            out.append((g[list(perm)], rhs[list(perm)], 0.0))
    tie = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 1.0], [1.0, -4.0, 2.0]])
    out.append((tie, np.array([-1.0, 0.0, -1.0]), 0.0))
    out.append((np.array([[2.0, 1.0, 0.0], [0.0, 3.0, 1.0], [0.0, 0.0, 4.0]]), np.ones(3), 0.0))
    a = rng.normal(size=(2, 3))
    out.append((np.vstack([a, a[0] + 2.0 * a[1]]), np.ones(3), 0.0))  # rank 2
    out.append((np.zeros((3, 3)), np.ones(3), 0.0))
    out.append((1e-14 * rng.normal(size=(3, 3)), np.ones(3), 1.0))  # round-off against ref
    return out


def test_register_elimination_is_bitwise_the_general_one():
    """`_solve3` follows `_solve_inplace` (partial pivoting, the same tolerance) operation by
    operation: the same success flag and the same bits of the solution."""
    singular = 0
    for g, rhs, ref in _systems():
        gg, rr = g.copy(), rhs.copy()
        ok = _solve_inplace(gg, rr, 3, ref)
        ok3, x0, x1, x2 = _solve3_of(np.ascontiguousarray(g), rhs.copy(), ref)
        assert ok3 == ok
        if ok:
            assert np.array_equal(np.array([x0, x1, x2]), rr)
        else:
            singular += 1
    assert singular == 3  # rank 2, zero, negligible


def _clouds():
    """Jittered 2-D lattices, one with a row of four particles so isolated that its members
    see only each other (collinear: B singular) and an isolated triangle, whose particles
    have two neighbours each (B regular, B̂ singular: three unknowns, two pairs)."""
    rng = np.random.default_rng(11)
    delta = 0.1
    g = (np.arange(12) + 0.5) * delta
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    x = x + rng.uniform(-0.2, 0.2, x.shape) * delta
    line = np.stack([5.0 + delta * np.arange(4), np.full(4, 5.0)], axis=1)
    tri = np.array([[9.0, 9.0], [9.0 + 0.7 * delta, 9.0 + 0.5 * delta], [9.0, 9.0 + delta]])
    return [np.ascontiguousarray(x), np.ascontiguousarray(np.vstack([x, line, tri]))]


@pytest.mark.parametrize("want_bhat", [True, False])
def test_2d_register_row_is_the_table_row(want_bhat):
    """The flags agree exactly; B agrees to 1e-14 and B̂ to 1e-12 of its largest entry. The
    two paths form the same moments with the products grouped differently, so they differ
    by the round-off of sums of ~20 terms (≈ 1e-16), which the 3×3 system of B̂ amplifies by
    its condition: at the lattice's corners |B̂| reaches ~500. Measured: 2.4e-16 for B and
    2.6e-14 for B̂ (relative to the largest entry)."""
    for x in _clouds():
        n = len(x)
        rng = np.random.default_rng(n)
        vol = np.full(n, 0.01) * rng.uniform(0.9, 1.1, n)
        nl = find_neighbours(x, 0.26)
        t = symmetric_tables(2)
        out = []
        for run in ("registers", "tables"):
            B, Bh = np.zeros((n, 2, 2)), np.full((n, 2, 2), -7.0)
            flag = np.zeros(n, np.int8)
            if run == "registers":
                correction_kernel(0, n, *nl.pairs, vol, *t, want_bhat, B, Bh, flag)
            else:
                _tables_rows(n, *nl.pairs, vol, t, want_bhat, B, Bh, flag)
            out.append((B, Bh, flag))
        (B1, Bh1, f1), (B2, Bh2, f2) = out
        assert np.array_equal(f1, f2)
        assert np.abs(B1 - B2).max() <= 1e-14 * np.abs(B2).max()
        assert np.abs(Bh1 - Bh2).max() <= 1e-12 * np.abs(Bh2).max()
        assert not np.any(f1[:144])
        if n > 144:  # the cloud with the isolated line and triangle
            assert np.all(f1[144:148] & FLAG_B)
            assert np.all(f1[148:] == (FLAG_BHAT if want_bhat else 0))
        if not want_bhat:
            assert np.all(Bh1 == -7.0)  # B̂ left untouched
