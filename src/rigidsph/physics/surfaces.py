"""Fixed surfaces of 3-D cases: circular cylinders, spheres and closed triangle meshes
(docs/method.md, M2, M10, M23 and "Surfaces in 3-D").

Each surface is a :class:`~rigidsph.physics.walls.WallParticles`: ONE layer of boundary particles
on the surface with unit normals into the fluid, an area weight ``ds`` each (Σ ds = the surface's
area inside the box, exactly), a prescribed velocity (zero, or a cylinder's axial sliding
velocity), the static-ghost layers behind it (M23, the baseline) and a signed distance, positive
on the fluid side, that cuts the fluid lattice (physics.geometry.build_particles).

Ghost layer k (k = 1..layers) lies at depth (k − ½)dx behind the surface and fills the band
(k − 1)dx..k·dx, as the box walls' ghosts continue the lattice (½, 3/2, 5/2 dx behind a wall):
layers at depths k·dx, the 2-D curves' rule, leave a band 1.5 dx wide between the fluid and the
first layer, and with them the start-up pipe flow diverges within ten steps (docs/method.md).

* :func:`cylinder_surface` — a circular cylinder along x, y or z spanning the box along its axis:
  rings at the lattice's axial positions lower + (i + ½)dx, N_θ = max(round(2πR/dx), 8) equally
  spaced particles per ring, ds = (2πR/N_θ)·dx. Where the axis ends at box walls a ring sits on
  each wall plane with ds = 0 (it only completes the support there, as the box's corner
  particles do).
* :func:`sphere_surface` — a sphere: N = max(round(4πR²/dx²), 12) points of a Fibonacci
  (golden-spiral) lattice, each the area 4πR²/N, radial normals.
* :func:`mesh_surface` — a closed, consistently oriented triangle mesh (STL, OBJ, ... read by
  trimesh): every face split into n² equal triangles (about one per dx²), a particle at the
  centroid of each with its area (Σ ds = the mesh's area exactly) and the face's normal. The
  signed distance is exact (the nearest point on the faces, the sign from the angle-weighted
  pseudo-normal of the nearest feature, Bærentzen & Aanæs 2005) up to a cutoff (1.5 dx) from
  the surface and ±cutoff beyond it (the sign from the winding number); a Numba kernel over a
  uniform grid of the faces evaluates it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numba import njit, prange

from .shapes.base import _as_points, _check_dx, _ring_layers, _unit
from .walls import WallParticles, lattice_counts

__all__ = [
    "AXIS_NAMES",
    "MeshError",
    "cylinder_surface",
    "fibonacci_sphere",
    "load_mesh",
    "mesh_surface",
    "sphere_surface",
    "surface_area_volume",
    "surface_wall",
]

AXIS_NAMES = ("x", "y", "z")
_SIDE = {"inside": -1.0, "outside": 1.0}  # normal = sign · outward normal of the solid's surface


class MeshError(ValueError):
    """A mesh file that cannot be used (unreadable, not closed, not consistently oriented)."""


def _fluid_sign(fluid_side: str) -> float:
    if fluid_side not in _SIDE:
        raise ValueError(f"fluid_side must be 'inside' or 'outside', got {fluid_side!r}")
    return _SIDE[fluid_side]


def _constant_velocity(velocity, n: int) -> np.ndarray:
    v = np.asarray(velocity, dtype=np.float64)
    if v.shape != (3,):
        raise ValueError(f"surface velocity must have shape (3,), got {v.shape}")
    return np.broadcast_to(v, (n, 3)).copy()


def _axis_index(axis) -> int:
    if isinstance(axis, str) and axis in AXIS_NAMES:
        return AXIS_NAMES.index(axis)
    if isinstance(axis, int | np.integer) and 0 <= int(axis) < 3:
        return int(axis)
    raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")


# --------------------------------------------------------------------------------------------------
# cylinder
# --------------------------------------------------------------------------------------------------
def cylinder_surface(
    axis,
    center,
    radius: float,
    lower,
    upper,
    dx: float,
    fluid_side: str = "inside",
    walled_ends: bool = False,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> WallParticles:
    """A circular cylinder of ``radius`` along ``axis`` ("x", "y" or "z") through ``center``
    (its component along the axis is not used), spanning the box [lower, upper] along the axis;
    fluid ``"inside"`` (a pipe) or ``"outside"`` (a rod).

    Rings at the lattice's axial positions lower + (i + ½)dx, N_θ = max(round(2πR/dx), 8)
    particles at angles 2πj/N_θ, ds = (2πR/N_θ)·dx: Σ ds = 2πR·(box length) exactly. With
    ``walled_ends`` (box walls at both ends of the axis) a ring also sits on each end plane, ds = 0,
    normal = the normalised sum of the cylinder's and the wall's normals, and the ghost rings
    continue ``layers`` spacings behind the end walls. ``velocity``: constant, along the axis
    (a sliding rod or pipe).
    """
    dx = _check_dx(dx)
    a = _axis_index(axis)
    r = float(radius)
    if not (r > 0.0 and math.isfinite(r)):
        raise ValueError(f"cylinder radius must be positive and finite, got {radius!r}")
    sgn = _fluid_sign(fluid_side)
    lower = np.asarray(lower, dtype=np.float64).reshape(3)
    upper = np.asarray(upper, dtype=np.float64).reshape(3)
    c = np.asarray(center, dtype=np.float64).reshape(3).copy()
    c[a] = 0.0
    vel = np.asarray(velocity, dtype=np.float64).reshape(3)
    if np.any(np.delete(vel, a) != 0.0):
        raise ValueError(f"a cylinder's velocity must be along its axis {AXIS_NAMES[a]}, got {vel}")
    u, w = [k for k in range(3) if k != a]  # the cross-section's axes, (u, w, a) right-handed
    n_ax = int(lattice_counts(lower[a : a + 1], upper[a : a + 1], dx)[0])
    s_ax = lower[a] + (np.arange(n_ax) + 0.5) * dx
    n_th = max(int(round(2.0 * math.pi * r / dx)), 8)
    th = 2.0 * math.pi * np.arange(n_th) / n_th
    radial2 = np.stack([np.cos(th), np.sin(th)], axis=1)

    def rings(s: np.ndarray, rad: float, dirs: np.ndarray) -> np.ndarray:
        p = np.zeros((s.size * dirs.shape[0], 3))
        p[:, u] = c[u] + rad * np.tile(dirs[:, 0], s.size)
        p[:, w] = c[w] + rad * np.tile(dirs[:, 1], s.size)
        p[:, a] = np.repeat(s, dirs.shape[0])
        return p

    x = rings(s_ax, r, radial2)
    nrm = np.zeros_like(x)
    nrm[:, u] = sgn * np.tile(radial2[:, 0], n_ax)
    nrm[:, w] = sgn * np.tile(radial2[:, 1], n_ax)
    ds = np.full(x.shape[0], 2.0 * math.pi * r / n_th * dx)
    if walled_ends:
        ends = []
        for plane, inward in ((lower[a], 1.0), (upper[a], -1.0)):
            xe = rings(np.array([plane]), r, radial2)
            ne = np.zeros_like(xe)
            ne[:, u] = sgn * radial2[:, 0]
            ne[:, w] = sgn * radial2[:, 1]
            ne[:, a] = inward
            ends.append((xe, _unit(ne)))
        x = np.vstack([x] + [e[0] for e in ends])
        nrm = np.vstack([nrm] + [e[1] for e in ends])
        ds = np.concatenate([ds, np.zeros(2 * n_th)])

    def sd(p: np.ndarray) -> np.ndarray:
        rr = np.hypot(p[:, u] - c[u], p[:, w] - c[w])
        return sgn * (rr - r)

    def ghosts(gdx: float, layers: int):
        """Rings of radius R ± (k − ½)·gdx (k = 1..layers) on the solid side at the axial
        lattice positions (continued ``layers`` spacings behind walled ends), each of volume
        (ring spacing)·gdx²: layer k fills the band (k − 1)gdx..k·gdx behind the surface
        exactly (the 2-D disk rule of physics.shapes.base._ring_layers, extruded)."""
        ng = int(lattice_counts(lower[a : a + 1], upper[a : a + 1], gdx)[0])
        idx = np.arange(-layers, ng + layers) if walled_ends else np.arange(ng)
        s = lower[a] + (idx + 0.5) * gdx
        if sgn < 0:  # fluid inside: rings outside the pipe
            pts2, vol2 = [], []
            for k in range(1, layers + 1):
                rk = r + (k - 0.5) * gdx
                nk = max(int(round(2.0 * math.pi * rk / gdx)), 8)
                tk = 2.0 * math.pi * np.arange(nk) / nk
                pts2.append(rk * np.stack([np.cos(tk), np.sin(tk)], axis=1))
                vol2.append(np.full(nk, 2.0 * math.pi * rk * gdx / nk))
            q2, v2 = np.concatenate(pts2), np.concatenate(vol2)
        else:  # fluid outside: rings (and the core) inside the rod
            q2, v2 = _ring_layers(lambda k: r - (k - 0.5) * gdx, layers, gdx)
        p = np.zeros((s.size * q2.shape[0], 3))
        p[:, u] = c[u] + np.tile(q2[:, 0], s.size)
        p[:, w] = c[w] + np.tile(q2[:, 1], s.size)
        p[:, a] = np.repeat(s, q2.shape[0])
        vol = np.tile(v2 * gdx, s.size)
        return p, vol, _constant_velocity(vel, p.shape[0])

    return WallParticles(
        x=x,
        normal=nrm,
        ds=ds,
        velocity=_constant_velocity(vel, x.shape[0]),
        kind="cylinder",
        _ghost_fn=ghosts,
        _sd_fn=sd,
    )


# --------------------------------------------------------------------------------------------------
# sphere
# --------------------------------------------------------------------------------------------------
def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` unit vectors of the Fibonacci (golden-spiral) lattice: z_k = 1 − (2k + 1)/n,
    azimuth k·π(3 − √5). Each stands for the area 4π/n (equal-area bands in z)."""
    if n < 1:
        raise ValueError(f"a Fibonacci lattice needs at least one point, got {n}")
    k = np.arange(n)
    z = 1.0 - (2.0 * k + 1.0) / n
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def sphere_surface(center, radius: float, dx: float, fluid_side: str = "outside") -> WallParticles:
    """A fixed sphere, fluid ``"inside"`` (a spherical container) or ``"outside"`` (an obstacle).

    N = max(round(4πR²/dx²), 12) Fibonacci points (:func:`fibonacci_sphere`), ds = 4πR²/N each
    (Σ ds = 4πR² exactly), normals radial into the fluid.
    """
    dx = _check_dx(dx)
    c = np.asarray(center, dtype=np.float64).reshape(3)
    r = float(radius)
    if not (r > 0.0 and math.isfinite(r)):
        raise ValueError(f"sphere radius must be positive and finite, got {radius!r}")
    sgn = _fluid_sign(fluid_side)
    n = max(int(round(4.0 * math.pi * r * r / (dx * dx))), 12)
    e = fibonacci_sphere(n)
    x = c + r * e

    def sd(p: np.ndarray) -> np.ndarray:
        return sgn * (np.linalg.norm(p - c, axis=1) - r)

    def ghosts(gdx: float, layers: int):
        """Spheres of radius R ± (k − ½)·gdx on the solid side, each a Fibonacci lattice of
        max(round(4πR_k²/gdx²), 1) points of volume (4πR_k²/N_k)·gdx; inside a sphere, a core of
        radius below gdx/2 is one particle at the centre with the core's volume."""
        pts, vol = [], []
        for k in range(1, layers + 1):
            rk = r - sgn * (k - 0.5) * gdx
            outer = rk + 0.5 * gdx
            if outer <= 0.0:
                break
            if rk >= 0.5 * gdx:
                nk = max(int(round(4.0 * math.pi * rk * rk / (gdx * gdx))), 1)
                pts.append(c + rk * fibonacci_sphere(nk))
                vol.append(np.full(nk, 4.0 * math.pi * rk * rk * gdx / nk))
            else:
                pts.append(c[None, :].copy())
                vol.append(np.array([4.0 / 3.0 * math.pi * outer**3]))
                break
        p, v = np.concatenate(pts), np.concatenate(vol)
        return p, v, np.zeros_like(p)

    return WallParticles(
        x=x,
        normal=sgn * e,
        ds=np.full(n, 4.0 * math.pi * r * r / n),
        velocity=np.zeros_like(x),
        kind="sphere",
        _ghost_fn=ghosts,
        _sd_fn=sd,
    )


# --------------------------------------------------------------------------------------------------
# triangle meshes
# --------------------------------------------------------------------------------------------------
def load_mesh(path, scale: float = 1.0, offset: Sequence[float] = (0.0, 0.0, 0.0)):
    """The closed triangle mesh of ``path`` (any format trimesh reads: STL, OBJ, PLY, OFF, ...),
    vertices scaled by ``scale`` about the file's origin, then shifted by ``offset``; faces
    oriented outward. MeshError where the file cannot be read, holds no triangles, or the mesh is
    not watertight (every edge shared by exactly two faces) or not consistently oriented."""
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise MeshError(f"no such file: {p}")
    try:
        mesh = trimesh.load_mesh(str(p), process=True)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise MeshError(f"cannot read {p.name} as a triangle mesh: {exc}") from None
    if isinstance(mesh, trimesh.Scene):
        mesh = mesh.to_geometry() if hasattr(mesh, "to_geometry") else mesh.dump(concatenate=True)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{p.name} holds no triangles")
    mesh.remove_unreferenced_vertices()
    if not mesh.is_watertight:
        raise MeshError(
            f"{p.name} is not a closed surface: {_open_edges(mesh)} edges do not belong to exactly "
            "two faces (a surface mesh must be watertight)"
        )
    if not mesh.is_winding_consistent:
        raise MeshError(f"{p.name}: its faces are not consistently oriented")
    mesh.apply_scale(float(scale))
    mesh.apply_translation(np.asarray(offset, dtype=np.float64).reshape(3))
    if mesh.volume < 0.0:
        mesh.invert()
    return mesh


def _open_edges(mesh) -> int:
    e = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return int(np.count_nonzero(counts != 2))


def _pseudo_normals(v: np.ndarray, f: np.ndarray):
    """Per face: its unit normal (F, 3), the normals of its edges v_k → v_{k+1} (F, 3, 3; the
    normalised sum of the two faces' normals) and of its vertices (F, 3, 3; angle-weighted)."""
    t = v[f]  # (F, 3, 3)
    fn = _unit(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]))
    # edges: the two faces sharing each undirected edge
    e = np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2)  # face edge k = f[k], f[k+1]
    key = np.sort(e, axis=1)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    esum = np.zeros((inv.max() + 1, 3))
    np.add.at(esum, inv, np.repeat(fn, 3, axis=0))
    en = _unit(esum[inv]).reshape(-1, 3, 3)
    # vertices: angle-weighted
    ang = np.empty((f.shape[0], 3))
    for k in range(3):
        a1 = _unit(t[:, (k + 1) % 3] - t[:, k])
        a2 = _unit(t[:, (k + 2) % 3] - t[:, k])
        ang[:, k] = np.arccos(np.clip(np.einsum("ij,ij->i", a1, a2), -1.0, 1.0))
    vsum = np.zeros_like(v)
    for k in range(3):
        np.add.at(vsum, f[:, k], ang[:, k, None] * fn)
    vn = _unit(vsum)[f]
    return fn, en, vn


@njit(cache=True)
def _grid_build(tri, lo, inv_cell, dims, cutoff):
    """CSR lists of the faces whose bounding box, widened by ``cutoff``, meets each cell."""
    nf = tri.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    count = np.zeros(ncell + 1, dtype=np.int64)
    rng = np.empty((nf, 6), dtype=np.int64)
    for t in range(nf):
        for k in range(3):
            mn = min(tri[t, 0, k], tri[t, 1, k], tri[t, 2, k]) - cutoff
            mx = max(tri[t, 0, k], tri[t, 1, k], tri[t, 2, k]) + cutoff
            i0 = int(math.floor((mn - lo[k]) * inv_cell))
            i1 = int(math.floor((mx - lo[k]) * inv_cell))
            rng[t, 2 * k] = max(i0, 0)
            rng[t, 2 * k + 1] = min(i1, dims[k] - 1)
        for i in range(rng[t, 0], rng[t, 1] + 1):
            for j in range(rng[t, 2], rng[t, 3] + 1):
                for m in range(rng[t, 4], rng[t, 5] + 1):
                    count[(i * dims[1] + j) * dims[2] + m + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    fill = count[:-1].copy()
    lst = np.empty(count[ncell], dtype=np.int64)
    for t in range(nf):
        for i in range(rng[t, 0], rng[t, 1] + 1):
            for j in range(rng[t, 2], rng[t, 3] + 1):
                for m in range(rng[t, 4], rng[t, 5] + 1):
                    c = (i * dims[1] + j) * dims[2] + m
                    lst[fill[c]] = t
                    fill[c] += 1
    return count, lst


@njit(cache=True, inline="always")
def _dot(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True)
def _closest_on_triangle(px, py, pz, tri, t):
    """Squared distance from p to face ``t`` of ``tri`` and the feature of the nearest point
    (Ericson, Real-Time Collision Detection 5.1.5): 0 the face, 1–3 the edges ab, bc, ca, 4–6
    the vertices a, b, c."""
    ax, ay, az = tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2]
    bx, by, bz = tri[t, 1, 0], tri[t, 1, 1], tri[t, 1, 2]
    cx, cy, cz = tri[t, 2, 0], tri[t, 2, 1], tri[t, 2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = _dot(abx, aby, abz, apx, apy, apz)
    d2 = _dot(acx, acy, acz, apx, apy, apz)
    if d1 <= 0.0 and d2 <= 0.0:
        return _dot(apx, apy, apz, apx, apy, apz), 4
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = _dot(abx, aby, abz, bpx, bpy, bpz)
    d4 = _dot(acx, acy, acz, bpx, bpy, bpz)
    if d3 >= 0.0 and d4 <= d3:
        return _dot(bpx, bpy, bpz, bpx, bpy, bpz), 5
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        s = d1 / (d1 - d3)
        qx, qy, qz = apx - s * abx, apy - s * aby, apz - s * abz
        return _dot(qx, qy, qz, qx, qy, qz), 1
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = _dot(abx, aby, abz, cpx, cpy, cpz)
    d6 = _dot(acx, acy, acz, cpx, cpy, cpz)
    if d6 >= 0.0 and d5 <= d6:
        return _dot(cpx, cpy, cpz, cpx, cpy, cpz), 6
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        s = d2 / (d2 - d6)
        qx, qy, qz = apx - s * acx, apy - s * acy, apz - s * acz
        return _dot(qx, qy, qz, qx, qy, qz), 3
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        s = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx, qy, qz = bpx - s * (cx - bx), bpy - s * (cy - by), bpz - s * (cz - bz)
        return _dot(qx, qy, qz, qx, qy, qz), 2
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    qx, qy, qz = apx - v * abx - w * acx, apy - v * aby - w * acy, apz - v * abz - w * acz
    return _dot(qx, qy, qz, qx, qy, qz), 0


@njit(cache=True)
def _winding(px, py, pz, tri):
    """Generalised winding number of the closed mesh about p (1 inside, 0 outside; Van
    Oosterom & Strackee's solid angle of each face)."""
    total = 0.0
    for t in range(tri.shape[0]):
        ax, ay, az = tri[t, 0, 0] - px, tri[t, 0, 1] - py, tri[t, 0, 2] - pz
        bx, by, bz = tri[t, 1, 0] - px, tri[t, 1, 1] - py, tri[t, 1, 2] - pz
        cx, cy, cz = tri[t, 2, 0] - px, tri[t, 2, 1] - py, tri[t, 2, 2] - pz
        la = math.sqrt(_dot(ax, ay, az, ax, ay, az))
        lb = math.sqrt(_dot(bx, by, bz, bx, by, bz))
        lc = math.sqrt(_dot(cx, cy, cz, cx, cy, cz))
        det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
        den = la * lb * lc + _dot(ax, ay, az, bx, by, bz) * lc
        den += _dot(ax, ay, az, cx, cy, cz) * lb + _dot(bx, by, bz, cx, cy, cz) * la
        total += 2.0 * math.atan2(det, den)
    return total / (4.0 * math.pi)


@njit(cache=True, parallel=True)
def _mesh_distance(pts, tri, pn, lo, inv_cell, dims, start, lst, cutoff, out):
    """Signed distance to the mesh, positive OUTSIDE the solid it bounds: exact within
    ``cutoff``, ±cutoff beyond (sign from the winding number inside the grid's box).
    ``pn[t, f]``: the pseudo-normal of feature f of face t (as _closest_on_triangle numbers
    them)."""
    c2 = cutoff * cutoff
    for i in prange(pts.shape[0]):
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        ci = int(math.floor((px - lo[0]) * inv_cell))
        cj = int(math.floor((py - lo[1]) * inv_cell))
        ck = int(math.floor((pz - lo[2]) * inv_cell))
        if ci < 0 or cj < 0 or ck < 0 or ci >= dims[0] or cj >= dims[1] or ck >= dims[2]:
            out[i] = cutoff  # outside the faces' box widened by the cutoff: outside the solid
            continue
        cid = (ci * dims[1] + cj) * dims[2] + ck
        best = np.inf
        bt = -1
        bf = 0
        for j in range(start[cid], start[cid + 1]):
            t = lst[j]
            d2, feat = _closest_on_triangle(px, py, pz, tri, t)
            if d2 < best:
                best, bt, bf = d2, t, feat
        if bt >= 0 and best <= c2:
            # the side of p: (p − q)·n with q the nearest point, n its feature's pseudo-normal
            dist = math.sqrt(best)
            sx, sy, sz = _nearest(px, py, pz, tri, bt, bf)
            side = _dot(px - sx, py - sy, pz - sz, pn[bt, bf, 0], pn[bt, bf, 1], pn[bt, bf, 2])
            out[i] = dist if side >= 0.0 else -dist
        else:
            out[i] = -cutoff if _winding(px, py, pz, tri) > 0.5 else cutoff


@njit(cache=True)
def _nearest(px, py, pz, tri, t, feat):
    """The nearest point of face ``t`` to p, given its feature (see _closest_on_triangle)."""
    if feat >= 4:
        k = feat - 4
        return tri[t, k, 0], tri[t, k, 1], tri[t, k, 2]
    if feat >= 1:
        k = feat - 1
        k1 = (k + 1) % 3
        ax, ay, az = tri[t, k, 0], tri[t, k, 1], tri[t, k, 2]
        ex, ey, ez = tri[t, k1, 0] - ax, tri[t, k1, 1] - ay, tri[t, k1, 2] - az
        s = _dot(px - ax, py - ay, pz - az, ex, ey, ez) / _dot(ex, ey, ez, ex, ey, ez)
        s = min(max(s, 0.0), 1.0)
        return ax + s * ex, ay + s * ey, az + s * ez
    # the face: p minus its normal component
    ax, ay, az = tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2]
    ux, uy, uz = tri[t, 1, 0] - ax, tri[t, 1, 1] - ay, tri[t, 1, 2] - az
    vx, vy, vz = tri[t, 2, 0] - ax, tri[t, 2, 1] - ay, tri[t, 2, 2] - az
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    h = _dot(px - ax, py - ay, pz - az, nx, ny, nz) / _dot(nx, ny, nz, nx, ny, nz)
    return px - h * nx, py - h * ny, pz - h * nz


class _MeshDistance:
    """The signed distance to a closed mesh (positive outside it), exact within ``cutoff``."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, cutoff: float):
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        self.tri = np.ascontiguousarray(v[f])
        fn, en, vn = _pseudo_normals(v, f)
        self.pn = np.ascontiguousarray(np.concatenate([fn[:, None, :], en, vn], axis=1))
        self.cutoff = float(cutoff)
        lo = v.min(axis=0) - self.cutoff
        hi = v.max(axis=0) + self.cutoff
        ext = hi - lo
        # cells a third of the cutoff wide (a point tests the faces within about 1.6 cutoffs),
        # at most ~2e6 of them
        cell = max(self.cutoff / 3.0, float(np.prod(ext) / 2e6) ** (1.0 / 3.0))
        self.dims = np.maximum(np.ceil(ext / cell).astype(np.int64), 1)
        self.lo = lo
        self.inv_cell = 1.0 / cell
        self.start, self.lst = _grid_build(self.tri, lo, self.inv_cell, self.dims, self.cutoff)

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        p = np.ascontiguousarray(pts, dtype=np.float64)
        out = np.empty(p.shape[0])
        _mesh_distance(
            p, self.tri, self.pn, self.lo, self.inv_cell, self.dims, self.start, self.lst,
            self.cutoff, out,
        )  # fmt: skip
        return out


def _face_samples(v: np.ndarray, f: np.ndarray, dx: float):
    """Each face split into n² equal triangles, n = max(round(√area/dx), ⌈longest edge/(2dx)⌉, 1)
    (about one per dx², none longer than 2 dx): their centroids, areas and the face's unit
    normal. Σ areas = the mesh's area."""
    t = v[f]
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    normal = cr / (2.0 * area[:, None])
    longest = np.max(np.linalg.norm(t - np.roll(t, 1, axis=1), axis=2), axis=1)
    n = np.maximum(np.rint(np.sqrt(area) / dx), np.ceil(longest / (2.0 * dx) - 1e-9))
    n = np.maximum(n, 1).astype(np.int64)
    xs, ns, ds = [], [], []
    for m in np.unique(n):
        sel = np.flatnonzero(n == m)
        i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
        up = (i + j) <= m - 1
        down = (i + j) <= m - 2
        bu = np.concatenate([i[up] + 1 / 3, i[down] + 2 / 3]) / m
        bv = np.concatenate([j[up] + 1 / 3, j[down] + 2 / 3]) / m
        a, e1, e2 = t[sel, 0], t[sel, 1] - t[sel, 0], t[sel, 2] - t[sel, 0]
        x = a[:, None, :] + bu[None, :, None] * e1[:, None, :] + bv[None, :, None] * e2[:, None, :]
        xs.append(x.reshape(-1, 3))
        ns.append(np.repeat(normal[sel], bu.size, axis=0))
        ds.append(np.repeat(area[sel] / (m * m), bu.size))
    return np.concatenate(xs), np.concatenate(ns), np.concatenate(ds)


def mesh_surface(
    mesh, dx: float, fluid_side: str = "outside", cutoff: float | None = None
) -> WallParticles:
    """The surface of a closed triangle mesh (a trimesh.Trimesh, e.g. from :func:`load_mesh`, or
    a (vertices, faces) pair with the faces oriented outward), fluid ``"inside"`` or
    ``"outside"``.

    Every face is split into n² equal triangles (:func:`_face_samples`, about one per dx²); a
    particle sits at the centroid of each with its area (Σ ds = the mesh's area exactly) and the
    face's normal. Signed distance exact within ``cutoff`` and ±cutoff beyond it; the default
    1.5 dx covers what build_particles needs exactly (the clearance dx/2, the cells cut by a
    surface within √3/2 dx, the jitter's reach); beyond it a lower bound serves.
    """
    dx = _check_dx(dx)
    sgn = _fluid_sign(fluid_side)
    if isinstance(mesh, tuple):
        v0, f0 = mesh
    else:
        v0, f0 = mesh.vertices, mesh.faces
    v0 = np.asarray(v0, dtype=np.float64)
    f0 = np.asarray(f0, dtype=np.int64)
    dist = _MeshDistance(v0, f0, 1.5 * dx if cutoff is None else cutoff)
    x, nout, area = _face_samples(v0, f0, dx)

    def sd(p: np.ndarray) -> np.ndarray:
        return sgn * dist(_as_points(p, 3))

    def ghosts(gdx: float, layers: int):
        """The particles moved (k − ½)·gdx (k = 1..layers) along their faces' normals into the
        solid, volume = area × gdx; one whose distance to the mesh is not that to within gdx/2 (near
        an edge where the solid is convex, where the offsets of two faces overlap, or past the
        medial axis of a thin part) is left out."""
        pts, vol = [], []
        deep = _MeshDistance(v0, f0, (layers + 1) * gdx)  # exact to the deepest layer
        for k in range(1, layers + 1):
            depth = (k - 0.5) * gdx
            q = x - sgn * depth * nout
            dq = sgn * deep(q)
            keep = (dq < 0.0) & (np.abs(dq + depth) <= 0.5 * gdx)
            pts.append(q[keep])
            vol.append(area[keep] * gdx)
        p = np.concatenate(pts)
        return p, np.concatenate(vol), np.zeros_like(p)

    return WallParticles(
        x=x,
        normal=sgn * nout,
        ds=area,
        velocity=np.zeros_like(x),
        kind="mesh",
        _ghost_fn=ghosts,
        _sd_fn=sd,
    )


# --------------------------------------------------------------------------------------------------
# from a resolved case
# --------------------------------------------------------------------------------------------------
def _spec_mesh(spec: dict):
    return load_mesh(spec["file"], spec.get("scale", 1.0), spec.get("offset", (0.0, 0.0, 0.0)))


def surface_wall(spec: dict, lower, upper, walls: Sequence[str], dx: float) -> WallParticles:
    """The WallParticles of one resolved ``[[surfaces]]`` entry in the box [lower, upper] whose
    box walls are ``walls`` (side names)."""
    side = spec["fluid_side"]
    if spec["type"] == "cylinder":
        a = _axis_index(spec["axis"])
        ends = ("left", "right", "bottom", "top", "back", "front")[2 * a : 2 * a + 2]
        return cylinder_surface(
            spec["axis"], spec["center"], spec["radius"], lower, upper, dx, side,
            walled_ends=all(e in walls for e in ends),
            velocity=spec.get("velocity", (0.0, 0.0, 0.0)),
        )  # fmt: skip
    if spec["type"] == "sphere":
        return sphere_surface(spec["center"], spec["radius"], dx, side)
    if spec["type"] == "mesh":
        return mesh_surface(_spec_mesh(spec), dx, side)
    raise ValueError(f"unknown surface type {spec['type']!r}")


def surface_area_volume(spec: dict, lower, upper) -> tuple[float, float]:
    """The area of a resolved ``[[surfaces]]`` entry and the volume it encloses (a cylinder's
    over the box length along its axis), for the estimates of rigidsph.io.checks."""
    if spec["type"] == "cylinder":
        a = _axis_index(spec["axis"])
        length = float(upper[a]) - float(lower[a])
        r = float(spec["radius"])
        return 2.0 * math.pi * r * length, math.pi * r * r * length
    if spec["type"] == "sphere":
        r = float(spec["radius"])
        return 4.0 * math.pi * r * r, 4.0 / 3.0 * math.pi * r**3
    mesh = _spec_mesh(spec)
    return float(mesh.area), float(mesh.volume)
