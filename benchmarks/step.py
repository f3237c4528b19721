"""Throughput of the complete step on paper case A.

    python benchmarks/step.py [--dx 2e-4 1e-4 5e-5] [--steps 20] [--threads 1 2]
                              [--set KEY=VALUE ...] [--checkpoint FILE] [--json out.json]

For each resolution and thread count (each in a fresh subprocess, so the thread pool is
set before Numba starts) it builds case A (single-layer walls, modified continuity and
shifting on), runs a warm-up step, then times ``--steps`` steps and reports particle-steps
per second, pair interactions per second, the time per phase, the peak resident memory
per particle and how many cell searches the neighbour search ran per step (fewer than one
with a Verlet skin, ``numerics.neighbour_skin``; the steps start from rest, where the
candidates last longest). ``--set`` overrides case keys as ``rigidsph run --set`` does.
Default sizes ≈ 30k, 120k and 480k particles (dx = 2e-4, 1e-4, 5e-5 m; the fluid count is
0.02 × 0.06 / dx²).

``--case channel3d`` times instead the 3-D square channel of `channel3d_overrides` (the
bundled ``duct`` case: single-layer walls on four sides, periodic along x, 20 spacings
across at dx = 5e-5 m, flow from rest driven by a body force), made ``--size`` particles
long (a list: one child per size); `benchmarks/step3d.py` compares it with case A.

``--checkpoint FILE`` starts instead from a run's checkpoint: a moving state, where the
particles use up the skin sooner and the neighbour search runs more often, as in a run.
The one used in docs/performance.md is case A at δ = 1e-4 m after 0.1 s:

    rigidsph run cases/single_disk.toml --set resolution.dx=1e-4 --set time.cfl=0.5 \
        --set time.end=0.1 --threads 2 --out runs/explore/A_10000_t0.1
    python benchmarks/step.py --checkpoint runs/explore/A_10000_t0.1/checkpoint.h5
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHANNEL_DX = 5e-5  # the 3-D channel's spacing: 20 across its 1 mm × 1 mm section
CHANNEL_WIDTH = 1e-3


def channel3d_overrides(size: float, dx: float = CHANNEL_DX) -> dict:
    """Overrides of the bundled ``duct`` case that make it a 3-D channel of about ``size``
    particles: the 1 mm square section at spacing ``dx`` (n = 1 mm/dx fluid particles across,
    n² + 4n particles per slice with the four single-layer walls), as many slices long as
    ``size`` needs."""
    n = round(CHANNEL_WIDTH / dx)
    slices = max(round(size / (n * n + 4 * n)), 6)
    return {
        "resolution.dx": dx,
        "domain.upper": [slices * dx, CHANNEL_WIDTH, CHANNEL_WIDTH],
        "time.end": 1e3,
    }


def _child(
    dx: float,
    steps: int,
    sets: list[str],
    checkpoint: Path | None = None,
    case_name: str = "A",
    size: float = 5e5,
) -> dict:
    import numba

    from rigidsph.io.case import Case
    from rigidsph.io.checkpoint import load_checkpoint
    from rigidsph.solver.simulation import Simulation

    over = dict(kv.split("=", 1) for kv in sets)
    if case_name == "channel3d":
        over = {**channel3d_overrides(size), **over}
        case = Case.from_toml(ROOT / "cases" / "duct.toml", overrides=over).resolved
        dx = float(case["resolution"]["dx"])
    elif checkpoint is None:
        over.update({"resolution.dx": dx, "time.end": 1.0})
        case = Case.from_toml(ROOT / "cases" / "single_disk.toml", overrides=over).resolved
    else:
        arrays, meta = load_checkpoint(checkpoint)
        over["time.end"] = 1e9
        case = Case.from_dict(meta["case"], name=meta["case"]["case"]["name"])
        case = case.with_overrides(over).resolved
    from rigidsph.solver.integrator import (
        PAIR_VISITS_PER_STEP,
    )  # (and JIT caches, before the baseline)

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    sim = Simulation(case, None)
    if checkpoint is not None:
        sim.restore(arrays, meta)
        dx = float(case["resolution"]["dx"])
    n = sim.system.n
    sim.advance(1e9, max_steps=2)  # compile + warm-up
    st = sim.stepper
    st.timer.t.clear()
    pairs0 = st.pairs_total
    t_start = float(sim.t)
    searches0 = st.search.searches
    t0 = time.perf_counter()
    c0 = time.process_time()
    sim.advance(1e9, max_steps=steps)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    pairs = (st.pairs_total - pairs0) / steps
    return {
        "case": case_name,
        "dx": dx,
        "particles": n,
        "threads": numba.get_num_threads(),
        "steps": steps,
        "wall_s": wall,
        "particle_steps_per_second": n * steps / wall,
        # CPU seconds of all threads (spinning ones included): on one thread, the cost
        # without the time other programs held the core
        "cpu_s": cpu,
        "cpu_particle_steps_per_second": n * steps / cpu,
        "pairs_per_particle": pairs / n,
        # pair visits per step (integrator.PAIR_VISITS_PER_STEP), neighbour search not counted
        "pair_interactions_per_second": pairs * PAIR_VISITS_PER_STEP * steps / wall,
        "phase_seconds_per_step": {k: v / steps for k, v in st.timer.t.items()},
        "peak_rss_bytes_per_particle": (rss - rss0 * 1024) / n,
        "cell_searches_per_step": (st.search.searches - searches0) / steps,
        "overrides": sets,
        "checkpoint": None if checkpoint is None else str(checkpoint),
        "t_start": t_start,
        "baseline_rss_bytes": rss0 * 1024,
    }


def require_checkpoint(ap: argparse.ArgumentParser, path: Path | None) -> None:
    """Stop with a usage error when ``--checkpoint`` names no file (also benchmarks/threads.py)."""
    if path is not None and not path.is_file():
        ap.error(
            f"--checkpoint {path}: no such file; write one with `rigidsph run "
            "cases/single_disk.toml --set resolution.dx=1e-4 --set time.cfl=0.5 --set "
            "time.end=0.1 --threads 2 --out runs/explore/A_10000_t0.1` (its checkpoint.h5)"
        )


def run_child(
    threads: int,
    dx: float,
    steps: int,
    sets=(),
    checkpoint: Path | None = None,
    case: str = "A",
    size: float = 0.0,
    src: Path | None = None,
) -> dict:
    """One measurement in a fresh process (``NUMBA_NUM_THREADS=threads``; ``src``: the package
    sources to run, default the working tree's); returns its `_child` record."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    if src is not None:
        env["PYTHONPATH"] = str(src)
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--dx", str(dx), "--steps", str(steps)]
        + ["--case", case, "--size", str(size or 5e5)]
        + [f"--set={kv}" for kv in sets]
        + ([] if checkpoint is None else ["--checkpoint", str(checkpoint)]),
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dx", type=float, nargs="+", default=[2e-4, 1e-4, 5e-5])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument(
        "--checkpoint",
        type=Path,
        help="start from this run checkpoint (a moving state) instead of case A at rest; "
        "--dx is then the checkpoint's own",
    )
    ap.add_argument("--case", choices=["A", "channel3d"], default="A")
    ap.add_argument(
        "--size",
        type=float,
        nargs="+",
        default=[5e5],
        help="particles of the 3-D channel (--case channel3d), one child per size",
    )
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    require_checkpoint(ap, a.checkpoint)
    if a.child:
        r = _child(a.dx[0], a.steps, a.set, a.checkpoint, a.case, a.size[0])
        print(json.dumps(r))
        return 0

    def child(dx: float, steps: int, threads: int, size: float = 0.0, case: str = "A") -> dict:
        return run_child(threads, dx, steps, a.set, a.checkpoint, case, size)

    # a small run first fills Numba's cache, so that every measured child loads compiled
    # kernels and its peak memory is the simulation's, not the compiler's
    child(2.5e-4, 1, 1, 2e4, a.case)
    results = []
    if a.case == "channel3d":
        sizes = [(CHANNEL_DX, s) for s in a.size]
    else:
        sizes = [(dx, 0.0) for dx in (a.dx if a.checkpoint is None else a.dx[:1])]
    for dx, size in sizes:
        for th in a.threads:
            r = child(dx, a.steps, th, size, a.case)
            results.append(r)
            ph = ", ".join(
                f"{k} {1e3 * v:.1f}"
                for k, v in sorted(r["phase_seconds_per_step"].items(), key=lambda kv: -kv[1])
            )
            print(
                f"N={r['particles']:>7d} threads={th}  {r['particle_steps_per_second']:.3g} "
                f"particle-steps/s  {r['pair_interactions_per_second']:.3g} pairs/s  "
                f"{r['peak_rss_bytes_per_particle']:.0f} B/particle  "
                f"{r['cell_searches_per_step']:.2f} searches/step  [ms/step: {ph}]",
                flush=True,
            )
    if a.json:
        a.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
