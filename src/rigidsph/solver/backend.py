"""The backend layer: the one place where the step calls its compiled kernels.

`Stepper` (solver.integrator) says *what* a step does — the stages, the order of the passes,
the bodies' updates — and calls the methods of a backend for every pass over particles or
pairs. `NumbaBackend` runs them on the CPU with Numba's parallel kernels (solver.kernels,
solver.update, numerics, physics.bodies). A GPU backend is another class with the same
methods, over device arrays; a domain-decomposed run keeps these methods and adds halo
particles to the arrays they are given. Each method names the equation it evaluates
(docs/method.md) and writes into the containers it is passed: the system's particle arrays
(solver.system.ParticleSystem), the step's working arrays (solver.state.StepWork), the pair
list (numerics.neighbours) and the solids' loads (physics.bodies.BodyLoads).
"""

from __future__ import annotations

import numpy as np

from ..numerics.dims import dim_tag
from ..numerics.surface_fit import FIT_ORDER, fitted_gradient_kernel, monomial_exponents
from ..numerics.tensors import symmetric_tables
from ..physics import bodies as bd
from . import kernels as K
from . import update as U


class NumbaBackend:
    """The step's passes on the CPU (Numba ``prange`` kernels), for one system."""

    name = "numba-cpu"

    def __init__(self, system):
        pr = system.params
        d = pr.dim
        self.sys = system
        self.dimt = dim_tag(d)  # the dimension as a compile-time constant (numerics.dims)
        self.tables = symmetric_tables(d)
        self.box = np.zeros(3)
        self.box[:d] = pr.box
        self.accel_extra = (pr.geff + pr.body_force).astype(np.float64)  # g_eff + f
        self.eos = (pr.p0, pr.c * pr.c, pr.rho0)  # (P0, c², ρ0) of the equation of state
        self.fit_expo = monomial_exponents(d, FIT_ORDER)
        # the fit serves the forces the bodies move by; walls keep the corrected gradient
        self.fit_solid = (system.solids.kind != bd.WALL).astype(np.int8)

    # ------------------------------------------------------------- pair passes
    def correction_velocity(self, w, nl) -> None:
        """B, B̂ (M3, M5), the pair weights, ⟨∇V⟩ and ⟨∇²V⟩ (M4, M6): the step's first sweep."""
        s = self.sys
        K.correction_velocity_kernel(
            self.dimt, 0, s.n, s.nf, *nl.pairs, s.vol, self.tables, w.B, w.Bhat, w.flag, s.v,
            w.gradv, w.lapv,
        )  # fmt: skip

    def velocity(self, w, nl) -> None:
        """⟨∇V⟩ and ⟨∇²V⟩ (M4, M6) with the step's pair weights."""
        s = self.sys
        K.velocity_pass_kernel(
            self.dimt, 0, s.n, s.nf, nl.start, nl.nbr, nl.dx, nl.fw, nl.ir2, w.B, s.v, w.gradv,
            w.lapv,
        )  # fmt: skip

    def wall_pressure(self, w, nl) -> None:
        """Pressure and density of single-layer surface particles (M11)."""
        s = self.sys
        pr = s.params
        nf, n = s.nf, s.n
        K.wall_pressure_kernel(
            nf, n, nf, nl.start, nl.nbr, nl.dx, nl.fw, w.B, pr.h, w.lapv, s.rho, s.p, s.normal,
            s.accel, pr.mu, self.accel_extra, pr.wall_pressure_solid_neighbours, pr.rho0, pr.p0,
            pr.c * pr.c, w.p_out, w.rho_out,
        )  # fmt: skip
        sp = s.solid_particles
        s.p[sp] = w.p_out[sp]
        s.rho[sp] = w.rho_out[sp]

    def pressure(self, w, nl) -> None:
        """⟨∇P⟩ (M4) and the compact term D_compact of the modified continuity (M9)."""
        s = self.sys
        K.pressure_pass_kernel(
            self.dimt, 0, s.n, nl.start, nl.nbr, nl.dx, nl.fw, nl.ir2, w.B, s.rho, s.p, w.gradp,
            w.dcomp, w.inv_rho,
        )  # fmt: skip

    def rates(self, w, nl, stage, lo, hi, dt, modified, momentum) -> None:
        """dV/dt (M7) and dρ/dt (M9, or the plain continuity equation) of [lo, hi)."""
        s = self.sys
        K.rates_kernel(
            self.dimt, lo, hi, nl.start, nl.nbr, nl.dx, nl.fw, w.B, s.rho, w.inv_rho, w.gradv,
            w.gradp, w.lapv, w.dcomp, s.params.mu, self.accel_extra, dt, modified, momentum,
            w.dv[stage], w.drho[stage],
        )  # fmt: skip

    # ------------------------------------------------------------ state passes
    def predict(self, w, nrho, dt) -> None:
        """V* = V^n + Δt dV/dt, ρ* likewise, P* from ρ* (M15, M8)."""
        s = self.sys
        U.predict_kernel(
            0, nrho, w.v0, w.rho0, w.dv[0], w.drho[0], dt, s.v, s.rho, s.nf, self.eos, s.p
        )

    def correct_and_move(self, w, nrho, dt) -> float:
        """V^(n+1), ρ^(n+1) as the average of the stages, r^(n+1) = r^n + Δt V^(n+1) (M15);
        returns the largest fluid speed."""
        s = self.sys
        return U.correct_move_kernel(
            s.nf, nrho, w.v0, w.rho0, w.dv[0], w.dv[1], w.drho[0], w.drho[1], dt, s.v, s.rho,
            s.x, self.box,
        )  # fmt: skip

    def shift(self, w, nl, coef) -> None:
        """Particle shifting with the Taylor correction of V and ρ, then P and ω (M17, M18)."""
        s = self.sys
        pr = s.params
        U.shift_kernel(
            self.dimt, s.nf, coef, w.shift, w.gradv, w.gradp, pr.c * pr.c, s.x, s.v, s.rho,
            self.box, self.eos, s.p, s.mass, s.vol, pr.shifting_walls == "tangential",
            nl.start, nl.nbr, s.normal, s.solid, s.solids.kind,
        )  # fmt: skip

    def conserve_volume(self, target: float) -> float:
        """Rescale the fluid densities so that Σ m/ρ = ``target`` (M26); returns k − 1."""
        s = self.sys
        return U.volume_kernel(s.nf, target, s.mass, s.rho, self.eos, s.p, s.vol)

    def equation_of_state(self, lo, hi) -> None:
        """P and ω = m/ρ of particles [lo, hi) from their ρ (M8)."""
        self.sys.eos(lo, hi, volume=True)

    # ------------------------------------------------------------------ solids
    def solid_end(self) -> int:
        """The end of the solid particles whose loads and surface gradients this backend
        computes (all of them; a decomposed run: its own, parallel.distributed)."""
        return self.sys.n

    def surface_kinematics(self, move: bool) -> None:
        """Velocity and acceleration of every solid particle from its solid's motion (and,
        with ``move``, its position and normal from the pose)."""
        s = self.sys
        sol = s.solids
        kernel = (
            bd.update_surface_kinematics if s.params.dim == 2 else bd.update_surface_kinematics_3d
        )
        kernel(
            s.nf, s.n, s.solid, s.body_x, s.body_n, sol.kind, sol.center, sol.orientation,
            sol.velocity, sol.omega, sol.accel, sol.alpha, s.wall_v, s.x, s.normal, s.v,
            s.accel, move,
        )  # fmt: skip

    def fitted_surface_gradient(self, w, nl) -> None:
        """∇V at body surface particles by the cubic least-squares fit (M20)."""
        s = self.sys
        fitted_gradient_kernel(
            self.dimt, s.nf, self.solid_end(), s.nf, nl.start, nl.nbr, nl.dx, s.params.h, s.v,
            self.fit_expo, True, s.solid, self.fit_solid, w.gradv, w.grad_wall, w.fit_flag,
        )  # fmt: skip

    def surface_traction(self, w, loads, rigid_form: bool) -> None:
        """Force and torque of the surface traction on every solid (M12, with M19 or M21)."""
        s = self.sys
        sol = s.solids
        kernel = bd.surface_traction_sums if s.params.dim == 2 else bd.surface_traction_sums_3d
        kernel(
            s.nf, self.solid_end(), s.solid, s.x, sol.center, s.normal, s.ds, s.p, s.params.p0,
            w.grad_wall, sol.kind, sol.omega, s.params.mu, rigid_form,
            1.0 if s.params.viscous_traction == "stress" else 0.0, loads.force_pressure,
            loads.force_viscous, loads.torque_pressure, loads.torque_viscous,
        )  # fmt: skip

    def ghost_forces(self, nl, loads) -> None:
        """Force and torque on every solid as the reaction of its ghosts' pair forces."""
        s = self.sys
        pr = s.params
        sol = s.solids
        kernel = bd.ghost_pair_forces if pr.dim == 2 else bd.ghost_pair_forces_3d
        kernel(
            s.nf, self.solid_end(), s.nf, s.solid, nl.start, nl.nbr, nl.dx, s.vol, s.rho, s.p,
            s.v, pr.mu, pr.h, s.x, sol.center, sol.n, loads.force_pressure, loads.force_viscous,
            loads.torque_pressure, loads.torque_viscous,
        )  # fmt: skip


BACKENDS = {NumbaBackend.name: NumbaBackend}
