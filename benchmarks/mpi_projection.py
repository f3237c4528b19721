"""The time per step of a 3-D run of 1e7–1e9 particles over 10–1,000 MPI ranks, projected
from the measured per-particle cost and communication volume.

    python benchmarks/mpi_projection.py [--from FILE] [--cost 7e-6] [--bytes-per-halo 232]
                                        [--messages-per-partner 9.1] [--migration-share 0.06]
                                        [--latency 2e-6] [--bandwidth 10e9] [--reductions 10]
                                        [--gathers 4] [--bodies 1] [--reach 2.86]
                                        [--partners 26] [--memory-per-particle 4700]
                                        [--particles 1e7 1e8 1e9] [--ranks 10 100 1000]

Prints a Markdown table: for each N and K, the particles per rank, the halo per rank, the
compute, communication and reduction times per step, their sum, the parallel efficiency and
the memory per rank.

**Inputs** (the defaults, or ``--from FILE``, the JSON of ``benchmarks/mpi_scaling.py
--json FILE``, whose measurements replace them where it has them):

* ``--cost`` c, seconds per particle-step on one thread in 3-D: 7e-6 (docs/performance.md,
  "3-D throughput by size": 6.5–7.2 µs from 1e5 to 2e6 particles, flat in N). From a 3-D
  FILE, the one-rank run's seconds per step over its particles.
* ``--bytes-per-halo`` b, the bytes the halo exchanges send per halo particle per step:
  232 in 3-D. The 9 exchanges of a step carry, per fluid halo particle, ∇²v (d values) and
  the pressure gradient (d) in each of the two stages, dv/dt and dρ/dt (d + 1) in each
  stage, and the shifted x, v, ρ, P, ω (2d + 3): 8d + 5 float64, 168 bytes in 2-D (case A
  measures 165) and 232 in 3-D. From FILE, the largest run's measured bytes per halo
  particle, times 29/21 when that run is 2-D.
* ``--messages-per-partner`` μ, the messages a rank sends per partner per step: 9 exchanges
  and, every ~20 steps, a migration and a halo rebuild (one message each to every partner):
  9.1. From FILE, the largest RCB run's messages per step over ranks × partners.
* ``--migration-share``: the migrations' and rebuilds' bytes over the exchanges' (0.06 in
  case A over 2 ranks); from FILE, the largest run's.
* ``--partners`` P: the ranks an inner box exchanges with, min(K − 1, 26): the 6 faces, 12
  edges and 8 corners of a box among boxes aligned like a grid (RCB's independent cuts at
  each level can add a few more).
* ``--reach`` r/δ: h + skin over the spacing, 2.86 by default (h = 2.6 δ, skin 0.1 h).
* ``--latency`` α = 2e-6 s and ``--bandwidth`` β = 10e9 bytes/s: one message's latency and
  one rank's injection bandwidth (a fast cluster network, InfiniBand HDR-class).
* ``--reductions``: about 10 scalar allreduces a step (Δt, the shifting's largest speed,
  the migration test, the checks, the stop signal), each ⌈log2 K⌉ α (a tree).
* ``--gathers`` and ``--bodies``: the bodies' loads and the fluid volume are added in rank
  order from an ``Allgather`` of every rank's part (4 a step: the loads of both stages,
  the ghosts' reaction, the volume), each K × 12 × bodies float64 received per rank, i.e.
  ⌈log2 K⌉ α + 96 K bodies / β: the one term that grows with K at any N.
* ``--memory-per-particle``: 4700 bytes (3-D peak resident memory per particle at 5e5
  particles, docs/performance.md), applied to a rank's owned + halo particles.

**Model** (one rank, an inner box: the slowest rank sets the pace of every exchange):

* n = N/K particles per rank in a cube of side s = n^(1/3) δ (RCB's boxes are near cubes).
* The halo is the particles within r = h + skin of the cube (the Euclidean distance, as
  `decomposition.RCB.near` selects them), at the fluid's density 1/δ³: the volume of the
  cube's parallel shell over δ³, by Steiner's formula 6 s² r + 3π s r² + (4π/3) r³ (the faces,
  12 quarter-cylinders along the edges, 8 eighth-spheres at the corners), i.e.
  H = 6 n^(2/3) ρ + 3π n^(1/3) ρ² + (4π/3) ρ³ with ρ = r/δ (`halo_particles`; the count of
  lattice points averaged over the cube's offset against the lattice, tests/
  test_mpi_projection.py). The box (Chebyshev) reach, (s + 2r)³ − s³ = 6 s² r + 12 s r² +
  8 r³, is an upper bound (12 and 8 for 3π and 4π/3).
* compute = (n + H) c: the kernels sweep the halo rows as they do the owned ones; the
  bodies' dynamics, contact and the outputs (replicated or gathered on rank 0) are left
  out, as is the imbalance (the cuts move above 1.05).
* communication = P μ α + b H (1 + migration share) / β: the messages' latencies and the
  bytes a rank sends (as many rows as it receives), not overlapped with the compute (each
  exchange waits for its messages right after posting them).
* reductions = (reductions + gathers) ⌈log2 K⌉ α + gathers × 96 × bodies × K / β.
* T = compute + communication + reductions; the efficiency E = (N c / K) / T, against one
  process at the same per-particle cost.
* memory per rank = (n + H) × memory per particle. This assumes that a rank holds only its
  particles and halo; `DistributedSimulation._setup` builds the whole system on every rank
  before it keeps its share, which bounds N by the memory of one rank.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

DOUBLES_2D, DOUBLES_3D = 8 * 2 + 5, 8 * 3 + 5  # float64 per fluid halo particle per step


def halo_particles(n: float, rho: float) -> float:
    """Particles within ρ spacings (Euclidean) of a cube holding ``n`` particles at unit
    spacing (side n^(1/3)), outside it: 6 n^(2/3) ρ + 3π n^(1/3) ρ² + (4π/3) ρ³."""
    s = n ** (1.0 / 3.0)
    return 6.0 * s * s * rho + 3.0 * math.pi * s * rho**2 + 4.0 * math.pi / 3.0 * rho**3


def halo_box(n: float, rho: float) -> float:
    """The same with the box (Chebyshev) reach: (s + 2ρ)³ − s³, an upper bound."""
    s = n ** (1.0 / 3.0)
    return 6.0 * s * s * rho + 12.0 * s * rho**2 + 8.0 * rho**3


def project(N: float, K: int, p: dict) -> dict:
    """The projected time per step of N particles over K ranks (seconds) and its parts."""
    n = N / K
    H = halo_particles(n, p["reach"]) if K > 1 else 0.0
    P = min(K - 1, p["partners"])
    hops = math.ceil(math.log2(K)) if K > 1 else 0
    compute = (n + H) * p["cost"]
    comm = P * p["messages_per_partner"] * p["latency"]
    comm += p["bytes_per_halo"] * H * (1.0 + p["migration_share"]) / p["bandwidth"]
    red = (p["reductions"] + p["gathers"]) * hops * p["latency"]
    if K > 1:
        red += p["gathers"] * 96.0 * p["bodies"] * K / p["bandwidth"]
    total = compute + comm + red
    return {
        "N": N,
        "K": K,
        "per_rank": n,
        "halo": H,
        "compute": compute,
        "communication": comm,
        "reductions": red,
        "total": total,
        "efficiency": N * p["cost"] / K / total,
        "memory": (n + H) * p["memory_per_particle"],
    }


DEFAULTS = {
    "cost": 7e-6,
    "bytes_per_halo": 8.0 * DOUBLES_3D,
    "messages_per_partner": 9.1,
    "migration_share": 0.06,
    "latency": 2e-6,
    "bandwidth": 10e9,
    "reductions": 10,
    "gathers": 4,
    "bodies": 1,
    "reach": 2.86,
    "partners": 26,
    "memory_per_particle": 4700.0,
}


def from_measured(data: dict) -> dict:
    """The inputs a JSON of ``mpi_scaling.py --json`` measures (see the module's text)."""
    out = {}
    runs = data.get("runs", [])
    dim = int(data.get("dim", 3))
    one = [r for r in runs if r["ranks"] == 1]
    if dim == 3 and one:
        r = one[0]
        out["cost"] = r["seconds_per_step"] / r["particles"] * (r.get("threads") or 1)
    many = [r for r in runs if r["ranks"] > 1 and r.get("bytes_per_halo_particle_per_step")]
    if many:
        r = max(many, key=lambda r: (r["ranks"], r["particles"]))
        b = r["bytes_per_halo_particle_per_step"]
        out["bytes_per_halo"] = b * (DOUBLES_3D / DOUBLES_2D if dim == 2 else 1.0)
        if r["exchange_bytes_per_step"] > 0:
            out["migration_share"] = r["migration_bytes_per_step"] / r["exchange_bytes_per_step"]
    rcb = [r for r in many if r.get("decomposition") == "rcb" and r.get("partners_mean")]
    if rcb:
        r = max(rcb, key=lambda r: (r["ranks"], r["particles"]))
        out["messages_per_partner"] = r["messages_per_step"] / (r["ranks"] * r["partners_mean"])
    return out


def table(params: dict, particles, ranks) -> str:
    head = (
        "| N | K | N/K | halo per rank (/ owned) | compute (ms) | communication (ms) "
        "| reductions (ms) | time per step (ms) | efficiency | memory per rank (GB) |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for N in particles:
        for K in ranks:
            r = project(N, K, params)
            rows.append(
                f"| {f'{N:.0e}'.replace('e+0', 'e')} | {K} | {r['per_rank']:.3g} | {r['halo']:.3g} "
                f"({r['halo'] / r['per_rank']:.1%}) | {1e3 * r['compute']:.4g} "
                f"| {1e3 * r['communication']:.3g} | {1e3 * r['reductions']:.3g} "
                f"| {1e3 * r['total']:.4g} | {r['efficiency']:.3f} | {r['memory'] / 1e9:.3g} |"
            )
    return head + "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="the JSON of benchmarks/mpi_scaling.py --json")  # fmt: skip
    for k, v in DEFAULTS.items():
        ap.add_argument("--" + k.replace("_", "-"), type=type(v), default=None,
                        help=f"default {v:g}")  # fmt: skip
    ap.add_argument("--particles", type=float, nargs="+", default=[1e7, 1e8, 1e9])
    ap.add_argument("--ranks", type=int, nargs="+", default=[10, 100, 1000])
    a = ap.parse_args(argv)
    params = dict(DEFAULTS)
    measured = {}
    if a.source is not None:
        measured = from_measured(json.loads(a.source.read_text()))
        params.update(measured)
    given = {k: getattr(a, k) for k in DEFAULTS if getattr(a, k) is not None}
    params.update(given)
    print("Inputs (" + ", ".join(
        f"{k} = {v:.4g}" + (" (measured)" if k in measured and k not in given else "")
        for k, v in params.items()
    ) + ")\n")  # fmt: skip
    print(table(params, a.particles, a.ranks), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
