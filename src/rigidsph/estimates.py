"""What `rigidsph info` estimates for a case before it runs: particles, h, Δt, steps, memory
and wall time, the last from the step's throughput measured by the benchmarks."""

from __future__ import annotations

import math

BYTES_PER_PARTICLE = 2048
# The throughput of the step by size, as measured by the benchmarks (docs/performance.md,
# "Throughput by size": `python benchmarks/step.py --steps 20 --threads 1 2`, one round at
# rest on a 2-core host): (particles, particle-steps/s on one thread, speed-up on two).
# `rigidsph info` interpolates it in log(particles) (held constant beyond its ends) and prints
# the rate it assumes; tests/test_user_api.py checks it against the page.
THROUGHPUT_BY_SIZE = (
    (30_696, 1.13e6, 2.05),
    (121_143, 1.24e6, 1.69),
    (481_330, 1.25e6, 1.78),
)
THROUGHPUT_SOURCE = "docs/performance.md, 2026-12-13"
# The same in 3-D (docs/performance.md, "3-D throughput by size": `python
# benchmarks/step3d.py`, the 3-D channel on one thread): (particles, particle-steps/s on one
# thread), and the two-thread speed-up measured at THREADS_3D_SIZE particles, assumed at
# every size. With ≈ 75 neighbours per particle against ≈ 20 in 2-D, a particle-step costs
# about six times more.
THROUGHPUT_BY_SIZE_3D = (
    (100_672, 1.39e5),
    (252_164, 1.54e5),
    (504_328, 1.42e5),
    (1_008_172, 1.51e5),
    (2_016_828, 1.53e5),
)
THREADS_3D_SIZE = 504_328
SPEEDUP_3D = 1.86  # the rounds that held both cores (docs/performance.md, "3-D threads")
THROUGHPUT_SOURCE_3D = "docs/performance.md, 2026-12-17"
BYTES_PER_PARTICLE_3D = 4700  # peak resident memory per particle at 504 328 (the same page)


def available_threads() -> int:
    """The CPUs this process may run on (solver.threadpool.allowed_cpus)."""
    from .solver.threadpool import allowed_cpus

    return len(allowed_cpus())


def assumed_throughput(particles: float, threads: int, dim: int = 2) -> float:
    """Particle-steps/s per thread that ``rigidsph info`` assumes for a run of ``particles`` on
    ``threads`` threads in ``dim`` dimensions: one thread's rate of THROUGHPUT_BY_SIZE (3-D:
    THROUGHPUT_BY_SIZE_3D), interpolated in log(particles); on two threads or more, times the
    two-thread speed-up over two (at most 1: no thread does more than one alone; beyond two
    threads the measured two-thread efficiency is assumed)."""
    table = THROUGHPUT_BY_SIZE
    if dim == 3:
        table = tuple((n, r, SPEEDUP_3D) for n, r in THROUGHPUT_BY_SIZE_3D)
    sizes = [math.log(n) for n, _, _ in table]
    x = math.log(max(float(particles), 1.0))

    def interp(column: int) -> float:
        values = [row[column] for row in table]
        if x <= sizes[0]:
            return values[0]
        for k in range(1, len(sizes)):
            if x <= sizes[k]:
                w = (x - sizes[k - 1]) / (sizes[k] - sizes[k - 1])
                return values[k - 1] + w * (values[k] - values[k - 1])
        return values[-1]

    one = interp(1)
    if threads <= 1:
        return one
    return one * min(interp(2) / 2.0, 1.0)


def case_info(case, threads: int | None = None) -> dict:
    """Estimates printed by ``rigidsph info`` (particle counts, h, dt, steps, memory, wall time)."""
    from rigidsph.io.case import estimate_flow_speed, estimate_particles
    from rigidsph.solver.timestep import stable_dt

    r = case.resolved
    dx = r["resolution"]["dx"]
    counts = estimate_particles(r)
    u, origin = estimate_flow_speed(r)
    c = r["fluid"]["sound_speed"]
    nu = r["fluid"]["viscosity"] / r["fluid"]["density"]
    cfl = r["time"]["cfl"]
    dt_stable = stable_dt(dx, c, u, nu, cfl)
    dt = r["time"]["dt"] if r["time"]["dt"] > 0 else dt_stable
    steps = math.ceil(r["time"]["end"] / dt - 1e-9)
    threads = threads or available_threads()
    work = counts["total"] * steps
    dim = int(r["case"].get("dimension", 2))
    rate = assumed_throughput(counts["total"], threads, dim)
    per_particle = BYTES_PER_PARTICLE_3D if dim == 3 else BYTES_PER_PARTICLE
    return {
        "particles": counts,
        "h": r["resolution"]["h_factor"] * dx,
        "flow_speed": u,
        "flow_speed_origin": origin,
        "dt": dt,
        "dt_stable": dt_stable,
        "dt_limit": "acoustic" if dx / (u + c) <= dx * dx / nu else "viscous",
        "steps": steps,
        "memory_bytes": counts["total"] * per_particle,
        "bytes_per_particle": per_particle,
        "threads": threads,
        "rate_per_thread": rate,
        "rate_source": THROUGHPUT_SOURCE_3D if dim == 3 else THROUGHPUT_SOURCE,
        "wall_time_s": work / (rate * threads),
    }
