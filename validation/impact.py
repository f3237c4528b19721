"""Impacts of a heavy body on a wall: does the run complete, how close does the body come,
and how fast does it leave (docs/method.md M28, docs/validation.md "Impacts").

The case is case A's disk made three times denser than the fluid (the impact of issue
reports: it reaches the bottom wall at about 0.2 m/s), run with the impact barrier off, with
lubrication instead, with the barrier at a stop gap of δ and at its default::

    python validation/impact.py run --out runs/impact --threads 1
    python validation/impact.py measure runs/impact/*

``run`` takes ``--variants`` (default: all four) and ``--end`` (s); ``measure`` prints one
table row per run folder: whether it completed (or where it stopped), the disk's speed on
entering the contact range ε, its closest gap, its largest upward speed after the impact
and their ratio (the rebound), the Stokes number ρ_s U D/(9 μ) of the impact and the
pair-stages in which the barrier acted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from rigidsph.io.results import load_body_history

BASE = [
    "bodies.disk.density=3000",
    "fluid.sound_speed=3.0",
    "output.interval=0.0002",  # the closest gap and the rebound resolved in bodies.csv
]
VARIANTS = {
    "no_barrier": ["contact.impact_barrier=false"],
    "lubrication": ["contact.impact_barrier=false", "contact.lubrication=true"],
    "stop_gap_1": ["contact.stop_gap=1"],
    "default": [],
}


def run(variants: list[str], out: Path, end: float, threads: int, extra=()) -> None:
    """Run each variant of case A's heavy disk into ``out/<variant>`` (a failed run leaves
    its folder with run.json's ``error``); ``extra``: more KEY=VALUE for every variant."""
    for name in variants:
        sets = [*BASE, *VARIANTS[name], *extra, f"time.end={end!r}"]
        cmd = ["rigidsph", "run", "single_disk", "--threads", str(threads),
               "--out", str(out / name)]  # fmt: skip
        for s in sets:
            cmd += ["--set", s]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=False)


def measure(folder: Path) -> dict:
    """The impact of the run in ``folder`` (its bodies.csv, run.json and case)."""
    info = json.loads((folder / "run.json").read_text())
    case = info["case"]
    body = case["bodies"][0]
    radius, rho_s = float(body["radius"]), float(body["density"])
    dx = float(case["resolution"]["dx"])
    con = case["contact"]
    eps = con["distance"] if con["distance"] > 0 else con["range"] * dx
    mu = float(case["fluid"]["viscosity"])
    lower = float(case["domain"]["lower"][1])
    h = load_body_history(folder)
    t = h["time"].to_numpy()
    gap = h["y"].to_numpy() - radius - lower
    vy = h["vy"].to_numpy()
    inside = np.flatnonzero(gap < eps)
    row = {
        "run": folder.name,
        "status": info.get("status"),
        "t_end": float(info.get("time", t[-1])),
        "error": info.get("error"),
        "closest_gap_dx": float(gap.min() / dx),
        "barrier_engaged": info.get("impact_barrier_engaged"),
    }
    if len(inside):
        k = int(inside[0])
        u_in = float(-vy[k - 1]) if k > 0 else float(-vy[k])  # the last row above ε
        row["impact_speed"] = u_in
        row["stokes"] = rho_s * u_in * 2 * radius / (9 * mu)
        if row["status"] != "failed":
            row["rebound_speed"] = float(max(vy[k:].max(), 0.0))
            row["rebound_ratio"] = row["rebound_speed"] / u_in if u_in > 0 else None
    return row


def table(rows: list[dict]) -> str:
    head = ("| run | outcome | impact speed (m/s) | Stokes number | closest gap (δ) | "
            "largest rebound speed (m/s) | rebound / impact | barrier pair-stages |\n"
            "|---|---|---|---|---|---|---|---|")  # fmt: skip
    lines = [head]
    for r in rows:
        if r["status"] == "failed":
            outcome = f"stopped at t = {r['t_end']:.4f} s"
        else:
            outcome = f"completed to t = {r['t_end']:.3f} s"

        def f(key, fmt, r=r):
            v = r.get(key)
            return "—" if v is None else format(v, fmt)

        lines.append(
            f"| `{r['run']}` | {outcome} | {f('impact_speed', '.3f')} | {f('stokes', '.0f')} | "
            f"{r['closest_gap_dx']:.2f} | {f('rebound_speed', '.3f')} | "
            f"{f('rebound_ratio', '.2f')} | {f('barrier_engaged', 'd')} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    r.add_argument("--out", type=Path, default=Path("runs/impact"))
    r.add_argument("--end", type=float, default=0.5)
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a case key for every variant (repeatable)")  # fmt: skip
    m = sub.add_parser("measure")
    m.add_argument("folders", nargs="+", type=Path)
    a = ap.parse_args(argv)
    if a.cmd == "run":
        run(a.variants, a.out, a.end, a.threads, a.set)
        return 0
    rows = [measure(f) for f in a.folders]
    print(table(rows))
    for row in rows:
        if row["error"]:
            print(f"\n{row['run']}: {row['error']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
