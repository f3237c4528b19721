"""A sphere at the centre of a fixed spherical container, in the Stokes regime
(docs/validation.md, "3-D bodies: a sphere in a spherical container").

    python validation/sphere3d.py                      # D/δ = 10, 15, 20, 30 -> docs/validation/
    python validation/sphere3d.py --n 10 15 --quick    # -> runs/sphere3d_quick/
    python validation/sphere3d.py --only rotation      # or translation
    python validation/sphere3d.py --sound 8            # the compressibility check (c = 8 m/s)

Geometry: a sphere of radius a = 5 mm (the body, a prescribed motion) inside a fixed sphere
of radius b = 10 mm (a [[surfaces]] sphere, fluid inside), fluid ρ = 1000 kg/m³, μ = 1 Pa·s.
The resolution is D/δ = 2a/δ particles across the body's diameter.

* **rotation**: the body turns at Ω = 0.1 rad/s about z (Re = Ωa²/ν = 2.5e-3). Exact steady
  torque from the Stokes solution between concentric spheres, u_φ = Ω a³ (b³ − r³) sin θ /
  (r² (b³ − a³)): T = 8πμΩa³/(1 − a³/b³), opposing the rotation.
* **translation**: the body moves at U = 2e-4 m/s along x (Re = Ua/ν = 1e-3; it moves
  1e-5 m = 1 % of δ at D/δ = 10 over the run, so the geometry stays concentric). Exact steady
  drag at the centre of a spherical container (Happel & Brenner, Low Reynolds Number
  Hydrodynamics, 1965, §4-22; Haberman & Sayre 1958): F = 6πμaU K(λ), λ = a/b,
  K = (1 − λ⁵)/(1 − 9λ/4 + 5λ³/2 − 9λ⁵/4 + λ⁶) (7.294 at λ = ½).

The runs go to t = 0.05 s: the slowest viscous mode of the gap decays in (b − a)²/(π²ν) =
2.5 ms, so the flow is steady to e^(−20). The sound speed c = 4 m/s makes the acoustic
crossing b/c = 2.5 ms short against the viscous time (b − a)²/ν = 25 ms (ratio 0.1); the
measured force is the mean over the last 20 % of the run. Writes ``sphere3d_results.json``
and prints a Markdown table with the observed orders. One Numba thread; import-safe
(tests/test_bodies3d.py uses :func:`container_case` and :func:`exact`).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "validation"
QUICK_OUT = ROOT / "runs" / "sphere3d_quick"

A = 5e-3  # m, body radius
B = 10e-3  # m, container radius
MU = 1.0  # Pa s
RHO = 1000.0  # kg/m³
OMEGA = 0.1  # rad/s
U = 2e-4  # m/s
END = 0.05  # s
SOUND = 4.0  # m/s
AVERAGE = 0.2  # the fraction of the run the force is averaged over


def drag_factor(lam: float) -> float:
    """K(λ) of the drag of a sphere at the centre of a spherical container (Happel–Brenner)."""
    return (1 - lam**5) / (1 - 2.25 * lam + 2.5 * lam**3 - 2.25 * lam**5 + lam**6)


def pressure_share(lam: float = A / B) -> float:
    """The pressure's share of the exact drag on a sphere translating at the centre of a fixed
    spherical container, λ = a/b: ψ = f(r) sin²θ, f = A r⁴ + B r² + C r + D/r with f(a) =
    U a²/2, f'(a) = U a, f(b) = f'(b) = 0 (u_r = 2 f cos θ/r², u_θ = −f' sin θ/r); p = μ cos θ
    (20 A r + 2C/r²) and F = −8πμC, so the pressure drag's share is 1/3 + (10/3) A a³/C
    (0.4946 at λ = ½; 1/3 unbounded)."""
    a, b = 1.0, 1.0 / lam
    row = lambda r: [r**4, r**2, r, 1 / r]  # noqa: E731
    drow = lambda r: [4 * r**3, 2 * r, 1.0, -1 / r**2]  # noqa: E731
    c = np.linalg.solve(np.array([row(a), drow(a), row(b), drow(b)]), [0.5, 1.0, 0.0, 0.0])
    return 1.0 / 3.0 + 10.0 / 3.0 * c[0] * a**3 / c[2]


def exact(motion: str, a: float = A, b: float = B, mu: float = MU) -> float:
    """The exact steady load's magnitude: torque (N m) for ``rotation``, drag (N) for
    ``translation``."""
    if motion == "rotation":
        return 8 * math.pi * mu * OMEGA * a**3 / (1 - (a / b) ** 3)
    return 6 * math.pi * mu * a * U * drag_factor(a / b)


TRACTION: dict = {}  # numerics keys: viscous_traction from ``--traction``, others from ``--set``


def container_case(n_across: float, motion: str, sound: float = SOUND, end: float = END) -> dict:
    """The case dict: D/δ = ``n_across``; ``motion`` "rotation" or "translation"."""
    dx = 2 * A / n_across
    vel = ["0", "0", "0"]
    rate = ["0", "0", "0"]
    if motion == "rotation":
        rate[2] = repr(OMEGA)
    else:
        vel[0] = repr(U)
    return {
        "case": {"name": f"sphere3d_{motion}_{n_across:g}", "dimension": 3},
        "domain": {"lower": [-B, -B, -B], "upper": [B, B, B], "walls": []},
        "surfaces": [
            {"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": B, "fluid_side": "inside"}
        ],  # fmt: skip
        "bodies": [
            {
                "name": "ball",
                "shape": "sphere",
                "radius": A,
                "center": [0.0, 0.0, 0.0],
                "motion": "prescribed",
                "density": RHO,
                "prescribed_velocity": vel,
                "prescribed_angular_velocity": rate,
            }
        ],
        "fluid": {"density": RHO, "viscosity": MU, "sound_speed": sound},
        "gravity": {"acceleration": [0.0, 0.0, 0.0]},
        "resolution": {"dx": dx},
        "time": {"end": end},
        "numerics": {"jitter": 0.0, **TRACTION},
        "output": {"interval": end / 50},
    }


def run(n_across: float, motion: str, sound: float = SOUND, end: float = END) -> dict:
    """One run: the load's mean over the last AVERAGE of the run against the exact value."""
    import numba

    from rigidsph.io.case import Case
    from rigidsph.solver.simulation import Simulation

    numba.set_num_threads(1)
    r = Case.from_dict(container_case(n_across, motion, sound, end)).resolved
    t0 = time.perf_counter()
    sim = Simulation(r)
    s = sim.system
    k = int(sim.body_ids[0])
    ld = sim.stepper.loads
    sys.path.insert(0, str(Path(__file__).parent))
    from traction_split import totals, traction_parts

    samples, times, parts = [], [], []
    while sim.t < end * (1 - 1e-12):
        sim.advance(min(end, sim.t + end / 200))
        if motion == "rotation":
            samples.append(float((ld.torque_pressure + ld.torque_viscous)[k, 2]))
        else:
            samples.append(float((ld.force_pressure + ld.force_viscous)[k, 0]))
            parts.append({key: float(v[0]) for key, v in traction_parts(sim, k).items()})
        times.append(sim.t)
    times, samples = np.array(times), np.array(samples)
    extra = {}
    if motion == "rotation":
        # the flow against the exact u = f(r) e_z × r, f = Ω a³ (b³ − r³)/(r³ (b³ − a³)), over
        # Ωa; and the torque on the container (not fitted, M20 fits bodies only)
        x, v = s.x[: s.nf], s.v[: s.nf]
        rr = np.linalg.norm(x, axis=1)
        f = OMEGA * A**3 * (B**3 - rr**3) / (rr**3 * (B**3 - A**3))
        ue = np.stack([-f * x[:, 1], f * x[:, 0], np.zeros_like(f)], axis=1)
        err = np.linalg.norm(v - ue, axis=1) / (OMEGA * A)
        walls = (ld.torque_pressure + ld.torque_viscous)[:k, 2].sum()
        extra = {
            "field_max_over_peak": float(err.max()),
            "field_rms_over_peak": float(np.sqrt(np.mean(err**2))),
            "container_torque_rel_error": float(walls / exact(motion) - 1),
        }
    late = times >= (1 - AVERAGE) * end
    value = -float(samples[late].mean())  # the load opposes the motion
    ref = exact(motion)
    if parts:  # the drag's parts against the exact split (validation/traction_split.py)
        mean = {key: -float(np.mean([p[key] for p, keep in zip(parts, late, strict=True) if keep]))
                for key in parts[0]}  # fmt: skip
        extra = {
            "split": {key: v / ref for key, v in mean.items()},
            "split_exact_pressure": pressure_share(),
            **{f"rel_error_{key}": v / ref - 1 for key, v in totals(mean).items()},
        }
    return {
        "motion": motion,
        "n_across": n_across,
        "dx": r["resolution"]["dx"],
        "sound_speed": sound,
        "fluid_particles": s.nf,
        "body_particles": int((s.solid == k).sum()),
        "steps": sim.step_count,
        "value": value,
        "exact": ref,
        "rel_error": value / ref - 1,
        "late_spread": float(np.ptp(samples[late]) / ref),
        "wall_s": time.perf_counter() - t0,
        **extra,
    }


def observed_order(errors, n_across):
    """validation/fluid.py's (through fluid3d, which loads it)."""
    sys.path.insert(0, str(Path(__file__).parent))
    from fluid3d import observed_order as order

    return order(errors, n_across)


def table(results: list[dict]) -> str:
    lines = [
        "| motion | D/δ | fluid particles | steps | load | exact | error | order |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for motion in ("rotation", "translation"):
        rows = [r for r in results if r["motion"] == motion]
        if not rows:
            continue
        orders = [
            None,
            *observed_order([abs(r["rel_error"]) for r in rows], [r["n_across"] for r in rows]),
        ]
        for r, o in zip(rows, orders, strict=True):
            lines.append(
                f"| {motion} | {r['n_across']:g} | {r['fluid_particles']} | {r['steps']} | "
                f"{r['value']:.5g} | {r['exact']:.5g} | {100 * r['rel_error']:+.2f} % | "
                + ("–" if o is None else f"{o:.2f}")
                + " |"
            )
    return "\n".join(lines)


def split_table(results: list[dict]) -> str:
    """The translating sphere's drag by part (fractions of the exact drag) and the error of
    each traction of M21 from the same run."""
    rows = [r for r in results if "split" in r]
    if not rows:
        return ""
    share = rows[0]["split_exact_pressure"]
    lines = [
        f"| D/δ | pressure (exact {share:.4f}) | viscous, tangential (exact {1 - share:.4f}) | "
        "viscous, normal (exact 0) | stress traction | flux traction |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        sp = r["split"]
        lines.append(
            f"| {r['n_across']:g} | {sp['pressure']:.4f} | {sp['tangential']:.4f} | "
            f"{sp['normal']:+.4f} | {100 * r['rel_error_stress']:+.2f} % | "
            f"{100 * r['rel_error_flux']:+.2f} % |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=float, nargs="+", default=[10, 15, 20, 30])
    ap.add_argument("--only", choices=("rotation", "translation"))
    ap.add_argument("--sound", type=float, default=SOUND)
    ap.add_argument("--quick", action="store_true", help="write to runs/sphere3d_quick/")
    ap.add_argument("--traction", choices=("stress", "flux"),
                    help="numerics.viscous_traction (default: the case default)")  # fmt: skip
    ap.add_argument("--end", type=float, default=END, help="the runs' end time (s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a numerics key for every run, e.g. continuity_filter=4 (repeatable)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.traction:
        TRACTION["viscous_traction"] = args.traction
    import tomllib

    for item in args.set:
        if "=" not in item:
            ap.error(f"--set {item!r}: expected KEY=VALUE, e.g. continuity_filter=4")
        key, value = item.split("=", 1)
        TRACTION[key.strip()] = tomllib.loads(f"v = {value}")["v"]
    if args.set or args.end != END:
        args.quick = True  # a probe, not the study: runs/sphere3d_quick/
    motions = [args.only] if args.only else ["rotation", "translation"]
    out_dir = QUICK_OUT if args.quick else DOCS
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for motion in motions:
        for n in args.n:
            res = run(n, motion, args.sound, args.end)
            print(json.dumps(res), flush=True)
            results.append(res)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    meta = {
        "command": "python validation/sphere3d.py " + " ".join(argv or sys.argv[1:]),
        "commit": commit,
        "date": time.strftime("%Y-%m-%d"),
        "machine": platform.processor() or platform.machine(),
    }
    name = "sphere3d_results.json" if args.sound == SOUND else f"sphere3d_c{args.sound:g}.json"
    if args.traction:
        name = name.replace(".json", f"_{args.traction}.json")
    path = out_dir / name
    if args.only and path.exists():  # keep the other motion's results of an earlier run
        kept = [r for r in json.loads(path.read_text())["results"] if r["motion"] != args.only]
        old = json.loads(path.read_text())["meta"]
        meta = {"runs": [*old.get("runs", [old]), meta]} if kept else meta
        results = kept + results
    path.write_text(json.dumps({"meta": meta, "results": results}, indent=1))
    print(table(results))
    print(split_table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
