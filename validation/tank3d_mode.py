"""Where the growing mode of the 3-D single-layer hydrostatic tank lives, and what it needs.

    python validation/tank3d_mode.py [--n 10] [--end 0.05]

The closed 1 cm cube of docs/validation.md ("Hydrostatic tank in 3-D"), 10³ fluid particles,
one Numba thread. Three diagnoses, each a run of the bundled ``hydrostatic`` case made 3-D:

* ``layers``: after ``--end`` s, the RMS speed of the fluid particles by their distance to
  the nearest wall (in spacings: 0.5, 1.5, ...) and the fastest particles with their
  distances to the three pairs of walls and the direction of their velocity;
* ``exact_wall``: the same run with the surface particles' pressure replaced, after every
  evaluation of M11, by the exact hydrostatic pressure (the density from the equation of
  state) — is the wall-pressure closure the cause?;
* ``cfl``: ``time.cfl = 0.5`` (twice the default step, so twice the modified continuity
  equation's filter Δt (D_wide − D_compact), M9) to ten times ``--end``;
* ``wall_volume``: the surface particles' quadrature volume ω_b = δ³ (M2) scaled by ½ and 2;
* ``h_factor``: the smoothing length h/δ = 2.0, 2.3, 2.4, 3.0 (default 2.6), and 2.3 to ten
  times ``--end``;
* ``filter`` (``--filter``, run instead of the above): ``numerics.continuity_filter`` = 2,
  4 and 8 to five times ``--end``, 4 with h/δ = 2.3 likewise and at twice the resolution to
  ``--end``; and what that setting costs in accuracy: the start-up square duct at 10 across
  to t = 0.125 s against its exact series (validation/fluid3d.py, ``duct_u``).

Prints one line per run: max |V| at five times.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fluid import hydrostatic_p_exact, load_case, single_thread  # noqa: E402

H, RHO0, G, C = 0.01, 1000.0, 9.81, 5.0


def tank(n: int, end: float, **extra) -> dict:
    ov = {
        "case.dimension": 3,
        "domain.lower": [0.0, 0.0, 0.0],
        "domain.upper": [H, H, H],
        "gravity.acceleration": [0.0, -G, 0.0],
        "resolution.dx": H / n,
        "time.end": end,
    }
    ov.update(extra)
    return load_case("hydrostatic", ov)


def run(r: dict, end: float, exact_wall: bool = False, wall_volume: float = 1.0):
    from rigidsph.io.errors import SimulationError
    from rigidsph.solver import backend, boundary
    from rigidsph.solver.simulation import Simulation

    original = backend.NumbaBackend.wall_pressure
    arrays = boundary.SingleLayer.solid_arrays

    def scaled(self, lay, dx, dim):
        out = arrays(self, lay, dx, dim)
        out["vol"] = out["vol"] * wall_volume
        return out

    def exact(self, w, nl):
        original(self, w, nl)
        s = self.sys
        sp = s.solid_particles
        s.p[sp] = hydrostatic_p_exact(s.x[sp, 1], H, RHO0, G, C)
        s.rho[sp] = RHO0 + s.p[sp] / C**2

    if exact_wall:
        backend.NumbaBackend.wall_pressure = exact
    boundary.SingleLayer.solid_arrays = scaled
    try:
        sim = Simulation(r)
        s = sim.system
        speeds, note, p_err = [], None, None
        try:
            for t in np.linspace(end / 5, end, 5):
                sim.advance(t)
                speeds.append(float(np.abs(s.v[: s.nf]).max()))
            p_exact = hydrostatic_p_exact(s.x[: s.nf, 1], H, RHO0, G, C)
            p_err = float(np.abs(s.p[: s.nf] - p_exact).max() / (RHO0 * G * H))
            note = f"max |P - P_exact| = {p_err:.1e} rho0 g H at the end"
        except SimulationError:
            note = f"stopped unstable at t = {sim.t:.4g} s, step {sim.step_count}"
    finally:
        backend.NumbaBackend.wall_pressure = original
        boundary.SingleLayer.solid_arrays = arrays
    return sim, speeds, note, p_err


def line(name: str, sim, speeds, note, p_err=None) -> str:
    v = ", ".join(f"{x:.1e}" for x in speeds)
    return f"{name}: {sim.step_count} steps, max |V| [m/s] = {v}" + (f"; {note}" if note else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=10, help="particles across (default 10)")
    ap.add_argument("--end", type=float, default=0.05, help="end time [s] (default 0.05)")
    ap.add_argument("--filter", action="store_true", help="the continuity_filter diagnosis")
    a = ap.parse_args(argv)
    single_thread()
    if a.filter:
        return filter_study(a.n, a.end)
    dx = H / a.n

    sim, speeds, note, _ = run(tank(a.n, a.end), a.end)
    print(line("default", sim, speeds, note))
    s = sim.system
    x, v = s.x[: s.nf], s.v[: s.nf]
    sp = np.linalg.norm(v, axis=1)
    dist = np.minimum(x, H - x) / dx  # distance to the lower and upper wall of each axis
    nearest = dist.min(axis=1)
    for k in range(4):
        m = (nearest >= k) & (nearest < k + 1)
        print(f"  fluid at {k + 0.5:g} dx from the nearest wall: {int(m.sum())} particles, "
              f"RMS speed {np.sqrt(np.mean(sp[m] ** 2)):.2e} m/s")  # fmt: skip
    for i in np.argsort(-sp)[:6]:
        d = ", ".join(f"{e:.2f}" for e in dist[i])
        u = ", ".join(f"{e:+.2f}" for e in v[i] / sp[i])
        print(f"  |V| = {sp[i]:.2e} m/s at ({d}) dx from the walls, direction ({u})")

    print(line("exact wall pressure", *run(tank(a.n, a.end), a.end, exact_wall=True)))
    print(line("time.cfl = 0.5", *run(tank(a.n, 10 * a.end, **{"time.cfl": 0.5}), 10 * a.end)))
    for f in (0.5, 2.0):
        print(line(f"wall volume x {f:g}", *run(tank(a.n, a.end), a.end, wall_volume=f)))
    for hf in (2.0, 2.3, 2.4, 3.0):
        r = tank(a.n, a.end, **{"resolution.h_factor": hf})
        print(line(f"resolution.h_factor = {hf:g}", *run(r, a.end)))
    r = tank(a.n, 10 * a.end, **{"resolution.h_factor": 2.3})
    print(line("resolution.h_factor = 2.3, ten times as long", *run(r, 10 * a.end)))
    return 0


def duct_error(**extra) -> float:
    """L∞ of u − u_exact over u_c, the bundled duct at 10 across at t = 0.125 s."""
    from fluid3d import duct_overrides, duct_peak, duct_u

    from rigidsph.solver.simulation import Simulation

    r = load_case("duct", {**duct_overrides(10), **extra})
    sim = Simulation(r)
    s = sim.system
    sim.advance(0.125)
    a = r["domain"]["upper"][1] - r["domain"]["lower"][1]
    F, nu = r["fluid"]["body_force"][0], r["fluid"]["viscosity"] / r["fluid"]["density"]
    x = s.x[: s.nf]
    exact = duct_u(x[:, 1], x[:, 2], 0.125, F, a, a, nu)
    return float(np.abs(s.v[: s.nf, 0] - exact).max() / duct_peak(F, a, nu))


def filter_study(n: int, end: float) -> int:
    for f in (2.0, 4.0, 8.0):
        r = tank(n, 5 * end)
        # set in the resolved case: 8 is outside the key's range (≤ 4), which this shows why
        r["numerics"]["continuity_filter"] = f
        print(line(f"continuity_filter = {f:g}", *run(r, 5 * end)))
    both = {"numerics.continuity_filter": 4.0, "resolution.h_factor": 2.3}
    print(line("continuity_filter = 4, h/dx = 2.3", *run(tank(n, 5 * end, **both), 5 * end)))
    print(line(f"the same at {2 * n} across", *run(tank(2 * n, end, **both), end)))
    for name, extra in (("default", {}), ("continuity_filter = 4, h/dx = 2.3", both)):
        print(f"duct, 10 across, t = 0.125 s, {name}: L-inf/u_c = {duct_error(**extra):.3e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
