"""The body work of a step at scale: many bodies against the same fluid without them.

    python benchmarks/bodies_scale.py [--dims 2 3] [--fluid 5e5] [--bodies 1000]
                                      [--fluid3d 5e5] [--spheres 200] [--steps 3]
                                      [--rounds 2] [--threads 1] [--quick] [--json out.json]

Two cases, each built twice in one process — with its bodies and without them (the same box,
fluid and settings; the fluid then also fills the bodies' room):

* 2-D: ``--bodies`` disks (R = 5 dx, D/dx = 10; ρ = 1100 kg/m³) placed at random (a
  ``[[body_sets]]`` of random sequential addition, seeded) in a closed square box of the
  fluid of ``cases/suspension.toml`` holding about ``--fluid`` fluid particles;
* 3-D: ``--spheres`` spheres (R = 4 dx, the fewest spacings the body checks allow; ρ = 1120)
  at random in a closed cube of the fluid and settings of ``cases/ten_cate.toml`` holding
  about ``--fluid3d`` fluid particles.

After two warm-up steps of each (Numba's compilation), ``--rounds`` rounds alternate
``--steps`` steps with bodies and ``--steps`` without, so that the host's drift falls on
both. Each step is timed whole: `Simulation.advance` (re-sort, the step) and then
`Simulation.check` (the checks a run makes after every step). Printed per round: the 1-minute
load average at its start (on a 2-core host a load above ~1 means another program shared the
cores), ms per step with and without bodies, the cost per particle-step of each and their
ratio, the **body work** — the share of the step with bodies above the cost of its particles
at the rate without bodies, 1 − (t₀/N₀)·N/t, by wall time and by the process's CPU time (on
one thread, the cost without the time other programs held the core) — and the shares of the
stepper's phases (`integrator.PhaseTimer`, as run.json's ``phase_seconds``: ``bodies`` is the
solids' loads — the fitted surface gradient, the traction sums, contact and lubrication;
``update`` includes the surface kinematics and the clearance safeguard; ``checks`` is
`Simulation.check`). At the end of each case, a table of each phase's ms per step with
bodies, without (scaled to the particle count with bodies) and the excess, medians over the
rounds. ``--quick``: small sizes (a check of the script in about a minute).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _base(name: str) -> dict:
    with open(ROOT / "cases" / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def case_2d(fluid: float, bodies: int, dx: float = 1e-4, radius_dx: float = 5.0) -> dict:
    """The 2-D case as a case dict (``cases/suspension.toml``'s fluid): a closed square box
    of about ``fluid`` fluid particles around ``bodies`` disks of radius ``radius_dx`` dx."""
    d = _base("suspension")
    r = radius_dx * dx
    cells = fluid + bodies * math.pi * radius_dx**2  # the box in dx²
    side = round(math.sqrt(cells)) * dx
    d["case"] = {"name": "bodies_scale_2d", "description": "bodies_scale.py, 2-D"}
    d["domain"] = {"lower": [0.0, 0.0], "upper": [side, side]}
    d["resolution"] = {"dx": dx}
    d["time"] = {"end": 10.0}
    d["output"] = {"interval": 1.0, "snapshot_interval": 0.0, "checkpoint_interval": 0.0}
    s = d["body_sets"][0]
    s.update(count=int(bodies), radius=r, region_lower=[0.0, 0.0], region_upper=[side, side])
    return d


def case_3d(fluid: float, spheres: int, dx: float = 1e-3, radius_dx: float = 4.0) -> dict:
    """The 3-D case as a case dict (``cases/ten_cate.toml``'s fluid and settings): a closed
    cube of about ``fluid`` fluid particles around ``spheres`` spheres of radius
    ``radius_dx`` dx."""
    d = _base("ten_cate")
    for k in ("bodies", "reference"):
        d.pop(k, None)
    r = radius_dx * dx
    cells = fluid + spheres * 4.0 / 3.0 * math.pi * radius_dx**3
    side = round(cells ** (1.0 / 3.0)) * dx
    d["case"] = {"name": "bodies_scale_3d", "dimension": 3, "description": "bodies_scale.py"}
    d["domain"] = {"lower": [0.0] * 3, "upper": [side] * 3}
    d["resolution"] = {**d["resolution"], "dx": dx}
    d["time"] = {"end": 10.0}
    d["output"] = {"interval": 1.0, "snapshot_interval": 0.0, "checkpoint_interval": 0.0}
    d["body_sets"] = [
        {
            "name": "cloud",
            "arrangement": "random",
            "shape": "sphere",
            "radius": r,
            "density": 1120.0,
            "count": int(spheres),
        }
    ]
    return d


def without_bodies(d: dict) -> dict:
    d = copy.deepcopy(d)
    d.pop("body_sets", None)
    d.pop("bodies", None)
    d["case"]["name"] += "_fluid"
    return d


def simulation(d: dict):
    from rigidsph.io.case import Case
    from rigidsph.solver.simulation import Simulation

    return Simulation(Case.from_dict(d, name=d["case"]["name"]).resolved, None)


def timed_steps(sim, steps: int) -> dict:
    """``steps`` steps of ``sim``, each `advance` then `check`: wall time per step and the
    phases per step (the stepper's, ``checks`` added)."""
    st = sim.stepper
    st.timer.t.clear()
    checks = 0.0
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    for _ in range(steps):
        sim.advance(1e9, check=False, max_steps=1)
        c0 = time.perf_counter()
        sim.check()
        checks += time.perf_counter() - c0
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    phases = {k: v / steps for k, v in st.timer.t.items()}
    phases["checks"] = checks / steps
    phases["untimed"] = wall / steps - sum(phases.values())
    return {"s_per_step": wall / steps, "cpu_s_per_step": cpu / steps, "phases": phases}


def compare(label: str, d: dict, steps: int, rounds: int) -> dict:
    print(f"{label}: building ...", flush=True)
    t0 = time.perf_counter()
    with_b = simulation(d)
    fluid = simulation(without_bodies(d))
    nb = len(with_b.body_ids)
    print(
        f"{label}: {nb} bodies, {with_b.system.n} particles ({with_b.system.nf} fluid); "
        f"without bodies {fluid.system.n} particles; built in {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    for sim in (with_b, fluid):
        sim.advance(1e9, max_steps=2)  # compilation, warm-up
    out = []
    for k in range(rounds):
        load = os.getloadavg()[0]
        a = timed_steps(with_b, steps)
        b = timed_steps(fluid, steps)
        n_a, n_b = with_b.system.n, fluid.system.n
        cost_a, cost_b = a["s_per_step"] / n_a, b["s_per_step"] / n_b
        work = 1.0 - cost_b / cost_a
        # by CPU time (one thread: the cost without the time other programs held the core)
        cpu_work = 1.0 - (b["cpu_s_per_step"] / n_b) / (a["cpu_s_per_step"] / n_a)
        ph = a["phases"]
        share = {p: v / a["s_per_step"] for p, v in ph.items()}
        top = ", ".join(
            f"{p} {100 * v:.1f} %" for p, v in sorted(share.items(), key=lambda kv: -kv[1])
        )
        print(
            f"{label} round {k + 1}: load {load:.2f}; with bodies {1e3 * a['s_per_step']:.1f} ms"
            f"/step ({1e6 * cost_a:.3f} µs per particle-step), without {1e3 * b['s_per_step']:.1f}"
            f" ms/step ({1e6 * cost_b:.3f} µs); per particle-step {cost_a / cost_b:.3f}×; body "
            f"work {100 * work:.1f} % (by CPU time {100 * cpu_work:.1f} %); phases with bodies: "
            f"{top}",
            flush=True,
        )
        out.append(
            {
                "load_1min": load,
                "with": a,
                "without": b,
                "particles_with": n_a,
                "particles_without": n_b,
                "cost_ratio": cost_a / cost_b,
                "body_work": work,
                "body_work_cpu": cpu_work,
                "bodies_phase_share": share.get("bodies", 0.0),
            }
        )
    med = statistics.median(r["body_work"] for r in out)
    med_cpu = statistics.median(r["body_work_cpu"] for r in out)
    bph = statistics.median(r["bodies_phase_share"] for r in out)
    # per phase: ms per step with bodies, without (scaled to the particles with bodies) and
    # the excess, medians over the rounds
    scale = with_b.system.n / fluid.system.n
    names = sorted({p for r in out for p in r["with"]["phases"]} | {"total"})
    rows = []
    for p in names:

        def ms(r, side, p=p):
            v = r[side]["s_per_step"] if p == "total" else r[side]["phases"].get(p, 0.0)
            return 1e3 * v

        w = statistics.median(ms(r, "with") for r in out)
        wo = statistics.median(scale * ms(r, "without") for r in out)
        rows.append((p, w, wo))
    rows.sort(key=lambda t: -(t[1] - t[2]) if t[0] != "total" else -1e300)
    print(f"{label}: per phase, ms per step (medians; without bodies scaled by {scale:.3f}):")
    for p, w, wo in rows:
        print(f"    {p:20s} with {w:9.1f}   without {wo:9.1f}   excess {w - wo:+9.1f}")
    print(
        f"{label}: median body work {100 * med:.1f} % of a step, by CPU time "
        f"{100 * med_cpu:.1f} % (goal ≤ 10 %); median "
        f"'bodies' phase {100 * bph:.1f} %; loads "
        + ", ".join(f"{r['load_1min']:.2f}" for r in out),
        flush=True,
    )
    return {
        "bodies": nb,
        "rounds": out,
        "median_body_work": med,
        "median_body_work_cpu": med_cpu,
        "median_bodies_phase": bph,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3], choices=[2, 3])
    ap.add_argument("--fluid", type=float, default=5e5, help="2-D fluid particles")
    ap.add_argument("--bodies", type=int, default=1000, help="2-D disks")
    ap.add_argument("--fluid3d", type=float, default=5e5, help="3-D fluid particles")
    ap.add_argument("--spheres", type=int, default=200, help="3-D spheres")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--quick", action="store_true", help="small sizes: 2e4 / 3e4 fluid, 40 / 5 bodies"
    )
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    if a.quick:
        a.fluid, a.bodies, a.fluid3d, a.spheres = 2e4, 40, 3e4, 5
    from rigidsph.solver import threadpool

    threadpool.start(threads=a.threads)
    print(f"threads {a.threads}, load {os.getloadavg()[0]:.2f} at the start", flush=True)
    results = {}
    for dim in a.dims:
        d = case_2d(a.fluid, a.bodies) if dim == 2 else case_3d(a.fluid3d, a.spheres)
        results[f"{dim}d"] = compare(f"{dim}-D", d, a.steps, a.rounds)
        if a.json:  # after each case, so that a failure later keeps it
            a.json.write_text(
                json.dumps({"args": vars(a) | {"json": str(a.json)}, **results}, indent=2)
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
