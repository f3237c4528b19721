"""Rigid-body shapes in their body frame (METHOD.md §1, §6, §7).

A :class:`Shape` is described in its body frame: area centroid at the origin, angle 0. It provides the
exact mass properties needed by the rigid-body equations of §7 (``mass = ρ_s·area``,
``inertia = ρ_s·polar_moment``), the single layer of boundary particles of §1/§6.1 (:meth:`Shape.surface`)
and the static-ghost layers of §6.2 (:meth:`Shape.ghosts`).

Shapes are 2-D (``dim == 2``); all point arrays are float64 of shape ``(n, dim)`` so that a 3-D shape can
share the same layout later. This is setup code (run once), written in vectorised NumPy.

Conventions
-----------
* Surface normals point out of the solid, into the fluid (§1).
* Surface particles lie ON the boundary; ``ds`` is the boundary length each one represents.
* Ghost layer ``k`` (k = 1..layers) lies at depth ``k·dx`` behind the surface, is sampled at spacing ≈ dx
  along the layer, and each ghost carries the area of its slab of the band
  ``(k − ½)dx < depth < (k + ½)dx``: ``volume = (spacing along the layer)·dx``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

__all__ = [
    "Shape",
    "Disk",
    "Ellipse",
    "Polygon",
    "make_shape",
    "rotation_matrix",
    "rotate",
    "to_world",
    "to_body",
]

_FloatArray = np.ndarray

# Dense sampling of offset curves: h = dx / _DENSE_PER_DX. Resampled ghosts lie exactly on the offset
# curve (they are re-evaluated from the curve parameter); only their arc position carries the O(h²)
# chord error of the polyline arc-length estimate.
_DENSE_PER_DX = 32
# A dense offset point is "valid" (has not crossed the medial axis) when its true distance to the
# surface equals the offset depth to within this fraction of dx.
_VALID_TOL = 1e-7
# Points per chunk when forming (points × segments) distance tables.
_CHUNK = 1 << 21


# --------------------------------------------------------------------------------------------------
# frames
# --------------------------------------------------------------------------------------------------
def rotation_matrix(angle) -> _FloatArray:
    """Rotation matrix of a body-frame angle (radians, CCW) in 2-D; a (d, d) matrix is passed through."""
    a = np.asarray(angle, dtype=np.float64)
    if a.ndim == 2:
        return a
    if a.ndim != 0:
        raise ValueError("angle must be a scalar (2-D) or a (d, d) rotation matrix")
    c, s = math.cos(float(a)), math.sin(float(a))
    return np.array([[c, -s], [s, c]])


def rotate(vectors, angle) -> _FloatArray:
    """Rotate vectors (n, d) (e.g. normals) by ``angle`` (body → world)."""
    v = np.asarray(vectors, dtype=np.float64)
    return v @ rotation_matrix(angle).T


def to_world(pts, center, angle) -> _FloatArray:
    """Body-frame points (n, d) → world frame: ``x = center + R(angle) p``."""
    return rotate(pts, angle) + np.asarray(center, dtype=np.float64)


def to_body(pts, center, angle) -> _FloatArray:
    """World points (n, d) → body frame: ``p = R(angle)ᵀ (x − center)``."""
    rel = np.asarray(pts, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    return rel @ rotation_matrix(angle)


# --------------------------------------------------------------------------------------------------
# small geometric kernels (shared with walls.py)
# --------------------------------------------------------------------------------------------------
def _as_points(pts, dim: int = 2) -> _FloatArray:
    p = np.asarray(pts, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == dim:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"points must have shape (n, {dim}), got {p.shape}")
    return p


def _unit(v: _FloatArray) -> _FloatArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cross2(a: _FloatArray, b: _FloatArray) -> _FloatArray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _left_normal(t: _FloatArray) -> _FloatArray:
    return np.stack([-t[..., 1], t[..., 0]], axis=-1)


def _closest_on_segments(
    pts: _FloatArray, a: _FloatArray, b: _FloatArray
) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
    """Distance from each point to the nearest segment a[k]→b[k]; also its index k and clipped u∈[0,1]."""
    n, m = pts.shape[0], a.shape[0]
    ab = b - a
    l2 = np.einsum("ij,ij->i", ab, ab)
    l2 = np.where(l2 > 0.0, l2, 1.0)
    dist = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    upar = np.empty(n)
    step = max(1, _CHUNK // max(m, 1))
    for s in range(0, n, step):
        p = pts[s : s + step]
        rel = p[:, None, :] - a[None, :, :]
        u = np.clip(np.einsum("ijk,jk->ij", rel, ab) / l2, 0.0, 1.0)
        diff = rel - u[..., None] * ab[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        k = np.argmin(d2, axis=1)
        rows = np.arange(p.shape[0])
        dist[s : s + step] = np.sqrt(d2[rows, k])
        idx[s : s + step] = k
        upar[s : s + step] = u[rows, k]
    return dist, idx, upar


def _points_in_polygon(pts: _FloatArray, verts: _FloatArray) -> _FloatArray:
    """Even–odd crossing test (vectorised, chunked)."""
    x0, y0 = verts[:, 0], verts[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    dy = np.where(y1 != y0, y1 - y0, 1.0)
    out = np.empty(pts.shape[0], dtype=bool)
    step = max(1, _CHUNK // verts.shape[0])
    for s in range(0, pts.shape[0], step):
        x = pts[s : s + step, 0:1]
        y = pts[s : s + step, 1:2]
        cond = (y0 > y) != (y1 > y)
        xint = x0 + (y - y0) * (x1 - x0) / dy
        out[s : s + step] = (np.count_nonzero(cond & (x < xint), axis=1) % 2) == 1
    return out


def _polyline_length(q: _FloatArray) -> _FloatArray:
    """Cumulative arc length (starting at 0) of the polyline q (n, d)."""
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _resample_layer(
    evaluate: Callable[[_FloatArray], _FloatArray],
    tau: _FloatArray,
    period: float | None,
    valid: _FloatArray,
    dx: float,
) -> tuple[_FloatArray, _FloatArray]:
    """Resample the valid parts of a densely sampled curve at spacing ≈ dx (METHOD §6.2 ghost layers).

    ``evaluate(tau)`` gives exact curve points; ``tau`` is the increasing dense parameter (for a closed
    curve it spans ``[0, period)``; for an open one it includes the end). Each maximal run of valid dense
    points of length L gets ``n = max(round(L/dx), 1)`` samples at the mid-points of n equal arcs (a fully
    valid closed curve gets n uniformly spaced samples). Returns (points, arc spacing of each sample).
    """
    q = evaluate(tau)
    if period is not None:
        if valid.all():
            tt = np.append(tau, tau[0] + period)
            cum = _polyline_length(np.vstack([q, q[:1]]))
            length = cum[-1]
            if length <= 1e-12 * dx:  # collapsed to a point (e.g. a square at its half-width)
                return np.empty((0, q.shape[1])), np.empty(0)
            n = max(int(round(length / dx)), 1)
            ts = np.interp(np.arange(n) * (length / n), cum, tt)
            return evaluate(np.mod(ts, period)), np.full(n, length / n)
        k = int(np.argmin(valid))  # first invalid point: runs then never wrap
        tau = np.concatenate([tau[k:], tau[:k] + period])
        q = np.concatenate([q[k:], q[:k]])
        valid = np.concatenate([valid[k:], valid[:k]])
    flag = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(flag == 1), np.flatnonzero(flag == -1)
    pts_out, sp_out = [], []
    for i0, i1 in zip(starts, ends, strict=True):
        if i1 - i0 < 2:
            continue
        cum = _polyline_length(q[i0:i1])
        length = cum[-1]
        if length <= 1e-12 * dx:
            continue
        n = max(int(round(length / dx)), 1)
        ts = np.interp((np.arange(n) + 0.5) * (length / n), cum, tau[i0:i1])
        if period is not None:
            ts = np.mod(ts, period)
        pts_out.append(evaluate(ts))
        sp_out.append(np.full(n, length / n))
    if not pts_out:
        return np.empty((0, q.shape[1])), np.empty(0)
    return np.concatenate(pts_out), np.concatenate(sp_out)


def _polyline_offset_curve(
    verts: _FloatArray, closed: bool, side: int, depth: float, h: float
) -> tuple[Callable[[_FloatArray], _FloatArray], _FloatArray, float | None]:
    """The offset of a polyline at distance ``depth`` on one side, as an exactly evaluable curve.

    ``side = +1`` offsets to the left of the direction of travel, ``−1`` to the right. Each edge is
    shifted along its offset normal; at a vertex turning towards the offset side the shifted edges meet
    at the mitre point (distance ``depth`` from both edges); at a vertex turning away an arc of radius
    ``depth`` about the vertex joins them. Parts that have crossed the medial axis are NOT removed here
    (the caller keeps only points at true distance ``depth``).

    Returns ``(evaluate, dense_tau, period)`` with dense samples ≤ h apart; ``period`` is None for an
    open polyline. The parameter runs over pieces: piece p covers ``[p, p+1)``.
    """
    m = verts.shape[0]
    ne = m if closed else m - 1
    a = verts[:ne]
    b = verts[(np.arange(ne) + 1) % m]
    t = _unit(b - a)
    nu = side * _left_normal(t)
    seg_start = a + depth * nu
    seg_end = b + depth * nu
    joints = range(m) if closed else range(1, m - 1)
    arc_after: dict[int, tuple[_FloatArray, float, float]] = {}
    for j in joints:
        ei, eo = (j - 1) % ne, j % ne
        turn = math.atan2(float(_cross2(t[ei], t[eo])), float(np.dot(t[ei], t[eo])))
        if side * turn >= -1e-12:  # towards the offset side (or straight): mitre
            mitre = verts[j] + depth * (nu[ei] + nu[eo]) / (1.0 + float(np.dot(nu[ei], nu[eo])))
            seg_end[ei] = mitre
            seg_start[eo] = mitre
        else:  # away from the offset side: arc about the vertex
            arc_after[ei] = (verts[j], math.atan2(nu[ei, 1], nu[ei, 0]), turn)
    kind, p0, p1, cen, phi0, dphi = [], [], [], [], [], []
    for e in range(ne):
        kind.append(0)
        p0.append(seg_start[e])
        p1.append(seg_end[e])
        cen.append(np.zeros(2))
        phi0.append(0.0)
        dphi.append(0.0)
        if e in arc_after:
            c, f0, df = arc_after[e]
            kind.append(1)
            p0.append(np.zeros(2))
            p1.append(np.zeros(2))
            cen.append(c)
            phi0.append(f0)
            dphi.append(df)
    kind_a = np.asarray(kind)
    p0_a, p1_a, cen_a = np.asarray(p0), np.asarray(p1), np.asarray(cen)
    phi0_a, dphi_a = np.asarray(phi0), np.asarray(dphi)
    npieces = kind_a.size

    def evaluate(tau: _FloatArray) -> _FloatArray:
        tau = np.asarray(tau, dtype=np.float64)
        p = np.clip(np.floor(tau).astype(np.int64), 0, npieces - 1)
        u = (tau - p)[:, None]
        seg = p0_a[p] + u * (p1_a[p] - p0_a[p])
        ang = phi0_a[p] + u[:, 0] * dphi_a[p]
        arc = cen_a[p] + depth * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return np.where((kind_a[p] == 1)[:, None], arc, seg)

    lengths = np.where(kind_a == 1, depth * np.abs(dphi_a), np.linalg.norm(p1_a - p0_a, axis=1))
    counts = np.maximum(np.ceil(lengths / h).astype(np.int64), 1)
    piece = np.repeat(np.arange(npieces), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    tau = piece + (np.arange(piece.size) - first) / np.repeat(counts, counts)
    if not closed:
        tau = np.append(tau, float(npieces))
    return evaluate, tau, (float(npieces) if closed else None)


def _ring_layers(
    radius_of_layer: Callable[[int], float], layers: int, dx: float, center=(0.0, 0.0)
) -> tuple[_FloatArray, _FloatArray]:
    """Concentric full-circle ghost layers (disk interior, §6.2).

    Layer k has radius r_k and n_k = max(round(2π r_k/dx), 3) equally spaced points of volume
    2π r_k dx / n_k (the exact area of the annulus r_k ± dx/2). When r_k < dx/2 the remaining core disk
    of radius r_k + dx/2 is represented by one particle at the centre.
    """
    pts, vol = [], []
    c = np.asarray(center, dtype=np.float64)
    for k in range(1, layers + 1):
        r = radius_of_layer(k)
        outer = r + 0.5 * dx
        if outer <= 0.0:
            break
        if r >= 0.5 * dx:
            n = max(int(round(2.0 * math.pi * r / dx)), 3)
            th = 2.0 * math.pi * np.arange(n) / n
            pts.append(c + r * np.stack([np.cos(th), np.sin(th)], axis=1))
            vol.append(np.full(n, 2.0 * math.pi * r * dx / n))
        else:
            pts.append(c[None, :].copy())
            vol.append(np.array([math.pi * outer * outer]))
            break
    if not pts:
        return np.empty((0, 2)), np.empty(0)
    return np.concatenate(pts), np.concatenate(vol)


def _check_dx(dx: float) -> float:
    dx = float(dx)
    if not (dx > 0.0 and math.isfinite(dx)):
        raise ValueError(f"dx must be positive and finite, got {dx}")
    return dx


def _check_layers(layers: int) -> int:
    if int(layers) != layers or layers < 1:
        raise ValueError(f"layers must be a positive integer, got {layers}")
    return int(layers)


# --------------------------------------------------------------------------------------------------
# shapes
# --------------------------------------------------------------------------------------------------
class Shape(ABC):
    """A rigid 2-D shape in its body frame (area centroid at the origin, angle 0).

    Attributes: ``dim``, ``area``, ``polar_moment`` (∫ r² dA about the centroid), ``perimeter``,
    ``bounding_radius`` (max distance of the boundary from the centroid), ``min_width`` and ``offset``
    (where the body-frame origin lies in the coordinates the shape was specified in; zero except for a
    polygon whose vertices were not centred).
    """

    dim: int = 2
    kind: str = "shape"
    area: float
    polar_moment: float
    perimeter: float
    bounding_radius: float
    min_width: float
    offset: _FloatArray

    @abstractmethod
    def surface(self, dx: float) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """One layer of boundary particles (METHOD §1, §6.1): (points, outward unit normals, ds)."""

    @abstractmethod
    def ghosts(self, dx: float, layers: int = 3) -> tuple[_FloatArray, _FloatArray]:
        """Static-ghost particles inside the solid (METHOD §6.2): (points, volumes)."""

    @abstractmethod
    def signed_distance(self, pts) -> _FloatArray:
        """Signed distance to the boundary (body frame): negative inside, positive outside."""

    @abstractmethod
    def boundary_polygon(self, n: int) -> _FloatArray:
        """n points on the boundary, in order (CCW), for overlap checks."""

    def contains(self, pts) -> _FloatArray:
        """Boolean mask of points strictly inside the solid (body frame)."""
        return self.signed_distance(pts) < 0.0

    def mass(self, density: float) -> float:
        """ρ_s · area (METHOD §7)."""
        return density * self.area

    def inertia(self, density: float) -> float:
        """ρ_s · polar moment about the centroid (METHOD §7)."""
        return density * self.polar_moment

    def __repr__(self) -> str:
        return f"{type(self).__name__}(area={self.area:.6g}, perimeter={self.perimeter:.6g})"


class Disk(Shape):
    """Disk of radius R: area πR², polar moment πR⁴/2."""

    kind = "disk"

    def __init__(self, radius: float):
        r = float(radius)
        if not (r > 0.0 and math.isfinite(r)):
            raise ValueError(f"disk radius must be positive and finite, got {radius!r}")
        self.radius = r
        self.area = math.pi * r * r
        self.polar_moment = 0.5 * math.pi * r**4
        self.perimeter = 2.0 * math.pi * r
        self.bounding_radius = r
        self.min_width = 2.0 * r
        self.offset = np.zeros(2)

    def surface(self, dx):
        """n = max(ceil(2πR/dx), 8) points at equal angles from θ = 0; ds = 2πR/n, n = radial."""
        dx = _check_dx(dx)
        n = max(math.ceil(self.perimeter / dx - 1e-9), 8)
        th = 2.0 * math.pi * np.arange(n) / n
        nrm = np.stack([np.cos(th), np.sin(th)], axis=1)
        return self.radius * nrm, nrm, np.full(n, self.perimeter / n)

    def ghosts(self, dx, layers=3):
        """Concentric circles of radius R − k·dx (k = 1..layers), spacing ≈ dx (see _ring_layers)."""
        dx, layers = _check_dx(dx), _check_layers(layers)
        return _ring_layers(lambda k: self.radius - k * dx, layers, dx)

    def signed_distance(self, pts):
        p = _as_points(pts)
        return np.hypot(p[:, 0], p[:, 1]) - self.radius

    def boundary_polygon(self, n):
        th = 2.0 * math.pi * np.arange(int(n)) / int(n)
        return self.radius * np.stack([np.cos(th), np.sin(th)], axis=1)


class _EllipseArcLength:
    """Arc length s(t) of (a cos t, b sin t), spectrally accurate (Fourier series of the speed).

    The speed |c'(t)| = sqrt(a² sin²t + b² cos²t) is analytic; its Fourier coefficients decay like
    ((a−b)/(a+b))^(k/2), so N = 2·ceil(80 / ln((a+b)/(a−b))) samples give round-off accuracy and
    the trapezoid rule gives the perimeter to round-off.
    """

    def __init__(self, a: float, b: float):
        self.a, self.b = a, b
        ratio = abs(a - b) / (a + b)
        n = 64 if ratio < 1e-300 else 2 * math.ceil(80.0 / math.log(1.0 / ratio))
        n = int(min(max(n, 64), 1 << 20))
        t = 2.0 * math.pi * np.arange(n) / n
        c = np.fft.rfft(self.speed(t)) / n
        self.mean = float(c[0].real)
        self.perimeter = 2.0 * math.pi * self.mean
        ck = c[1 : n // 2]
        keep = np.abs(ck) > 1e-18 * self.mean
        last = int(np.flatnonzero(keep)[-1]) + 1 if keep.any() else 0
        self.ck = ck[:last]
        self.k = np.arange(1, last + 1, dtype=np.float64)

    def speed(self, t):
        return np.hypot(self.a * np.sin(t), self.b * np.cos(t))

    def s(self, t):
        t = np.asarray(t, dtype=np.float64)
        if self.ck.size == 0:
            return self.mean * t
        e = (np.exp(1j * np.outer(t, self.k)) - 1.0) / (1j * self.k)
        return self.mean * t + 2.0 * (e @ self.ck).real

    def t_of_s(self, s):
        """Inverse of s(t) by Newton's method from a dense-table initial guess."""
        s = np.asarray(s, dtype=np.float64)
        tg = np.linspace(0.0, 2.0 * math.pi, 2049)
        t = np.interp(s, self.s(tg), tg)
        for _ in range(50):
            r = self.s(t) - s
            t = t - r / self.speed(t)
            if np.max(np.abs(r), initial=0.0) < 1e-15 * self.perimeter:
                break
        return t


class Ellipse(Shape):
    """Ellipse with semi-axes (a, b) along the body x and y axes: area πab, polar moment πab(a²+b²)/4."""

    kind = "ellipse"

    def __init__(self, a: float, b: float):
        a, b = float(a), float(b)
        if not (a > 0.0 and b > 0.0 and math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"ellipse semi-axes must be positive and finite, got {(a, b)!r}")
        self.a, self.b = a, b
        self.area = math.pi * a * b
        self.polar_moment = 0.25 * math.pi * a * b * (a * a + b * b)
        self._arc = _EllipseArcLength(a, b)
        self.perimeter = self._arc.perimeter
        self.bounding_radius = max(a, b)
        self.min_width = 2.0 * min(a, b)
        self.offset = np.zeros(2)

    def _point(self, t):
        return np.stack([self.a * np.cos(t), self.b * np.sin(t)], axis=1)

    def _normal(self, t):
        return _unit(np.stack([self.b * np.cos(t), self.a * np.sin(t)], axis=1))

    def _uniform_t(self, n: int):
        return self._arc.t_of_s(np.arange(n) * (self.perimeter / n))

    def surface(self, dx):
        """n = max(ceil(P/dx), 8) points uniform in arc length (spectral arc length); ds = P/n."""
        dx = _check_dx(dx)
        n = max(math.ceil(self.perimeter / dx - 1e-9), 8)
        t = self._uniform_t(n)
        return self._point(t), self._normal(t), np.full(n, self.perimeter / n)

    def ghosts(self, dx, layers=3):
        """Inward offset curves at depth k·dx resampled at ≈ dx; parts past the medial axis dropped."""
        dx, layers = _check_dx(dx), _check_layers(layers)
        m = max(math.ceil(2.0 * math.pi * max(self.a, self.b) * _DENSE_PER_DX / dx), 256)
        tau = 2.0 * math.pi * np.arange(m) / m
        pts, vol = [], []
        for k in range(1, layers + 1):
            depth = k * dx

            def curve(t, depth=depth):
                return self._point(t) - depth * self._normal(t)

            q = curve(tau)
            valid = np.abs(self.signed_distance(q) + depth) <= _VALID_TOL * dx
            if not valid.any():
                break
            p, sp = _resample_layer(curve, tau, 2.0 * math.pi, valid, dx)
            pts.append(p)
            vol.append(sp * dx)
        if not pts:
            return np.empty((0, 2)), np.empty(0)
        return np.concatenate(pts), np.concatenate(vol)

    def signed_distance(self, pts):
        """Exact distance to the ellipse (Eberly's robust bisection, vectorised); negative inside."""
        p = _as_points(pts)
        x, y = np.abs(p[:, 0]), np.abs(p[:, 1])
        e0, e1 = self.a, self.b
        if e0 < e1:
            x, y, e0, e1 = y, x, e1, e0
        inside = (x / e0) ** 2 + (y / e1) ** 2 < 1.0
        dist = np.empty(p.shape[0])
        gen = (x > 0.0) & (y > 0.0)
        on_minor = (x == 0.0) & (y > 0.0)
        on_major = y == 0.0
        dist[on_minor] = np.abs(y[on_minor] - e1)
        if on_major.any():
            y0 = x[on_major]
            numer, denom = e0 * y0, e0 * e0 - e1 * e1
            interior = numer < denom
            xde = np.where(interior, numer / (denom if denom > 0 else 1.0), 0.0)
            d_in = np.hypot(e0 * xde - y0, e1 * np.sqrt(np.clip(1.0 - xde * xde, 0.0, None)))
            dist[on_major] = np.where(interior, d_in, np.abs(y0 - e0))
        if gen.any():
            y0, y1 = x[gen], y[gen]
            z0, z1 = y0 / e0, y1 / e1
            g = z0 * z0 + z1 * z1 - 1.0
            r0 = (e0 / e1) ** 2
            n0 = r0 * z0
            s0 = z1 - 1.0
            s1 = np.where(g < 0.0, 0.0, np.hypot(n0, z1) - 1.0)
            for _ in range(120):
                s = 0.5 * (s0 + s1)
                gg = (n0 / (s + r0)) ** 2 + (z1 / (s + 1.0)) ** 2 - 1.0
                s0 = np.where(gg > 0.0, s, s0)
                s1 = np.where(gg < 0.0, s, s1)
                s0 = np.where(gg == 0.0, s, s0)
                s1 = np.where(gg == 0.0, s, s1)
            s = 0.5 * (s0 + s1)
            x0 = r0 * y0 / (s + r0)
            x1 = y1 / (s + 1.0)
            dist[gen] = np.hypot(x0 - y0, x1 - y1)
        both0 = (x == 0.0) & (y == 0.0)
        dist[both0] = e1
        return np.where(inside, -dist, dist)

    def contains(self, pts):
        p = _as_points(pts)
        return (p[:, 0] / self.a) ** 2 + (p[:, 1] / self.b) ** 2 < 1.0

    def boundary_polygon(self, n):
        t = self._uniform_t(int(n))
        return self._point(t)


class Polygon(Shape):
    """Simple polygon. Vertices are normalised to CCW and re-centred on the exact area centroid.

    ``offset`` is the area centroid of the vertices as given, so the polygon specified by ``vertices``
    occupies ``offset + self.vertices``; a caller placing the given vertices at ``(center, angle)``
    puts the body centroid at ``center + R(angle)·offset``. A repeated closing vertex is accepted and
    dropped. Raises ValueError for fewer than 3 vertices, zero-length edges, zero area, spikes or
    self-intersections.
    """

    kind = "polygon"

    def __init__(self, vertices):
        v = np.asarray(vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"polygon vertices must have shape (n, 2), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("polygon vertices must be finite")
        if v.shape[0] > 3 and np.array_equal(v[0], v[-1]):
            v = v[:-1]
        if v.shape[0] < 3:
            raise ValueError(f"a polygon needs at least 3 distinct vertices, got {v.shape[0]}")
        scale = float(np.max(np.ptp(v, axis=0)))
        if scale <= 0.0:
            raise ValueError("degenerate polygon: all vertices coincide")
        w = np.roll(v, -1, axis=0)
        if np.any(np.linalg.norm(w - v, axis=1) <= 1e-12 * scale):
            raise ValueError("degenerate polygon: repeated consecutive vertices (zero-length edge)")
        _check_simple(v, scale)
        signed_area = 0.5 * float(np.sum(_cross2(v, w)))
        if abs(signed_area) <= 1e-12 * scale * scale:
            raise ValueError("degenerate polygon: zero area (collinear vertices)")
        if signed_area < 0.0:
            v = v[::-1].copy()
        w = np.roll(v, -1, axis=0)
        cr = _cross2(v, w)
        area = 0.5 * float(np.sum(cr))
        centroid = np.array(
            [np.sum((v[:, 0] + w[:, 0]) * cr), np.sum((v[:, 1] + w[:, 1]) * cr)]
        ) / (6.0 * area)
        self.offset = centroid
        v = v - centroid
        w = np.roll(v, -1, axis=0)
        cr = _cross2(v, w)
        self.vertices = v
        self.area = 0.5 * float(np.sum(cr))
        self.polar_moment = float(
            np.sum(
                cr
                * (
                    v[:, 0] ** 2
                    + v[:, 0] * w[:, 0]
                    + w[:, 0] ** 2
                    + v[:, 1] ** 2
                    + v[:, 1] * w[:, 1]
                    + w[:, 1] ** 2
                )
            )
            / 12.0
        )
        edge = w - v
        self.edge_length = np.linalg.norm(edge, axis=1)
        self.tangent = edge / self.edge_length[:, None]
        self.edge_normal = -_left_normal(self.tangent)  # right of travel = outward for CCW
        self.perimeter = float(np.sum(self.edge_length))
        self.bounding_radius = float(np.max(np.linalg.norm(v, axis=1)))
        hull = _convex_hull(v)
        hn = -_left_normal(_unit(np.roll(hull, -1, axis=0) - hull))
        proj = hull @ hn.T  # (nh, nedges)
        self.min_width = float(np.min(proj.max(axis=0) - proj.min(axis=0)))

    def surface(self, dx, corner: str = "bisector"):
        """Particles at every vertex and uniformly along each edge.

        Edge e of length L_e is cut into m_e = max(ceil(L_e/dx), 1) equal intervals (spacing ≤ dx);
        interior edge particles carry the edge normal and ds = L_e/m_e. Corner particles:

        * ``corner="bisector"`` (default, as specified): normal = normalised bisector of the two edge
          normals, ds = half of each adjacent spacing. Σ ds is the exact perimeter, but the vector
          area Σ ds·n of a corner is not that of the two half-intervals it stands for, so Σ ds·n = 0
          and Σ ds·(x·n) = 2A hold only up to O(dx) per corner (Σ ds·n = 0 still holds by symmetry
          for regular polygons and rectangles).
        * ``corner="vector-area"``: the corner carries the exact vector area of its two half-intervals,
          S = (sp₋ n₋ + sp₊ n₊)/2: normal = S/|S|, ds = |S|. Then Σ ds·n = 0 and Σ ds·(x·n) = 2A
          exactly (no spurious net force or torque from a uniform pressure, §7), at the price of
          Σ ds < perimeter.
        """
        dx = _check_dx(dx)
        m = np.maximum(np.ceil(self.edge_length / dx - 1e-9).astype(np.int64), 1)
        sp = self.edge_length / m
        e = np.repeat(np.arange(m.size), m)
        j = np.arange(e.size) - np.repeat(np.cumsum(m) - m, m)
        pts = self.vertices[e] + (j * sp[e])[:, None] * self.tangent[e]
        nrm = self.edge_normal[e].copy()
        ds = sp[e].copy()
        corner_idx = np.cumsum(m) - m
        n_prev = np.roll(self.edge_normal, 1, axis=0)
        sp_prev = np.roll(sp, 1)
        if corner == "bisector":
            nrm[corner_idx] = _unit(n_prev + self.edge_normal)
            ds[corner_idx] = 0.5 * (sp_prev + sp)
        elif corner == "vector-area":
            s = 0.5 * (sp_prev[:, None] * n_prev + sp[:, None] * self.edge_normal)
            mag = np.linalg.norm(s, axis=1)
            nrm[corner_idx] = s / mag[:, None]
            ds[corner_idx] = mag
        else:
            raise ValueError(f"corner must be 'bisector' or 'vector-area', got {corner!r}")
        pts[corner_idx] = self.vertices  # exact corners
        return pts, nrm, ds

    def ghosts(self, dx, layers=3):
        """Inward offset polygons at depth k·dx (mitred at convex corners, arcs about reflex ones),
        resampled at ≈ dx; parts past the medial axis (true depth ≠ k·dx) are dropped."""
        dx, layers = _check_dx(dx), _check_layers(layers)
        pts, vol = [], []
        for k in range(1, layers + 1):
            depth = k * dx
            curve, tau, period = _polyline_offset_curve(
                self.vertices, True, +1, depth, dx / _DENSE_PER_DX
            )
            valid = np.abs(self.signed_distance(curve(tau)) + depth) <= _VALID_TOL * dx
            if not valid.any():
                break
            p, sp = _resample_layer(curve, tau, period, valid, dx)
            pts.append(p)
            vol.append(sp * dx)
        if not pts:
            return np.empty((0, 2)), np.empty(0)
        return np.concatenate(pts), np.concatenate(vol)

    def signed_distance(self, pts):
        """Exact: distance to the nearest edge, negative inside (even–odd test)."""
        p = _as_points(pts)
        dist, _, _ = _closest_on_segments(p, self.vertices, np.roll(self.vertices, -1, axis=0))
        return np.where(_points_in_polygon(p, self.vertices), -dist, dist)

    def contains(self, pts):
        return self.signed_distance(pts) < 0.0

    def boundary_polygon(self, n):
        """At least n points (max(n, n_vertices)) in CCW order: all vertices, plus points along the
        edges, allotted by length (largest remainder)."""
        n = max(int(n), self.vertices.shape[0])
        share = n * self.edge_length / self.perimeter
        m = np.maximum(np.floor(share).astype(np.int64), 1)
        extra = n - int(m.sum())
        if extra > 0:
            m[np.argsort(-(share - m))[:extra]] += 1
        while m.sum() > n:  # only when many short edges were rounded up to 1
            i = int(np.argmax(np.where(m > 1, m - share, -np.inf)))
            m[i] -= 1
        e = np.repeat(np.arange(m.size), m)
        j = np.arange(e.size) - np.repeat(np.cumsum(m) - m, m)
        frac = j / m[e]
        return self.vertices[e] + (frac * self.edge_length[e])[:, None] * self.tangent[e]


def _convex_hull(v: _FloatArray) -> _FloatArray:
    """Andrew's monotone chain; CCW hull vertices."""
    pts = v[np.lexsort((v[:, 1], v[:, 0]))]

    def half(points):
        out: list[np.ndarray] = []
        for p in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], p - out[-2]) <= 0.0:
                out.pop()
            out.append(p)
        return out

    lower = half(pts)
    upper = half(pts[::-1])
    return np.asarray(lower[:-1] + upper[:-1])


def _check_simple(v: _FloatArray, scale: float) -> None:
    """Raise ValueError if the closed polygon v self-intersects or folds back on itself."""
    n = v.shape[0]
    w = np.roll(v, -1, axis=0)
    t_in = v - np.roll(v, 1, axis=0)
    t_out = w - v
    crs = _cross2(t_in, t_out)
    dots = np.einsum("ij,ij->i", t_in, t_out)
    norms = np.linalg.norm(t_in, axis=1) * np.linalg.norm(t_out, axis=1)
    if np.any((np.abs(crs) <= 1e-12 * norms) & (dots < 0.0)):
        raise ValueError("invalid polygon: an edge folds back onto the previous one (spike)")
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    if i.size == 0:
        return
    p1, p2, q1, q2 = v[i], w[i], v[j], w[j]
    eps = 1e-12 * scale * scale

    def orient(a, b, c):
        return _cross2(b - a, c - a)

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    proper = (((d1 > eps) & (d2 < -eps)) | ((d1 < -eps) & (d2 > eps))) & (
        ((d3 > eps) & (d4 < -eps)) | ((d3 < -eps) & (d4 > eps))
    )
    tol = 1e-12 * scale

    def on_seg(p, a, b, d):
        lo, hi = np.minimum(a, b) - tol, np.maximum(a, b) + tol
        return (np.abs(d) <= eps) & np.all((p >= lo) & (p <= hi), axis=1)

    touch = on_seg(p1, q1, q2, d1) | on_seg(p2, q1, q2, d2) | on_seg(q1, p1, p2, d3)
    touch |= on_seg(q2, p1, p2, d4)
    bad = proper | touch
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"invalid polygon: self-intersecting (edge {int(i[k])} meets edge {int(j[k])})"
        )


def make_shape(spec: dict) -> Shape:
    """Build a shape from a case-file dict.

    ``{"shape": "disk", "radius": R}``, ``{"shape": "ellipse", "semi_axes": [a, b]}`` or
    ``{"shape": "polygon", "vertices": [[x, y], ...]}``. Raises ValueError on a bad spec.
    """
    if not isinstance(spec, dict):
        raise ValueError(f"shape spec must be a dict, got {type(spec).__name__}")
    kind = spec.get("shape")
    allowed = {"disk": {"radius"}, "ellipse": {"semi_axes"}, "polygon": {"vertices"}}
    if kind not in allowed:
        raise ValueError(f"unknown shape {kind!r}; expected one of {sorted(allowed)}")
    missing = allowed[kind] - spec.keys()
    if missing:
        raise ValueError(f"{kind} spec is missing {sorted(missing)}")
    try:
        if kind == "disk":
            return Disk(float(spec["radius"]))
        if kind == "ellipse":
            ax = np.asarray(spec["semi_axes"], dtype=np.float64)
            if ax.shape != (2,):
                raise ValueError(f"ellipse semi_axes must be [a, b], got {spec['semi_axes']!r}")
            return Ellipse(ax[0], ax[1])
        return Polygon(spec["vertices"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"bad {kind} spec {spec!r}: {err}") from err
