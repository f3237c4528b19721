"""Rigid bodies in 3-D inside the solver: kinematics of the surface particles, the surface
traction's force and torque against exact Stokes solutions, contact, outputs and resume
(docs/validation.md, "3-D bodies")."""

from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from rigidsph.io.case import Case
from rigidsph.physics import bodies as bd
from rigidsph.physics.rotation import quat_from_axis_angle, quat_to_matrix
from rigidsph.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def _validation(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "validation" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


sphere3d = _validation("sphere3d")


def _box_case(bodies, end=0.01, dx=1e-3, gravity=(0.0, 0.0, 0.0), upper=(0.02, 0.02, 0.02)):
    return {
        "case": {"name": "b3", "dimension": 3},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": list(upper)},
        "fluid": {"density": 1000.0, "viscosity": 1.0, "sound_speed": 1.0},
        "gravity": {"acceleration": list(gravity), "in_fluid": False},
        "resolution": {"dx": dx},
        "time": {"end": end},
        "numerics": {"jitter": 0.0},
        "bodies": bodies,
    }


def _ball(center, density, radius=4e-3, **keys):
    """A sphere body named ``ball``."""
    return {"name": "ball", "shape": "sphere", "radius": radius, "center": list(center),
            "density": density, **keys}  # fmt: skip


def test_surface_kinematics_follow_the_pose():
    """Every surface particle of a turned, moving sphere sits at c + R(q) r_body with normal
    R(q) n_body and has the rigid velocity U + Ω × r (M10) and acceleration
    A + α × r + Ω × (Ω × r) (M11), to round-off."""
    q = quat_from_axis_angle([1.0, 2.0, 0.5], 0.7)
    case = _box_case([_ball([0.01, 0.01, 0.01], 1200.0, radius=5e-3, orientation=list(q))])
    sim = Simulation(Case.from_dict(case).resolved)
    s = sim.system
    sol = s.solids
    k = int(sim.body_ids[0])
    sol.velocity[k] = [0.1, -0.2, 0.3]
    sol.omega[k] = [1.0, -2.0, 0.5]
    sol.accel[k] = [0.5, 0.0, -1.0]
    sol.alpha[k] = [-3.0, 1.0, 2.0]
    sol.center[k] = [0.0101, 0.0099, 0.0102]
    sol.orientation[k] = quat_from_axis_angle([0.0, 1.0, 1.0], 0.3)
    sim.stepper.be.surface_kinematics(True)
    m = s.solid == k
    R = quat_to_matrix(sol.orientation[k])
    r = s.body_x[m] @ R.T
    np.testing.assert_allclose(s.x[m], sol.center[k] + r, rtol=0, atol=1e-16)
    np.testing.assert_allclose(s.normal[m], s.body_n[m] @ R.T, rtol=0, atol=1e-15)
    w, al = sol.omega[k], sol.alpha[k]
    np.testing.assert_allclose(s.v[m], sol.velocity[k] + np.cross(w, r), rtol=0, atol=1e-15)
    a = sol.accel[k] + np.cross(al, r) + np.cross(w, np.cross(w, r))
    np.testing.assert_allclose(s.accel[m], a, rtol=0, atol=1e-14)
    # the surface: Σ Δs = 4πR² and the normals radial
    assert s.ds[m].sum() == pytest.approx(4 * math.pi * 25e-6, rel=1e-12)
    np.testing.assert_allclose(s.normal[m], r / np.linalg.norm(r, axis=1)[:, None], atol=1e-12)


def test_traction_sums_3d_exact_cases():
    """The 3-D traction sums (M12 with M21): fluid turning rigidly with the sphere has no
    strain, so zero viscous force and torque (to round-off); a uniform pressure gives zero
    force (Σ n Δs = 0 on the balanced sphere sampling, to round-off); and for a velocity
    gradient that is purely normal, ∇V = γ n⊗n, the rigid form (M21) equals the paper's
    μ(∇V + ∇Vᵀ)·n (M19) to round-off."""
    case = _box_case(
        [_ball([0.01, 0.01, 0.01], 1200.0, radius=5e-3)],
    )
    sim = Simulation(Case.from_dict(case).resolved)
    s = sim.system
    sol = s.solids
    k = int(sim.body_ids[0])
    nf, n = s.nf, s.n
    w = sim.stepper.work
    loads = bd.BodyLoads.zeros(sol.n, 3)
    sol.omega[k] = [0.3, -0.2, 0.7]
    W = np.array([[0, -0.7, -0.2], [0.7, 0, -0.3], [0.2, 0.3, 0]])  # ∇(Ω × r)
    w.grad_wall[: n - nf] = W
    s.p[nf:] = 123.0
    sim.stepper.be.surface_traction(w, loads, True)
    assert np.abs(loads.force_viscous[k]).max() < 1e-15
    assert np.abs(loads.torque_viscous[k]).max() < 1e-17
    assert np.abs(loads.force_pressure[k]).max() < 1e-12 * 123.0 * 4 * math.pi * 25e-6
    # a purely normal derivative: M21 reduces to M19
    gam = 2.5
    nrm = s.normal[nf:]
    sol.omega[k] = 0.0
    w.grad_wall[: n - nf] = gam * nrm[:, :, None] * nrm[:, None, :]
    sim.stepper.be.surface_traction(w, loads, True)
    f_rigid = loads.force_viscous[k].copy()
    sim.stepper.be.surface_traction(w, loads, False)
    np.testing.assert_allclose(f_rigid, loads.force_viscous[k], rtol=1e-12, atol=1e-18)


# the convergence study (validation/sphere3d.py, docs/validation.md "A sphere in a spherical
# container"): at D/δ = 10 the torque is −2.98 % off (−0.25 % at 15, +0.10 % at 20) and the
# drag −1.82 % with the flux traction (+0.21 % at 15, +0.54 % at 20; to 0.05 s; −3.01 % and
# −1.36 % in this test's 0.02 s); the torque's bound is its error with 0.5 % of margin, the
# drag's the 2 % target at 10 particles per diameter
ROTATION_TOL_10 = 0.035
TRANSLATION_TOL_10 = 0.02


@pytest.mark.parametrize(
    "motion", ["rotation", pytest.param("translation", marks=pytest.mark.slow)]
)
def test_sphere_in_a_spherical_container(motion):
    """The steady Stokes load on a sphere turning (torque 8πμΩa³/(1 − a³/b³)) or translating
    (drag 6πμaU K(a/b), Happel–Brenner) at the centre of a fixed spherical container, at
    D/δ = 10 to t = 0.02 s (8 slowest-mode times; validation/sphere3d.py runs it to 0.05 s
    at D/δ = 10–30)."""
    res = sphere3d.run(10, motion, end=0.02)
    tol = ROTATION_TOL_10 if motion == "rotation" else TRANSLATION_TOL_10
    assert abs(res["rel_error"]) < tol, res


def test_free_sphere_falls_and_resumes_bitwise(tmp_path):
    """A free sphere heavier than the fluid falls (vz < 0 after a few steps); a run
    interrupted after 9 steps (as Ctrl-C does: a checkpoint, status "interrupted") and
    resumed writes the same bodies.csv, byte for byte, as the run that went through."""
    from rigidsph.solver.runs import Interrupted, resume_run, run_case

    case = _box_case(
        [_ball([0.01, 0.01, 0.012], 2000.0, radius=4e-3)],
        end=0.004,
        gravity=(0.0, 0.0, -9.81),
    )
    case["output"] = {"interval": 0.001, "checkpoint_interval": 0.002, "plot": False}
    a = tmp_path / "a"
    run_case(Case.from_dict(copy.deepcopy(case)), a, threads=1, quiet=True)
    rows = (a / "bodies.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert head[:9] == ["time", "body", "x", "y", "z", "qw", "qx", "qy", "qz"]
    last = dict(zip(head, rows[-1].split(","), strict=True))
    assert float(last["vz"]) < 0.0
    b = tmp_path / "b"
    with pytest.raises(Interrupted):
        run_case(Case.from_dict(case), b, threads=1, quiet=True, stop_after_steps=9)
    resume_run(b, threads=1, quiet=True)
    assert (b / "bodies.csv").read_bytes() == (a / "bodies.csv").read_bytes()


def test_contact_keeps_a_sphere_off_the_floor():
    """A dense sphere released just above the bottom wall is held by the contact law (M14,
    the same law and parameters as in 2-D): its gap stays above zero, and the force pushes
    along +z only (a central force: no torque)."""
    case = _box_case(
        [_ball([0.01, 0.01, 0.0055], 3000.0, radius=4e-3)],
        end=0.01,
        gravity=(0.0, 0.0, -9.81),
    )
    case["contact"] = {"enabled": True}
    sim = Simulation(Case.from_dict(case).resolved)
    k = int(sim.body_ids[0])
    sol = sim.system.solids
    gaps = []
    while sim.t < 0.01 - 1e-12:
        sim.advance(min(0.01, sim.t + 0.001))
        gaps.append(sol.center[k, 2] - 4e-3)
    assert min(gaps) > 0.0
    fc = sim.stepper.loads.force_contact[k]
    assert fc[2] > 0.0 and abs(fc[0]) < 1e-12 * fc[2] and abs(fc[1]) < 1e-12 * fc[2]
    assert np.abs(sim.stepper.loads.torque_contact[k]).max() == 0.0


def test_two_spheres_collide_with_equal_and_opposite_contact_forces():
    """Two free spheres driven towards each other along x (no gravity): the contact law acts
    once their gap is below ε, on both with equal and opposite forces along the line of
    centres (Newton's third law, M14), so their total contact force is
    zero to round-off, the torques vanish to round-off and the spheres never overlap."""
    r = 4e-3
    bodies = [
        {"name": "a", "shape": "sphere", "radius": r, "center": [0.0055, 0.01, 0.01],
         "density": 1000.0, "velocity": [0.05, 0.0, 0.0]},
        {"name": "b", "shape": "sphere", "radius": r, "center": [0.0145, 0.01, 0.01],
         "density": 1000.0, "velocity": [-0.05, 0.0, 0.0]},
    ]  # fmt: skip
    case = _box_case(bodies, end=0.01, upper=(0.02, 0.02, 0.02))
    case["contact"] = {"enabled": True, "distance": 1e-3, "stiffness": 5.0}
    case["fluid"]["viscosity"] = 0.01
    sim = Simulation(Case.from_dict(case).resolved)
    sol = sim.system.solids
    ia, ib = (int(k) for k in sim.body_ids)
    touched = False
    while sim.t < 0.01 - 1e-12:
        sim.advance(min(0.01, sim.t + 0.0005))
        gap = np.linalg.norm(sol.center[ib] - sol.center[ia]) - 2 * r
        assert gap > 0.0
        fc = sim.stepper.loads.force_contact
        if np.abs(fc[ia]).max() > 0.0:
            touched = True
            np.testing.assert_allclose(fc[ia] + fc[ib], 0.0, atol=1e-15 * np.abs(fc[ia]).max())
            # central: along the line of centres at the pose the force was evaluated at (the
            # step's start); the centres checked here are the step's end, whose line turns by
            # the transverse drift, measured ≈ 1e-9 rad
            line = sol.center[ia] - sol.center[ib]
            assert fc[ia] @ line > 0.0
            cross = np.linalg.norm(np.cross(fc[ia], line))
            assert cross < 1e-6 * np.linalg.norm(fc[ia]) * np.linalg.norm(line)
            tc = sim.stepper.loads.torque_contact
            assert np.abs(tc).max() < 1e-15 * np.abs(fc[ia]).max() * r  # round-off
    assert touched


def test_every_3d_shape_runs_as_a_body(tmp_path):
    """A free turned ellipsoid, a fixed cylinder and a prescribed spinning mesh body (a box
    from trimesh) in one 3-D case: each gets its exact mass and body-frame inertia (M13),
    its surface particles (Σ Δs = the exact area), and a few steps give finite loads with a
    rotation of the free body about its own axes only through the fluid's torque."""
    import trimesh

    mesh_file = tmp_path / "brick.stl"
    trimesh.creation.box(extents=(6e-3, 4e-3, 4e-3)).export(mesh_file)
    bodies = [
        {"name": "egg", "shape": "ellipsoid", "semi_axes": [4e-3, 2.5e-3, 2e-3],
         "center": [0.008, 0.006, 0.006], "density": 1500.0, "angle": 0.4,
         "axis": [1.0, 1.0, 0.0]},
        {"name": "can", "shape": "cylinder", "radius": 2e-3, "length": 8e-3,
         "center": [0.02, 0.006, 0.006], "motion": "fixed"},
        {"name": "brick", "shape": "mesh", "file": str(mesh_file),
         "center": [0.032, 0.006, 0.006], "motion": "prescribed", "density": 1000.0,
         "prescribed_velocity": ["0", "0", "0"],
         "prescribed_angular_velocity": ["0", "0", "0.5"]},
    ]  # fmt: skip
    case = _box_case(bodies, end=0.001, dx=5e-4, upper=(0.04, 0.012, 0.012))
    sim = Simulation(Case.from_dict(case).resolved)
    s = sim.system
    sol = s.solids
    ids = [int(k) for k in sim.body_ids]
    egg, can, brick = ids
    a, b, c = 4e-3, 2.5e-3, 2e-3
    vol = 4.0 / 3.0 * math.pi * a * b * c
    assert sol.mass[egg] == pytest.approx(1500.0 * vol, rel=1e-12)
    np.testing.assert_allclose(
        np.diag(sol.inertia[egg]), 1500.0 * vol / 5 * np.array([b * b + c * c, a * a + c * c,
                                                                a * a + b * b]), rtol=1e-12
    )  # fmt: skip
    # an STL file stores float32 vertices: 6e-8 relative per coordinate, ~2e-7 on the volume
    assert sol.mass[brick] == pytest.approx(1000.0 * 96e-9, rel=1e-6)
    for k in ids:
        shp = sol.shapes[k]
        m = s.solid == k
        # particles cut by nothing (the bodies are apart and inside): Σ Δs is the area
        assert s.ds[m].sum() == pytest.approx(shp.surface_area, rel=1e-12)
    sim.advance(0.001)
    ld = sim.stepper.loads
    for arr in (ld.force_pressure, ld.force_viscous, ld.torque_pressure, ld.torque_viscous):
        assert np.all(np.isfinite(arr[ids]))
    assert np.all(sol.center[can] == [0.02, 0.006, 0.006])
    # the prescribed mesh turned by 0.5 rad/s × t about z
    turn = 2.0 * math.atan2(sol.orientation[brick, 3], sol.orientation[brick, 0])
    assert turn == pytest.approx(0.5 * sim.t, rel=1e-12)
    assert np.linalg.norm(sol.orientation[egg]) == pytest.approx(1.0, abs=1e-15)
