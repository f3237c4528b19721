"""The 3-D correction row in registers is the table-driven row of M3 and M5 (docs/method.md).

`numerics.consistent.correction_row_3d` sums the moments of B_i and B̂_i in registers with
the products of the table-driven row (`correction_row_tables`) in the same order, and solves
the same 6×6 system by the same elimination: B, B̂ and the flags must agree bit for bit, on
clouds cut by walls and at rows flagged singular. The solver's first sweep in 3-D
(`solver.kernels.correction_velocity_kernel`) must equal the table row followed by the pair
weights and the velocity pass.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from rigidsph.numerics.consistent import (
    FLAG_B,
    FLAG_BHAT,
    correction_kernel,
    correction_row_tables,
    correction_scratch,
    pair_weights_kernel,
)
from rigidsph.numerics.dims import dim_tag
from rigidsph.numerics.neighbours import find_neighbours
from rigidsph.numerics.tensors import symmetric_tables
from rigidsph.solver.kernels import correction_velocity_kernel, velocity_pass_kernel

pytestmark = pytest.mark.usefixtures("one_numba_thread")


@njit(cache=True)
def _tables_rows(n, start, nbr, dx, fw, ir2, vol, tables, want_bhat, B, Bhat, flag):
    scratch = correction_scratch(dx.shape[1], tables)
    for i in range(n):
        correction_row_tables(
            i, start, nbr, dx, fw, ir2, vol, tables, want_bhat, scratch, B, Bhat, flag
        )


N_LATTICE = 7**3


def _cloud():
    """A jittered 7³ lattice (its faces cut the kernel support as walls do, corners
    included), a row of four collinear particles so isolated that they see only each other
    (B singular) and an isolated triangle (B regular in no direction: singular too), and a
    flat square of four (B singular: coplanar)."""
    rng = np.random.default_rng(5)
    delta = 0.1
    g = (np.arange(7) + 0.5) * delta
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x + rng.uniform(-0.2, 0.2, x.shape) * delta
    line = np.stack([5.0 + delta * np.arange(4), np.full(4, 5.0), np.full(4, 5.0)], axis=1)
    square = np.array([[9.0, 9.0, 9.0], [9.1, 9.0, 9.0], [9.0, 9.1, 9.0], [9.1, 9.1, 9.0]])
    return np.ascontiguousarray(np.vstack([x, line, square]))


@pytest.mark.parametrize("want_bhat", [True, False])
def test_3d_register_row_is_the_table_row(want_bhat):
    """B, B̂ and the flags of `correction_kernel` (which calls `correction_row_3d` in 3-D)
    equal those of `correction_row_tables` exactly."""
    x = _cloud()
    n = len(x)
    rng = np.random.default_rng(n)
    vol = np.full(n, 1e-3) * rng.uniform(0.9, 1.1, n)
    nl = find_neighbours(x, 0.26)
    t = symmetric_tables(3)
    out = []
    for run in ("registers", "tables"):
        B, Bh = np.zeros((n, 3, 3)), np.full((n, 3, 3), -7.0)
        flag = np.zeros(n, np.int8)
        if run == "registers":
            correction_kernel(0, n, *nl.pairs, vol, *t, want_bhat, B, Bh, flag)
        else:
            _tables_rows(n, *nl.pairs, vol, t, want_bhat, B, Bh, flag)
        out.append((B, Bh, flag))
    (B1, Bh1, f1), (B2, Bh2, f2) = out
    assert np.array_equal(f1, f2)
    assert np.array_equal(B1, B2)
    assert np.array_equal(Bh1, Bh2)
    assert not np.any(f1[:N_LATTICE])
    assert np.all(f1[N_LATTICE:] & FLAG_B)  # collinear and coplanar groups
    if want_bhat:
        assert np.all(f1[N_LATTICE:] & FLAG_BHAT)
    else:
        assert np.all(Bh1 == -7.0)  # B̂ left untouched


def test_3d_first_sweep_is_table_row_weights_and_velocity_pass():
    """`correction_velocity_kernel` in 3-D: B, B̂, the pair weights it leaves in fw and ir2,
    ⟨∇V⟩ and ⟨∇²V⟩ equal the table row, `pair_weights_kernel` and the velocity pass, bit
    for bit; the rows beyond ``nf`` get no Laplacian."""
    x = _cloud()[:N_LATTICE]
    n = len(x)
    nf = n - 40
    rng = np.random.default_rng(3)
    vol = np.full(n, 1e-3) * rng.uniform(0.9, 1.1, n)
    v = np.ascontiguousarray(rng.normal(size=(n, 3)))
    t = symmetric_tables(3)
    dimt = dim_tag(3)
    got = []
    for run in ("fused", "reference"):
        nl = find_neighbours(x, 0.26)
        B, Bh = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
        flag = np.zeros(n, np.int8)
        gv, lv = np.zeros((n, 3, 3)), np.full((n, 3), -5.0)
        if run == "fused":
            correction_velocity_kernel(dimt, 0, n, nf, *nl.pairs, vol, t, B, Bh, flag, v, gv, lv)
        else:
            _tables_rows(n, *nl.pairs, vol, t, True, B, Bh, flag)
            pair_weights_kernel(dimt, 0, n, nl.start, nl.nbr, nl.dx, nl.fw, nl.ir2, vol, Bh)
            velocity_pass_kernel(
                dimt, 0, n, nf, nl.start, nl.nbr, nl.dx, nl.fw, nl.ir2, B, v, gv, lv
            )
        got.append((B, Bh, flag, nl.fw.copy(), nl.ir2.copy(), gv, lv))
    for a, b in zip(*got, strict=True):
        assert np.array_equal(a, b)
    assert np.all(got[0][6][nf:] == -5.0)
