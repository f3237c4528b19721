"""Parallel reductions over the particles, run once or twice per step.

The time step (M16: the largest speed and acceleration) and the run's health checks
each need one scan of the particle arrays. As NumPy expressions they would be serial and
make temporaries (≈ 12 % of a step at 120k particles, docs/performance.md); these kernels scan
in parallel blocks and return what NumPy's ``max`` and ``argmax`` would: the same values,
and the first index where several particles tie. (The shifting's largest speed comes out
of the corrector pass, with `norm2`.)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

SCAN_BLOCK = 4096  # particles per parallel work item


@njit(cache=True, inline="always")
def norm2(v, i):
    """|v_i|², summed over the components in order (the bits of NumPy's ``(v**2).sum(1)``
    for d ≤ 3)."""
    s2 = v[i, 0] * v[i, 0]
    for q in range(1, v.shape[1]):
        s2 += v[i, q] * v[i, q]
    return s2


@njit(cache=True, parallel=True)
def max_norms(v, n, a, m):
    """(max_i<n |v_i|, max_i<m |a_i|) in one parallel region (0 for an empty range): the
    time step's two scans, `Simulation.dt`."""
    nblk = (max(n, m) + SCAN_BLOCK - 1) // SCAN_BLOCK
    part = np.zeros((nblk, 2))
    for b in prange(nblk):
        mv = 0.0
        ma = 0.0
        for i in range(b * SCAN_BLOCK, min(max(n, m), (b + 1) * SCAN_BLOCK)):
            if i < n:
                mv = max(mv, norm2(v, i))
            if i < m:
                ma = max(ma, norm2(a, i))
        part[b, 0] = mv
        part[b, 1] = ma
    if nblk == 0:
        return 0.0, 0.0
    return np.sqrt(part[:, 0].max()), np.sqrt(part[:, 1].max())


@njit(cache=True, inline="always")
def _scan_block(b, n, v, rho, x, rho0, lower, upper, tol, walled, bad, dev_i, dev_v, esc):
    """The checks of `scan_fluid` for one block, particle by particle."""
    d = x.shape[1]
    for i in range(b * SCAN_BLOCK, min(n, (b + 1) * SCAN_BLOCK)):
        ok = np.isfinite(rho[i])
        for a in range(d):
            ok = ok and np.isfinite(v[i, a]) and np.isfinite(x[i, a])
        if not ok:
            if bad[b] < 0:
                bad[b] = i
            continue
        dv = abs(rho[i] / rho0 - 1.0)
        if dv > dev_v[b]:
            dev_v[b] = dv
            dev_i[b] = i
        for a in range(d):
            if walled[a] and esc[b, a] < 0:
                if x[i, a] < lower[a] - tol or x[i, a] > upper[a] + tol:
                    esc[b, a] = i


@njit(cache=True, parallel=True)
def scan_fluid(n, v, rho, x, rho0, lower, upper, tol, walled):
    """One pass over the first n (fluid) particles for the run checks. Returns

    * the first particle with a non-finite velocity, density or position (−1: none);
    * the first particle of largest |ρ/ρ0 − 1|, and that deviation;
    * the first axis (−1: none) along which a particle lies outside [lower − tol,
      upper + tol], among the axes with ``walled[a]`` (not periodic), and the first such
      particle along it.

    Each block first takes the fast way: the largest deviation, the extent of the block
    along each axis, and s − s summed over the particles' values s (0 unless one of them
    is NaN or ±inf, or their sum overflows). Only a block where that sum is not 0, or
    whose extent leaves the domain, is scanned again particle by particle
    (`_scan_block`); the answers are those of that scan for every block."""
    d = x.shape[1]
    nblk = (n + SCAN_BLOCK - 1) // SCAN_BLOCK
    bad = np.full(nblk, -1, np.int64)
    dev_i = np.full(nblk, -1, np.int64)
    dev_v = np.full(nblk, -1.0)
    esc = np.full((nblk, d), -1, np.int64)
    for b in prange(nblk):
        z = 0.0
        m = -1.0
        mi = -1
        lo0 = lo1 = lo2 = np.inf
        hi0 = hi1 = hi2 = -np.inf
        for i in range(b * SCAN_BLOCK, min(n, (b + 1) * SCAN_BLOCK)):
            r = rho[i]
            s = r + v[i, 0] + x[i, 0]
            lo0 = min(lo0, x[i, 0])
            hi0 = max(hi0, x[i, 0])
            if d > 1:
                s += v[i, 1] + x[i, 1]
                lo1 = min(lo1, x[i, 1])
                hi1 = max(hi1, x[i, 1])
            if d > 2:
                s += v[i, 2] + x[i, 2]
                lo2 = min(lo2, x[i, 2])
                hi2 = max(hi2, x[i, 2])
            z += s - s
            dv = abs(r / rho0 - 1.0)
            if dv > m:
                m = dv
                mi = i
        lo = (lo0, lo1, lo2)
        hi = (hi0, hi1, hi2)
        leaves = False
        for a in range(d):
            if walled[a] and (lo[a] < lower[a] - tol or hi[a] > upper[a] + tol):
                leaves = True
        if z != 0.0 or leaves:
            _scan_block(b, n, v, rho, x, rho0, lower, upper, tol, walled, bad, dev_i, dev_v, esc)
        else:
            dev_v[b] = m
            dev_i[b] = mi
    first_bad = -1
    best_i = -1
    best_v = -1.0
    for b in range(nblk):  # blocks in order: the first index wins ties, as in argmax
        if first_bad < 0 and bad[b] >= 0:
            first_bad = bad[b]
        if dev_v[b] > best_v:
            best_v = dev_v[b]
            best_i = dev_i[b]
    axis = -1
    first_out = -1
    for a in range(d):
        for b in range(nblk):
            if esc[b, a] >= 0:
                first_out = esc[b, a]
                break
        if first_out >= 0:
            axis = a
            break
    return first_bad, best_i, best_v, axis, first_out


@njit(cache=True, parallel=True)
def in_box(x, n, center, reach):
    """Indices i < n, in increasing order, with |x_ia − center_a| < reach on every axis:
    the candidates of a per-body test (what ``np.nonzero`` of that mask returns)."""
    d = x.shape[1]
    nblk = (n + SCAN_BLOCK - 1) // SCAN_BLOCK
    cnt = np.zeros(nblk + 1, np.int64)
    for b in prange(nblk):
        k = 0
        for i in range(b * SCAN_BLOCK, min(n, (b + 1) * SCAN_BLOCK)):
            inside = True
            for a in range(d):
                inside = inside and abs(x[i, a] - center[a]) < reach
            if inside:
                k += 1
        cnt[b + 1] = k
    for b in range(nblk):
        cnt[b + 1] += cnt[b]
    out = np.empty(cnt[nblk], np.int64)
    for b in prange(nblk):
        k = cnt[b]
        for i in range(b * SCAN_BLOCK, min(n, (b + 1) * SCAN_BLOCK)):
            inside = True
            for a in range(d):
                inside = inside and abs(x[i, a] - center[a]) < reach
            if inside:
                out[k] = i
                k += 1
    return out


@njit(cache=True, parallel=True)
def count_flagged(flag, mask):
    """Number of entries of ``flag`` with any bit of ``mask`` set."""
    n = flag.shape[0]
    nblk = (n + SCAN_BLOCK - 1) // SCAN_BLOCK
    part = np.zeros(nblk, np.int64)
    for b in prange(nblk):
        k = 0
        for i in range(b * SCAN_BLOCK, min(n, (b + 1) * SCAN_BLOCK)):
            if flag[i] & mask:
                k += 1
        part[b] = k
    return part.sum()


@njit(cache=True)
def _bin_points(x, n, lo, cell, gdims):
    """The points i < n by cell of the grid (lo, cell, gdims), increasing i within a cell
    (a counting sort; points outside the grid left out): (cell start, point order)."""
    d = x.shape[1]
    total = 1
    for a in range(d):
        total *= gdims[a]
    key = np.full(n, -1, np.int64)
    cstart = np.zeros(total + 1, np.int64)
    for i in range(n):
        lin = 0
        for a in range(d):
            c = math.floor((x[i, a] - lo[a]) / cell)
            if c < 0 or c >= gdims[a]:
                lin = -1
                break
            lin = lin * gdims[a] + int(c)
        key[i] = lin
        if lin >= 0:
            cstart[lin + 1] += 1
    for c in range(total):
        cstart[c + 1] += cstart[c]
    fill = cstart[:-1].copy()
    order = np.empty(cstart[total], np.int64)
    for i in range(n):
        if key[i] >= 0:
            order[fill[key[i]]] = i
            fill[key[i]] += 1
    return cstart, order


@njit(cache=True, parallel=True)
def in_boxes(x, n, centers, reaches):
    """`in_box` for many boxes at once: for box k (centre ``centers[k]``, half-width
    ``reaches[k]``) the indices i < n, in increasing order, with |x_ia − centers_ka| <
    reaches_k on every axis, as ``idx[start[k]:start[k + 1]]`` (what ``in_box(x, n,
    centers[k], reaches[k])`` returns). The points are binned once in a grid over the boxes
    (cells of the largest half-width), and each box tests only the points of the cells it
    covers: one light sweep over the points for all boxes instead of one test per point
    and box."""
    nb, d = centers.shape
    start = np.zeros(nb + 1, np.int64)
    if nb == 0 or n == 0:
        return start, np.empty(0, np.int64)
    cell = 1e-300
    for k in range(nb):
        cell = max(cell, reaches[k])
    lo = np.empty(d)
    hi = np.empty(d)
    for a in range(d):
        lo[a] = centers[0, a] - reaches[0]
        hi[a] = centers[0, a] + reaches[0]
        for k in range(1, nb):
            lo[a] = min(lo[a], centers[k, a] - reaches[k])
            hi[a] = max(hi[a], centers[k, a] + reaches[k])
    gdims = np.empty(d, np.int64)
    while True:  # boxes sparse in a large region: fewer, larger cells
        total = 1
        for a in range(d):
            gdims[a] = min(int((hi[a] - lo[a]) / cell) + 1, 1 << 20)
            total *= gdims[a]
        if total <= 4 * n + 64:
            break
        cell *= 2.0
    cstart, order = _bin_points(x, n, lo, cell, gdims)
    # each box: the cells it covers (one more on each side for round-off), then the exact test
    span = np.empty((nb, d, 2), np.int64)
    for k in range(nb):
        for a in range(d):
            span[k, a, 0] = max(int(math.floor((centers[k, a] - reaches[k] - lo[a]) / cell)) - 1, 0)
            span[k, a, 1] = min(int(math.floor((centers[k, a] + reaches[k] - lo[a]) / cell)) + 1,
                                gdims[a] - 1)  # fmt: skip
    cnt = np.zeros(nb, np.int64)
    for sweep in range(2):
        if sweep == 1:
            for k in range(nb):
                start[k + 1] = start[k] + cnt[k]
        idx = np.empty(start[nb] if sweep == 1 else 0, np.int64)
        for k in prange(nb):
            m = 0
            pos = start[k]
            ncell = 1
            for a in range(d):
                ncell *= span[k, a, 1] - span[k, a, 0] + 1
            for o in range(ncell):
                lin = 0
                rem = o
                for a in range(d - 1, -1, -1):  # the cell's index, last axis fastest
                    w = span[k, a, 1] - span[k, a, 0] + 1
                    rem_a = rem % w
                    rem //= w
                    lin += (span[k, a, 0] + rem_a) * _stride(gdims, a)
                for s in range(cstart[lin], cstart[lin + 1]):
                    i = order[s]
                    inside = True
                    for a in range(d):
                        inside = inside and abs(x[i, a] - centers[k, a]) < reaches[k]
                    if inside:
                        if sweep == 1:
                            idx[pos + m] = i
                        m += 1
            if sweep == 0:
                cnt[k] = m
            else:
                idx[pos : pos + m] = np.sort(idx[pos : pos + m])
    return start, idx


@njit(cache=True)
def _stride(gdims, a):
    """The step of the linear cell index along axis ``a`` (row-major, last axis fastest)."""
    st = 1
    for b in range(a + 1, gdims.shape[0]):
        st *= gdims[b]
    return st


@njit(cache=True, parallel=True)
def any_within(x, start, idx, centers, reaches):
    """For each box k of `in_boxes` (``idx[start[k]:start[k + 1]]``), whether one of its
    points lies within the distance ``reaches[k]`` of ``centers[k]`` (a ball, not the box;
    a relative 1e-9 added for round-off): a body none of whose candidates does has none
    within its bounding radius plus the reach of the clearance safeguard."""
    nb, d = centers.shape
    out = np.zeros(nb, np.bool_)
    for k in prange(nb):
        lim = reaches[k] * (1.0 + 1e-9)
        lim2 = lim * lim
        for s in range(start[k], start[k + 1]):
            i = idx[s]
            r2 = 0.0
            for a in range(d):
                t = x[i, a] - centers[k, a]
                r2 += t * t
            if r2 < lim2:
                out[k] = True
                break
    return out
