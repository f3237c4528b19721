"""Slabs along one axis: the cut positions weighted by particle count, the owner of a
particle, and the particles within a reach of another rank's slab (its halo).

A rank owns the particles whose coordinate along ``axis`` lies in ``[cuts[r], cuts[r+1])``;
the first and last slabs are open towards the domain's ends (surface particles a little
outside the box belong to them), or, on a periodic axis, the coordinate is wrapped first.
Pure NumPy, no MPI: every function is tested on one process.
"""

from __future__ import annotations

import numpy as np

HISTOGRAM_BINS = 4096  # resolution of the weighted cuts along the axis


def split_axis(lower: np.ndarray, upper: np.ndarray) -> int:
    """The axis the slabs cut: the domain's longest (the first of equal ones)."""
    return int(np.argmax(np.asarray(upper, float) - np.asarray(lower, float)))


def histogram(coord: np.ndarray, lo: float, hi: float, bins: int = HISTOGRAM_BINS) -> np.ndarray:
    """Particle counts in ``bins`` equal bins over [lo, hi] (points outside go to the end
    bins), int64: the per-rank part of the weighted cuts, summed over ranks."""
    k = np.floor((np.asarray(coord, float) - lo) / (hi - lo) * bins).astype(np.int64)
    return np.bincount(np.clip(k, 0, bins - 1), minlength=bins).astype(np.int64)


def weighted_cuts(counts: np.ndarray, lo: float, hi: float, ranks: int, min_width: float):
    """The ranks + 1 slab edges over [lo, hi] that put about equally many particles in each
    slab (the histogram ``counts``'s quantiles, on bin edges), every slab at least
    ``min_width`` wide; the outer edges are ±inf. ValueError where the axis is too short."""
    length = hi - lo
    if ranks * min_width > length * (1.0 + 1e-12):
        most = int(length // min_width)
        raise ValueError(
            f"{ranks} MPI ranks need slabs at least {min_width:.4g} m wide (the support radius "
            f"h and the neighbour skin) along the longest axis, {length:.4g} m long: at most "
            f"{max(most, 1)} ranks fit; run with fewer ranks (mpiexec -n) or a longer domain"
        )
    bins = counts.size
    edges = lo + length * np.arange(bins + 1) / bins
    cum = np.concatenate([[0], np.cumsum(counts)])
    total = max(int(cum[-1]), 1)
    cuts = np.empty(ranks + 1)
    cuts[0] = lo
    for r in range(1, ranks):
        k = int(np.searchsorted(cum, total * r / ranks))
        c = edges[min(k, bins)]
        # at least min_width after the previous cut, and room for the slabs still to come
        c = max(c, cuts[r - 1] + min_width)
        c = min(c, hi - (ranks - r) * min_width)
        cuts[r] = c
    cuts[ranks] = hi
    return cuts


def owner(coord: np.ndarray, cuts: np.ndarray, period: float) -> np.ndarray:
    """The rank that owns each coordinate (int64): wrapped into [cuts[0], cuts[0] + period)
    on a periodic axis (``period`` > 0), else the slab of the open-ended partition."""
    c = np.asarray(coord, float)
    if period > 0.0:
        c = cuts[0] + np.mod(c - cuts[0], period)
    ranks = cuts.size - 1
    return np.clip(np.searchsorted(cuts[1:-1], c, side="right"), 0, ranks - 1).astype(np.int64)


def near_slab(coord: np.ndarray, lo: float, hi: float, reach: float, period: float, first: bool,
              last: bool) -> np.ndarray:  # fmt: skip
    """Which coordinates lie within ``reach`` of the slab [lo, hi) (the periodic distance on
    a periodic axis; a first or last slab of a non-periodic axis is open towards its end)."""
    c = np.asarray(coord, float)
    if period > 0.0:
        mid = 0.5 * (lo + hi)
        d = np.abs(c - mid)
        d = np.minimum(np.mod(d, period), period - np.mod(d, period))
        return d <= 0.5 * (hi - lo) + reach
    above = c >= lo - reach if not first else np.ones(c.shape, bool)
    below = c < hi + reach if not last else np.ones(c.shape, bool)
    return above & below


def imbalance(counts) -> float:
    """Largest over mean of the particles per rank (1 = perfectly balanced)."""
    c = np.asarray(counts, float)
    return float(c.max() / max(c.mean(), 1e-300))
