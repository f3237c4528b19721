"""Fixed 3-D surfaces (physics/surfaces.py): cylinders, spheres and triangle meshes — their
particles, area weights, normals, signed distances and ghosts; the [[surfaces]] keys and
rules; a small end-to-end pipe run against the exact Hagen–Poiseuille start-up solution."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rigidsph.physics.surfaces import (
    MeshError,
    cylinder_surface,
    fibonacci_sphere,
    load_mesh,
    mesh_surface,
    sphere_surface,
)

DATA = Path(__file__).parent / "data"
LO = np.array([0.0, 0.0, 0.0])
HI = np.array([4e-4, 1e-3, 1e-3])
DX = 5e-5


# ------------------------------------------------------------------------------ cylinder
@pytest.mark.parametrize("side", ["inside", "outside"])
def test_cylinder_area_normals_distance(side):
    R = 4e-4
    c = [123.0, 5e-4, 5e-4]  # the axial component is not used
    w = cylinder_surface("x", c, R, LO, HI, DX, side)
    # rings at the axial lattice positions, N_θ = round(2πR/dx) each
    n_th = round(2 * math.pi * R / DX)
    assert w.n == 8 * n_th
    assert np.allclose(np.unique(w.x[:, 0]), (np.arange(8) + 0.5) * DX)
    assert w.ds.sum() == pytest.approx(2 * math.pi * R * (HI[0] - LO[0]), rel=1e-13)
    rel = w.x[:, 1:] - 5e-4
    assert np.allclose(np.hypot(rel[:, 0], rel[:, 1]), R, rtol=1e-13)
    assert np.allclose(np.linalg.norm(w.normal, axis=1), 1.0)
    assert np.all(w.normal[:, 0] == 0.0)
    # normals into the fluid: a step along them enters the fluid (sd > 0)
    sgn = -1.0 if side == "inside" else 1.0
    assert np.allclose(w.normal[:, 1:], sgn * rel / R)
    assert np.all(w.distance_to_walls(w.x + 0.1 * DX * w.normal) > 0.0)
    assert np.all(w.distance_to_walls(w.x - 0.1 * DX * w.normal) < 0.0)
    assert np.allclose(w.distance_to_walls(w.x), 0.0, atol=1e-18)
    axis_pt = np.array([[2e-4, 5e-4, 5e-4]])
    assert w.distance_to_walls(axis_pt)[0] == pytest.approx(-sgn * R)


def test_cylinder_ghosts_fill_the_band_behind_the_surface():
    """Layer k at depth (k − ½)dx: the 3 layers fill the band 0..3 dx behind the surface with
    exactly its volume."""
    R = 4e-4
    length = HI[0] - LO[0]
    for side, (r0, r1) in (("inside", (R, R + 3 * DX)), ("outside", (R - 3 * DX, R))):
        w = cylinder_surface("x", [0, 5e-4, 5e-4], R, LO, HI, DX, side)
        p, vol, v = w.ghosts(DX, 3)
        assert vol.sum() == pytest.approx(math.pi * (r1**2 - r0**2) * length, rel=1e-12)
        d = w.distance_to_walls(p)
        assert np.allclose(np.unique(np.round(-d / DX, 9)), [0.5, 1.5, 2.5])
        assert p.shape[0] == vol.size == v.shape[0]
        assert np.all(v == 0.0)


def test_cylinder_walled_ends_and_velocity():
    w = cylinder_surface(
        "z", [5e-4, 5e-4, 0.0], 3e-4, [0, 0, 0], [1e-3, 1e-3, 1e-3], DX, "outside",
        walled_ends=True, velocity=[0.0, 0.0, 1e-5],
    )  # fmt: skip
    n_th = round(2 * math.pi * 3e-4 / DX)
    assert w.n == (20 + 2) * n_th
    on_plane = (w.x[:, 2] == 0.0) | (w.x[:, 2] == 1e-3)
    assert np.count_nonzero(on_plane) == 2 * n_th
    assert np.all(w.ds[on_plane] == 0.0)
    assert w.ds.sum() == pytest.approx(2 * math.pi * 3e-4 * 1e-3)
    assert np.allclose(np.linalg.norm(w.normal, axis=1), 1.0)
    assert np.all(w.velocity == [0.0, 0.0, 1e-5])
    p, vol, v = w.ghosts(DX, 3)
    assert p[:, 2].min() == pytest.approx(-2.5 * DX)
    assert p[:, 2].max() == pytest.approx(1e-3 + 2.5 * DX)
    with pytest.raises(ValueError, match="along its axis z"):
        cylinder_surface("z", [5e-4, 5e-4, 0], 3e-4, LO, [1e-3] * 3, DX, velocity=[1e-5, 0, 0])


# ------------------------------------------------------------------------------ sphere
def test_fibonacci_points_unit_and_balanced():
    e = fibonacci_sphere(1000)
    assert np.allclose(np.linalg.norm(e, axis=1), 1.0)
    assert np.linalg.norm(e.mean(axis=0)) < 2e-3


@pytest.mark.parametrize("side", ["inside", "outside"])
def test_sphere_area_normals_distance_ghosts(side):
    R, dx = 1e-3, 1e-4
    c = np.array([1e-3, 2e-3, 3e-3])
    s = sphere_surface(c, R, dx, side)
    n = round(4 * math.pi * R * R / dx**2)
    assert s.n == n
    assert s.ds.sum() == pytest.approx(4 * math.pi * R * R, rel=1e-13)
    rel = s.x - c
    assert np.allclose(np.linalg.norm(rel, axis=1), R)
    sgn = -1.0 if side == "inside" else 1.0
    assert np.allclose(s.normal, sgn * rel / R)
    # nearest-neighbour spacing close to dx (a near-uniform set)
    d = np.linalg.norm(s.x[:, None] - s.x[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = d.min(axis=1)
    assert 0.8 * dx < np.median(nn) < 1.2 * dx and nn.min() > 0.5 * dx
    assert np.all(s.distance_to_walls(s.x + 0.1 * dx * s.normal) > 0.0)
    assert s.distance_to_walls(c[None])[0] == pytest.approx(-sgn * R)
    p, vol, _ = s.ghosts(dx, 3)
    assert np.all(s.distance_to_walls(p) < 0.0)
    radii = [R - sgn * (k - 0.5) * dx for k in (1, 2, 3)]
    assert vol.sum() == pytest.approx(sum(4 * math.pi * r * r * dx for r in radii), rel=1e-12)


# ------------------------------------------------------------------------------ meshes
def test_mesh_loads_and_refuses_open_meshes(tmp_path):
    m = load_mesh(DATA / "icosphere.obj", scale=2.0, offset=[1.0, 0.0, 0.0])
    assert m.is_watertight and m.volume > 0
    assert np.allclose(m.vertices.mean(axis=0), [1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(MeshError, match="is not a closed surface"):
        load_mesh(DATA / "open_box.stl")
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "none.stl")
    bad = tmp_path / "bad.stl"
    bad.write_text("solid nothing\nendsolid nothing\n")
    with pytest.raises(MeshError):
        load_mesh(bad)


def test_meshed_sphere_against_the_analytic_sphere():
    """The icosphere (320 faces, vertices on the unit sphere, scaled to R = 1 mm) against the
    sphere: its area 0.981 and volume 0.966 of the sphere's (an inscribed polyhedron, exact
    values from trimesh); Σ ds = its area; particles within the sagitta of a face (≤ 1.9 % of R)
    inside the sphere; normals within 5.5° of radial (half a face's angular size); signed
    distance exact against brute force, within the sagitta of the sphere's."""
    from trimesh.triangles import closest_point

    R, dx = 1e-3, 1e-4
    mesh = load_mesh(DATA / "icosphere.obj", scale=R)
    assert mesh.area == pytest.approx(4 * math.pi * R * R * 0.98118, rel=1e-4)
    assert mesh.volume == pytest.approx(4 / 3 * math.pi * R**3 * 0.96616, rel=1e-4)
    for side in ("outside", "inside"):
        s = mesh_surface(mesh, dx, side)
        sgn = -1.0 if side == "inside" else 1.0
        assert s.ds.sum() == pytest.approx(mesh.area, rel=1e-13)
        assert 0.9 < s.n * dx * dx / mesh.area < 1.15  # about one particle per dx²
        r = np.linalg.norm(s.x, axis=1)
        assert np.all(r <= R * (1 + 1e-12)) and np.all(r > 0.98 * R)
        assert np.allclose(np.linalg.norm(s.normal, axis=1), 1.0)
        cosang = np.einsum("ij,ij->i", sgn * s.normal, s.x / r[:, None])
        assert np.degrees(np.arccos(cosang.clip(-1, 1))).max() < 5.5
        assert np.all(s.distance_to_walls(s.x + 0.1 * dx * s.normal) > 0.0)
        assert np.all(s.distance_to_walls(s.x - 0.1 * dx * s.normal) < 0.0)
    s = mesh_surface(mesh, dx, "outside")
    rng = np.random.default_rng(1)
    q = rng.normal(size=(400, 3))
    q *= (R * rng.uniform(0.75, 1.25, 400) / np.linalg.norm(q, axis=1))[:, None]
    d = s.distance_to_walls(q)
    brute = np.min(
        [np.linalg.norm(closest_point(np.repeat(t[None], len(q), 0), q) - q, axis=1) for t in mesh.triangles],
        axis=0,
    )  # fmt: skip
    near = brute < 3 * dx
    assert np.allclose(np.abs(d[near]), brute[near], rtol=0, atol=1e-15)
    assert np.allclose(np.abs(d[~near]), 3 * dx)
    inside = np.linalg.norm(q, axis=1) < 0.98 * R  # inside every face's plane
    assert np.all(d[inside] < 0) and np.all(d[np.linalg.norm(q, axis=1) > R] > 0)
    assert np.abs(d - (np.linalg.norm(q, axis=1) - R))[near].max() < 0.019 * R
    p, vol, _ = s.ghosts(dx, 3)
    dp = s.distance_to_walls(p)
    assert np.all(dp < 0.0)
    assert vol.sum() == pytest.approx(3 * mesh.area * dx, rel=0.02)


def test_cube_mesh_distance_and_ghosts():
    mesh = load_mesh(DATA / "cube.stl", scale=1e-3, offset=[5e-4, 5e-4, 5e-4])
    dx = 1e-4
    s = mesh_surface(mesh, dx, "outside")
    assert s.ds.sum() == pytest.approx(6e-6, rel=1e-13)
    # face normals: axis-aligned, pointing out of the cube
    assert np.allclose(np.abs(s.normal).max(axis=1), 1.0)
    pts = np.array([[5e-4, 5e-4, 5e-4], [1.1e-3, 5e-4, 5e-4], [1.05e-3, 1.05e-3, 1.05e-3],
                    [9.5e-4, 9.5e-4, 9.5e-4], [1e-3, 1e-3, 1e-3]])  # fmt: skip
    d = s.distance_to_walls(pts)
    assert d == pytest.approx([-3e-4, 1e-4, math.sqrt(3) * 5e-5, -5e-5, 0.0], abs=1e-18)
    p, vol, _ = s.ghosts(dx, 3)
    assert np.all(s.distance_to_walls(p) < 0)
