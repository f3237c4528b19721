"""Forces on bodies against exact and tabulated Stokes flows, at two or three resolutions each.

    python validation/body_forces.py couette [--gaps 12.5 25 50] [--gradient fitted corrected]
    python validation/body_forces.py array   [--cells 24 36 48] [--gradient fitted corrected]
    python validation/body_forces.py parts   [--gaps 12.5 25]
    python validation/body_forces.py translate [--gaps 12.5 25] [--gradient fitted corrected]
    python validation/body_forces.py momentum  [--diameters 12 24] [--gradient fitted corrected]
    python validation/body_forces.py settle    [--fractions 0.05 0.1 0.2] [--resolutions 12 18 24]
                                               [--end 0.3] [--exchange]

``couette``: a disk of radius R1 = 2 mm turning at Ω = 1 rad/s inside a fixed circular wall of
radius R2 = 4 mm (μ = 0.01 Pa·s, Re = ΩR1(R2 − R1)/ν = 0.4), run to t = 0.4 s (the torque is
steady to 1e-5 from 0.3 s). Exact torque per unit length on the rotor
T = −4πμΩR1²R2²/(R2² − R1²); the outer wall feels −T (walls are not fitted, M20: their
column shows the corrected gradient in the same run). ``--gaps`` are the spacings across
the gap (R2 − R1)/δ.

``array``: a fixed disk at the centre of a periodic square cell of side L = 4 mm at area
fraction c = πR²/L² = 0.2, the fluid driven by a body force g = 0.4 m/s² (μ = 0.1 Pa·s,
Re ≈ 0.03), averaged over t = 0.1–0.2 s (steady from 0.05 s). Two references:
* momentum balance, exact: at steady state the drag equals the body force on the fluid,
  ρ g A_fluid (A_fluid = L² − πR²); the code's fluid has the mass Σ m_i = ρ0 Σ ω_i, whose
  volumes Σ ω_i match A_fluid to the last column's accuracy (M22), so both F/(Σ m g) and
  F/(ρ g A_fluid) are printed;
* Sangani & Acrivos (1982), Table 1: F_cell/(μU) = 51.53 at c = 0.2, with F_cell = ρ g L²
  the force per cell of the pressure-driven problem (the body-force problem's drag plus the
  "buoyancy" ρ g πR² that the mean pressure gradient exerts on the disk) and U the flux
  velocity (the mean over the whole cell, (1 − c) times the fluid's mean).
``--cells`` are the particles across the cell L/δ (D/δ = 0.505 L/δ).

``parts``: the Couette torque of each way of evaluating the traction on the same steady
state (docs/method.md, M19, "the cause of the first-order force"): the exact gradient at the
surface particles (the quadrature alone), the corrected gradient, the fits of degree 2 and
3, each in μ(∇V + ∇Vᵀ)·n and in the rigid-surface form μ(g + (g·n)n) of M21, and the
velocity field's error.

``translate``: the disk of ``couette`` translating at U = 1e-4 m/s inside the fixed wall
(μ = 0.1 Pa·s, c = 0.2 m/s), steady from ≈ 0.6 s; the force at t = 0.8 s (the disk has
moved 0.8e-4 m, 4 % of the gap: the eccentricity changes the drag at second order, by
≈ 2e-3 of it). Exact Stokes drag per unit length of a cylinder translating at the centre of
a cylindrical container, F = 4πμU / (ln k − (k² − 1)/(k² + 1)), k = R2/R1 (Happel & Brenner).

``momentum``: a free, neutrally buoyant disk (D = 2 mm) in a fully periodic 4 mm box with
no gravity, μ = 0.01 Pa·s, c = 0.05 m/s; total momentum of fluid and disk must be
conserved. Two starts: "impulsive" (the disk at 1e-4 m/s in fluid at rest) and "smooth"
(the disk at rest, a band of fluid u_x = 1e-3 exp(−y²/s²) m/s, s = 0.4 mm, periodic in y,
away from the disk). It prints the drift at t = 0.2 s (smooth) or 0.05 s (impulsive) and
the impulses exchanged, separately for pressure and viscosity: what the fluid's equations
gave the fluid, Σ_i m_i(−⟨∇P⟩_i/ρ_i) and Σ_i m_i ν⟨∇²V⟩_i, and what the traction gave the
disk; each pair's sum is that part's share of the drift.

``settle``: the free version of ``array`` — one free disk (ρ_s = 1200 kg/m³) per periodic
square cell of side L = 4 mm at area fraction c, settling from rest under g = 9.81 m/s²
(gravity not in the fluid: the disk gets its buoyant weight W = (ρ_s − ρ_f) V_s g, M13),
μ = 0.1 Pa·s, to t = 0.3 s (≈ 2 L²/ν). A periodic box cannot carry the weight, so the
fluid gets the uniform backflow body force f = −W/(ρ_f V_F), V_F = L² − πR² (M22): the net
external force on fluid + disk is zero and the total momentum must stay zero. At steady
state the traction on the disk is −W, and in the disk's frame the flow is the pressure-driven
flow through a fixed array with F_cell = ρ_f |f| L² = |W|/(1 − c) per cell; the velocity of
Sangani & Acrivos (1982, Table 1) is the superficial velocity of the fluid relative to the
array, U_rel = (1 − c)(⟨u_f⟩ − U_s), ⟨u_f⟩ the fluid's mass-weighted mean. K = F_cell/(μ U_rel)
is compared with 15.56, 24.83, 51.53 at c = 0.05, 0.1, 0.2; averages over t = 0.15–0.3 s.
``--resolutions`` are the targets D/δ; L/δ is the nearest integer to D/δ √(π/(4c)) (a
periodic lattice), so the D/δ printed is the one run. Re = U_rel D/ν ≤ 0.03. ``--exchange``
prints instead the impulses by part (as in ``momentum``) as fractions of the weight's
impulse |W| t, at six times: where the total momentum that should stay zero comes from.

Each prints a markdown table (error per resolution and the observed order between
successive resolutions); docs/validation.md quotes them.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from rigidsph.io.case import Case
from rigidsph.solver.simulation import Simulation

# numerics keys every study's case takes (``--traction`` sets numerics.viscous_traction)
NUMERICS: dict = {}


def _numerics(**keys) -> dict:
    """The numerics of a study's case: ``keys``, then ``--traction``; the "corrected" gradient
    is the paper's traction M19, hence with the Newtonian stress unless ``--traction`` says
    otherwise (docs/method.md, M21)."""
    paper = {"viscous_traction": "stress"} if keys.get("surface_gradient") == "corrected" else {}
    return {**paper, **keys, **NUMERICS}


SA_C02 = 51.53  # Sangani & Acrivos (1982), Table 1, square array, c = 0.2
# Sangani & Acrivos (1982), Table 1, square array: F_cell/(μU) against the area fraction c
SA_SQUARE = {0.05: 15.56, 0.1: 24.83, 0.2: SA_C02}


def couette_case(gap_cells: float, gradient: str, end: float = 0.4) -> dict:
    r1, r2 = 0.002, 0.004
    dx = (r2 - r1) / gap_cells
    side = 2 * r2 + 4 * dx
    return {
        "case": {"name": "annulus"},
        "domain": {"lower": [0.0, 0.0], "upper": [side, side]},
        "curves": [
            {"type": "arc", "center": [side / 2, side / 2], "radius": r2, "start_angle": 0.0,
             "end_angle": 2 * math.pi, "fluid_side": "inside"}
        ],
        "fluid": {"viscosity": 0.01, "sound_speed": 0.05, "density": 1000.0},
        "resolution": {"dx": dx},
        "time": {"end": end},
        "numerics": _numerics(surface_gradient=gradient),
        "bodies": [
            {"name": "rotor", "shape": "disk", "radius": r1, "center": [side / 2, side / 2],
             "motion": "prescribed", "density": 1000.0, "prescribed_velocity": ["0", "0"],
             "prescribed_angular_velocity": "1.0"}
        ],
    }  # fmt: skip


def couette_torque(gap_cells: float, gradient: str) -> dict:
    """Relative errors of the torque on the rotor and on the outer wall at t = 0.4 s."""
    case = couette_case(gap_cells, gradient)
    sim = Simulation(Case.from_dict(case).resolved, None)
    sim.advance(case["time"]["end"])
    st, names = sim.stepper, sim.system.solids.names
    r1, r2, mu, om = 0.002, 0.004, 0.01, 1.0
    exact = -4 * math.pi * mu * om * r1**2 * r2**2 / (r2**2 - r1**2)
    k, kw = names.index("rotor"), names.index("curve0")
    return {
        "rotor": (st.loads.torque_pressure[k] + st.loads.torque_viscous[k]) / exact - 1,
        "wall": -(st.loads.torque_pressure[kw] + st.loads.torque_viscous[kw]) / exact - 1,
    }


def array_case(cells: int, gradient: str, end: float = 0.2) -> dict:
    side = 0.004
    radius = side * math.sqrt(0.2 / math.pi)
    return {
        "case": {"name": "array"},
        "domain": {"lower": [0.0, 0.0], "upper": [side, side], "periodic": [True, True]},
        "fluid": {"viscosity": 0.1, "sound_speed": 2.0, "density": 1000.0,
                  "body_force": [0.4, 0.0]},
        "resolution": {"dx": side / cells},
        "time": {"end": end},
        "numerics": _numerics(surface_gradient=gradient),
        "bodies": [{"name": "disk", "shape": "disk", "radius": radius,
                    "center": [side / 2, side / 2], "motion": "fixed"}],
    }  # fmt: skip


BAND = 0.15  # half-width of the band at the cell boundary, a fraction of L (clear of the disk)


def boundary_band_mean(
    system, axis: int, side: float, centre: float, half_width: float = BAND
) -> float:
    """The mean ``axis`` velocity of the fluid particles within ``half_width`` L of the plane
    normal to ``axis`` half a cell from the disk's centre coordinate ``centre`` (the cell
    boundary seen from the disk: the band holds fluid only, laid and kept at the lattice's
    spacing). It is Q/L, Q the volume flux through a
    cross-section (the same through each, by continuity), to second order: the superficial
    velocity of Sangani & Acrivos. The particles' mass-weighted mean over the whole cell is
    not: each fluid particle carries the same share V_F/N of the fluid's volume (M22),
    including the unsampled layer within about δ/2 of the disk, where the fluid is nearly
    at the disk's velocity, so that mean over-weights the fast fluid by about that layer's
    share of V_F (≈ 5 % at c = 0.2, D/δ = 12)."""
    x = (system.x[: system.nf, axis] - centre) % side
    band = np.abs(x - 0.5 * side) < half_width * side
    return float(system.v[: system.nf][band, axis].mean())


def array_drag(cells: int, gradient: str) -> dict:
    """Momentum balance F/(Σm g) − 1 and the Sangani–Acrivos drag error, averaged over the
    second half of the run (21 samples)."""
    case = array_case(cells, gradient)
    sim = Simulation(Case.from_dict(case).resolved, None)
    s = sim.system
    k = s.solids.names.index("disk")
    g, mu, rho, side = 0.4, 0.1, 1000.0, 0.004
    mf = s.mass[: s.nf].sum()
    force, flux, mean = [], [], []
    for t in np.linspace(case["time"]["end"] / 2, case["time"]["end"], 21):
        sim.advance(t)
        force.append(sim.stepper.loads.force_pressure[k, 0] + sim.stepper.loads.force_viscous[k, 0])
        flux.append(boundary_band_mean(s, 0, side, float(s.solids.center[k, 0])))
        mean.append((s.mass[: s.nf] * s.v[: s.nf, 0]).sum() / mf * (1 - 0.2))
    f, u, um = float(np.mean(force)), float(np.mean(flux)), float(np.mean(mean))
    return {
        "balance": f / (mf * g) - 1,
        "sangani": rho * g * side**2 / (mu * u) / SA_C02 - 1,
        "sangani_mean": rho * g * side**2 / (mu * um) / SA_C02 - 1,
        "fluid_volume": mf / rho / (side**2 * 0.8) - 1,
    }


SETTLE = {"side": 0.004, "mu": 0.1, "rho_f": 1000.0, "rho_s": 1200.0, "g": 9.81}


def settle_cells(fraction: float, diameter_cells: float) -> int:
    """L/δ of the periodic cell (an integer, so that the lattice is periodic) nearest to the
    target D/δ at area fraction ``fraction``."""
    return round(diameter_cells * math.sqrt(math.pi / (4 * fraction)))


def settle_case(fraction: float, cells: int, end: float = 0.3) -> dict:
    """A free disk at the centre of a periodic square cell (``settle``), the fluid carrying the
    backflow body force f = −(ρ_s − ρ_f) V_s g/(ρ_f V_F) that makes the net external force zero."""
    p = SETTLE
    side = p["side"]
    radius = side * math.sqrt(fraction / math.pi)
    v_s, v_f = math.pi * radius**2, side**2 - math.pi * radius**2
    backflow = (p["rho_s"] - p["rho_f"]) * v_s * p["g"] / (p["rho_f"] * v_f)  # upwards
    return {
        "case": {"name": "settling_array"},
        "domain": {"lower": [0.0, 0.0], "upper": [side, side], "periodic": [True, True]},
        "fluid": {"viscosity": p["mu"], "sound_speed": 2.0, "density": p["rho_f"],
                  "body_force": [0.0, backflow]},
        "gravity": {"acceleration": [0.0, -p["g"]], "in_fluid": False},
        "resolution": {"dx": side / cells},
        "time": {"end": end},
        "numerics": _numerics(),
        "bodies": [{"name": "disk", "shape": "disk", "radius": radius,
                    "center": [side / 2, side / 2], "density": p["rho_s"]}],
        "contact": {"enabled": False},
    }  # fmt: skip


def settle_run(cells: int, fraction: float, end: float = 0.3, samples: int = 41) -> dict:
    """Run ``settle_case`` from rest and sample it at ``samples`` times over [0, end]: the
    disk's velocity U_s, the fluid's mean ⟨u_f⟩ = Σ m_i v_i/Σ m_i, the mean u_b of the band
    at the cell boundary (`boundary_band_mean`), the total momentum P = Σ m_i v_i + M U_s and
    the traction on the disk (y components), and the averages over the second half: U_s,
    U_rel = u_b − U_s, K = F_cell/(μ U_rel) against Sangani & Acrivos (and, biased, with
    (1 − c)(⟨u_f⟩ − U_s) for U_rel), traction/(−W) − 1; U_s is taken in the frame of zero total momentum,
    U_s − P/(Σ m_i + M) (the lab frame, were P conserved), with the lab-frame range beside
    it; ``drift`` is max |P(t)|/(M |U_s|) over the run and ``imbalance`` max |P(t)|/(|W| t_end),
    the largest spurious momentum as a fraction of the weight's impulse over the run."""
    p = SETTLE
    case = settle_case(fraction, cells, end)
    sim = Simulation(Case.from_dict(case).resolved, None)
    s = sim.system
    k = s.solids.names.index("disk")
    mass, vol = float(s.solids.mass[k]), float(s.solids.volume[k])
    weight = (mass - p["rho_f"] * vol) * -p["g"]  # buoyant weight, y (M13)
    mf = float(s.mass[: s.nf].sum())
    f_cell = p["rho_f"] * case["fluid"]["body_force"][1] * p["side"] ** 2
    hist = {key: [] for key in ("t", "u_s", "u_f", "u_band", "momentum", "traction")}
    for t in np.linspace(0.0, end, samples):
        if t > 0:
            sim.advance(t)
        ld = sim.stepper.loads
        u_f = float((s.mass[: s.nf] * s.v[: s.nf, 1]).sum()) / mf
        u_s = float(s.solids.velocity[k, 1])
        hist["t"].append(t)
        hist["u_s"].append(u_s)
        hist["u_f"].append(u_f)
        hist["u_band"].append(boundary_band_mean(s, 1, p["side"], float(s.solids.center[k, 1])))
        hist["momentum"].append(mf * u_f + mass * u_s)
        hist["traction"].append(float(ld.force_pressure[k, 1] + ld.force_viscous[k, 1]))
    h = {key: np.array(val) for key, val in hist.items()}
    late = h["t"] >= end / 2
    u_rel = h["u_band"] - h["u_s"]  # the flux velocity relative to the array
    u_mean = (1 - fraction) * (h["u_f"] - h["u_s"])  # from the particles' mean (biased)
    q = np.array_split(u_rel[late], 2)  # the two quarters of the averaging window
    u_star = h["u_s"] - h["momentum"] / (mf + mass)  # in the frame of zero total momentum
    u_s = float(u_star[late].mean())
    k_num = f_cell / (p["mu"] * float(u_rel[late].mean()))
    diameter = 2 * math.sqrt(fraction / math.pi) * p["side"]
    return {
        "cells": cells,
        "diameter_cells": 2 * math.sqrt(fraction / math.pi) * cells,
        "u_s": u_s,
        "u_s_range": (float(h["u_s"][late].min()), float(h["u_s"][late].max())),
        "u_rel": float(u_rel[late].mean()),
        "K": k_num,
        "sangani": k_num / SA_SQUARE[fraction] - 1,
        "sangani_mean": f_cell / (p["mu"] * float(u_mean[late].mean())) / SA_SQUARE[fraction] - 1,
        "steady": float(q[1].mean() / q[0].mean() - 1),
        "traction": float(h["traction"][late].mean()) / -weight - 1,
        "drift": float(np.abs(h["momentum"]).max()) / (mass * abs(u_s)),
        "imbalance": float(np.abs(h["momentum"]).max()) / abs(weight * end),
        "fluid_volume": mf / p["rho_f"] / (p["side"] ** 2 * (1 - fraction)) - 1,
        "reynolds": float(u_rel[late].mean()) * diameter * p["rho_f"] / p["mu"],
        "history": h,
    }


def settle_exchange(cells: int, fraction: float, end: float = 0.3, samples: int = 6) -> list:
    """The y impulses of ``settle_case`` up to ``samples`` times in (0, end], as fractions of
    the weight's impulse |W| t: what the fluid's equations gave the fluid by pressure,
    Σ_i m_i(−⟨∇P⟩_i/ρ_i), and by viscosity, Σ_i m_i ν⟨∇²V⟩_i, what the traction gave the disk
    by part, and the total momentum P (``momentum``'s bookkeeping)."""
    from rigidsph.solver import integrator

    p = SETTLE
    case = settle_case(fraction, cells, end)
    sim = Simulation(Case.from_dict(case).resolved, None)
    s, stepper = sim.system, sim.stepper
    k = s.solids.names.index("disk")
    weight = abs((s.solids.mass[k] - p["rho_f"] * s.solids.volume[k]) * p["g"])
    imp = {"fluid_p": 0.0, "fluid_v": 0.0, "body_p": 0.0, "body_v": 0.0}
    rates = integrator.Stepper._rates

    def recording(stage, dt, t, velocity_done=False):
        rates(stepper, stage, dt, t, velocity_done)
        nf, w_ = s.nf, 0.5 * dt  # Heun: each stage's rate counts half a step
        vol = s.mass[:nf] / s.rho[:nf]
        imp["fluid_p"] += w_ * float(-(vol * stepper.work.gradp[:nf, 0, 1]).sum())
        imp["fluid_v"] += w_ * float(p["mu"] * (vol * stepper.work.lapv[:nf, 1]).sum())
        imp["body_p"] += w_ * float(stepper.loads.force_pressure[k, 1])
        imp["body_v"] += w_ * float(stepper.loads.force_viscous[k, 1])

    stepper._rates = recording
    out = []
    for t in np.linspace(end / samples, end, samples):
        sim.advance(t)
        mom = float((s.mass[: s.nf] * s.v[: s.nf, 1]).sum()) + s.solids.mass[k] * float(
            s.solids.velocity[k, 1]
        )
        row = {key: val / (weight * t) for key, val in imp.items()}
        row.update(t=float(t), momentum=mom / (weight * t))
        out.append(row)
    return out


def _exact_couette_gradient(rel, r1=0.002, r2=0.004, om=1.0):
    """∇V of u_θ = A r + B/r about the axis at the offsets ``rel``: V = (A + B/r²)(−y, x)."""
    a = -om * r1**2 / (r2**2 - r1**2)
    b = om * r1**2 * r2**2 / (r2**2 - r1**2)
    x, y = rel[:, 0], rel[:, 1]
    r2_ = x * x + y * y
    f, fx, fy = a + b / r2_, -2 * b * x / r2_**2, -2 * b * y / r2_**2
    g = np.empty((len(x), 2, 2))
    g[:, 0, 0], g[:, 0, 1] = -y * fx, -f - y * fy
    g[:, 1, 0], g[:, 1, 1] = f + x * fx, x * fy
    return g, a, b


def couette_parts(gap_cells: float) -> dict:
    """Torque errors of the traction's evaluations on one steady state (see ``parts``)."""
    from rigidsph.numerics.dims import dim_tag
    from rigidsph.numerics.neighbours import NeighbourSearch
    from rigidsph.numerics.surface_fit import fitted_gradient_kernel, monomial_exponents

    case = couette_case(gap_cells, "fitted")
    sim = Simulation(Case.from_dict(case).resolved, None)
    sim.advance(case["time"]["end"])
    s, pr = sim.system, sim.system.params
    k = s.solids.names.index("rotor")
    idx = np.nonzero(s.solid == k)[0]
    centre = s.solids.center[k]
    rel, nrm, ds = s.x[idx] - centre, s.normal[idx], s.ds[idx]
    mu, om = 0.01, 1.0
    exact = -4 * math.pi * mu * om * 0.002**2 * 0.004**2 / (0.004**2 - 0.002**2)
    w = om * np.array([[0.0, -1.0], [1.0, 0.0]])

    def torque(g, rigid):
        if rigid:
            gn = np.einsum("iab,ib->ia", g - w, nrm)
            t = mu * (gn + nrm * (gn * nrm).sum(1)[:, None])
        else:
            t = mu * np.einsum("iab,ib->ia", g + g.transpose(0, 2, 1), nrm)
        t = t * ds[:, None]
        return float((rel[:, 0] * t[:, 1] - rel[:, 1] * t[:, 0]).sum()) / exact - 1

    gex, a, b = _exact_couette_gradient(rel)
    nl = NeighbourSearch(2, pr.h).build(s.x)
    grad_b = sim.stepper.work.gradv

    def fit(order):
        out = np.zeros((s.n - s.nf, 2, 2))
        flag = np.zeros(s.n - s.nf, np.int8)
        fitted_gradient_kernel(
            dim_tag(2), s.nf, s.n, s.nf, nl.start, nl.nbr, nl.dx, pr.h, s.v,
            monomial_exponents(2, order), True, s.solid, np.ones(s.solids.n, np.int8),
            grad_b, out, flag,
        )  # fmt: skip
        return out[idx - s.nf]

    xf = s.x[: s.nf] - centre
    r = np.hypot(xf[:, 0], xf[:, 1])
    ut = (-xf[:, 1] * s.v[: s.nf, 0] + xf[:, 0] * s.v[: s.nf, 1]) / r
    inside = (r > 0.002) & (r < 0.004)
    q2, q3 = fit(2), fit(3)
    return {
        "quadrature (exact gradient)": torque(gex, False),
        "corrected, μ(∇V + ∇Vᵀ)·n": torque(grad_b[idx], False),
        "corrected, rigid form": torque(grad_b[idx], True),
        "degree-2 fit, μ(∇V + ∇Vᵀ)·n": torque(q2, False),
        "degree-2 fit, rigid form": torque(q2, True),
        "degree-3 fit, μ(∇V + ∇Vᵀ)·n": torque(q3, False),
        "degree-3 fit, rigid form (default)": torque(q3, True),
        "velocity error max |Δu_θ|/(ΩR1)": float(
            np.abs(ut[inside] - (a * r[inside] + b / r[inside])).max() / (om * 0.002)
        ),
    }


def translate_drag(gap_cells: float, gradient: str, end: float = 0.8) -> float:
    """Relative error of the drag on the translating disk at ``end`` (see ``translate``)."""
    case = couette_case(gap_cells, gradient, end=end)
    case["fluid"].update(viscosity=0.1, sound_speed=0.2)
    case["bodies"][0].update(prescribed_velocity=["1e-4", "0"], prescribed_angular_velocity="0")
    sim = Simulation(Case.from_dict(case).resolved, None)
    sim.advance(end)
    k = sim.system.solids.names.index("rotor")
    ratio = 2.0
    exact = -4 * math.pi * 0.1 * 1e-4 / (math.log(ratio) - (ratio**2 - 1) / (ratio**2 + 1))
    return (
        float(sim.stepper.loads.force_pressure[k, 0] + sim.stepper.loads.force_viscous[k, 0])
        / exact
        - 1
    )


def annulus_pressure_share(ratio: float = 2.0) -> float:
    """The pressure's share of the exact Stokes drag on a cylinder translating at the centre of
    a fixed cylindrical container, k = R2/R1 = ``ratio``: ψ = f(r) sin θ, f = A r³ + B r ln r
    + C r + D/r with f(R1) = U R1, f'(R1) = U, f(R2) = f'(R2) = 0 (u_r = f cos θ/r, u_θ = −f'
    sin θ); p = μ cos θ (8 A r − 2B/r), so the pressure drag is −πμ(8 A R1² − 2B) and the
    viscous one πR1μ(f'' + f'/R1 − f/R1²) at R1 (0.7 at k = 2)."""
    a, b = 1.0, ratio
    f = lambda r: [r**3, r * math.log(r), r, 1 / r]  # noqa: E731
    f1 = lambda r: [3 * r * r, math.log(r) + 1, 1.0, -1 / r**2]  # noqa: E731
    f2 = lambda r: [6 * r, 1 / r, 0.0, 2 / r**3]  # noqa: E731
    c = np.linalg.solve(np.array([f(a), f1(a), f(b), f1(b)]), [a, 1.0, 0.0, 0.0])
    pressure = -math.pi * (8 * c[0] * a * a - 2 * c[1])
    viscous = math.pi * a * (np.dot(f2(a), c) + np.dot(f1(a), c) / a - np.dot(f(a), c) / a**2)
    return pressure / (pressure + viscous)


def split_loads(size: float, study: str) -> dict:
    """The drag's parts (validation/traction_split.py) as fractions of the reference load:
    ``array`` at L/δ = ``size`` against the exact momentum balance Σm g (sampled as in
    ``array``), ``translate`` at (R2 − R1)/δ = ``size`` against the exact drag (the mean of six
    samples over t = 0.7–0.8 s)."""
    sys.path.insert(0, str(Path(__file__).parent))
    from traction_split import totals, traction_parts

    if study == "array":
        case = array_case(int(size), "fitted")
        name, times = "disk", np.linspace(0.1, 0.2, 21)
    else:
        case = couette_case(size, "fitted", end=0.8)
        case["fluid"].update(viscosity=0.1, sound_speed=0.2)
        case["bodies"][0].update(prescribed_velocity=["1e-4", "0"], prescribed_angular_velocity="0")
        name, times = "rotor", np.linspace(0.7, 0.8, 6)
    sim = Simulation(Case.from_dict(case).resolved, None)
    k = sim.system.solids.names.index(name)
    acc = {"pressure": 0.0, "tangential": 0.0, "normal": 0.0}
    for t in times:
        sim.advance(t)
        for key, val in traction_parts(sim, k).items():
            acc[key] += val[0] / times.size
    if study == "array":
        ref = float(sim.system.mass[: sim.system.nf].sum()) * 0.4
    else:
        ref = -4 * math.pi * 0.1 * 1e-4 / (math.log(2.0) - 3.0 / 5.0)
    out = {key: val / ref for key, val in acc.items()}
    out.update({f"total_{key}": val / ref - 1 for key, val in totals(acc).items()})
    return out


def momentum_exchange(diameter_cells: float, gradient: str, start: str) -> dict:
    """Total-momentum drift of a free disk and its fluid, and the impulses by part (see
    ``momentum``), as fractions of the initial momentum."""
    from rigidsph.solver import integrator

    side, radius, mu = 0.004, 0.001, 0.01
    body = {"name": "disk", "shape": "disk", "radius": radius, "center": [side / 2] * 2,
            "density": 1000.0}  # fmt: skip
    if start == "impulsive":
        ux, end = "0", 0.05
        body["velocity"] = [1e-4, 0.0]
    else:
        w = 0.0004
        ux = f"1e-3*(exp(-(y**2)/{w**2}) + exp(-((y-{side})**2)/{w**2}))"
        end = 0.2
    case = {
        "case": {"name": "momentum"},
        "domain": {"lower": [0.0, 0.0], "upper": [side, side], "periodic": [True, True]},
        "fluid": {"viscosity": mu, "sound_speed": 0.05, "density": 1000.0,
                  "initial_velocity": [ux, "0"]},
        "resolution": {"dx": 2 * radius / diameter_cells},
        "time": {"end": end},
        "numerics": _numerics(surface_gradient=gradient),
        "bodies": [body],
        "contact": {"enabled": False},
    }  # fmt: skip
    sim = Simulation(Case.from_dict(case).resolved, None)
    s = sim.system
    k = s.solids.names.index("disk")
    mass = s.solids.mass[k]
    imp = {"fluid_p": 0.0, "fluid_v": 0.0, "body_p": 0.0, "body_v": 0.0}
    stepper = sim.stepper
    rates = integrator.Stepper._rates

    def recording(stage, dt, t, velocity_done=False):
        rates(stepper, stage, dt, t, velocity_done)
        nf, w_ = s.nf, 0.5 * dt  # Heun: each stage's rate counts half a step
        vol = s.mass[:nf] / s.rho[:nf]
        imp["fluid_p"] += w_ * float(-(vol * stepper.work.gradp[:nf, 0, 0]).sum())
        imp["fluid_v"] += w_ * float(mu * (vol * stepper.work.lapv[:nf, 0]).sum())
        imp["body_p"] += w_ * float(stepper.loads.force_pressure[k, 0])
        imp["body_v"] += w_ * float(stepper.loads.force_viscous[k, 0])

    stepper._rates = recording

    def total():
        return mass * s.solids.velocity[k, 0] + float((s.mass[: s.nf] * s.v[: s.nf, 0]).sum())

    p0 = total()
    sim.advance(end)
    out = {key: val / p0 for key, val in imp.items()}
    out["drift"] = total() / p0 - 1
    return out


def _order(errs, sizes):
    out = ["–"]
    for a in range(1, len(errs)):
        e0, e1 = abs(errs[a - 1]), abs(errs[a])
        out.append(
            f"{math.log(e0 / e1) / math.log(sizes[a] / sizes[a - 1]):.2f}" if e1 > 0 else "–"
        )
    return out


def _timed(study, sizes, *args):
    """(size, study(size, *args), wall seconds) for each size of a resolution series."""
    rows = []
    for n in sizes:
        t0 = time.perf_counter()
        rows.append((n, study(n, *args), time.perf_counter() - t0))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--traction", choices=("stress", "flux"),
                    help="numerics.viscous_traction of every run (default: the case default)")  # fmt: skip
    sub = ap.add_subparsers(dest="study", required=True)
    c = sub.add_parser("couette")
    c.add_argument("--gaps", type=float, nargs="+", default=[12.5, 25.0, 50.0])
    c.add_argument("--gradient", nargs="+", default=["fitted", "corrected"])
    a = sub.add_parser("array")
    a.add_argument("--cells", type=int, nargs="+", default=[24, 36, 48])
    a.add_argument("--gradient", nargs="+", default=["fitted", "corrected"])
    tr = sub.add_parser("translate")
    tr.add_argument("--gaps", type=float, nargs="+", default=[12.5, 25.0])
    tr.add_argument("--gradient", nargs="+", default=["fitted", "corrected"])
    mo = sub.add_parser("momentum")
    mo.add_argument("--diameters", type=float, nargs="+", default=[12.0, 24.0])
    mo.add_argument("--gradient", nargs="+", default=["fitted", "corrected"])
    se = sub.add_parser("settle")
    se.add_argument("--fractions", type=float, nargs="+", default=[0.05, 0.1, 0.2])
    se.add_argument("--resolutions", type=float, nargs="+", default=[12.0, 18.0, 24.0])
    se.add_argument("--end", type=float, default=0.3)
    se.add_argument("--exchange", action="store_true",
                    help="the impulses by part over time instead (settle_exchange)")  # fmt: skip
    sp = sub.add_parser("split")
    sp.add_argument("--cells", type=int, nargs="*", default=[24, 28, 32, 36])
    sp.add_argument("--gaps", type=float, nargs="*", default=[12.5, 25.0])
    pa = sub.add_parser("parts")
    pa.add_argument("--gaps", type=float, nargs="+", default=[12.5, 25.0])
    args = ap.parse_args(argv)
    if args.traction:
        NUMERICS["viscous_traction"] = args.traction
    if args.study == "split":
        share = annulus_pressure_share()
        print("| flow | size | pressure | viscous, tangential | viscous, normal (exact 0) | "
              "stress traction | flux traction | wall time |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|")
        for study, sizes, label in (
            ("array", args.cells, "L/δ"),
            ("translate", args.gaps, "gap/δ"),
        ):
            for n, e, wt in _timed(split_loads, sizes, study):
                ref = "" if study == "array" else f" (exact {share:.4f})"
                tan = "" if study == "array" else f" (exact {1 - share:.4f})"
                print(f"| {study} | {label} {n:g} | {e['pressure']:.4f}{ref} | "
                      f"{e['tangential']:.4f}{tan} | {e['normal']:+.4f} | "
                      f"{100 * e['total_stress']:+.2f} % | {100 * e['total_flux']:+.2f} % | "
                      f"{wt:.0f} s |", flush=True)  # fmt: skip
        return
    if args.study == "translate":
        print("| gradient | (R2 − R1)/δ | drag error at t = 0.8 s | order | wall time |")
        print("|---|---|---|---|---|")
        for grad in args.gradient:
            rows = _timed(translate_drag, args.gaps, grad)
            for (n, e, wt), o in zip(rows, _order([r[1] for r in rows], args.gaps), strict=True):
                print(f"| {grad} | {n:g} | {100 * e:+.3f} % | {o} | {wt:.0f} s |", flush=True)
        return
    if args.study == "momentum":
        print("| start | gradient | D/δ | drift | order | fluid: pressure, viscous | "
              "disk: pressure, viscous | sums: pressure, viscous | wall time |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|")
        for start in ("smooth", "impulsive"):
            for grad in args.gradient:
                rows = _timed(momentum_exchange, args.diameters, grad, start)
                orders = _order([r[1]["drift"] for r in rows], args.diameters)
                for (n, e, wt), o in zip(rows, orders, strict=True):
                    print(
                        f"| {start} | {grad} | {n:g} | {100 * e['drift']:+.2f} % | {o} | "
                        f"{100 * e['fluid_p']:+.1f} %, {100 * e['fluid_v']:+.1f} % | "
                        f"{100 * e['body_p']:+.1f} %, {100 * e['body_v']:+.1f} % | "
                        f"{100 * (e['fluid_p'] + e['body_p']):+.2f} %, "
                        f"{100 * (e['fluid_v'] + e['body_v']):+.2f} % | {wt:.0f} s |",
                        flush=True,
                    )
        return
    if args.study == "settle" and args.exchange:
        print("| c | L/δ | D/δ | t (s) | P/(W t) | fluid: pressure, viscous | "
              "disk: pressure, viscous | sums: pressure, viscous |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|")
        for c in args.fractions:
            for d in args.resolutions:
                n = settle_cells(c, d)
                for e in settle_exchange(n, c, args.end):
                    print(
                        f"| {c:g} | {n} | {2 * math.sqrt(c / math.pi) * n:.1f} | {e['t']:.2f} | "
                        f"{100 * e['momentum']:+.2f} % | "
                        f"{100 * e['fluid_p']:+.1f} %, {100 * e['fluid_v']:+.1f} % | "
                        f"{100 * e['body_p']:+.1f} %, {100 * e['body_v']:+.1f} % | "
                        f"{100 * (e['fluid_p'] + e['body_p']):+.2f} %, "
                        f"{100 * (e['fluid_v'] + e['body_v']):+.2f} % |",
                        flush=True,
                    )
        return
    if args.study == "settle":
        print("| c | L/δ | D/δ | U_s (m/s) | lab-frame U_s range (m/s) | Re | K = F_cell/(μU_rel) | "
              "reference | error | order | error with U_rel from the particles' mean | "
              "U_rel change, last two quarters | "
              "traction/weight − 1 | P_max/(M U_s) | P_max/(W t_end) | wall time |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in args.fractions:
            cells = [settle_cells(c, n) for n in args.resolutions]
            rows = _timed(settle_run, cells, c, args.end)
            orders = _order([r[1]["sangani"] for r in rows], [r[1]["diameter_cells"] for r in rows])
            for (n, e, wt), o in zip(rows, orders, strict=True):
                lo, hi = e["u_s_range"]
                print(f"| {c:g} | {n} | {e['diameter_cells']:.1f} | {e['u_s']:.4e} | "
                      f"{lo:.3e} to {hi:.3e} | {e['reynolds']:.3f} | {e['K']:.2f} | "
                      f"{SA_SQUARE[c]:.2f} | {100 * e['sangani']:+.2f} % | {o} | "
                      f"{100 * e['sangani_mean']:+.2f} % | {100 * e['steady']:+.2f} % | {100 * e['traction']:+.2f} % | "
                      f"{e['drift']:.2f} | {100 * e['imbalance']:.2f} % | {wt:.0f} s |",
                      flush=True)  # fmt: skip
        return
    if args.study == "parts":
        res = [couette_parts(n) for n in args.gaps]
        print("| evaluation | " + " | ".join(f"(R2 − R1)/δ = {n:g}" for n in args.gaps) + " |")
        print("|---|" + "---|" * len(args.gaps))
        for key in res[0]:
            if key.startswith("velocity"):
                print(f"| {key} | " + " | ".join(f"{r[key]:.1e}" for r in res) + " |")
            else:
                print(f"| {key} | " + " | ".join(f"{100 * r[key]:+.3f} %" for r in res) + " |")
        return
    if args.study == "couette":
        print(
            "| gradient | (R2 − R1)/δ | rotor torque error | order | outer wall (not fitted) | order | wall time |"
        )
        print("|---|---|---|---|---|---|---|")
        for grad in args.gradient:
            rows = _timed(couette_torque, args.gaps, grad)
            o1 = _order([r[1]["rotor"] for r in rows], [r[0] for r in rows])
            o2 = _order([r[1]["wall"] for r in rows], [r[0] for r in rows])
            for (n, e, wt), a1, a2 in zip(rows, o1, o2, strict=True):
                print(f"| {grad} | {n:g} | {100 * e['rotor']:+.3f} % | {a1} | "
                      f"{100 * e['wall']:+.3f} % | {a2} | {wt:.0f} s |", flush=True)  # fmt: skip
    else:
        print("| gradient | L/δ | D/δ | F/(Σm g) − 1 | F/(ρ g A_fluid) − 1 | order | "
              "F_cell/(μU) vs 51.53, U the flux at the cell boundary | order | "
              "the same with U from the particles' mean velocity | "
              "Σ particle volumes vs A_fluid | wall time |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for grad in args.gradient:
            rows = _timed(array_drag, args.cells, grad)
            phys = [(1 + r[1]["balance"]) * (1 + r[1]["fluid_volume"]) - 1 for r in rows]
            o1 = _order(phys, [r[0] for r in rows])
            o2 = _order([r[1]["sangani"] for r in rows], [r[0] for r in rows])
            for (n, e, wt), ph, a1, a2 in zip(rows, phys, o1, o2, strict=True):
                dd = 2 * math.sqrt(0.2 / math.pi) * n
                print(f"| {grad} | {n} | {dd:.1f} | {100 * e['balance']:+.2f} % | "
                      f"{100 * ph:+.2f} % | {a1} | "
                      f"{100 * e['sangani']:+.2f} % | {a2} | {100 * e['sangani_mean']:+.2f} % | "
                      f"{100 * e['fluid_volume']:+.2f} % | {wt:.0f} s |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
