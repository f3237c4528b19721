"""The fluid's smallest gap to the box walls, step by step, from a run's checkpoint.

Continues a run from one of its checkpoints for ``--steps`` steps (nothing is written to the
run folder) with the given ``numerics.shifting_walls`` and prints, after each step, the
smallest distance of a fluid particle to a box wall (in dx) and that particle's density. It is
the measurement behind docs/method.md, M17 (shifting next to walls): on the ten Cate case with
the paper's full shifting, the particle nearest a top corner creeps towards the top wall;
with ``tangential`` it stays where it is::

    rigidsph run ten_cate --set numerics.shifting_walls=full --set time.end=0.5 \\
        --out runs/ten_cate_full
    python validation/wall_gap.py runs/ten_cate_full/checkpoint.h5 --steps 50 --mode full
    python validation/wall_gap.py runs/ten_cate_full/checkpoint.h5 --steps 50 --mode tangential
"""

from __future__ import annotations

import argparse
import copy
import math

import numpy as np

from rigidsph.io.checkpoint import load_checkpoint
from rigidsph.solver.simulation import Simulation


def wall_gaps(path: str, steps: int, mode: str, every: int = 1) -> list[dict]:
    """Step the checkpoint's state ``steps`` times with ``numerics.shifting_walls = mode``;
    the smallest fluid–wall gap (over the non-periodic axes) after every ``every`` steps."""
    arrays, meta = load_checkpoint(path)
    case = copy.deepcopy(meta["case"])
    case["numerics"]["shifting_walls"] = mode
    sim = Simulation(case, None)
    sim.restore(arrays, meta)
    s = sim.system
    pr = s.params
    walled = pr.box <= 0.0
    rows = []
    for k in range(steps):
        sim.advance(math.inf, check=True, max_steps=1)
        if (k + 1) % every and k + 1 < steps:
            continue
        x = s.x[: s.nf][:, walled]
        gap = np.minimum(x - pr.lower[walled], pr.upper[walled] - x).min(axis=1)
        i = int(np.argmin(gap))
        rows.append(
            {
                "t": sim.t,
                "step": sim.step_count,
                "gap_dx": float(gap[i] / pr.dx),
                "x": s.x[i].tolist(),
                "density": float(s.rho[i]),
            }
        )
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", help="a run's checkpoint.h5 (or checkpoint.1.h5, ...)")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--every", type=int, default=10, help="print every N steps")
    ap.add_argument("--mode", choices=("full", "tangential"), default="tangential")
    a = ap.parse_args(argv)
    for r in wall_gaps(a.checkpoint, a.steps, a.mode, a.every):
        pos = ", ".join(f"{v:.5f}" for v in r["x"])
        print(
            f"t = {r['t']:.5f} s  step {r['step']}  smallest wall gap {r['gap_dx']:.3f} dx  "
            f"at ({pos}) m, density {r['density']:.1f} kg/m³"
        )


if __name__ == "__main__":
    main()
