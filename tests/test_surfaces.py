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
    near = brute < 1.5 * dx
    assert np.allclose(np.abs(d[near]), brute[near], rtol=0, atol=1e-15)
    assert np.allclose(np.abs(d[~near]), 1.5 * dx)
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
    # exact within the cutoff 1.5 dx, -cutoff deep inside
    assert d == pytest.approx([-1.5e-4, 1e-4, math.sqrt(3) * 5e-5, -5e-5, 0.0], abs=1e-18)
    p, vol, _ = s.ghosts(dx, 3)
    assert np.all(s.distance_to_walls(p) < 0)


# ------------------------------------------------------------------------------ case files
def _pipe(overrides=None, surfaces=None, **sections) -> dict:
    """The bundled pipe case as a dict, with ``overrides`` (dotted keys) applied."""
    from rigidsph.io.case import bundled_case_file, read_toml

    d = read_toml(bundled_case_file("pipe"))
    if surfaces is not None:
        d["surfaces"] = surfaces
    for name, table in sections.items():
        d[name] = table
    for k, v in (overrides or {}).items():
        sec, key = k.split(".", 1)
        d.setdefault(sec, {})[key] = v
    return d


def _errors(d: dict, base_dir=None) -> list:
    from rigidsph.io.case import resolve
    from rigidsph.io.errors import CaseError, CaseErrors

    with pytest.raises(CaseError) as err:
        resolve(d, "t", base_dir)
    e = err.value
    return e.errors if isinstance(e, CaseErrors) else [e]


def _one(d: dict, key: str, base_dir=None) -> str:
    errs = [e for e in _errors(d, base_dir) if e.key == key]
    assert errs, f"no error for {key}: {[str(e) for e in _errors(d, base_dir)]}"
    return str(errs[0])


CYL = {"type": "cylinder", "axis": "x", "center": [0.0, 5e-4, 5e-4], "radius": 5e-4}


def test_bundled_pipe_resolves_with_surface_defaults():
    from rigidsph.io.case import Case

    r = Case.from_toml("pipe").resolved
    (sf,) = r["surfaces"]
    assert sf == dict(CYL, fluid_side="inside", velocity=[0.0, 0.0, 0.0])
    assert r["domain"]["walls"] == []
    est = Case.from_toml("pipe").particle_estimate()
    # fluid ≈ πR²L/dx³ = 2513, boundary ≈ 2πRL/dx² = 503
    assert est["fluid"] == round(math.pi * 100 * 8) and est["boundary"] == round(
        2 * math.pi * 10 * 8
    )


def test_surfaces_are_refused_in_2d_with_a_pointer_to_curves():
    from rigidsph.io.case import bundled_case_file, read_toml

    d = read_toml(bundled_case_file("poiseuille"))
    d["surfaces"] = [dict(CYL, fluid_side="inside")]
    msg = _one(d, "surfaces")
    assert "is not available in 2-D cases" in msg and "[[curves]]" in msg and "1 given" in msg


@pytest.mark.parametrize(
    ("change", "key", "text"),
    [
        ({"radius": 6e-4}, "surfaces.0.radius", "surfaces.0.radius = 0.0006: the cylinder reaches "
         "y = -0.0001 m, outside the box [0, 0.001] m; valid: radius <= 0.0005 m at this centre"),
        ({"center": [0.0, 1.2e-3, 5e-4]}, "surfaces.0.center", "the cylinder's centre must lie "
         "inside the box; valid: y in [0, 0.001], z in [0, 0.001]"),
        ({"velocity": [1e-5, 1e-6, 0.0]}, "surfaces.0.velocity", "a cylinder slides along its "
         "axis only: the components other than x must be 0"),
        ({"fluid_side": "within"}, "surfaces.0.fluid_side", "surfaces.0.fluid_side = 'within': "
         "must be one of 'inside', 'outside'"),
        ({"axis": "w"}, "surfaces.0.axis", "must be one of 'x', 'y', 'z'"),
        ({"radius": -1.0}, "surfaces.0.radius", "must be > 0 (m)"),
        ({"file": "a.stl"}, "surfaces.0.file", "not a key of a 'cylinder' surface (keys: type, "
         "axis, center, radius, fluid_side, velocity)"),
    ],
)  # fmt: skip
def test_cylinder_errors_name_key_value_and_what_is_valid(change, key, text):
    d = _pipe(surfaces=[dict(CYL, fluid_side="inside") | change])
    assert text in _one(d, key)


def test_cylinder_axis_must_be_periodic_or_walled():
    d = _pipe(
        {"domain.periodic": [False, False, False], "domain.walls": ["left"]},
        surfaces=[dict(CYL, fluid_side="inside")],
    )
    msg = _one(d, "surfaces.0.axis")
    assert "neither periodic nor closed by box walls on both sides ('left', 'right')" in msg
    assert "valid: an axis with domain.periodic[0] = true or both sides in domain.walls" in msg


def test_sphere_errors():
    sph = {
        "type": "sphere",
        "center": [2e-4, 5e-4, 5e-4],
        "radius": 2.5e-4,
        "fluid_side": "outside",
    }
    d = _pipe({"domain.walls": ["bottom", "top", "back", "front"]}, surfaces=[sph])
    msg = _one(d, "surfaces.0.radius")
    assert "the sphere reaches x = -5e-05 m, outside the box [0, 0.0004] m" in msg
    assert "valid: radius <= 0.0002 m at this centre" in msg
    d = _pipe({"domain.walls": ["bottom", "top", "back", "front"]}, surfaces=[sph | {"axis": "x"}])
    assert "not a key of a 'sphere' surface" in _one(d, "surfaces.0.axis")


def test_sphere_radius_must_resolve():
    sph = {
        "type": "sphere",
        "center": [2e-4, 5e-4, 5e-4],
        "radius": 1.5e-4,
        "fluid_side": "outside",
    }
    d = _pipe({"domain.walls": ["bottom", "top", "back", "front"]}, surfaces=[sph])
    d["domain"]["upper"] = [1e-3, 1e-3, 1e-3]
    d["surfaces"][0]["center"] = [5e-4, 5e-4, 5e-4]
    msg = _one(d, "resolution.dx")
    assert "is too coarse for the sphere surfaces.0 of radius 0.00015 m: only 3 dx" in msg
    assert "(dx <= 3.75e-05 m)" in msg


def test_open_sides_must_be_sealed_by_the_surfaces():
    # a rod (fluid outside) cannot seal the y and z sides
    d = _pipe(surfaces=[dict(CYL, radius=3e-4, fluid_side="outside")])
    msgs = [str(e) for e in _errors(d) if e.key == "domain.walls"]
    assert len(msgs) == 4
    assert any(
        "side 'bottom' of the non-periodic y axis has no wall and the [[surfaces]] do not seal "
        "the fluid off from it" in m
        for m in msgs
    )
    assert all("valid: add" in m and "to domain.walls" in m for m in msgs)
    # a pipe that does not reach the z sides leaves fluid... no: its inside is the fluid, so
    # a smaller pipe seals every side (the box outside it holds no fluid)
    d = _pipe(surfaces=[dict(CYL, radius=3e-4, fluid_side="inside")])
    from rigidsph.io.case import resolve

    resolve(d, "small_pipe")
    # without any surface a missing wall is the usual error, with the hint
    d = _pipe()
    d.pop("surfaces")
    msg = _one(d, "domain.walls")
    assert "side 'bottom' of the non-periodic y axis has no wall; open boundaries are not " in msg
    assert "seal the fluid off from it with closed [[surfaces]]" in msg


def test_mesh_file_relative_to_the_case_and_its_errors(tmp_path):
    import shutil

    from rigidsph.io.case import Case

    shutil.copy(DATA / "cube.stl", tmp_path / "cube.stl")
    shutil.copy(DATA / "open_box.stl", tmp_path / "open_box.stl")
    mesh = {"type": "mesh", "file": "cube.stl", "scale": 4e-4, "offset": [5e-4, 5e-4, 5e-4],
            "fluid_side": "outside"}  # fmt: skip
    d = _pipe(
        {"domain.upper": [1e-3, 1e-3, 1e-3], "domain.walls": ["bottom", "top", "back", "front"]},
        surfaces=[mesh],
    )
    import tomli_w

    (tmp_path / "c.toml").write_text(tomli_w.dumps(d))
    r = Case.from_toml(tmp_path / "c.toml").resolved
    assert r["surfaces"][0]["file"] == str((tmp_path / "cube.stl").resolve())
    assert Case.from_dict(r).resolved["surfaces"] == r["surfaces"]  # absolute: found again
    msg = _one(d | {"surfaces": [mesh | {"file": "none.stl"}]}, "surfaces.0.file", tmp_path)
    assert "surfaces.0.file = 'none.stl': no such file (looked for" in msg
    assert "valid: a mesh file, its path relative to the case file's folder or absolute" in msg
    msg = _one(d | {"surfaces": [mesh | {"file": "open_box.stl"}]}, "surfaces.0.file", tmp_path)
    assert "open_box.stl is not a closed surface" in msg
    msg = _one(d | {"surfaces": [mesh | {"offset": [9e-4, 5e-4, 5e-4]}]}, "surfaces.0.offset",
               tmp_path)  # fmt: skip
    assert "the mesh reaches x = 0.0011 m, outside the box [0, 0.001] m along x" in msg
    assert "not a key of a 'mesh' surface" in _one(
        d | {"surfaces": [mesh | {"radius": 1.0}]}, "surfaces.0.radius", tmp_path
    )


def test_system_builds_surfaces_and_their_ghosts(tmp_path):
    """The pipe's layout: the cylinder's particles and ghosts as the geometry makes them, the
    fluid inside it at least dx/2 from it."""
    from rigidsph.io.case import Case
    from rigidsph.solver.system import build_system

    for boundary in ("single_layer", "static_ghost"):
        r = Case.from_toml("pipe", overrides={"numerics.boundary": boundary}).resolved
        s = build_system(r)
        assert s.solids.names == ["surface0"]
        nf = s.nf
        rr = np.hypot(s.x[:nf, 1] - 5e-4, s.x[:nf, 2] - 5e-4)
        assert rr.max() <= 5e-4 - 0.5 * DX * (1 - 1e-9)
        solid = s.x[nf:]
        rs = np.hypot(solid[:, 1] - 5e-4, solid[:, 2] - 5e-4)
        if boundary == "single_layer":
            assert s.n - nf == 8 * 63 and np.allclose(rs, 5e-4)
            assert s.ds[nf:].sum() == pytest.approx(2 * math.pi * 5e-4 * 4e-4)
        else:
            assert np.all(rs > 5e-4)
            assert s.vol[nf:].sum() == pytest.approx(
                math.pi * ((5e-4 + 3 * DX) ** 2 - 25e-8) * 4e-4
            )


# ------------------------------------------------------------------------------ end to end
def _pipe3d():
    import importlib.util
    import sys

    name = "rigidsph_validation_pipe3d"
    if name not in sys.modules:
        path = Path(__file__).parents[1] / "validation" / "pipe3d.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def test_exact_pipe_solution_is_verified():
    """validation/pipe3d.py's series: 0 at t = 0 (to the truncation of 200 terms), 0 on the
    wall, and it satisfies u_t = ν(u_rr + u_r/r) + F (to the central differences' error)."""
    chk = _pipe3d().check_series()
    assert chk["u_t0_over_peak"] < 2e-6
    assert chk["u_wall_over_peak"] < 1e-14
    assert chk["pde_residual_over_F"] < 1e-4


def test_start_up_pipe_flow_matches_hagen_poiseuille():
    """The bundled pipe at 10 particles across (dx = 0.1 mm, 8 dx long), single layer, to
    t = 0.05 s (20 steps): the largest |u − u_exact(r, t)| over the fluid particles is 1.05 % of
    the peak F R²/(4ν) (validation/pipe3d.py, docs/validation.md: 0.26 % at 20 across, 2nd
    order); the tolerance 1.3 % leaves 25 % above it. Reference: pipe_u, the Bessel series."""
    o = _pipe3d().run_pipe(10, "single_layer", times=(0.05,))
    assert o["failed"] is None
    assert o["linf_over_peak"][0] < 1.3e-2
    assert o["cross_over_peak"][0] < 1e-4
    assert o["r_max_over_R"] < 1.0


def test_mesh_and_sphere_cut_the_fluid_lattice():
    """A meshed sphere and an analytic sphere (fluid outside, R = 0.3 mm) in a closed 1 mm cube: no fluid
    particle within dx/2 of either surface; the solid's particles are those of the surface."""
    from rigidsph.io.case import Case
    from rigidsph.solver.system import build_system

    base = {
        "case": {"dimension": 3},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [1e-3, 1e-3, 1e-3]},
        "fluid": {"viscosity": 1e-3, "sound_speed": 5e-3},
        "gravity": {"acceleration": [0.0, 0.0, 0.0]},
        "resolution": {"dx": 6.25e-5},
        "time": {"end": 0.01},
        "numerics": {"jitter": 0.0},
    }
    mesh = {"type": "mesh", "file": str(DATA / "icosphere.obj"), "scale": 3e-4,
            "offset": [5e-4, 5e-4, 5e-4], "fluid_side": "outside"}  # fmt: skip
    sph = {"type": "sphere", "center": [5e-4, 5e-4, 5e-4], "radius": 3e-4, "fluid_side": "outside"}
    for sf in (mesh, sph):
        s = build_system(Case.from_dict(base | {"surfaces": [sf]}).resolved)
        wall = [k for k, n in enumerate(s.solids.names) if n == "surface0"][0]
        sx = s.x[s.particles_of(wall)]
        d = np.linalg.norm(s.x[: s.nf] - 5e-4, axis=1)
        assert d.min() >= 3e-4 * (0.98 if sf is mesh else 1.0) + 0.5 * 6.25e-5 * (1 - 1e-9)
        assert np.allclose(np.linalg.norm(sx - 5e-4, axis=1), 3e-4, rtol=0.02)
        assert s.ds[s.particles_of(wall)].sum() == pytest.approx(
            4 * math.pi * 9e-8 * (0.98118 if sf is mesh else 1.0), rel=1e-4
        )


def test_flow_past_a_meshed_sphere_runs():
    """The icosphere (R = 0.3 mm) as a fixed obstacle in a 1 mm box, walls on y and z,
    periodic in x, driven by a body force: 20 steps (0.0195 s) of the single layer stay
    stable, the fluid outside the sphere and the flow along +x."""
    from rigidsph.io.case import Case
    from rigidsph.solver.simulation import Simulation

    case = {
        "case": {"dimension": 3},
        "domain": {
            "lower": [0.0, 0.0, 0.0],
            "upper": [1e-3, 1e-3, 1e-3],
            "periodic": [True, False, False],
        },
        "surfaces": [
            {
                "type": "mesh",
                "file": str(DATA / "icosphere.obj"),
                "scale": 3e-4,
                "offset": [5e-4, 5e-4, 5e-4],
                "fluid_side": "outside",
            }
        ],  # fmt: skip
        "fluid": {"viscosity": 1e-3, "sound_speed": 5e-3, "body_force": [2e-4, 0.0, 0.0]},
        "gravity": {"acceleration": [0.0, 0.0, 0.0]},
        "resolution": {"dx": 6.25e-5},
        "time": {"end": 0.05},
        "numerics": {"jitter": 0.0},
    }
    sim = Simulation(Case.from_dict(case).resolved)
    s = sim.system
    dt = sim.dt()
    sim.advance(20 * dt)
    nf = s.nf
    assert np.all(np.isfinite(s.v[:nf]))
    assert np.linalg.norm(s.x[:nf] - 5e-4, axis=1).min() > 0.98 * 3e-4
    u = s.v[:nf, 0]
    assert u.mean() > 0 and u.max() <= 2e-4 * sim.t * (1 + 1e-6)  # at most free acceleration
