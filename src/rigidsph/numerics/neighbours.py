"""Cell-linked-list neighbour search (cells of size ≥ h, counting sort), 2-D and 3-D.

The result is a compressed pair list (CSR): the neighbours of particle i are
``nbr[start[i]:start[i+1]]``; for every pair p the geometry r_ij = r_i − r_j (minimum
image on periodic axes), |r_ij| and W'(|r_ij|) is stored once, so that every operator
pass of a step reads the same pair data (METHOD.md §1 notation). Self-pairs are excluded.
All loops are Numba kernels free of Python objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .kernel import sigma


@dataclass
class NeighbourList:
    """Pairs within the support radius h: CSR ``start`` (N+1), ``nbr`` (P,), ``dx`` (P, d),
    ``r`` (P,), ``dw`` (P,) = W'(r). ``cell_order`` is the counting-sort order by cell."""

    start: np.ndarray
    nbr: np.ndarray
    dx: np.ndarray
    r: np.ndarray
    dw: np.ndarray
    h: float
    cell_order: np.ndarray

    @property
    def n_pairs(self) -> int:
        return int(self.start[-1])


SUBCELLS = 2  # cells of size h/2 with a 5-cell stencil: 30 % fewer candidates than h-cells


def _grid(x: np.ndarray, h: float, box: np.ndarray):
    """Cell grid: cells of size ≥ h/sub per axis (sub = SUBCELLS, or 1 on short periodic
    axes), searched over ±sub neighbouring cells; periodic axes (box > 0) split evenly."""
    n, d = x.shape
    lo = np.zeros(3)
    cs = np.ones(3)
    nc = np.ones(3, dtype=np.int64)
    sub = np.ones(3, dtype=np.int64)
    for a in range(d):
        if box[a] > 0.0:
            if box[a] <= 2.0 * h:
                raise ValueError(
                    f"periodic length {box[a]:g} along axis {a} must exceed 2h = {2 * h:g}"
                )
            sa = SUBCELLS
            ncell = int(np.floor(box[a] * sa / h))
            if ncell < 2 * sa + 1:
                sa = 1
                ncell = max(int(np.floor(box[a] / h)), 1)
            sub[a] = sa
            nc[a] = ncell
            cs[a] = box[a] / ncell
            lo[a] = 0.0
        else:
            xmin = float(x[:, a].min()) if n else 0.0
            xmax = float(x[:, a].max()) if n else 0.0
            sub[a] = SUBCELLS
            lo[a] = xmin
            cs[a] = h / SUBCELLS
            nc[a] = int(np.floor((xmax - xmin) / cs[a])) + 1
    return lo, cs, nc, sub


@njit(cache=True, parallel=True)
def _cell_ids(x, lo, cs, nc, box, cell):
    n, d = x.shape
    for i in prange(n):
        cid = 0
        mul = 1
        for a in range(d):
            xa = x[i, a]
            if box[a] > 0.0:
                xa = xa - box[a] * np.floor(xa / box[a])
            c = int((xa - lo[a]) / cs[a])
            if c < 0:
                c = 0
            if c >= nc[a]:
                c = nc[a] - 1
            cid += c * mul
            mul *= nc[a]
        cell[i] = cid


@njit(cache=True)
def _counting_sort(cell, ncells, cell_start, order):
    """Stable counting sort of particles by cell id: ``order`` lists particles cell by cell."""
    cell_start[:] = 0
    for i in range(cell.size):
        cell_start[cell[i] + 1] += 1
    for c in range(ncells):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(cell.size):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1


@njit(cache=True, inline="always")
def _axis_range(n, sub):
    """Neighbour-cell offsets [a, b) along one axis.

    Always the full ±sub stencil: cells outside a non-periodic axis are skipped by `_wrap`,
    and on a short periodic axis (n < 2·sub + 1) a cell met twice is met with two different
    image shifts, of which at most one can lie within h because the length exceeds 2h.
    (Trimming the stencil to distinct cells missed pairs: on non-periodic axes with 2–4
    cells, and the wrapped image on periodic axes with 2 cells.)
    """
    if n == 1:
        return 0, 1
    return -sub, sub + 1


@njit(cache=True, inline="always")
def _wrap(c, n, length):
    """Neighbour cell index along one axis and the image shift of its particles
    (−1 when the cell lies outside a non-periodic axis)."""
    if length > 0.0:
        if c < 0:
            return c + n, -length
        if c >= n:
            return c - n, length
        return c, 0.0
    if c < 0 or c >= n:
        return -1, 0.0
    return c, 0.0


@njit(cache=True, parallel=True)
def _gather_sorted(x, order, box, xs):
    n, d = x.shape
    for q in prange(n):
        j = order[q]
        for a in range(d):
            xa = x[j, a]
            if box[a] > 0.0:
                xa -= box[a] * np.floor(xa / box[a])
            xs[q, a] = xa


@njit(cache=True, parallel=True)
def _pair_pass(
    x, xs, cell, cell_start, order, nc, sub, box, h, fill_mode, start, nbr, dxp, rp, dwp
):
    """Count (fill_mode=False) or store (True) the pairs of every particle.

    Candidates are read from ``xs``, the positions in cell order, so the inner loop streams
    through contiguous memory; rows of cells along axis 0 are scanned as one range; periodic
    images are handled by a per-cell shift instead of a per-pair minimum-image test.
    """
    n, d = x.shape
    h2 = h * h
    sig = sigma(h, d)
    inv_h = 1.0 / h
    c20 = -20.0 * sig * inv_h  # W'(r) = c20 q (1 − q)³ (kernel.dwdr without divisions)
    n0, n1, n2 = nc[0], nc[1], nc[2]
    a0, b0 = _axis_range(n0, sub[0])
    a1, b1 = _axis_range(n1, sub[1])
    a2, b2 = _axis_range(n2, sub[2])
    for i in prange(n):
        cid = cell[i]
        c0 = cid % n0
        c1 = (cid // n0) % n1
        c2 = cid // (n0 * n1)
        xi0 = x[i, 0]
        xi1 = x[i, 1] if d > 1 else 0.0
        xi2 = x[i, 2] if d > 2 else 0.0
        if box[0] > 0.0:
            xi0 -= box[0] * np.floor(xi0 / box[0])
        if d > 1 and box[1] > 0.0:
            xi1 -= box[1] * np.floor(xi1 / box[1])
        if d > 2 and box[2] > 0.0:
            xi2 -= box[2] * np.floor(xi2 / box[2])
        cnt = 0
        p = start[i] if fill_mode else 0
        for o2 in range(a2, b2):
            k2, s2 = _wrap(c2 + o2, n2, box[2])
            if k2 < 0:
                continue
            for o1 in range(a1, b1):
                k1, s1 = _wrap(c1 + o1, n1, box[1])
                if k1 < 0:
                    continue
                r0 = c0 + a0
                r1 = c0 + b0 - 1
                if box[0] <= 0.0:
                    r0 = max(r0, 0)
                    r1 = min(r1, n0 - 1)
                nseg = 1 if (r0 >= 0 and r1 < n0) else b0 - a0
                for sgi in range(nseg):
                    if nseg == 1:
                        s0 = 0.0
                        q0 = cell_start[r0 + n0 * (k1 + n1 * k2)]
                        q1 = cell_start[r1 + n0 * (k1 + n1 * k2) + 1]
                    else:
                        k0, s0 = _wrap(c0 + a0 + sgi, n0, box[0])
                        kc = k0 + n0 * (k1 + n1 * k2)
                        q0 = cell_start[kc]
                        q1 = cell_start[kc + 1]
                    for q in range(q0, q1):
                        d0 = xi0 - (xs[q, 0] + s0)
                        r2 = d0 * d0
                        d1 = 0.0
                        d2 = 0.0
                        if d > 1:
                            d1 = xi1 - (xs[q, 1] + s1)
                            r2 += d1 * d1
                        if d > 2:
                            d2 = xi2 - (xs[q, 2] + s2)
                            r2 += d2 * d2
                        if r2 < h2:
                            j = order[q]
                            if j != i:
                                if fill_mode:
                                    rr = np.sqrt(r2)
                                    nbr[p] = j
                                    dxp[p, 0] = d0
                                    if d > 1:
                                        dxp[p, 1] = d1
                                    if d > 2:
                                        dxp[p, 2] = d2
                                    rp[p] = rr
                                    q_ = rr * inv_h
                                    a_ = 1.0 - q_
                                    dwp[p] = c20 * q_ * a_ * a_ * a_
                                    p += 1
                                else:
                                    cnt += 1
        if not fill_mode:
            start[i + 1] = cnt


class NeighbourSearch:
    """Reusable cell-list neighbour search; buffers grow only when the pair count does.

    ``box`` gives the periodic length per axis (0 or None entries: not periodic).
    """

    def __init__(self, dim: int, h: float, box=None):
        self.dim = dim
        self.h = float(h)
        self.box = normalise_box(box, dim)
        self._cap = 0
        self._n = -1

    def _ensure(self, n: int):
        if n != self._n:
            self._cell = np.empty(n, dtype=np.int64)
            self._order = np.empty(n, dtype=np.int64)
            self._start = np.zeros(n + 1, dtype=np.int64)
            self._xs = np.empty((n, self.dim))
            self._n = n

    def build(self, x: np.ndarray) -> NeighbourList:
        """Find all pairs closer than h among the rows of ``x`` (N, d)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.shape[0]
        self._ensure(n)
        lo, cs, nc, sub = _grid(x, self.h, self.box)
        ncells = int(np.prod(nc))
        cell_start = np.empty(ncells + 1, dtype=np.int64)
        _cell_ids(x, lo, cs, nc, self.box, self._cell)
        _counting_sort(self._cell, ncells, cell_start, self._order)
        start = self._start
        start[0] = 0
        dummy_i = np.empty(0, dtype=np.int32)
        dummy_f = np.empty((0, self.dim))
        dummy_1 = np.empty(0)
        _gather_sorted(x, self._order, self.box, self._xs)

        def sweep(fill, nbr, dxp, rp, dwp):
            _pair_pass(
                x,
                self._xs,
                self._cell,
                cell_start,
                self._order,
                nc,
                sub,
                self.box,
                self.h,
                fill,
                start,
                nbr,
                dxp,
                rp,
                dwp,
            )

        sweep(False, dummy_i, dummy_f, dummy_1, dummy_1)
        np.cumsum(start, out=start)
        npairs = int(start[-1])
        if npairs > self._cap or self._cap == 0:  # also allocate when there are no pairs
            cap = int(npairs * 1.2) + 16
            self._nbr = np.empty(cap, dtype=np.int32)
            self._dx = np.empty((cap, self.dim))
            self._r = np.empty(cap)
            self._dw = np.empty(cap)
            self._cap = cap
        nbr, dxp = self._nbr[:npairs], self._dx[:npairs]
        rp, dwp = self._r[:npairs], self._dw[:npairs]
        sweep(True, nbr, dxp, rp, dwp)
        return NeighbourList(start, nbr, dxp, rp, dwp, self.h, self._order)


def normalise_box(box, dim: int) -> np.ndarray:
    """Periodic lengths as a float array of length 3 (0 = not periodic)."""
    out = np.zeros(3)
    if box is None:
        return out
    b = np.atleast_1d(np.asarray([0.0 if v is None else v for v in np.atleast_1d(box)], float))
    if b.size != dim:
        raise ValueError(f"box must have one periodic length per axis ({dim}), got {b.size}")
    if np.any(b < 0) or not np.all(np.isfinite(b)):
        raise ValueError(f"periodic lengths must be finite and >= 0 (0 = not periodic), got {b}")
    out[:dim] = b
    return out


def find_neighbours(x: np.ndarray, h: float, box=None) -> NeighbourList:
    """One-shot neighbour search (see NeighbourSearch)."""
    x = np.asarray(x, dtype=np.float64)
    return NeighbourSearch(x.shape[1], h, box).build(x)


def cell_sort_order(x: np.ndarray, h: float, box=None) -> np.ndarray:
    """Permutation that sorts particles by cell (apply it to every particle array)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    dim = x.shape[1]
    b = normalise_box(box, dim)
    lo, cs, nc, sub = _grid(x, h, b)
    cell = np.empty(x.shape[0], dtype=np.int64)
    order = np.empty(x.shape[0], dtype=np.int64)
    ncells = int(np.prod(nc))
    cs_arr = np.empty(ncells + 1, dtype=np.int64)
    _cell_ids(x, lo, cs, nc, b, cell)
    _counting_sort(cell, ncells, cs_arr, order)
    return order
