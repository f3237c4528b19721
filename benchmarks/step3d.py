"""The 3-D step against the 2-D one: cost per particle-step, threads, size, memory.

    python benchmarks/step3d.py [--rounds 3] [--size 5e5] [--steps 5] [--a-steps 30]
                                [--threads 1 2] [--sizes 1e5 2.5e5 5e5 1e6 2e6] [--json out.json]

Every measurement is a fresh process running `benchmarks/step.py --child` (compiled kernels
from Numba's cache; a first small run of each case fills it), at rest, so that the thread
count is set before Numba starts and the peak memory is that of one simulation. Three parts,
each optional (an empty list skips it):

* ``--rounds``: case A (δ = 1e-4 m, 121 143 particles, ``--a-steps`` steps) and the 3-D
  channel of `step.channel3d_overrides` (``--size`` particles, ``--steps`` steps), one thread,
  alternating, ``--rounds`` times: µs per particle-step of each, their ratio per round
  (3-D / 2-D), median and quartiles — by wall time and by the process's CPU time (on one
  thread, the cost without the time other programs held the core);
* ``--threads``: the channel at ``--size`` on each thread count, alternating, ``--rounds``
  times: particle-steps/s and the speed-up of each round over its one-thread run;
* ``--sizes``: the channel at each size, one thread: µs per particle-step and the peak
  resident memory per particle (`step.py`'s ``peak_rss_bytes_per_particle``).

Each line also prints the 1-minute load average when the child started (``os.getloadavg``):
on a 2-core host a load above ~1 means another program shared the cores, and a two-thread
figure taken then says little about the code.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from step import run_child  # noqa: E402

A_DX = 1e-4


def quartiles(v: list[float]) -> tuple[float, float, float]:
    if len(v) < 2:
        return v[0], v[0], v[0]
    q = statistics.quantiles(v, n=4)
    return q[0], statistics.median(v), q[2]


def measure(threads: int, case: str, steps: int, size: float = 0.0) -> dict:
    load = os.getloadavg()[0]
    r = run_child(threads, A_DX, steps, case=case, size=size)
    r["load_1min"] = load
    r["us_per_particle_step"] = 1e6 / r["particle_steps_per_second"]
    r["cpu_us_per_particle_step"] = 1e6 / r["cpu_particle_steps_per_second"]
    return r


def line(tag: str, r: dict) -> str:
    ph = ", ".join(
        f"{k} {1e3 * v:.0f}"
        for k, v in sorted(r["phase_seconds_per_step"].items(), key=lambda kv: -kv[1])[:6]
    )
    return (
        f"{tag:10s} N={r['particles']:>8d} threads={r['threads']} "
        f"{r['particle_steps_per_second']:.3g} particle-steps/s  "
        f"{r['us_per_particle_step']:.2f} µs (cpu {r['cpu_us_per_particle_step']:.2f})  "
        f"{r['pairs_per_particle']:.1f} pairs  {r['peak_rss_bytes_per_particle']:.0f} B/particle  "
        f"load {r['load_1min']:.2f}  [ms/step: {ph}]"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--size", type=float, default=5e5)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--a-steps", type=int, default=30)
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--sizes", type=float, nargs="*", default=[1e5, 2.5e5, 5e5, 1e6, 2e6])
    ap.add_argument("--no-compare", action="store_true", help="skip the 3-D / 2-D rounds")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    out: dict = {"compare": [], "threads": [], "sizes": []}
    run_child(1, 2.5e-4, 1)  # fill Numba's cache for both cases
    run_child(1, A_DX, 1, case="channel3d", size=2e4)

    if not a.no_compare and a.rounds > 0:
        ratio, ratio_cpu = [], []
        for k in range(a.rounds):
            r2 = measure(1, "A", a.a_steps)
            r3 = measure(1, "channel3d", a.steps, a.size)
            out["compare"].append({"A": r2, "channel3d": r3})
            print(line(f"{k + 1} A", r2), flush=True)
            print(line(f"{k + 1} 3-D", r3), flush=True)
            ratio.append(r3["us_per_particle_step"] / r2["us_per_particle_step"])
            ratio_cpu.append(r3["cpu_us_per_particle_step"] / r2["cpu_us_per_particle_step"])
        for name, v in (("wall", ratio), ("cpu", ratio_cpu)):
            q1, med, q3 = quartiles(v)
            print(f"3-D / 2-D cost per particle-step ({name}): median {med:.2f}, quartiles "
                  f"{q1:.2f}–{q3:.2f} ({a.rounds} rounds)")  # fmt: skip

    if len(a.threads) > 1 and a.rounds > 0:
        speedups: dict[int, list[float]] = {t: [] for t in a.threads[1:]}
        for k in range(a.rounds):
            base = None
            for t in a.threads:
                r = measure(t, "channel3d", a.steps, a.size)
                out["threads"].append(r)
                print(line(f"{k + 1} th{t}", r), flush=True)
                if base is None:
                    base = r
                else:
                    speedups[t].append(
                        r["particle_steps_per_second"] / base["particle_steps_per_second"]
                    )
        for t, v in speedups.items():
            q1, med, q3 = quartiles(v)
            print(f"speed-up {t} threads / {a.threads[0]}: median {med:.2f}, quartiles "
                  f"{q1:.2f}–{q3:.2f} ({a.rounds} rounds)")  # fmt: skip

    for size in a.sizes:
        r = measure(1, "channel3d", max(2, a.steps // 2) if size > 1e6 else a.steps, size)
        out["sizes"].append(r)
        print(line("size", r), flush=True)
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
