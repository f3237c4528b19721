"""Do two versions of rigidsph give the same results up to round-off?

    python validation/roundoff_check.py --base 609c828 [--threads 1] [--new-set KEY=VALUE ...]

Checks out ``--base`` (any git revision) into a temporary worktree, runs a few short cases
with it and with the working tree — case A (single layer, and static ghosts), Taylor–Green
(periodic) and the two-disk case B (contact, two bodies) — and prints, for each, the largest
difference of the final particle fields and of the bodies' velocities relative to their size.
Optimisations must leave these at the level of floating-point round-off (≲ 1e-12 after a
few hundred steps; chaotic growth over long runs aside). ``--new-set`` adds case overrides to
the working tree's runs only (keys the base may not know), e.g. ``--new-set
numerics.neighbour_skin=0`` for a cell search at every step, as before the Verlet skin.
"""

from __future__ import annotations

import argparse
import csv
import glob
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import meshio
import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "A": ("single_disk.toml", ["resolution.dx=2.5e-4", "time.end=0.03"]),
    "A_ghost": (
        "single_disk.toml",
        ["resolution.dx=2.5e-4", "time.end=0.02", "numerics.boundary=static_ghost"],
    ),
    "taylor_green": ("taylor_green.toml", ["time.end=0.05"]),
    "B": ("dkt.toml", ["time.end=0.02", "fluid.viscosity=0.005"]),  # pinned: the default changed
}


def run(tree: Path, case: str, sets: list[str], out: Path, threads: int) -> None:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    cmd = [sys.executable, "-m", "rigidsph.cli", "run", str(tree / "cases" / case)]
    cmd += ["--out", str(out), "--quiet", "--threads", str(threads)]
    for s in sets + [f"output.snapshot_interval={sets_end(sets)}"]:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True, env=env, cwd=tree, stdout=subprocess.DEVNULL)


def sets_end(sets: list[str]) -> str:
    return next(s.split("=")[1] for s in sets if s.startswith("time.end="))


def rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.abs(a).max()) or 1.0
    return float(np.abs(a - b).max()) / scale


def compare(a: Path, b: Path) -> dict[str, float]:
    fa = sorted(glob.glob(str(a / "snapshots" / "*.vtu")))[-1]
    fb = sorted(glob.glob(str(b / "snapshots" / "*.vtu")))[-1]
    ma, mb = meshio.read(fa), meshio.read(fb)
    out = {"positions": rel(ma.points, mb.points)}
    for k in ("velocity", "pressure", "density"):
        out[k] = rel(np.asarray(ma.point_data[k], float), np.asarray(mb.point_data[k], float))

    def bodies(p: Path) -> np.ndarray:
        rows = list(csv.DictReader(open(p / "bodies.csv")))
        return np.array([[float(r["vx"]), float(r["vy"]), float(r["omega"])] for r in rows])

    if (a / "bodies.csv").exists() and bodies(a).size:
        out["body velocities"] = rel(bodies(a), bodies(b))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--new-set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(base), a.base],
            check=True,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
        )
        try:
            worst = 0.0
            for name in a.cases:
                case, sets = CASES[name]
                ra, rb = Path(tmp) / f"{name}_base", Path(tmp) / f"{name}_new"
                run(base, case, sets, ra, a.threads)
                run(ROOT, case, sets + a.new_set, rb, a.threads)
                d = compare(ra, rb)
                worst = max(worst, *d.values())
                print(f"{name:13s} " + "  ".join(f"{k} {v:.1e}" for k, v in d.items()), flush=True)
            print(f"largest relative difference: {worst:.1e}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
