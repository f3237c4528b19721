"""3-D fluid validation of rigidsph against exact solutions (docs/validation.md, "3-D flows").

    python validation/fluid3d.py                     # full study -> docs/validation/ (~2 h
                                                     #   on one core; better: --only, in parallel)
    python validation/fluid3d.py --quick             # coarse subset -> runs/validation3d_quick/
    python validation/fluid3d.py --only duct beltrami [--out DIR]   # merges into the JSON there
    python validation/fluid3d.py --only growth       # the tank's growing mode (~2 min)
    python validation/fluid3d.py --json FILE         # also write the results to FILE
    python validation/fluid3d.py --replot            # figures and tables from the saved results

Studies (``--only`` names), each at three resolutions with the observed order:

* ``tank``: the bundled hydrostatic tank as a closed 1 cm cube (walls on all six sides, gravity
  along −y), 10³, 15³ and 20³ fluid particles for 0.05 s: pressure against the EOS-consistent
  law of validation/fluid.py (``hydrostatic_p_exact``) at the fluid and the wall particles;
* ``plates``: start-up plane Poiseuille and Couette flow (the bundled 2-D cases extended in z,
  periodic in x and z) at 10, 20 and 40 particles across: L∞ error of u against the series of
  validation/fluid.py (``poiseuille_u``, ``couette_u``) over the peak velocity;
* ``duct``: start-up and steady flow in the bundled square duct (walls on four sides,
  periodic in x) at 10, 20 and 40 across: L∞ error of u against :func:`duct_u` over the
  exact peak (the centreline value 0.0737 F a²/ν);
* ``beltrami``: the bundled decaying ABC flow in the periodic cube at 16³, 24³ and 32³: the
  decay rate of the projection on the initial field against ν k²;
* ``noise``: the modified continuity equation's pressure-noise reduction (the RMS of
  ``highpass_pressure`` of validation/fluid.py), with and without it, in the duct and the
  Beltrami box.

* ``growth`` (only when named): the tank's growing mode at 10³, one key changed at a time.

The single-layer walls are the default; the static-ghost baseline is run beside them in the
tank (10³, 15³), between the plates (10, 20, 40) and in the duct (10, 20). Every run uses one Numba thread and the bundled cases
changed only by the overrides stored with its results (``--set`` keys of ``rigidsph run``).
Writes ``fluid3d_results.json`` and the ``*_3d.png`` figures into the output folder and prints
a Markdown table (:func:`markdown`). The module is import-safe: tests/test_fluid3d.py uses its
exact solutions, measures and runners.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "validation"
QUICK_OUT = ROOT / "runs" / "validation3d_quick"


def _fluid2d():
    """validation/fluid.py, loaded once under the name the 2-D tests use."""
    name = "rigidsph_validation_fluid"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("fluid.py"))
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


F2 = _fluid2d()
poiseuille_u = F2.poiseuille_u
couette_u = F2.couette_u
hydrostatic_p_exact = F2.hydrostatic_p_exact
hydrostatic_p_linear = F2.hydrostatic_p_linear
highpass_pressure = F2.highpass_pressure
observed_order = F2.observed_order
rms = F2.rms
load_case = F2.load_case
_fmt_overrides = F2._fmt_overrides

PLATE_TIMES = (0.0225, 0.045, 0.1125, 0.5)  # s; 0.5 s: the first mode at e^{−π²/2} = 0.7 %
DUCT_TIMES = (0.025, 0.05, 0.125, 0.5)  # s; 0.5 s: the slowest mode at e^{−π²} = 5e-5
TANK_T_END = 0.05  # s: 25 sound crossings of the tank (H/c = 2 ms)
BELTRAMI_T_END = 0.5  # s: the amplitude falls to e^{−νk²t} = 0.82
BELTRAMI_SAMPLE = 0.025  # s
PERIODIC_WIDTH = 8  # periodic extents (x between the plates and along the duct, z) in dx


# ================================================================ exact solutions
def duct_u_steady(y, z, F, a, b, nu, n_terms=4000):
    """Steady flow in the duct 0 < y < a, 0 < z < b driven by the body force F along x,
    ν ∇²u = −F with u = 0 on the walls, as the single series

    u = F y (a − y)/(2ν) − (4 F a²/(ν π³)) Σ_{odd n} n⁻³ sin(nπy/a) cosh(nπ(z − b/2)/a)/cosh(nπb/(2a)).

    The cosh ratio is evaluated as e^{|ζ|−β}(1 + e^{−2|ζ|})/(1 + e^{−2β}) (no overflow). The terms
    fall as n⁻³ (at the walls z = 0, b; faster inside): the omitted tail is below
    (4 F a²/(ν π³)) / (4 (2 n_terms)²) = 5e-10 F a²/ν for 4000 terms, 7e-9 of the peak.
    """
    y = np.asarray(y, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    n = (2.0 * np.arange(n_terms) + 1.0)[:, None]
    zeta = np.abs(n * math.pi * (z[None, :] - 0.5 * b) / a)
    beta = n * math.pi * b / (2.0 * a)
    ratio = np.exp(zeta - beta) * (1.0 + np.exp(-2.0 * zeta)) / (1.0 + np.exp(-2.0 * beta))
    series = (np.sin(n * math.pi * y[None, :] / a) * ratio / n**3).sum(axis=0)
    return F * y * (a - y) / (2.0 * nu) - 4.0 * F * a * a / (nu * math.pi**3) * series


def duct_u_double(y, z, t, F, a, b, nu, n_terms=200):
    """The double series of the start-up duct flow from rest (u = 0 at t = 0):

    u = Σ_{odd n, m} 16 F /(ν π² n m λ_nm) (1 − e^{−ν λ_nm t}) sin(nπy/a) sin(mπz/b),
    λ_nm = (nπ/a)² + (mπ/b)²,

    from expanding the forcing 1 = Σ 16/(π² n m) sin sin over the odd modes; ``t = None`` is the
    steady limit. That sums to :func:`duct_u_steady`, but slowly (terms ~ 1/(n m (n² + m²)));
    :func:`duct_u` uses the double series for the transient part only. ``n_terms`` odd values
    of n and of m.
    """
    y = np.asarray(y, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    k = 2.0 * np.arange(n_terms) + 1.0
    sy = np.sin(k[:, None] * math.pi * y[None, :] / a)  # (n, P)
    sz = np.sin(k[:, None] * math.pi * z[None, :] / b)  # (m, P)
    lam = (k[:, None] * math.pi / a) ** 2 + (k[None, :] * math.pi / b) ** 2
    coef = 16.0 * F / (nu * math.pi**2 * k[:, None] * k[None, :] * lam)
    if t is not None:
        coef = coef * (-np.expm1(-nu * lam * t))
    return np.einsum("nm,np,mp->p", coef, sy, sz)


def duct_u(y, z, t, F, a, b, nu, n_transient=60):
    """Start-up flow from rest in the duct 0 < y < a, 0 < z < b (body force F along x, no-slip
    walls):

    u(y, z, t) = u_s(y, z) − Σ_{odd n, m} 16 F/(ν π² n m λ_nm) e^{−ν λ_nm t} sin(nπy/a) sin(mπz/b),

    u_s the steady :func:`duct_u_steady`, λ_nm = (nπ/a)² + (mπ/b)². For t > 0 the transient
    terms fall as e^{−ν λ_nm t}: with 60 odd values each the first omitted one is below
    e^{−ν π² 119² t/a²} < 1e-30 of the first for ν t/a² ≥ 5e-3 (t ≥ 5 ms here); ``t = None``
    gives the steady flow.
    """
    us = duct_u_steady(y, z, F, a, b, nu)
    if t is None:
        return us
    y = np.asarray(y, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    k = 2.0 * np.arange(n_transient) + 1.0
    sy = np.sin(k[:, None] * math.pi * y[None, :] / a)
    sz = np.sin(k[:, None] * math.pi * z[None, :] / b)
    lam = (k[:, None] * math.pi / a) ** 2 + (k[None, :] * math.pi / b) ** 2
    coef = 16.0 * F / (nu * math.pi**2 * k[:, None] * k[None, :] * lam) * np.exp(-nu * lam * t)
    return us - np.einsum("nm,np,mp->p", coef, sy, sz)


def duct_peak(F, a, nu):
    """Steady centreline velocity of the square duct of side a: (1/8 − (4/π³) Σ_{odd n}
    (−1)^((n−1)/2) n⁻³ / cosh(nπ/2)) F a²/ν = 0.073671 F a²/ν."""
    return float(duct_u_steady(np.array([0.5 * a]), np.array([0.5 * a]), F, a, a, nu)[0])


def abc_field(x, L):
    """The bundled Beltrami case's initial velocity (A = B = C = 1, k = 2π/L):
    (sin kz + cos ky, sin kx + cos kz, sin ky + cos kx). An exact Navier–Stokes solution:
    ∇×u = k u, so u·∇u = ∇|u|²/2 and u(t) = u(0) e^{−νk²t}, P = P0 − ρ|u|²/2."""
    k = 2.0 * math.pi / L
    X, Y, Z = (k * x[:, 0], k * x[:, 1], k * x[:, 2])
    return np.stack([np.sin(Z) + np.cos(Y), np.sin(X) + np.cos(Z), np.sin(Y) + np.cos(X)], axis=1)


# ================================================================ helpers
def _simulation(resolved: dict):
    return F2._simulation(resolved)


def _err_msg(exc) -> str:
    return str(exc)[:400]


def plates_overrides(
    flow: str, n_across: int, boundary: str = "single_layer", modified_continuity: bool = True
) -> dict:
    """The bundled 2-D ``poiseuille``/``couette`` case in 3-D: plates y = 0 and L, periodic in x
    and z, both 8 dx wide (the validator's minimum; neither enters the 1-D solution)."""
    base = load_case(flow)
    L = base["domain"]["upper"][1] - base["domain"]["lower"][1]
    dx = L / n_across
    w = PERIODIC_WIDTH * dx
    ov: dict = {
        "case.dimension": 3,
        "domain.lower": [0.0, 0.0, 0.0],
        "domain.upper": [w, L, w],
        "domain.periodic": [True, False, True],
        "gravity.acceleration": [0.0, 0.0, 0.0],
        "resolution.dx": dx,
        "numerics.boundary": boundary,
        "numerics.modified_continuity": modified_continuity,
    }
    if flow == "poiseuille":
        ov["fluid.body_force"] = [base["fluid"]["body_force"][0], 0.0, 0.0]
    else:
        ov["domain.wall_velocity"] = {"top": [base["domain"]["wall_velocity"]["top"][0], 0.0, 0.0]}
    return ov


def duct_overrides(n_across: int, boundary: str = "single_layer", mc: bool = True) -> dict:
    """The bundled duct at n particles across its side a; its periodic length is 8 dx."""
    base = load_case("duct")
    a = base["domain"]["upper"][1] - base["domain"]["lower"][1]
    dx = a / n_across
    up = list(base["domain"]["upper"])
    up[0] = base["domain"]["lower"][0] + PERIODIC_WIDTH * dx
    return {
        "resolution.dx": dx,
        "domain.upper": up,
        "numerics.boundary": boundary,
        "numerics.modified_continuity": mc,
    }


def tank_overrides(n_cells: int, boundary: str = "single_layer", mc: bool = True) -> dict:
    """The bundled hydrostatic tank as a closed cube (walls on all six sides, the default of a
    box without ``domain.walls``), gravity along −y, n_cells particles per side."""
    base = load_case("hydrostatic")
    H = base["domain"]["upper"][1] - base["domain"]["lower"][1]
    return {
        "case.dimension": 3,
        "domain.lower": [0.0, 0.0, 0.0],
        "domain.upper": [H, H, H],
        "gravity.acceleration": [0.0, base["gravity"]["acceleration"][1], 0.0],
        "resolution.dx": H / n_cells,
        "numerics.boundary": boundary,
        "numerics.modified_continuity": mc,
    }


def _fmt(ov: dict) -> str:
    """The overrides as ``--set`` options of ``rigidsph run``."""

    def val(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list | tuple):
            return "[" + ",".join(val(e) for e in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    parts = []
    for k, v in ov.items():
        if isinstance(v, dict):
            parts += [f"--set {k}.{kk}={val(vv)}" for kk, vv in v.items()]
        else:
            parts.append(f"--set {k}={v if isinstance(v, str) else val(v)}")
    return " ".join(parts)


# ================================================================ runners
def run_plates(
    flow: str,
    n_across: int,
    boundary: str = "single_layer",
    modified_continuity: bool = True,
    times=PLATE_TIMES,
    keep_profiles: bool = False,
) -> dict:
    """Start-up Poiseuille or Couette flow between plates in 3-D (:func:`plates_overrides`).

    At each of ``times``: the L∞ error of u over the fluid particles divided by the peak
    (F L²/(8ν) resp. V0), and the largest |v_y|, |v_z| (zero exactly)."""
    from rigidsph.io.errors import SimulationError

    ov = plates_overrides(flow, n_across, boundary, modified_continuity)
    r = load_case(flow, ov)
    y0, y1 = r["domain"]["lower"][1], r["domain"]["upper"][1]
    L = y1 - y0
    nu = r["fluid"]["viscosity"] / r["fluid"]["density"]
    if flow == "poiseuille":
        F = r["fluid"]["body_force"][0]
        peak = F * L * L / (8.0 * nu)

        def exact(y, t):
            return poiseuille_u(y - y0, t, F, L, nu)
    else:
        V0 = r["domain"]["wall_velocity"]["top"][0]
        peak = V0

        def exact(y, t):
            return couette_u(y - y0, t, V0, L, nu)

    t_wall = time.perf_counter()
    sim = _simulation(r)
    s = sim.system
    nf = s.nf
    out = {
        "flow": flow,
        "n_across": n_across,
        "dx": r["resolution"]["dx"],
        "boundary": boundary,
        "modified_continuity": modified_continuity,
        "overrides": _fmt(ov),
        "fluid_particles": nf,
        "solid_particles": s.n - nf,
        "peak_velocity": peak,
        "times": [],
        "linf_over_peak": [],
        "max_cross_velocity": [],
        "failed": None,
        "profiles": {},
    }
    try:
        for t in times:
            sim.advance(t)
            y = s.x[:nf, 1]
            u = s.v[:nf, 0]
            out["times"].append(float(t))
            out["linf_over_peak"].append(float(np.abs(u - exact(y, t)).max() / peak))
            out["max_cross_velocity"].append(float(np.abs(s.v[:nf, 1:]).max()))
            if keep_profiles:
                out["profiles"][f"{t:g}"] = {"y": y.tolist(), "u": u.tolist()}
    except SimulationError as exc:
        out["failed"] = _err_msg(exc)
    out["inside"] = bool(np.all((s.x[:nf, 1] > y0) & (s.x[:nf, 1] < y1)))
    out["steps"] = sim.step_count
    out["t_reached"] = sim.t
    out["wall_s"] = time.perf_counter() - t_wall
    return out


def run_duct(
    n_across: int,
    boundary: str = "single_layer",
    modified_continuity: bool = True,
    times=DUCT_TIMES,
    keep_profiles: bool = False,
    noise: bool = False,
) -> dict:
    """Start-up flow from rest in the bundled square duct (:func:`duct_overrides`).

    At each of ``times``: ``linf_over_peak``, the L∞ error of u over the fluid particles against
    :func:`duct_u` divided by the steady centreline velocity; ``linf_edge_over_peak`` the same
    over the fluid particles within 2 dx of two walls (next to the edges); the largest |v_y|,
    |v_z|; with ``noise`` the RMS of the high-pass pressure (``rms_hf``) and of P minus its mean
    (the exact P is uniform)."""
    from rigidsph.io.errors import SimulationError

    ov = duct_overrides(n_across, boundary, modified_continuity)
    r = load_case("duct", ov)
    lo = np.asarray(r["domain"]["lower"])
    up = np.asarray(r["domain"]["upper"])
    a, b = up[1] - lo[1], up[2] - lo[2]
    nu = r["fluid"]["viscosity"] / r["fluid"]["density"]
    F = r["fluid"]["body_force"][0]
    peak = duct_peak(F, a, nu)
    dx = r["resolution"]["dx"]
    t_wall = time.perf_counter()
    sim = _simulation(r)
    s = sim.system
    nf = s.nf
    pr = s.params
    out = {
        "n_across": n_across,
        "dx": dx,
        "boundary": boundary,
        "modified_continuity": modified_continuity,
        "overrides": _fmt(ov),
        "fluid_particles": nf,
        "solid_particles": s.n - nf,
        "peak_velocity": peak,
        "times": [],
        "linf_over_peak": [],
        "linf_edge_over_peak": [],
        "max_cross_velocity": [],
        "rms_hf": [],
        "rms_p": [],
        "failed": None,
        "profiles": {},
    }
    try:
        for t in times:
            sim.advance(t)
            y = s.x[:nf, 1] - lo[1]
            z = s.x[:nf, 2] - lo[2]
            u = s.v[:nf, 0]
            err = np.abs(u - duct_u(y, z, t, F, a, b, nu))
            dy = np.minimum(y, a - y)
            dz = np.minimum(z, b - z)
            edge = (dy < 2 * dx) & (dz < 2 * dx)
            out["times"].append(float(t))
            out["linf_over_peak"].append(float(err.max() / peak))
            out["linf_edge_over_peak"].append(float(err[edge].max() / peak))
            out["max_cross_velocity"].append(float(np.abs(s.v[:nf, 1:]).max()))
            if noise:
                p = s.p[:nf]
                out["rms_hf"].append(rms(highpass_pressure(s.x[:nf], p, pr.h, pr.box)))
                out["rms_p"].append(rms(p - p.mean()))
            if keep_profiles:
                out["profiles"][f"{t:g}"] = {"y": y.tolist(), "z": z.tolist(), "u": u.tolist()}
    except SimulationError as exc:
        out["failed"] = _err_msg(exc)
    out["inside"] = bool(np.all((s.x[:nf, 1:] > lo[None, 1:]) & (s.x[:nf, 1:] < up[None, 1:])))
    out["steps"] = sim.step_count
    out["t_reached"] = sim.t
    out["wall_s"] = time.perf_counter() - t_wall
    return out


def run_tank(
    n_cells: int,
    boundary: str = "single_layer",
    modified_continuity: bool = True,
    t_end: float = TANK_T_END,
    n_records: int = 10,
) -> dict:
    """The closed hydrostatic cube (:func:`tank_overrides`) at rest for ``t_end`` seconds.

    Per record (``n_records``): max |P − P_exact| / (ρ0 g H) over the fluid, the face-wall, the
    edge and the corner particles (P_exact the EOS-consistent law of validation/fluid.py,
    ``hydrostatic_p_exact``); the same against the linear law ρ0 g (H − y) for the fluid;
    ``offset``, the fluid mean of P − P_exact; the largest |V|; whether the fluid is inside."""
    from rigidsph.io.errors import SimulationError

    ov = tank_overrides(n_cells, boundary, modified_continuity)
    r = load_case("hydrostatic", ov)
    lo, up = np.asarray(r["domain"]["lower"]), np.asarray(r["domain"]["upper"])
    H = up[1] - lo[1]
    rho0, c = r["fluid"]["density"], r["fluid"]["sound_speed"]
    p0 = r["fluid"]["background_pressure"]
    g = -r["gravity"]["acceleration"][1]
    scale = rho0 * g * H
    t_wall = time.perf_counter()
    sim = _simulation(r)
    s = sim.system
    nf = s.nf
    dx = r["resolution"]["dx"]
    # solid particles by the number of walls they lie on (1 face, 2 edge, 3 corner); ghosts: 0
    xs = s.x[nf:]
    on = (np.abs(xs - lo) < 1e-9 * dx) | (np.abs(xs - up) < 1e-9 * dx)
    n_on = on.sum(axis=1)
    out = {
        "n_cells": n_cells,
        "dx": dx,
        "boundary": boundary,
        "modified_continuity": modified_continuity,
        "overrides": _fmt(ov),
        "fluid_particles": nf,
        "solid_particles": s.n - nf,
        "sound_speed": c,
        "rho_g_H": scale,
        "history": [],
        "failed": None,
    }

    def worst(d, mask):
        return float(np.abs(d[mask]).max() / scale) if mask.any() else 0.0

    def record():
        y = s.x[:, 1] - lo[1]
        d = s.p - hydrostatic_p_exact(y, H, rho0, g, c, p0)
        dl = s.p[:nf] - hydrostatic_p_linear(y[:nf], H, rho0, g, p0)
        ds = d[nf:]
        out["history"].append(
            {
                "step": sim.step_count,
                "t": sim.t,
                "err_fluid": worst(d[:nf], np.ones(nf, bool)),
                "err_face": worst(ds, n_on == 1),
                "err_edge": worst(ds, n_on == 2),
                "err_corner": worst(ds, n_on == 3),
                "err_solid": worst(ds, np.ones(ds.size, bool)),
                "err_linear_fluid": float(np.abs(dl).max() / scale),
                "offset": float(d[:nf].mean() / scale),
                "max_speed": float(np.sqrt((s.v[:nf] ** 2).sum(axis=1)).max()),
                "inside": bool(np.all((s.x[:nf] > lo) & (s.x[:nf] < up))),
            }
        )

    try:
        for k in range(1, n_records + 1):
            sim.advance(t_end * k / n_records)
            record()
    except SimulationError as exc:
        out["failed"] = _err_msg(exc)
    out["steps"] = sim.step_count
    out["t_reached"] = sim.t
    out["wall_s"] = time.perf_counter() - t_wall
    if out["history"]:
        out["final"] = out["history"][-1]
    return out


def run_beltrami(
    n: int,
    t_end: float = BELTRAMI_T_END,
    sample: float = BELTRAMI_SAMPLE,
    modified_continuity: bool = True,
    noise: bool = False,
    overrides: dict | None = None,
) -> dict:
    """The bundled decaying ABC flow with n³ particles, to ``t_end``.

    Every ``sample`` seconds: the projection A = Σ V·Φ / Σ Φ·Φ on the unit initial field Φ
    (:func:`abc_field`) at the particle positions, the kinetic-energy amplitude
    (Σ m|V|² / Σ m|Φ|²)^½, and the relative L2 error ‖V − Φ e^{−νk²t}‖/‖Φ e^{−νk²t}‖. The
    decay rate is the least-squares slope of −ln A over the samples, compared with ν k²
    (``rate_err``; the same for the energy amplitude); ``amp_err_end`` is A(t_end) e^{νk²t} − 1.
    With ``noise``: the RMS of the high-pass pressure of P (as in 2-D) and of P − P_exact."""
    from rigidsph.io.errors import SimulationError

    base = load_case("beltrami")
    L = base["domain"]["upper"][0] - base["domain"]["lower"][0]
    ov = {
        "resolution.dx": L / n,
        "numerics.modified_continuity": modified_continuity,
        **(overrides or {}),
    }
    r = load_case("beltrami", ov)
    rho0 = r["fluid"]["density"]
    nu = r["fluid"]["viscosity"] / rho0
    p0 = r["fluid"]["background_pressure"]
    k = 2.0 * math.pi / L
    rate_exact = nu * k * k
    t_wall = time.perf_counter()
    sim = _simulation(r)
    s = sim.system
    pr = s.params
    lo = np.asarray(r["domain"]["lower"])
    out = {
        "n": n,
        "dx": r["resolution"]["dx"],
        "modified_continuity": modified_continuity,
        "overrides": _fmt(ov),
        "particles": s.n,
        "nu": nu,
        "rate_exact": rate_exact,
        "t": [],
        "amp_proj": [],
        "amp_energy": [],
        "l2_err": [],
        "rms_hf": [],
        "rms_hf_error": [],
        "rms_p": [],
        "failed": None,
    }

    def record():
        phi = abc_field(s.x - lo, L)
        v = s.v
        ex = math.exp(-rate_exact * sim.t)
        out["t"].append(sim.t)
        out["amp_proj"].append(float((v * phi).sum() / (phi * phi).sum()))
        out["amp_energy"].append(
            float(
                math.sqrt(
                    (s.mass * (v * v).sum(axis=1)).sum() / (s.mass * (phi * phi).sum(axis=1)).sum()
                )
            )
        )
        out["l2_err"].append(float(np.sqrt(((v - ex * phi) ** 2).sum() / ((ex * phi) ** 2).sum())))
        if noise:
            p = s.p
            pe = p0 - 0.5 * rho0 * (phi * phi).sum(axis=1) * ex * ex
            out["rms_hf"].append(rms(highpass_pressure(s.x, p, pr.h, pr.box)))
            out["rms_hf_error"].append(rms(highpass_pressure(s.x, p - pe, pr.h, pr.box)))
            out["rms_p"].append(rms(p - p.mean()))

    record()
    try:
        for j in range(1, int(round(t_end / sample)) + 1):
            sim.advance(j * sample)
            record()
    except SimulationError as exc:
        out["failed"] = _err_msg(exc)
    t = np.asarray(out["t"])
    for key, name in (("amp_proj", "rate"), ("amp_energy", "rate_energy")):
        a = np.asarray(out[key])
        if len(t) > 2 and np.all(a > 0):
            slope = float(np.polyfit(t, np.log(a), 1)[0])
            out[name] = -slope
            out[name + "_err"] = -slope / rate_exact - 1.0
        else:
            out[name] = out[name + "_err"] = None
    out["amp_err_end"] = float(out["amp_proj"][-1] / math.exp(-rate_exact * t[-1]) - 1.0)
    out["steps"] = sim.step_count
    out["t_reached"] = sim.t
    out["wall_s"] = time.perf_counter() - t_wall
    return out


# ================================================================ the study
SECTIONS = ("tank", "plates", "duct", "beltrami", "noise", "growth")
DEFAULT_SECTIONS = ("tank", "plates", "duct", "beltrami", "noise")  # "growth" only when named

# the tank's growing mode (``--only growth``): the 10³ tank with walls at the bottom and top
# only (periodic in x and z: no edges, no corners), changed one key at a time
GROWTH_BASE = {
    "domain.periodic": [True, False, True],
    "domain.walls": ["bottom", "top"],
}
GROWTH_VARIANTS = (
    ("closed cube (six walls)", {}),
    ("bottom and top walls, periodic x, z", GROWTH_BASE),
    ("  time.cfl = 0.125", {**GROWTH_BASE, "time.cfl": 0.125}),
    ("  time.cfl = 0.5", {**GROWTH_BASE, "time.cfl": 0.5}),
    ("  numerics.jitter = 0", {**GROWTH_BASE, "numerics.jitter": 0.0}),
    ("  numerics.shifting = false", {**GROWTH_BASE, "numerics.shifting": False}),
    (
        "  numerics.volume_conservation = false",
        {**GROWTH_BASE, "numerics.volume_conservation": False},
    ),
    ("  fluid.viscosity = 0.1 (10 ×)", {**GROWTH_BASE, "fluid.viscosity": 0.1}),
    ("  numerics.boundary = static_ghost", {**GROWTH_BASE, "numerics.boundary": "static_ghost"}),
    ("  the 2-D tank (10², closed)", None),
)
GROWTH_TIMES = (0.01, 0.02, 0.03, 0.04, 0.05)


def _sizes(quick: bool) -> dict:
    return {
        "tank": (10, 12) if quick else (10, 15, 20),
        "tank_ghost": (10,) if quick else (10, 15),  # 20³ (17 576 particles): ~10 min
        "plates": (10, 20) if quick else (10, 20, 40),
        "duct": (10, 20) if quick else (10, 20, 40),
        "duct_ghost": (10,) if quick else (10, 20),  # 40 (19 000 particles): ~15 min
        "beltrami": (12, 16) if quick else (16, 24, 32),
        "noise_beltrami": (12,) if quick else (12, 16),
        "noise_duct": 10 if quick else 20,
    }


def study(quick: bool, only: set[str] | None, log=print) -> dict:
    want = (lambda k: k in DEFAULT_SECTIONS) if not only else (lambda k: k in only)
    ns = _sizes(quick)
    res: dict = {}

    def failed(o):
        return f" FAILED {o['failed'][:100]}" if o["failed"] else ""

    if want("tank"):
        res["tank"] = []
        for boundary in ("single_layer", "static_ghost"):
            for n in ns["tank" if boundary == "single_layer" else "tank_ghost"]:
                o = run_tank(n, boundary)
                res["tank"].append(o)
                f = o.get("final", {})
                log(
                    f"tank {boundary:12s} n={n:3d} steps={o['steps']} t={o['t_reached']:.4f} "
                    f"err fluid={f.get('err_fluid', math.nan):.2e} "
                    f"face={f.get('err_face', math.nan):.2e} "
                    f"edge={f.get('err_edge', math.nan):.2e} "
                    f"corner={f.get('err_corner', math.nan):.2e} "
                    f"|V|={f.get('max_speed', math.nan):.2e} wall={o['wall_s']:.1f}s" + failed(o)
                )
    if want("plates"):
        res["plates"] = []
        for flow in ("poiseuille", "couette"):
            for boundary in ("single_layer", "static_ghost"):
                for n in ns["plates"]:
                    o = run_plates(flow, n, boundary, keep_profiles=(n == 20))
                    res["plates"].append(o)
                    log(
                        f"plates {flow:10s} {boundary:12s} n={n:3d} err/peak="
                        + " ".join(f"{e:.2e}" for e in o["linf_over_peak"])
                        + f" steps={o['steps']} wall={o['wall_s']:.1f}s"
                        + failed(o)
                    )
    if want("duct"):
        res["duct"] = []
        for boundary in ("single_layer", "static_ghost"):
            for n in ns["duct" if boundary == "single_layer" else "duct_ghost"]:
                o = run_duct(n, boundary, keep_profiles=(n == 20))
                res["duct"].append(o)
                log(
                    f"duct {boundary:12s} n={n:3d} err/peak="
                    + " ".join(f"{e:.2e}" for e in o["linf_over_peak"])
                    + " (edges "
                    + " ".join(f"{e:.2e}" for e in o["linf_edge_over_peak"])
                    + f") steps={o['steps']} wall={o['wall_s']:.1f}s"
                    + failed(o)
                )
    if want("beltrami"):
        res["beltrami"] = []
        for n in ns["beltrami"]:
            o = run_beltrami(n)
            res["beltrami"].append(o)
            log(
                f"beltrami n={n}^3 rate err={_pct(o['rate_err'])} (energy "
                f"{_pct(o['rate_energy_err'])}) amplitude at t_end {100 * o['amp_err_end']:+.3f} % "
                f"L2 {o['l2_err'][-1]:.2e} steps={o['steps']} wall={o['wall_s']:.1f}s" + failed(o)
            )
    if want("noise"):
        res["noise"] = []
        cases = [("beltrami", n) for n in ns["noise_beltrami"]] + [("duct", ns["noise_duct"])]
        for case, n in cases:
            pair = {}
            for mc in (True, False):
                if case == "beltrami":
                    pair[mc] = run_beltrami(n, modified_continuity=mc, noise=True)
                else:
                    pair[mc] = run_duct(n, modified_continuity=mc, noise=True)
            on, off = pair[True], pair[False]
            k = min(len(on["rms_hf"]), len(off["rms_hf"]))
            factors = [
                off["rms_hf"][j] / on["rms_hf"][j] if on["rms_hf"][j] > 0 else None
                for j in range(k)
            ]
            e = {
                "case": case,
                "n": n,
                "with": on,
                "without": off,
                "factor": factors,
                "factor_final": factors[-1] if factors else None,
            }
            if case == "beltrami":
                fe = [
                    b / a if a > 0 else None
                    for a, b in zip(on["rms_hf_error"][:k], off["rms_hf_error"][:k], strict=True)
                ]
                e["factor_error"] = fe
                e["factor_error_final"] = fe[-1] if fe else None
            res["noise"].append(e)
            log(
                f"noise {case} n={n}: rms_hf with MC {on['rms_hf'][-1]:.3e}, without "
                f"{off['rms_hf'][-1]:.3e} Pa, factor {e['factor_final']:.2f}"
                + (
                    f" (of P − P_exact: {e['factor_error_final']:.2f})"
                    if "factor_error_final" in e
                    else ""
                )
                + f"; wall {on['wall_s'] + off['wall_s']:.1f}s"
                + failed(on)
                + failed(off)
            )
    if want("growth"):
        res["growth"] = growth_study(log)
    return res


def growth_study(log=print, n: int = 10, times=GROWTH_TIMES) -> list[dict]:
    """The largest |V| and max |P − P_exact|/(ρ0 g H) over the fluid at ``times`` for the
    variants :data:`GROWTH_VARIANTS` of the 10³ tank (the last one is the bundled 2-D tank at
    10², ``--set resolution.dx=1e-3``)."""
    from rigidsph.io.errors import SimulationError

    out = []
    base2d = load_case("hydrostatic")
    H = base2d["domain"]["upper"][1] - base2d["domain"]["lower"][1]
    for name, extra in GROWTH_VARIANTS:
        ov = {"resolution.dx": H / n} if extra is None else {**tank_overrides(n), **extra}
        r = load_case("hydrostatic", ov)
        rho0, c = r["fluid"]["density"], r["fluid"]["sound_speed"]
        p0 = r["fluid"]["background_pressure"]
        g = -r["gravity"]["acceleration"][1]
        t_wall = time.perf_counter()
        sim = _simulation(r)
        s = sim.system
        nf = s.nf
        e = {"variant": name.strip(), "overrides": _fmt(ov), "t": [], "max_speed": [], "err": []}
        e["failed"] = None
        try:
            for t in times:
                sim.advance(t)
                d = s.p[:nf] - hydrostatic_p_exact(s.x[:nf, 1], H, rho0, g, c, p0)
                e["t"].append(sim.t)
                e["max_speed"].append(float(np.sqrt((s.v[:nf] ** 2).sum(axis=1)).max()))
                e["err"].append(float(np.abs(d).max() / (rho0 * g * H)))
        except SimulationError as exc:
            e["failed"] = _err_msg(exc)
        e["steps"] = sim.step_count
        e["wall_s"] = time.perf_counter() - t_wall
        out.append(e)
        log(
            f"growth {e['variant']}: |V| "
            + " ".join(f"{v:.1e}" for v in e["max_speed"])
            + " err "
            + " ".join(f"{v:.1e}" for v in e["err"])
            + f" steps={e['steps']}"
            + (f" FAILED {e['failed'][:80]}" if e["failed"] else "")
        )
    return out


def _growth_per_step(steps, values):
    """exp of the least-squares slope of ln(values) against the step number."""
    if len(steps) < 2 or min(values) <= 0:
        return None
    return float(math.exp(np.polyfit(np.asarray(steps, float), np.log(values), 1)[0]))


def _pct(v) -> str:
    return "—" if v is None else f"{100 * v:+.3f} %"


# ================================================================ outputs
def _orders(runs, key_err, key_n, k=None):
    runs = sorted(runs, key=lambda o: o[key_n])
    if k is None:
        errs = [o[key_err] for o in runs]
    else:
        errs = [o[key_err][k] if len(o[key_err]) > k else 0.0 for o in runs]
    return observed_order(errs, [o[key_n] for o in runs])


def _ord_str(od) -> str:
    return ", ".join("—" if v is None else f"{v:.2f}" for v in od) or "—"


def markdown(res: dict) -> str:
    lines = []
    if "tank" in res:
        lines += [
            "| tank boundary | n³ | steps | t s | fluid | wall or ghost particles | face walls | "
            "edges | corners | linear law (fluid) | offset | max \\|V\\| m/s | wall s | status |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for o in res["tank"]:
            f = o.get("final")
            ghost = o["boundary"] == "static_ghost"  # no particle on the walls
            if f is None or o["failed"]:
                vals = ["—"] * 8
            else:
                vals = [
                    f"{f['err_fluid']:.2e}",
                    f"{f['err_solid']:.2e}",
                    "—" if ghost else f"{f['err_face']:.2e}",
                    "—" if ghost else f"{f['err_edge']:.2e}",
                    "—" if ghost else f"{f['err_corner']:.2e}",
                    f"{f['err_linear_fluid']:.2e}",
                    f"{f['offset']:+.1e}",
                    f"{f['max_speed']:.1e}",
                ]
            status = "ok" if not o["failed"] else f"stopped at step {o['steps']}"
            lines.append(
                f"| {o['boundary']} | {o['n_cells']} | {o['steps']} | {o['t_reached']:.4f} | "
                + " | ".join(vals)
                + f" | {o['wall_s']:.0f} | {status} |"
            )
        lines += [
            "",
            "| tank boundary | n³ | max \\|P − P_exact\\|/(ρ0 g H), fluid, at the records | "
            "growth per step (fit from the 4th record on) |",
            "|---|---|---|---|",
        ]
        for o in res["tank"]:
            h = o["history"]
            g = _growth_per_step([e["step"] for e in h][3:], [e["err_fluid"] for e in h][3:])
            lines.append(
                f"| {o['boundary']} | {o['n_cells']} | "
                + ", ".join(f"{e['err_fluid']:.1e}" for e in h)
                + f" | {'—' if g is None else f'×{g:.4f}'} |"
            )
        lines += ["", "| tank boundary | observed order of the fluid error |", "|---|---|"]
        for boundary in ("single_layer", "static_ghost"):
            runs = [
                {"n": o["n_cells"], "e": o["final"]["err_fluid"]}
                for o in res["tank"]
                if o["boundary"] == boundary and not o["failed"] and o.get("final")
            ]
            if len(runs) > 1:
                lines.append(f"| {boundary} | {_ord_str(_orders(runs, 'e', 'n'))} |")
        lines.append("")
    for key, label in (("plates", "flow"), ("duct", "duct")):
        if key not in res:
            continue
        times = PLATE_TIMES if key == "plates" else DUCT_TIMES
        head = " | ".join(f"t={t:g}" for t in times)
        lines += [
            f"| {label} | boundary | n across | L∞/peak {head} | steps | wall s |",
            "|---|---|---|" + "---|" * len(times) + "---|---|",
        ]
        for o in res[key]:
            e = [f"{v:.2e}" for v in o["linf_over_peak"]]
            e += ["—"] * (len(times) - len(e))
            lines.append(
                f"| {o.get('flow', 'duct')} | {o['boundary']} | {o['n_across']} | "
                + " | ".join(e)
                + f" | {o['steps']} | {o['wall_s']:.0f} |"
                + (" failed" if o["failed"] else "")
            )
        lines += ["", f"| {label} | boundary | t | observed orders |", "|---|---|---|---|"]
        flows = ("poiseuille", "couette") if key == "plates" else ("duct",)
        for flow in flows:
            for boundary in ("single_layer", "static_ghost"):
                runs = [
                    o
                    for o in res[key]
                    if o.get("flow", "duct") == flow and o["boundary"] == boundary
                ]
                if len(runs) < 2:
                    continue
                for k, t in enumerate(times):
                    od = _orders(runs, "linf_over_peak", "n_across", k)
                    lines.append(f"| {flow} | {boundary} | {t:g} | {_ord_str(od)} |")
        if key == "duct":
            lines += [
                "",
                "| duct | boundary | n across | L∞/peak within 2 dx of an edge, " + head + " |",
                "|---|---|---|" + "---|" * len(times),
            ]
            for o in res[key]:
                e = [f"{v:.2e}" for v in o["linf_edge_over_peak"]]
                e += ["—"] * (len(times) - len(e))
                lines.append(
                    f"| duct | {o['boundary']} | {o['n_across']} | " + " | ".join(e) + " |"
                )
        lines.append("")
    if "beltrami" in res:
        lines += [
            "| Beltrami n³ | steps | t_end s | decay rate / νk² − 1 (projection) | (energy) | "
            "amplitude error at t_end | L2 error at t_end | wall s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for o in res["beltrami"]:
            lines.append(
                f"| {o['n']}³ | {o['steps']} | {o['t_reached']:.3f} | {_pct(o['rate_err'])} | "
                f"{_pct(o['rate_energy_err'])} | {100 * o['amp_err_end']:+.3f} % | "
                f"{o['l2_err'][-1]:.2e} | {o['wall_s']:.0f} |" + (" failed" if o["failed"] else "")
            )
        runs = [{"n": o["n"], "e": abs(o["rate_err"] or 0.0)} for o in res["beltrami"]]
        lines += [
            "",
            f"Observed order of the decay-rate error: {_ord_str(_orders(runs, 'e', 'n'))}",
            "",
        ]
    if "growth" in res:
        ts = res["growth"][0]["t"]
        lines += [
            "| tank variant (10³) | steps to 0.05 s | max \\|V\\| [m/s] at t = "
            + ", ".join(f"{t:g}" for t in ts)
            + " s | max \\|P − P_exact\\|/(ρ0 g H) at the same times |",
            "|---|---|---|---|",
        ]
        for e in res["growth"]:
            lines.append(
                f"| {e['variant']} | {e['steps']} | "
                + ", ".join(f"{v:.1e}" for v in e["max_speed"])
                + " | "
                + ", ".join(f"{v:.1e}" for v in e["err"])
                + (" (stopped)" if e["failed"] else "")
                + " |"
            )
        lines.append("")
    if "noise" in res:
        lines += [
            "| noise case | n | t_end s | RMS high-pass P with MC [Pa] | without [Pa] | "
            "factor at t_end | factors over time | factor for P − P_exact | "
            "RMS(P − mean) with / without [Pa] | decay rate / νk² − 1 with / without |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for e in res["noise"]:
            ts = e["with"]["t"] if "t" in e["with"] else e["with"]["times"]
            step = max(1, (len(ts) - 1) // 4)
            hist = ", ".join(
                f"{e['factor'][j]:.1f} ({ts[j]:g} s)"
                for j in range(len(e["factor"]) - 1, 0, -step)[::-1]
                if e["factor"][j]
            )
            fe = e.get("factor_error_final")
            lines.append(
                f"| {e['case']} | {e['n']} | {ts[-1]:g} | {e['with']['rms_hf'][-1]:.3e} | "
                f"{e['without']['rms_hf'][-1]:.3e} | {e['factor_final']:.2f} | "
                f"{hist} | {'—' if fe is None else f'{fe:.2f}'} | "
                f"{e['with']['rms_p'][-1]:.3e} / {e['without']['rms_p'][-1]:.3e} | "
                + (
                    f"{_pct(e['with']['rate_err'])} / {_pct(e['without']['rate_err'])} |"
                    if "rate_err" in e["with"]
                    else "— |"
                )
            )
        lines.append("")
    return "\n".join(lines)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_all(res: dict, out: Path) -> list[Path]:
    """``duct_3d.png`` (the 20-across duct's profiles against :func:`duct_u`) and
    ``convergence_3d.png`` (the errors of every study against the resolution)."""
    plt = _plt()
    files: list[Path] = []
    out.mkdir(parents=True, exist_ok=True)
    duct = [o for o in res.get("duct", []) if o.get("profiles")]
    if duct:
        fig, axes = plt.subplots(1, len(duct), figsize=(5.5 * len(duct), 4.5), squeeze=False)
        r = load_case("duct")
        a = r["domain"]["upper"][1]
        nu = r["fluid"]["viscosity"] / r["fluid"]["density"]
        F = r["fluid"]["body_force"][0]
        peak = duct_peak(F, a, nu)
        yy = np.linspace(0.0, a, 201)
        for ax, o in zip(axes[0], duct, strict=True):
            dx = o["dx"]
            for k, t in enumerate(DUCT_TIMES):
                pr = o["profiles"].get(f"{t:g}")
                if not pr:
                    continue
                y, z, u = (np.asarray(pr[c]) for c in ("y", "z", "u"))
                for zc, mk, lab in ((0.5 * a + 0.5 * dx, ".", "mid"), (0.5 * dx, "x", "wall")):
                    m = np.abs(z - zc) < 0.25 * dx
                    ex = duct_u(yy, np.full_like(yy, zc), t, F, a, a, nu)
                    ax.plot(yy * 1e3, ex / peak, "-", color=f"C{k}", lw=0.8)
                    ax.plot(
                        y[m] * 1e3,
                        u[m] / peak,
                        mk,
                        ms=3,
                        color=f"C{k}",
                        label=f"t = {t:g} s, z = {zc * 1e3:.3f} mm" if lab else None,
                    )
            errs = ", ".join(f"{e:.1e}" for e in o["linf_over_peak"])
            ax.set_title(f"{o['boundary']}, {o['n_across']} across\nL∞/peak: {errs}", fontsize=9)
            ax.set_xlabel("y [mm]")
            ax.set_ylabel("u / u_centre,steady")
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=7)
        fig.suptitle(
            "square duct: particles (dots: mid-plane row, crosses: the row next to a wall) "
            "vs exact series (lines)",
            fontsize=10,
        )
        fig.tight_layout()
        p = out / "duct_3d.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    panels = [k for k in ("plates", "duct", "tank", "beltrami") if k in res]
    if panels:
        fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.2), squeeze=False)
        for ax, key in zip(axes[0], panels, strict=True):
            if key in ("plates", "duct"):
                times = PLATE_TIMES if key == "plates" else DUCT_TIMES
                flows = ("poiseuille", "couette") if key == "plates" else ("duct",)
                for fi, flow in enumerate(flows):
                    for boundary, ls in (("single_layer", "-o"), ("static_ghost", "--s")):
                        runs = sorted(
                            [
                                o
                                for o in res[key]
                                if o.get("flow", "duct") == flow and o["boundary"] == boundary
                            ],
                            key=lambda o: o["n_across"],
                        )
                        if not runs:
                            continue
                        kk = len(times) - 1
                        e = [
                            max(o["linf_over_peak"][kk], 1e-12)
                            if len(o["linf_over_peak"]) > kk
                            else np.nan
                            for o in runs
                        ]
                        ax.loglog(
                            [o["n_across"] for o in runs],
                            e,
                            ls,
                            color=f"C{fi}",
                            ms=4,
                            label=f"{flow} {boundary}, t = {times[kk]:g} s",
                        )
                ax.axhline(0.01, color="k", lw=0.8, ls=":")
                ax.set_xlabel("particles across")
                ax.set_ylabel("L∞ error of u / peak")
            elif key == "tank":
                for boundary, ls in (("single_layer", "-o"), ("static_ghost", "--s")):
                    runs = [
                        o
                        for o in res[key]
                        if o["boundary"] == boundary and not o["failed"] and o.get("final")
                    ]
                    if runs:
                        ax.loglog(
                            [o["n_cells"] for o in runs],
                            [max(o["final"]["err_fluid"], 1e-12) for o in runs],
                            ls,
                            ms=4,
                            label=f"{boundary}, t = {TANK_T_END:g} s",
                        )
                ax.axhline(0.005, color="k", lw=0.8, ls=":")
                ax.set_xlabel("particles per side")
                ax.set_ylabel("max |P − P_exact| / (ρ0 g H), fluid")
            else:
                runs = res[key]
                ax.loglog(
                    [o["n"] for o in runs],
                    [abs(o["rate_err"] or np.nan) for o in runs],
                    "-o",
                    ms=4,
                    label="|decay rate / νk² − 1|",
                )
                ax.loglog(
                    [o["n"] for o in runs],
                    [o["l2_err"][-1] for o in runs],
                    "-s",
                    ms=4,
                    label=f"L2 error of V at t = {runs[0]['t_reached']:.2g} s",
                )
                ax.axhline(0.01, color="k", lw=0.8, ls=":")
                ax.set_xlabel("particles per side")
            ax.set_title(key, fontsize=10)
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7)
        fig.suptitle("3-D flows: convergence (dotted: the targets)", fontsize=10)
        fig.tight_layout()
        p = out / "convergence_3d.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    return files


def _strip(res: dict) -> dict:
    """The results without the bulky profiles (for the JSON)."""
    r = copy.deepcopy(res)
    for key in ("plates", "duct"):
        for o in r.get(key, []):
            o.pop("profiles", None)
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse subset (a few minutes)")
    ap.add_argument(
        "--only", nargs="+", default=[], metavar="NAME", help="studies: " + ", ".join(SECTIONS)
    )
    ap.add_argument(
        "--out",
        default=None,
        help="output folder (default: docs/validation, or runs/validation3d_quick with --quick)",
    )
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the results here")
    ap.add_argument("--threads", type=int, default=1, help="Numba threads (default 1)")
    ap.add_argument(
        "--replot",
        action="store_true",
        help="redraw the PNGs and the table from runs/validation3d_full.json",
    )
    a = ap.parse_args(argv)
    only = {s.strip() for part in a.only for s in part.split(",") if s.strip()} or None
    bad = sorted((only or set()) - set(SECTIONS))
    if bad:
        ap.error(f"unknown study {bad}; choose from {', '.join(SECTIONS)}")
    out = Path(a.out) if a.out else (QUICK_OUT if a.quick else DOCS)
    full = ROOT / "runs" / ("validation3d_quick_full.json" if a.quick else "validation3d_full.json")
    if a.replot:
        res = json.loads(full.read_text())
        files = plot_all(res, out)
        print(markdown(res))
        print("".join(f"wrote {f}\n" for f in files), end="")
        return 0
    import numba

    numba.set_num_threads(a.threads)
    cmd = (
        "python validation/fluid3d.py"
        + (" --quick" if a.quick else "")
        + (f" --only {' '.join(sorted(only))}" if only else "")
    )
    src_before = F2.source_fingerprint()
    t0 = time.perf_counter()
    res = study(a.quick, only)
    wall = time.perf_counter() - t0
    src_after = F2.source_fingerprint()
    changed = sorted(
        k
        for k in set(src_before) | set(src_after)
        if (src_before.get(k) or {}).get("sha256") != (src_after.get(k) or {}).get("sha256")
    )
    if changed:
        print("WARNING: solver sources changed during the study: " + ", ".join(changed))
    run_meta = F2.study_metadata(cmd, res, a.quick, wall, a.threads, src_before, changed)
    out.mkdir(parents=True, exist_ok=True)
    # merged into what is there when only some studies ran (read just before writing: several
    # ``--only`` runs may finish into the same folder)
    jpath = out / "fluid3d_results.json"
    old = json.loads(jpath.read_text()) if (only and jpath.exists()) else {}
    runs = old.get("meta", {}).get("runs", []) if only else []
    data = {**old, **_strip(res), "meta": {"runs": [*runs, run_meta]}}
    jpath.write_text(json.dumps(data, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps({**_strip(res), "meta": run_meta}, indent=1))
    full.parent.mkdir(parents=True, exist_ok=True)
    old_full = json.loads(full.read_text()) if (only and full.exists()) else {}
    merged = {**old_full, **res}
    full.write_text(json.dumps(merged))
    files = plot_all(merged, out)
    print()
    print(markdown(res))
    print(f"wrote {jpath}" + "".join(f"\nwrote {f}" for f in files))
    print(f"total wall time {wall:.0f} s ({cmd})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
