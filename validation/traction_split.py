"""The parts of the traction on one body, for the split studies of validation/body_forces.py
(``split``) and validation/sphere3d.py (its translating sphere); docs/method.md, M21.

At a no-slip rigid surface the velocity relative to the body's rigid motion has the gradient
g ⊗ n, g = (∇V − W)·n (M21), and its normal part g·n = ∂u_n/∂n is the divergence of the
flow at the wall: zero for the exact incompressible flow. The viscous load splits into

    tangential  Σ_b μ (g_b − (g_b·n_b) n_b) Δs_b,
    normal      Σ_b 2 μ (g_b·n_b) n_b Δs_b        (the "stress" traction, μ(∇V + ∇Vᵀ)·n),

so that the "stress" traction is pressure + tangential + normal and the "flux" traction
μ(∇V − W)·n is pressure + tangential + normal/2, from the same run: the flow of a fixed or
prescribed body does not depend on how its load is evaluated.
"""

from __future__ import annotations

import numpy as np


def traction_parts(sim, body: int) -> dict:
    """The pressure, tangential and normal viscous loads (force vectors) on ``body`` after
    the last step of ``sim`` (a `Simulation`); the gradient is the one the traction used
    (``work.grad_wall``, M20 for bodies)."""
    s, w = sim.system, sim.stepper.work
    mu = s.params.mu
    rows = np.flatnonzero(s.solid[s.nf :] == body)
    i = s.nf + rows
    n, ds = s.normal[i], s.ds[i]
    g = np.einsum("kab,kb->ka", w.grad_wall[rows], n)
    om = np.asarray(s.solids.omega[body], dtype=float)
    if s.params.dim == 2:  # W·n = Ω J n = Ω (−n_y, n_x)
        g -= float(om) * np.stack([-n[:, 1], n[:, 0]], axis=1)
    else:
        g -= np.cross(om, n)
    gn = (g * n).sum(1)
    tangential = mu * (g - gn[:, None] * n)
    return {
        "pressure": np.array(sim.stepper.loads.force_pressure[body], dtype=float),
        "tangential": (tangential * ds[:, None]).sum(0),
        "normal": (2.0 * mu * gn[:, None] * n * ds[:, None]).sum(0),
    }


def totals(parts: dict) -> dict:
    """The load of each traction (M21) from the parts."""
    p, t, n = parts["pressure"], parts["tangential"], parts["normal"]
    return {"stress": p + t + n, "flux": p + t + 0.5 * n}
