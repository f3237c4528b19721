"""Rigid solids: walls, free bodies, fixed obstacles and bodies in prescribed motion (docs/method.md, M10, M12, M13).

Every solid has an index s. Its surface particles carry body-frame offsets so that their
world positions, normals, velocities V_b = U + Ω × (r_b − r_c) and accelerations
a_b = A + α × (r_b − r_c) + Ω × (Ω × (r_b − r_c)) follow the solid's pose. Free bodies obey
M dU/dt = f + b, I dΩ/dt = m with buoyancy b = (M − ρ_f V̄) g in the dynamic-pressure
formulation (b = M g when gravity acts in the fluid). The translational arrays have shape
(S, d); the rotational ones those of the orientation type: 2-D θ and scalar Ω
(`PlaneRotation`), 3-D a unit quaternion and vector Ω (physics.rotation.SpatialRotation).
Each kernel that rotates has a 2-D form and a ``_3d`` form.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..numerics.kernel import pair_fw, sigma
from .rotation import quat_matrix_rows

WALL, FREE, FIXED, PRESCRIBED = 0, 1, 2, 3
MOTION_CODES = {"free": FREE, "fixed": FIXED, "prescribed": PRESCRIBED}


class PlaneRotation:
    """The orientation of a 2-D body: an angle θ, turned by a scalar rate Ω (M13, M15). The
    3-D counterpart, physics.rotation.SpatialRotation (a unit quaternion turned by a vector Ω),
    provides the same methods; `Solids` calls only these, over the free bodies at once."""

    orientation_components = 1  # θ
    rate_components = 1  # Ω has one component (about z)

    @staticmethod
    def identity(S: int) -> np.ndarray:
        return np.zeros(S)

    @staticmethod
    def rates(q, inertia, omega, torque):
        """(what the corrector integrates, dΩ/dt): both α = m / I_zz in 2-D."""
        al = torque / inertia[:, 0, 0]
        return al, al

    @staticmethod
    def predict(q0, inertia, omega0, r1, dt):
        """Ω* = Ω^n + Δt α."""
        return omega0 + dt * r1

    @staticmethod
    def correct(q0, inertia, omega0, r1, r2, dt):
        """Ω^(n+1) = Ω^n + Δt (α* + α**)/2."""
        return omega0 + 0.5 * dt * (r1 + r2)

    @staticmethod
    def advance(q0, inertia, omega0, omega1, dt):
        """θ after dt at the constant rate Ω^(n+1) (the corrector's rule for free bodies), and
        Ω^(n+1) unchanged."""
        return q0 + dt * omega1, omega1

    @staticmethod
    def advance_trapezoid(q0, omega0, omega1, dt):
        """θ after dt with the rate going from Ω0 to Ω1 (trapezoidal rule; prescribed bodies)."""
        return q0 + 0.5 * dt * (omega0 + omega1)


def rotation_type(dim: int):
    """The orientation type of the bodies of a ``dim``-dimensional case."""
    if dim == 2:
        return PlaneRotation
    from .rotation import SpatialRotation

    return SpatialRotation


def shape_volume(shape) -> float:
    """V̄ of a shape: its volume in 3-D, its area (per unit depth) in 2-D."""
    return float(shape.volume if shape.dim == 3 else shape.area)


def equivalent_radius(volume: float, dim: int) -> float:
    """The radius of the disk (2-D) or sphere (3-D) of the same V̄ (contact's scale)."""
    if dim == 2:
        return float(np.sqrt(volume / np.pi))
    return float(np.cbrt(3.0 * volume / (4.0 * np.pi)))


def body_orientation(body: dict, dim: int):
    """The initial orientation of a resolved body: its ``angle`` in 2-D, its unit
    quaternion ``orientation`` (w, x, y, z) in 3-D."""
    if dim == 2:
        return float(body.get("angle", 0.0))
    q = body.get("orientation")
    return np.array([1.0, 0.0, 0.0, 0.0]) if q is None else np.asarray(q, dtype=np.float64)


def body_rate(value, components: int):
    """A rotation rate as the orientation type stores it: a number (2-D) or a 3-vector."""
    if components == 1:
        v = np.ravel(np.asarray(0.0 if value is None else value, dtype=np.float64))
        return float(v[0])
    return np.zeros(components) if value is None else np.asarray(value, dtype=np.float64)


@dataclass
class BodyLoads:
    """The loads on every solid from the latest rate evaluation (S solids): the fluid's
    force and torque split into their pressure and viscous parts (M12), contact (M14),
    lubrication (M27) and the impact barrier (M28). Torques are about each solid's centroid
    (2-D: the z component, (S,); 3-D: (S, 3)). The lubrication and barrier loads are not in
    the checkpoint: every stage computes them before they are used, and a checkpoint written
    without them resumes unchanged."""

    force_pressure: np.ndarray  # (S, d)
    force_viscous: np.ndarray  # (S, d)
    torque_pressure: np.ndarray  # (S,) or (S, 3)
    torque_viscous: np.ndarray  # (S,) or (S, 3)
    force_contact: np.ndarray  # (S, d)
    torque_contact: np.ndarray  # (S,) or (S, 3)
    force_lubrication: np.ndarray  # (S, d)
    torque_lubrication: np.ndarray  # (S,) or (S, 3)
    force_barrier: np.ndarray  # (S, d)
    torque_barrier: np.ndarray  # (S,) or (S, 3)

    # the names of the fields in checkpoint.h5 (``f_<name>``)
    CHECKPOINT_NAMES = {
        "fp": "force_pressure",
        "fv": "force_viscous",
        "tp": "torque_pressure",
        "tv": "torque_viscous",
        "fc": "force_contact",
        "tc": "torque_contact",
    }

    @classmethod
    def zeros(cls, S: int, d: int) -> BodyLoads:
        """Zero loads of S solids in d dimensions (torques: (S,) in 2-D, (S, 3) in 3-D)."""
        tshape = (S,) if d == 2 else (S, 3)
        names = (*cls.CHECKPOINT_NAMES.values(), "force_lubrication", "torque_lubrication",
                 "force_barrier", "torque_barrier")  # fmt: skip
        return cls(*(np.zeros((S, d)) if f.startswith("force") else np.zeros(tshape)
                     for f in names))  # fmt: skip

    def fluid_force(self) -> np.ndarray:
        return self.force_pressure + self.force_viscous

    def fluid_torque(self) -> np.ndarray:
        return self.torque_pressure + self.torque_viscous


@dataclass
class Solids:
    """Per-solid state (S solids: the walls first, then the bodies). The rotational arrays
    have the shapes of the orientation type (``rotation``): 2-D θ, Ω, dΩ/dt of shape (S,) and
    the inertia (S, 1, 1); 3-D a unit quaternion (S, 4), Ω and dΩ/dt (S, 3) in the world frame,
    the inertia tensor (S, 3, 3) in the body frame."""

    names: list[str]
    kind: np.ndarray  # (S,) int8: WALL, FREE, FIXED, PRESCRIBED
    center: np.ndarray  # (S, d) centroid (walls: 0)
    orientation: np.ndarray  # (S,) θ or (S, 4) quaternion (w, x, y, z), body → world
    velocity: np.ndarray  # (S, d) U
    omega: np.ndarray  # (S,) or (S, 3) Ω
    accel: np.ndarray  # (S, d) A (latest)
    alpha: np.ndarray  # (S,) or (S, 3) dΩ/dt (latest)
    mass: np.ndarray  # (S,)
    inertia: np.ndarray  # (S, r, r) about the centroid, body frame (r = 1 in 2-D: I_zz)
    volume: np.ndarray  # (S,) V̄ (2-D: area per unit depth)
    radius: np.ndarray  # (S,) equivalent radius (of the disk or sphere of volume V̄), contact
    shapes: list = field(default_factory=list)  # Shape objects for bodies (None for walls)
    prescribed: list = field(default_factory=list)  # (velocity fns, rate fns) or None
    rotation: type = PlaneRotation  # the orientation type of the bodies

    @property
    def n(self) -> int:
        return len(self.names)

    def body_indices(self) -> np.ndarray:
        return np.nonzero(self.kind != WALL)[0]

    def free_indices(self) -> np.ndarray:
        return np.nonzero(self.kind == FREE)[0]

    def rigid_velocity(self, k: int, pts: np.ndarray) -> np.ndarray:
        """U + Ω × (r − r_c) of solid k at the points ``pts`` (n, d)."""
        rel = pts - self.center[k]
        if rel.shape[1] == 2:
            return self.velocity[k] + self.omega[k] * np.stack([-rel[:, 1], rel[:, 0]], axis=1)
        return self.velocity[k] + np.cross(self.omega[k], rel)

    def copy_state(self) -> dict:
        return {
            "center": self.center.copy(),
            "orientation": self.orientation.copy(),
            "velocity": self.velocity.copy(),
            "omega": self.omega.copy(),
            "accel": self.accel.copy(),
            "alpha": self.alpha.copy(),
        }

    def set_state(self, st: dict) -> None:
        for k, v in st.items():
            # "angle": the 2-D orientation's name in checkpoints of earlier versions
            getattr(self, "orientation" if k == "angle" else k)[...] = v

    # ------------------------------------------------------------ dynamics (M13)
    def accelerations(self, force, torque, gravity, rho0, gravity_in_fluid):
        """The rates of the free bodies (zero for the others) from the total force ``force``
        (S, d) and torque ``torque`` of the fluid and contact: (A, r, α) with A = (f + b)/M,
        b = (M − ρ0 V̄) g the buoyant weight (M g when gravity acts in the fluid), r what the
        orientation type's corrector integrates (2-D: α; 3-D: the torque, dL/dt) and α = dΩ/dt
        (Euler's equations, for the surface accelerations M11)."""
        A = np.zeros_like(self.accel)
        r = np.zeros_like(self.alpha)
        al = np.zeros_like(self.alpha)
        free = self.free_indices()
        if len(free) == 0:
            return A, r, al
        m = self.mass[free]
        if gravity_in_fluid:
            b = m[:, None] * gravity
        else:
            b = (m - rho0 * self.volume[free])[:, None] * gravity
        A[free] = (force[free] + b) / m[:, None]
        r[free], al[free] = self.rotation.rates(
            self.orientation[free], self.inertia[free], self.omega[free], torque[free]
        )
        return A, r, al

    def predict(self, st0: dict, rates, dt: float) -> None:
        """Predictor of the free bodies: U* = U^n + Δt A, and the rotation type's Ω*."""
        A, r, al = rates
        free = self.free_indices()
        self.velocity[free] = st0["velocity"][free] + dt * A[free]
        self.omega[free] = self.rotation.predict(
            st0["orientation"][free], self.inertia[free], st0["omega"][free], r[free], dt
        )
        self.accel[free] = A[free]
        self.alpha[free] = al[free]

    def correct(self, st0: dict, rates1, rates2, dt: float) -> None:
        """Corrector of the free bodies: U^(n+1) = U^n + Δt (A* + A**)/2, Ω by the rotation
        type's corrector (2-D: the same rule on Ω; 3-D: on L = I Ω)."""
        A1, r1, _ = rates1
        A2, r2, al2 = rates2
        free = self.free_indices()
        self.velocity[free] = st0["velocity"][free] + 0.5 * dt * (A1[free] + A2[free])
        self.omega[free] = self.rotation.correct(
            st0["orientation"][free], self.inertia[free], st0["omega"][free], r1[free],
            r2[free], dt,
        )  # fmt: skip
        self.accel[free] = A2[free]
        self.alpha[free] = al2[free]

    def advance_pose(self, st0: dict, dt: float) -> None:
        """Positions and orientations at n+1: free bodies by r^(n+1) = r^n + Δt U^(n+1) and
        the rotation type's rule, prescribed ones by the trapezoidal rule on their prescribed
        velocity and rate."""
        rot = self.rotation
        pres = np.nonzero(self.kind == PRESCRIBED)[0]
        if len(pres):
            self.center[pres] = st0["center"][pres] + 0.5 * dt * (
                st0["velocity"][pres] + self.velocity[pres]
            )
            self.orientation[pres] = rot.advance_trapezoid(
                st0["orientation"][pres], st0["omega"][pres], self.omega[pres], dt
            )
        free = self.free_indices()
        if len(free):
            self.center[free] = st0["center"][free] + dt * self.velocity[free]
            self.orientation[free], self.omega[free] = rot.advance(
                st0["orientation"][free], self.inertia[free], st0["omega"][free],
                self.omega[free], dt,
            )  # fmt: skip

    def apply_prescribed(self, t: float) -> None:
        """Velocity, rotation rate and their time derivatives of prescribed bodies at t."""
        for s, pr in enumerate(self.prescribed):
            if pr is None:
                continue
            vel_fns, om_fns = pr
            eps = 1e-6 * max(abs(t), 1.0) if t > 0 else 1e-6
            for a, f in enumerate(vel_fns):
                self.velocity[s, a] = float(f(t=t))
                self.accel[s, a] = (float(f(t=t + eps)) - float(f(t=max(t - eps, 0.0)))) / (
                    eps + min(t, eps)
                )
            om = self.omega[s : s + 1].reshape(-1)  # views: (1,) in 2-D, (3,) in 3-D
            al = self.alpha[s : s + 1].reshape(-1)
            for a, f in enumerate(om_fns):
                om[a] = float(f(t=t))
                al[a] = (float(f(t=t + eps)) - float(f(t=max(t - eps, 0.0)))) / (eps + min(t, eps))


@njit(cache=True)
def update_surface_kinematics(
    lo,
    hi,
    solid,
    body_x,
    body_n,
    kind,
    center,
    angle,
    velocity,
    omega,
    accel,
    alpha,
    wall_velocity,
    x,
    normal,
    v,
    a,
    move_positions,
):
    """World position/normal (if move_positions), velocity and acceleration of each solid
    particle i in [lo, hi) from its solid's pose (2-D rigid motion)."""
    for i in range(lo, hi):
        s = solid[i]
        if kind[s] == WALL:
            v[i, 0] = wall_velocity[i, 0]
            v[i, 1] = wall_velocity[i, 1]
            a[i, 0] = 0.0
            a[i, 1] = 0.0
            continue
        c = np.cos(angle[s])
        sn = np.sin(angle[s])
        rx = c * body_x[i, 0] - sn * body_x[i, 1]
        ry = sn * body_x[i, 0] + c * body_x[i, 1]
        if move_positions:
            x[i, 0] = center[s, 0] + rx
            x[i, 1] = center[s, 1] + ry
            normal[i, 0] = c * body_n[i, 0] - sn * body_n[i, 1]
            normal[i, 1] = sn * body_n[i, 0] + c * body_n[i, 1]
        else:
            rx = x[i, 0] - center[s, 0]
            ry = x[i, 1] - center[s, 1]
        om = omega[s]
        v[i, 0] = velocity[s, 0] - om * ry
        v[i, 1] = velocity[s, 1] + om * rx
        a[i, 0] = accel[s, 0] - alpha[s] * ry - om * om * rx
        a[i, 1] = accel[s, 1] + alpha[s] * rx - om * om * ry


@njit(cache=True)
def update_surface_kinematics_3d(
    lo,
    hi,
    solid,
    body_x,
    body_n,
    kind,
    center,
    quat,
    velocity,
    omega,
    accel,
    alpha,
    wall_velocity,
    x,
    normal,
    v,
    a,
    move_positions,
):
    """The 3-D counterpart of `update_surface_kinematics` (M10, M11): r = R(q) r_body,
    n = R(q) n_body, V_b = U + Ω × r, a_b = A + α × r + Ω × (Ω × r), with R(q) the rotation
    matrix of the solid's unit quaternion."""
    for i in range(lo, hi):
        s = solid[i]
        if kind[s] == WALL:
            for c in range(3):
                v[i, c] = wall_velocity[i, c]
                a[i, c] = 0.0
            continue
        if move_positions:
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_matrix_rows(
                quat[s, 0], quat[s, 1], quat[s, 2], quat[s, 3]
            )
            bx, by, bz = body_x[i, 0], body_x[i, 1], body_x[i, 2]
            rx = r00 * bx + r01 * by + r02 * bz
            ry = r10 * bx + r11 * by + r12 * bz
            rz = r20 * bx + r21 * by + r22 * bz
            x[i, 0] = center[s, 0] + rx
            x[i, 1] = center[s, 1] + ry
            x[i, 2] = center[s, 2] + rz
            nx, ny, nz = body_n[i, 0], body_n[i, 1], body_n[i, 2]
            normal[i, 0] = r00 * nx + r01 * ny + r02 * nz
            normal[i, 1] = r10 * nx + r11 * ny + r12 * nz
            normal[i, 2] = r20 * nx + r21 * ny + r22 * nz
        else:
            rx = x[i, 0] - center[s, 0]
            ry = x[i, 1] - center[s, 1]
            rz = x[i, 2] - center[s, 2]
        wx, wy, wz = omega[s, 0], omega[s, 1], omega[s, 2]
        ax, ay, az = alpha[s, 0], alpha[s, 1], alpha[s, 2]
        # Ω × r and α × r
        cx = wy * rz - wz * ry
        cy = wz * rx - wx * rz
        cz = wx * ry - wy * rx
        v[i, 0] = velocity[s, 0] + cx
        v[i, 1] = velocity[s, 1] + cy
        v[i, 2] = velocity[s, 2] + cz
        a[i, 0] = accel[s, 0] + (ay * rz - az * ry) + (wy * cz - wz * cy)
        a[i, 1] = accel[s, 1] + (az * rx - ax * rz) + (wz * cx - wx * cz)
        a[i, 2] = accel[s, 2] + (ax * ry - ay * rx) + (wx * cy - wy * cx)


@njit(cache=True)
def surface_traction_sums(
    lo,
    hi,
    solid,
    x,
    center,
    normal,
    ds,
    p,
    p0,
    grad_wall,
    kind,
    omega,
    mu,
    rigid_form,
    normal_share,
    fp,
    fv,
    tp,
    tv,
):
    """f = Σ_b (−(P_b − P0) n_b + τ_b·n_b) Δs_b and its torque about the centroid (M12),
    pressure and viscous parts separately. ``grad_wall[b − lo]`` is ∇V at surface particle b
    from the fitted gradient (numerics.surface_fit, M20). At a no-slip rigid surface the
    velocity relative to the solid's rigid motion, u = V − V_rigid, vanishes along the
    surface, so ∇u = (∂u/∂n) ⊗ n and the rigid part has no strain: the viscous traction
    μ(∇V + ∇Vᵀ)·n is exactly μ(g + (g·n) n) with g = (∇V − W)·n, W the solid's rate of
    rotation (ω J in 2-D; 0 for walls, which translate). Only the normal derivative of the
    fit enters (M21). Without ``rigid_form`` the traction is μ(∇V + ∇Vᵀ)·n as the paper
    writes it (M19, numerics.surface_gradient = "corrected"). ``normal_share`` weighs the
    term (g·n) n: 1 for the Newtonian stress μ(∇V + ∇Vᵀ)·n, 0 for the flux μ(∇V − W)·n = μ g
    of the momentum equation's viscous term μ∇²V (numerics.viscous_traction = "flux", M21),
    which is then used with either gradient. Serial, hence deterministic."""
    fp[:, :] = 0.0
    fv[:, :] = 0.0
    tp[:] = 0.0
    tv[:] = 0.0
    for i in range(lo, hi):
        s = solid[i]
        n0 = normal[i, 0]
        n1 = normal[i, 1]
        pr = -(p[i] - p0) * ds[i]
        px = pr * n0
        py = pr * n1
        k = i - lo
        if rigid_form or normal_share != 1.0:
            om = 0.0 if kind[s] == WALL else omega[s]
            g0 = grad_wall[k, 0, 0] * n0 + grad_wall[k, 0, 1] * n1 + om * n1
            g1 = grad_wall[k, 1, 0] * n0 + grad_wall[k, 1, 1] * n1 - om * n0
            gn = (g0 * n0 + g1 * n1) * normal_share
            vx = mu * (g0 + gn * n0) * ds[i]
            vy = mu * (g1 + gn * n1) * ds[i]
        else:
            vx = 0.0
            vy = 0.0
            for b in range(2):
                vx += mu * (grad_wall[k, 0, b] + grad_wall[k, b, 0]) * normal[i, b]
                vy += mu * (grad_wall[k, 1, b] + grad_wall[k, b, 1]) * normal[i, b]
            vx *= ds[i]
            vy *= ds[i]
        rx = x[i, 0] - center[s, 0]
        ry = x[i, 1] - center[s, 1]
        fp[s, 0] += px
        fp[s, 1] += py
        fv[s, 0] += vx
        fv[s, 1] += vy
        tp[s] += rx * py - ry * px
        tv[s] += rx * vy - ry * vx


@njit(cache=True, parallel=False)
def ghost_pair_forces(
    lo,
    hi,
    nf,
    solid,
    start,
    nbr,
    dx,
    vol,
    rho,
    p,
    v,
    mu,
    h,
    x,
    center,
    nsolid,
    fp,
    fv,
    tp,
    tv,
):
    """Force on each solid from its static ghosts (M24, the static-ghost baseline): minus the sum of the
    symmetric SPH pressure and Morris viscous pair forces that the ghosts exert on fluid
    particles, f_ig = −m_i m_g (P_i/ρ_i² + P_g/ρ_g²)∇_iW_ig + m_i m_g 2μ/(ρ_iρ_g)
    W'_ig r/(r² + 0.01h²) (V_i − V_g). Serial, hence deterministic. W'/r is recomputed from
    r² (the step has replaced the stored one by the pair weights, solver.kernels)."""
    d = dx.shape[1]
    inv_h = 1.0 / h
    c20 = -20.0 * sigma(h, d) * inv_h * inv_h
    fp[:, :] = 0.0
    fv[:, :] = 0.0
    tp[:] = 0.0
    tv[:] = 0.0
    eta2 = 0.01 * h * h
    for g in range(lo, hi):
        s = solid[g]
        mg = rho[g] * vol[g]
        fgx = 0.0
        fgy = 0.0
        gvx = 0.0
        gvy = 0.0
        for p_ in range(start[g], start[g + 1]):
            i = nbr[p_]
            if i >= nf:
                continue
            mi = rho[i] * vol[i]
            r2 = dx[p_, 0] * dx[p_, 0] + dx[p_, 1] * dx[p_, 1]
            fw = pair_fw(np.sqrt(r2), inv_h, c20)
            # ∇_i W_ig = (W'/r)(r_i − r_g) = −F dx (dx = r_g − r_i for this pair)
            cp = -mi * mg * (p[i] / (rho[i] * rho[i]) + p[g] / (rho[g] * rho[g]))
            gx = -fw * dx[p_, 0]
            gy = -fw * dx[p_, 1]
            fgx += cp * gx
            fgy += cp * gy
            cv = mi * mg * 2.0 * mu / (rho[i] * rho[g]) * fw * r2 / (r2 + eta2)
            gvx += cv * (v[i, 0] - v[g, 0])
            gvy += cv * (v[i, 1] - v[g, 1])
        # force on the solid = − force on the fluid
        rx = x[g, 0] - center[s, 0]
        ry = x[g, 1] - center[s, 1]
        fp[s, 0] -= fgx
        fp[s, 1] -= fgy
        fv[s, 0] -= gvx
        fv[s, 1] -= gvy
        tp[s] -= rx * fgy - ry * fgx
        tv[s] -= rx * gvy - ry * gvx
    _ = d


@njit(cache=True)
def surface_traction_sums_3d(
    lo,
    hi,
    solid,
    x,
    center,
    normal,
    ds,
    p,
    p0,
    grad_wall,
    kind,
    omega,
    mu,
    rigid_form,
    normal_share,
    fp,
    fv,
    tp,
    tv,
):
    """The 3-D counterpart of `surface_traction_sums` (M12 with M19 or M21): the rigid form
    uses g = (∇V − W)·n = ∇V·n − Ω × n, and the torques are the vectors (r_b − r_c) × f_b.
    Serial, hence deterministic."""
    fp[:, :] = 0.0
    fv[:, :] = 0.0
    tp[:, :] = 0.0
    tv[:, :] = 0.0
    for i in range(lo, hi):
        s = solid[i]
        n0 = normal[i, 0]
        n1 = normal[i, 1]
        n2 = normal[i, 2]
        pr = -(p[i] - p0) * ds[i]
        px = pr * n0
        py = pr * n1
        pz = pr * n2
        k = i - lo
        if rigid_form or normal_share != 1.0:
            if kind[s] == WALL:
                w0 = 0.0
                w1 = 0.0
                w2 = 0.0
            else:
                w0 = omega[s, 0]
                w1 = omega[s, 1]
                w2 = omega[s, 2]
            g0 = grad_wall[k, 0, 0] * n0 + grad_wall[k, 0, 1] * n1 + grad_wall[k, 0, 2] * n2
            g1 = grad_wall[k, 1, 0] * n0 + grad_wall[k, 1, 1] * n1 + grad_wall[k, 1, 2] * n2
            g2 = grad_wall[k, 2, 0] * n0 + grad_wall[k, 2, 1] * n1 + grad_wall[k, 2, 2] * n2
            g0 -= w1 * n2 - w2 * n1
            g1 -= w2 * n0 - w0 * n2
            g2 -= w0 * n1 - w1 * n0
            gn = (g0 * n0 + g1 * n1 + g2 * n2) * normal_share
            vx = mu * (g0 + gn * n0) * ds[i]
            vy = mu * (g1 + gn * n1) * ds[i]
            vz = mu * (g2 + gn * n2) * ds[i]
        else:
            vx = 0.0
            vy = 0.0
            vz = 0.0
            for b in range(3):
                vx += mu * (grad_wall[k, 0, b] + grad_wall[k, b, 0]) * normal[i, b]
                vy += mu * (grad_wall[k, 1, b] + grad_wall[k, b, 1]) * normal[i, b]
                vz += mu * (grad_wall[k, 2, b] + grad_wall[k, b, 2]) * normal[i, b]
            vx *= ds[i]
            vy *= ds[i]
            vz *= ds[i]
        rx = x[i, 0] - center[s, 0]
        ry = x[i, 1] - center[s, 1]
        rz = x[i, 2] - center[s, 2]
        fp[s, 0] += px
        fp[s, 1] += py
        fp[s, 2] += pz
        fv[s, 0] += vx
        fv[s, 1] += vy
        fv[s, 2] += vz
        tp[s, 0] += ry * pz - rz * py
        tp[s, 1] += rz * px - rx * pz
        tp[s, 2] += rx * py - ry * px
        tv[s, 0] += ry * vz - rz * vy
        tv[s, 1] += rz * vx - rx * vz
        tv[s, 2] += rx * vy - ry * vx


@njit(cache=True, parallel=False)
def ghost_pair_forces_3d(
    lo,
    hi,
    nf,
    solid,
    start,
    nbr,
    dx,
    vol,
    rho,
    p,
    v,
    mu,
    h,
    x,
    center,
    nsolid,
    fp,
    fv,
    tp,
    tv,
):
    """The 3-D counterpart of `ghost_pair_forces` (M24): the same pair forces, vector
    torques. Serial, hence deterministic."""
    inv_h = 1.0 / h
    c20 = -20.0 * sigma(h, 3) * inv_h * inv_h
    fp[:, :] = 0.0
    fv[:, :] = 0.0
    tp[:, :] = 0.0
    tv[:, :] = 0.0
    eta2 = 0.01 * h * h
    f = np.empty(3)
    g = np.empty(3)
    for gi in range(lo, hi):
        s = solid[gi]
        mg = rho[gi] * vol[gi]
        f[:] = 0.0
        g[:] = 0.0
        for p_ in range(start[gi], start[gi + 1]):
            i = nbr[p_]
            if i >= nf:
                continue
            mi = rho[i] * vol[i]
            r2 = dx[p_, 0] * dx[p_, 0] + dx[p_, 1] * dx[p_, 1] + dx[p_, 2] * dx[p_, 2]
            fw = pair_fw(np.sqrt(r2), inv_h, c20)
            cp = -mi * mg * (p[i] / (rho[i] * rho[i]) + p[gi] / (rho[gi] * rho[gi]))
            cv = mi * mg * 2.0 * mu / (rho[i] * rho[gi]) * fw * r2 / (r2 + eta2)
            for c in range(3):
                f[c] += cp * (-fw * dx[p_, c])
                g[c] += cv * (v[i, c] - v[gi, c])
        rx = x[gi, 0] - center[s, 0]
        ry = x[gi, 1] - center[s, 1]
        rz = x[gi, 2] - center[s, 2]
        for c in range(3):
            fp[s, c] -= f[c]
            fv[s, c] -= g[c]
        tp[s, 0] -= ry * f[2] - rz * f[1]
        tp[s, 1] -= rz * f[0] - rx * f[2]
        tp[s, 2] -= rx * f[1] - ry * f[0]
        tv[s, 0] -= ry * g[2] - rz * g[1]
        tv[s, 1] -= rz * g[0] - rx * g[2]
        tv[s, 2] -= rx * g[1] - ry * g[0]
