"""Throughput of a run over 1, 2, … MPI ranks, and what its halos cost.

    python benchmarks/mpi_scaling.py [--case single_disk] [--dx 2e-4] [--steps 60]
                                     [--ranks 1 2] [--threads 1] [--set KEY=VALUE ...]
                                     [--decomposition rcb slabs] [--weak] [--weak-by dx|domain]
                                     [--json FILE]

Runs ``rigidsph run CASE`` (``mpiexec -n K`` for K > 1, the mpiexec beside the Python
executable or on PATH) for about ``--steps`` steps with ``--threads`` Numba threads per rank,
each into a fresh folder, and prints from its run.json:

* **strong scaling** (the same problem at every K): particles, particle-steps per second
  (the whole loop: time step, steps, checks, outputs), the speed-up over the first entry of
  ``--ranks``, the halo particles per rank (mean and largest) and as a fraction of the owned
  ones, the bytes a step sends (all ranks: the halo exchanges of the passes; migrations and
  halo rebuilds), the share of the step spent in halo exchanges and migration (rank 0's),
  the point-to-point messages a step sends (all ranks, exchanges and migrations together)
  and the largest peak memory of a rank (run.json ``mpi.peak_memory_mb``; for one process
  the peak resident memory of the child process);
* with ``--weak``, also **weak scaling** (the same particles per rank): each K runs the case
  at δ_K = δ K^(-1/d) (d the case's dimension: dx/√K in 2-D, dx/∛K in 3-D), so that
  N ∝ 1/δ^d ∝ K in a domain of fixed size (the case's lattice snaps δ_K to divide the box,
  so N/K varies by a few per cent: the efficiency is taken per particle), for the same
  number of steps. It prints the particles per rank, the time per step, its ratio to K = 1,
  the weak-scaling efficiency E_w = (particle-steps/s per rank at K) / (particle-steps/s at
  K = 1) (= t(1)/t(K) where N/K is the same), the halo fraction, the bytes per halo particle
  per step, the messages per step and the peak memory per rank. ``--weak-by domain`` keeps δ
  and makes the domain K times as long along its longest axis instead (the bodies where they
  are): for cases whose δ must divide a periodic length, and the usual weak scaling of a
  growing domain.

``--decomposition`` runs each K > 1 with each of the decompositions named
(``RIGIDSPH_DECOMPOSITION``: "rcb", the default, or "slabs"). ``--json FILE`` writes every
measured number (one record per run: the series, K, decomposition, δ, particles, steps,
particle-steps/s, seconds per step, the halo and byte and message counts, the memory) for
`benchmarks/mpi_projection.py`. Needs ``pip install "rigidsph[mpi]"`` for K > 1. The time step
of the case at rest sets ``time.end`` (Δt = CFL δ / c), so every K of a series runs the same
steps.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _mpiexec() -> str:
    exe = Path(sys.executable).with_name("mpiexec")
    found = str(exe) if exe.exists() else shutil.which("mpiexec")
    if found is None:
        raise SystemExit('no mpiexec: pip install "rigidsph[mpi]"')
    return found


def run(case: str, sets: list[str], ranks: int, threads: int, out: Path,
        decomposition: str | None = None) -> dict:  # fmt: skip
    """run.json of one run, with ``child_peak_memory_mb`` (the peak resident memory of the
    process started: the run itself for one rank, the launcher for several)."""
    cmd = [sys.executable, "-m", "rigidsph.cli", "run", case, "--out", str(out), "--quiet"]
    cmd += ["--threads", str(threads)]
    for s in sets:
        cmd += ["--set", s]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    env = {k: v for k, v in os.environ.items() if k not in ("PMI_SIZE", "PMI_RANK")}
    if decomposition is not None:
        env["RIGIDSPH_DECOMPOSITION"] = decomposition
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    info = json.loads((out / "run.json").read_text())
    scale = 2**20 if sys.platform == "darwin" else 2**10  # ru_maxrss: bytes on macOS, else KiB
    info["child_peak_memory_mb"] = usage.ru_maxrss / scale
    return info


def _sets(resolved: dict, dx: float, steps: int, extra: list[str]) -> list[str]:
    cfl = float(resolved["time"]["cfl"])
    c = float(resolved["fluid"]["sound_speed"])
    end = steps * cfl * dx / c
    return [
        f"resolution.dx={dx!r}",
        f"time.end={end!r}",
        "output.plot=false",
        "output.snapshot_interval=0",
        f"output.interval={end!r}",
        f"output.checkpoint_interval={end!r}",
        *extra,
    ]


def record(info: dict, series: str, ranks: int, dx: float) -> dict:
    """The measured numbers of one run (what ``--json`` writes)."""
    ph = info["phase_seconds"]
    comm = ph.get("halo_exchange", 0.0) + ph.get("migration", 0.0)
    rate = info["particle_steps_per_second"]
    n = info["particles"]
    rec = {
        "series": series,
        "ranks": ranks,
        "dx": dx,
        "dim": info.get("dim"),
        "particles": n,
        "steps": info["steps"],
        "particle_steps_per_second": rate,
        "seconds_per_step": n / rate,
        "communication_share": comm / max(sum(ph.values()), 1e-30),
        "threads": info.get("threads"),
    }
    mpi = info.get("mpi")
    if mpi:
        hp = mpi["halo_particles"]
        halo = sum(hp)
        ex_b = mpi["exchange_bytes_per_step"]
        rec.update(
            decomposition=mpi.get("decomposition", "slabs"),
            owned_particles=mpi["owned_particles"],
            halo_particles=hp,
            halo_fraction=halo / max(sum(mpi["owned_particles"]), 1),
            exchange_bytes_per_step=ex_b,
            migration_bytes_per_step=mpi["migration_bytes_per_step"],
            bytes_per_halo_particle_per_step=ex_b / max(halo, 1),
            halo_exchanges_per_step=mpi["halo_exchanges_per_step"],
            exchange_messages_per_step=mpi.get("exchange_messages_per_step"),
            migration_messages_per_step=mpi.get("migration_messages_per_step"),
            messages_per_step=(mpi.get("exchange_messages_per_step") or 0.0)
            + (mpi.get("migration_messages_per_step") or 0.0),
            peak_memory_mb=mpi["peak_memory_mb"],
            # the ranks each rank exchanges halos with (RCB's neighbours; every other for slabs)
            partners_mean=(
                sum(len(q) for q in mpi["neighbours"]) / ranks
                if mpi.get("neighbours") is not None
                else ranks - 1.0
            ),
        )
    else:
        rec.update(
            decomposition=None,
            owned_particles=[n],
            halo_particles=[0],
            halo_fraction=0.0,
            exchange_bytes_per_step=0.0,
            migration_bytes_per_step=0.0,
            bytes_per_halo_particle_per_step=None,
            halo_exchanges_per_step=0.0,
            exchange_messages_per_step=0.0,
            migration_messages_per_step=0.0,
            messages_per_step=0.0,
            peak_memory_mb=[round(info["child_peak_memory_mb"], 1)],
            partners_mean=0.0,
        )
    rec["peak_memory_mb_max"] = max(rec["peak_memory_mb"])
    rec["peak_memory_bytes_per_particle"] = (
        rec["peak_memory_mb_max"] * 2**20 / max(max(rec["owned_particles"]), 1)
    )
    return rec


def _strong_row(rec: dict, base: float) -> str:
    k, rate = rec["ranks"], rec["particle_steps_per_second"]
    if rec["decomposition"] is not None:
        hp = rec["halo_particles"]
        per = f"{sum(hp) / len(hp):8.0f}, {max(hp):6d}"
        mb = rec["exchange_bytes_per_step"] / 1e6
        mm = rec["migration_bytes_per_step"] / 1e6
        extra = (
            f"{per:>25}  {rec['halo_fraction']:10.3f}  {mb:17.3f}, {mm:8.3f}  "
            f"{100 * rec['communication_share']:17.1f} %"
        )
        name = rec["decomposition"]
    else:
        name = "-"
        extra = f"{'-':>25}  {'-':>10}  {'-':>27}  {'-':>19}"
    return (
        f"{k:5d}  {name:>13}  {rec['particles']:9d}  {rate:16.3g}  {rate / base:8.2f}  {extra}"
        f"  {rec['messages_per_step']:13.1f}  {rec['peak_memory_mb_max']:14.1f}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--case", default="single_disk")
    ap.add_argument("--dx", type=float, default=2e-4)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--decomposition", nargs="+", choices=["rcb", "slabs"], default=[None])
    ap.add_argument("--weak", action="store_true",
                    help="also weak scaling: the same particles per rank (see --weak-by)")  # fmt: skip
    ap.add_argument("--weak-by", choices=("dx", "domain"), default="dx",
                    help="dx: δ K^(-1/d) at K ranks; domain: the same δ in a domain K times "
                         "as long along its longest axis (any δ the case takes)")  # fmt: skip
    ap.add_argument("--json", type=Path, default=None, help="write every measured number here")
    a = ap.parse_args(argv)
    from rigidsph.io.case import Case

    resolved = Case.from_toml(a.case, overrides={"resolution.dx": a.dx}).resolved
    dim = len(resolved["domain"]["lower"])
    records = []
    print(f"{a.case}, dx = {a.dx:g} m, about {a.steps} steps, {a.threads} thread(s) per rank")
    print("strong scaling (the same problem on every K):")
    print(
        "ranks  decomposition  particles  particle-steps/s  speed-up  halo per rank (mean, max)"
        "  halo/owned  MB/step exchanged, migrated  exchange+migration  messages/step"
        "  peak MB (rank)"
    )
    base = None
    first = {}  # the first run of each K at dx, reused by the weak series
    with tempfile.TemporaryDirectory() as tmp:
        sets = _sets(resolved, a.dx, a.steps, a.sets)
        for k in a.ranks:
            for kind in a.decomposition if k > 1 else [None]:
                info = run(a.case, sets, k, a.threads, Path(tmp) / f"r{k}_{kind}", kind)
                info.setdefault("dim", dim)
                rec = record(info, "strong", k, a.dx)
                records.append(rec)
                first.setdefault(k, rec)
                base = base or rec["particle_steps_per_second"]
                print(_strong_row(rec, base))
        if a.weak:
            lo = [float(v) for v in resolved["domain"]["lower"]]
            up = [float(v) for v in resolved["domain"]["upper"]]
            axis = int(np.argmax(np.subtract(up, lo)))
            how = (f"dx / K^(1/{dim})" if a.weak_by == "dx"
                   else f"the domain K times as long along axis {axis}")  # fmt: skip
            print(f"weak scaling ({how} at K ranks, the same particles per rank):")
            print(
                "ranks  decomposition  dx (m)      particles  per rank  ms/step  t(K)/t(1)"
                "  efficiency  halo/owned  B/halo particle/step  messages/step  peak MB (rank)"
            )
            wbase = None
            for k in sorted(set(a.ranks) | {1}):
                dxk = a.dx * k ** (-1.0 / dim) if a.weak_by == "dx" else a.dx
                grow = []
                if a.weak_by == "domain":
                    upk = list(up)
                    upk[axis] = lo[axis] + k * (up[axis] - lo[axis])
                    grow = [f"domain.upper=[{','.join(repr(v) for v in upk)}]"]
                for kind in a.decomposition if k > 1 else [None]:
                    if k == 1 and 1 in first:
                        rec = dict(first[1], series="weak")
                    else:
                        info = run(a.case, _sets(resolved, dxk, a.steps, a.sets + grow), k,
                                   a.threads, Path(tmp) / f"w{k}_{kind}", kind)  # fmt: skip
                        info.setdefault("dim", dim)
                        rec = record(info, "weak", k, dxk)
                    per_rank = rec["particle_steps_per_second"] / k
                    wbase = wbase or (per_rank, rec["seconds_per_step"])
                    rec["weak_efficiency"] = per_rank / wbase[0]
                    rec["time_ratio"] = rec["seconds_per_step"] / wbase[1]
                    records.append(rec)
                    bph = rec["bytes_per_halo_particle_per_step"]
                    print(
                        f"{k:5d}  {rec['decomposition'] or '-':>13}  {dxk:9.4g}  "
                        f"{rec['particles']:11d}  {rec['particles'] / k:8.0f}  "
                        f"{1e3 * rec['seconds_per_step']:7.2f}  {rec['time_ratio']:9.3f}  "
                        f"{rec['weak_efficiency']:10.3f}  {rec['halo_fraction']:10.3f}  "
                        f"{bph if bph is not None else float('nan'):20.1f}  "
                        f"{rec['messages_per_step']:13.1f}  {rec['peak_memory_mb_max']:14.1f}"
                    )
    if a.json is not None:
        out = {
            "case": a.case,
            "dim": dim,
            "dx": a.dx,
            "steps": a.steps,
            "threads": a.threads,
            "runs": records,
        }
        a.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
