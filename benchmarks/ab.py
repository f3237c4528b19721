"""The step's throughput of the working tree against another revision, side by side.

    python benchmarks/ab.py --base REV [--dx 1e-4] [--steps 30] [--threads 2] [--rounds 3]
                            [--case A|channel3d] [--size 1e5]

Checks out ``--base`` into a temporary worktree and runs `benchmarks/step.py` of the working
tree (case A at ``--dx``, or with ``--case channel3d`` the 3-D channel of ``--size``
particles; one thread count) alternately with the base's package and the working tree's,
``--rounds`` times each, so that both see the same drift of the machine's speed. Prints each
measurement, the median particle-steps/s of each side and their ratio (new / base), by wall
time and by the processes' CPU time (on one thread, the cost without the time other programs
held the core). The comparisons in docs/performance.md come from this command.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))
from roundoff_check import worktree  # noqa: E402  (the same checkout as the round-off check)


def measure(
    src: Path, dx: float, steps: int, threads: int, case: str = "A", size: float = 1e5
) -> tuple[float, float]:
    """(particle-steps/s by wall time, by CPU time) of one `step.py` child on ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_NUM_THREADS=str(threads))
    cmd = [sys.executable, str(ROOT / "benchmarks" / "step.py"), "--child", "--dx", str(dx)]
    cmd += ["--steps", str(steps), "--case", case, "--size", str(size)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    # (a base older than the CPU-time field reports only the wall rate)
    return float(r["particle_steps_per_second"]), float(r.get("cpu_particle_steps_per_second", 0))


def paired(new: list[float], base: list[float]) -> str:
    pairs = sorted(n / b for n, b in zip(new, base, strict=True))
    q = statistics.quantiles(pairs, n=4) if len(pairs) > 1 else [pairs[0]] * 3
    return f"median {statistics.median(pairs):.3f}, quartiles {q[0]:.3f}–{q[2]:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--dx", type=float, default=1e-4)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--case", choices=["A", "channel3d"], default="A")
    ap.add_argument("--size", type=float, default=1e5, help="particles (--case channel3d)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp, worktree(a.base, Path(tmp)) as base:
        sides = {"base": base / "src", "new": ROOT / "src"}
        for src in sides.values():  # compile both (Numba's cache), not timed
            measure(src, 2.5e-4, 1, 1, a.case, 2e4)
        got: dict[str, list[float]] = {k: [] for k in sides}
        cpu: dict[str, list[float]] = {k: [] for k in sides}
        for r in range(a.rounds):
            for k, src in sides.items():
                wall, c = measure(src, a.dx, a.steps, a.threads, a.case, a.size)
                got[k].append(wall)
                cpu[k].append(c)
                print(
                    f"round {r + 1} {k:4s} {wall:.4g} particle-steps/s (by CPU time {c:.4g}), "
                    f"load {os.getloadavg()[0]:.2f}",
                    flush=True,
                )
        med = {k: statistics.median(v) for k, v in got.items()}
        # paired ratios (each round's new against the base just before it) cancel the slow
        # drift of the machine's speed; their median and quartiles say how sure the ratio is
        what = f"dx {a.dx:g}" if a.case == "A" else f"channel3d {a.size:g} particles"
        print(
            f"median base {med['base']:.4g}, new {med['new']:.4g} particle-steps/s; "
            f"ratio new/base {med['new'] / med['base']:.3f}; paired ratios: "
            f"{paired(got['new'], got['base'])}; by CPU time: "
            + (paired(cpu["new"], cpu["base"]) if min(cpu["base"] + cpu["new"]) > 0 else "–")
            + f" ({what}, {a.steps} steps, {a.threads} threads, {a.rounds} rounds, base {a.base})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
