"""Where the time of a case-A step goes, below the phases that run.json reports.

    python benchmarks/profile_step.py [--dx 1e-4] [--repeats 10] [--threads 1]

Builds case A (as benchmarks/step.py), runs two steps, then times, each as the best of
``--repeats`` calls on the state after those steps:

* the stages of the neighbour search (grid, cell ids, counting sort, gather of the sorted
  positions, the counting sweep, the prefix sum, the store of the pairs with the shifting
  geometry) and the number of candidates tested per particle; with the case's Verlet skin
  (``numerics.neighbour_skin``), the candidate search and the two passes over the candidates
  that each step runs instead;
* the correction tensors alone (B only, and B with B̂, `numerics.consistent.correction_kernel`)
  and a bare loop over the pairs that forms only B's three moment sums, i.e. the floor that
  reading the pairs and summing sets;
* the pair-weight conversion (`solver.kernels.pair_weights_kernel`), on copies;
* the per-step work outside the stepper: the run checks (``Simulation.check``), the time
  step (``Simulation.dt``) and the re-sort by cell (``ParticleSystem.resort``, every
  ``numerics.resort_interval`` steps).

With ``--only loop`` just the last group is timed: it calls nothing but the public
Simulation API, so it also runs against an older checkout
(``PYTHONPATH=/path/to/old/src python benchmarks/profile_step.py --only loop``).

These are the committed kernels called one by one, so that docs/performance.md can say
what a phase is made of; a change is measured with benchmarks/step.py.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def best(f, repeats: int) -> float:
    f()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dx", type=float, default=1e-4)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--only", choices=["loop"], help="time only the per-step work outside the stepper"
    )
    a = ap.parse_args(argv)
    os.environ["NUMBA_NUM_THREADS"] = str(a.threads)
    import numpy as np
    from numba import njit, prange

    from rigidsph.io.case import Case
    from rigidsph.numerics import neighbours as nb
    from rigidsph.numerics.consistent import correction_kernel
    from rigidsph.numerics.tensors import symmetric_tables
    from rigidsph.solver import kernels as K
    from rigidsph.solver.simulation import Simulation

    @njit(cache=True, parallel=True)
    def moment_sums(start, nbr, dx, fw, vol, out):
        for i in prange(len(start) - 1):
            m00 = m01 = m11 = 0.0
            for p in range(start[i], start[i + 1]):
                c = vol[nbr[p]] * fw[p]
                m00 -= c * dx[p, 0] * dx[p, 0]
                m01 -= c * dx[p, 0] * dx[p, 1]
                m11 -= c * dx[p, 1] * dx[p, 1]
            out[i, 0] = m00
            out[i, 1] = m01
            out[i, 2] = m11

    case = Case.from_toml(
        ROOT / "cases" / "single_disk.toml", overrides={"resolution.dx": a.dx, "time.end": 1.0}
    )
    sim = Simulation(case.resolved, None)
    sim.advance(1e9, max_steps=2)
    s, se = sim.system, sim.stepper.search
    loop = {
        "run checks (Simulation.check)": best(sim.check, a.repeats),
        "time step (Simulation.dt)": best(sim.dt, a.repeats),
        f"re-sort by cell (every {s.params.resort_interval} steps)": best(s.resort, a.repeats),
    }
    if a.only == "loop":
        print(f"case A, dx = {a.dx:g}: {s.n} particles, {a.threads} thread(s), best of {a.repeats}")
        for k, v in loop.items():
            print(f"  {k:48s} {1e3 * v:7.2f} ms")
        return 0
    x = np.ascontiguousarray(s.x)
    n, d = x.shape
    geom = np.empty_like(x)
    nl = se.build(x, geom)
    ms = {}

    # neighbour search, stage by stage (NeighbourSearch._count and .build, unrolled)
    lo, cs, nc, sub = nb._grid(x, se.h, se.box)
    ncells = int(np.prod(nc))
    cell_start = np.empty(ncells + 1, dtype=np.int64)
    none = np.empty((0, d))
    ms["search: grid"] = best(lambda: nb._grid(x, se.h, se.box), a.repeats)
    ms["search: cell ids"] = best(lambda: nb._cell_ids(x, lo, cs, nc, se.box, se._cell), a.repeats)
    ms["search: counting sort"] = best(
        lambda: nb._counting_sort(se._cell, ncells, cell_start, se._order), a.repeats
    )
    se._g = (cell_start, nc, sub)
    ms["search: gather sorted"] = best(
        lambda: nb._gather_sorted(x, se._order, se.box, se._xs), a.repeats
    )

    def count():
        se._sweep(x, False, np.empty(0, np.int32), none, np.empty(0), np.empty(0), none)

    ms["search: counting sweep"] = best(count, a.repeats)
    counts = se._start[1:].copy()
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    se._start[:] = start
    ms["search: prefix sum"] = best(lambda: np.cumsum(start), a.repeats)
    npairs = int(start[-1])
    nbr, dxp = np.empty(npairs, np.int32), np.empty((npairs, d))
    fwp, ir2p = np.empty(npairs), np.empty(npairs)
    ms["search: store pairs + shift geometry"] = best(
        lambda: nb._store_from_buffer(
            se._dimt, se._wrapt, x, se.box, se.h, start, se._buf, nbr, dxp, fwp, ir2p, geom
        ),
        a.repeats,
    )
    # candidates per particle: the (2 sub + 1)^d stencil times the mean cell occupancy
    cand = float(np.prod(2 * sub[:d] + 1)) * n / ncells

    # the Verlet-skin path of a run (numerics.neighbour_skin): the candidate search, done
    # now and then, and the two passes of every step over the candidates
    sk = nb.NeighbourSearch(d, se.h, se.box if np.any(se.box > 0) else None, skin=se.skin)
    if sk.skin > 0.0:
        sk.build(x, geom)
        ms[f"skin {sk.skin / se.h:g} h: candidate search + row sort"] = best(
            lambda: (
                sk._count(x, sk.h + sk.skin),
                nb._sort_rows(sk._buf, np.diff(sk._start).astype(np.int32)),
            ),
            a.repeats,
        )
        sk.build(x, geom)  # candidates of x again
        ncand_per = float(sk._ncand.mean())
        ms["skin: count candidates within h (every step)"] = best(
            lambda: nb._count_candidates(
                sk._dimt, sk._wrapt, x, sk.box, sk.h, sk._ncand, sk._buf, sk._start
            ),
            a.repeats,
        )
        sk.build(x, geom)
        ms["skin: build from candidates (every step)"] = best(lambda: sk.build(x, geom), a.repeats)

    # correction tensors and pair weights (on fresh pairs)
    nl = se.build(x, geom)
    t = symmetric_tables(d)
    B, Bh, fl = np.empty((n, d, d)), np.empty((n, d, d)), np.zeros(n, np.int8)
    for want, name in ((False, "B only"), (True, "B and B̂")):
        ms[f"correction: {name}"] = best(
            lambda want=want: correction_kernel(0, n, *nl.pairs, s.vol, *t, want, B, Bh, fl),
            a.repeats,
        )
    out = np.empty((n, 3))
    ms["correction: bare loop of B's moment sums"] = best(
        lambda: moment_sums(nl.start, nl.nbr, nl.dx, nl.fw, s.vol, out), a.repeats
    )
    fw, ir2 = nl.fw.copy(), nl.ir2.copy()

    def weights():
        fw[:] = nl.fw
        ir2[:] = nl.ir2
        K.pair_weights_kernel(se._dimt, 0, n, nl.start, nl.nbr, nl.dx, fw, ir2, s.vol, Bh)

    ms["pair weights (incl. 2 copies of the pair data)"] = best(weights, a.repeats)
    ms["2 copies of the pair data alone"] = best(
        lambda: (fw.__setitem__(slice(None), nl.fw), ir2.__setitem__(slice(None), nl.ir2)),
        a.repeats,
    )

    print(
        f"case A, dx = {a.dx:g}: {n} particles, {npairs / n:.2f} pairs and about "
        f"{cand:.1f} candidates per particle, {a.threads} thread(s), best of {a.repeats}"
    )
    if sk.skin > 0.0:
        print(f"  (with the skin: {ncand_per:.2f} candidates per particle)")
    for k, v in ms.items():
        print(f"  {k:48s} {1e3 * v:7.2f} ms   {1e9 * v / npairs:6.2f} ns/pair")
    for k, v in loop.items():
        print(f"  {k:48s} {1e3 * v:7.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
