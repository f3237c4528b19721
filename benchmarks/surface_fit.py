"""The fitted surface gradient's kernel alone, against the kernel it replaced.

    python benchmarks/surface_fit.py [--dims 2 3] [--rounds 7] [--calls 5] [--threads 1]
                                     [--fluid 4e4] [--bodies 40] [--fluid3d 6e4] [--spheres 10]

Builds the many-bodies cases of benchmarks/bodies_scale.py at small sizes (2-D: ``--bodies``
disks among about ``--fluid`` fluid particles; 3-D: ``--spheres`` spheres among about
``--fluid3d``), takes one step, and then calls on that state, with the step's neighbour list
and velocities, `numerics.surface_fit.fitted_gradient_kernel` and ``kernel_before`` below (a
copy of the kernel, and of its elimination, before the fit accumulated one triangle of the
normal matrix, four pairs at a time, unrolled the cubic monomials and vectorised the
elimination), as `solver.backend.NumbaBackend.fitted_surface_gradient` calls it.
``--rounds`` rounds alternate ``--calls`` calls of each; printed per round are the CPU time
(process time) per call of each and their ratio; at the end the medians, the number of
fitted points and of their pairs, the largest difference of the two gradients relative to
the largest gradient, whether the singular-system flags agree, and whether the kernel
before with its lower triangle replaced by the mirror of its upper one (``mirror=True``)
gives the kernel's gradients bit for bit (the mirror is then the only change of result).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def _before():
    """The kernel before, verbatim but for its name and docstrings, with its helpers."""
    import math

    import numpy as np
    from numba import njit, prange

    from rigidsph.numerics.consistent import SINGULAR_PIVOT
    from rigidsph.numerics.indexing import as_index, pair_range
    from rigidsph.numerics.surface_fit import FIT_BLOCK

    @njit
    def _solve_columns(g, rhs, n, ref):
        m = rhs.shape[1]
        scale = ref if ref > 0.0 else 0.0
        for r in range(n):
            for c in range(n):
                v = abs(g[r, c])
                if v > scale:
                    scale = v
        if scale == 0.0:
            return False
        for k in range(n):
            piv = k
            best = abs(g[k, k])
            for r in range(k + 1, n):
                v = abs(g[r, k])
                if v > best:
                    best = v
                    piv = r
            if best < SINGULAR_PIVOT * scale:
                return False
            if piv != k:
                for c in range(n):
                    t = g[k, c]
                    g[k, c] = g[piv, c]
                    g[piv, c] = t
                for q in range(m):
                    t = rhs[k, q]
                    rhs[k, q] = rhs[piv, q]
                    rhs[piv, q] = t
            inv = 1.0 / g[k, k]
            for r in range(k + 1, n):
                f = g[r, k] * inv
                if f != 0.0:
                    for c in range(k, n):
                        g[r, c] -= f * g[k, c]
                    for q in range(m):
                        rhs[r, q] -= f * rhs[k, q]
        for q in range(m):
            for k in range(n - 1, -1, -1):
                s = rhs[k, q]
                for c in range(k + 1, n):
                    s -= g[k, c] * rhs[c, q]
                rhs[k, q] = s / g[k, k]
        return True

    @njit(inline="always")
    def _fit_basis(y, expo, phi):
        for k in range(expo.shape[0]):
            v = 1.0
            for a in range(3):
                for _ in range(expo[k, a]):
                    v *= y[a]
            phi[k] = v

    @njit(parallel=True)
    def kernel_before(
        dimt, lo, hi, nf, start, nbr, dx, h, u, expo, with_solid, owner, fit, grad_in,
        grad_out, flag_out, mirror=False,
    ):  # fmt: skip
        d = len(dimt)
        nb = expo.shape[0]
        ncomp = u.shape[1]
        inv_h = 1.0 / h
        nblk = (hi - lo + FIT_BLOCK - 1) // FIT_BLOCK
        for blk in prange(nblk):
            m = np.empty((nb, nb))
            rhs = np.empty((nb, ncomp))
            phi = np.empty(nb)
            y = np.zeros(3)
            for b in range(lo + blk * FIT_BLOCK, min(hi, lo + (blk + 1) * FIT_BLOCK)):
                if not fit[owner[b]]:
                    flag_out[b - lo] = 0
                    for c in range(ncomp):
                        for a in range(d):
                            grad_out[b - lo, c, a] = grad_in[b, c, a]
                    continue
                m[:, :] = 0.0
                rhs[:, :] = 0.0
                for p_ in pair_range(start, b):
                    j = as_index(nbr[p_])
                    if j >= nf and not with_solid:
                        continue
                    r2 = 0.0
                    for a in range(d):
                        y[a] = -dx[p_, a] * inv_h
                        r2 += y[a] * y[a]
                    q = math.sqrt(r2)
                    if q >= 1.0:
                        continue
                    om = 1.0 - q
                    wgt = om * om * om * om * (1.0 + 4.0 * q)
                    _fit_basis(y, expo, phi)
                    for r in range(nb):
                        wr = wgt * phi[r]
                        for c in range(nb):
                            m[r, c] += wr * phi[c]
                        for c in range(ncomp):
                            rhs[r, c] += wr * (u[j, c] - u[b, c])
                if mirror:  # not in the kernel before: its upper triangle mirrored
                    for r in range(1, nb):
                        for c in range(r):
                            m[r, c] = m[c, r]
                ok = _solve_columns(m, rhs, nb, 0.0)
                if ok:
                    for c in range(ncomp):
                        for a in range(d):
                            grad_out[b - lo, c, a] = rhs[a, c] * inv_h
                flag_out[b - lo] = 0 if ok else 1
                if not ok:
                    for c in range(ncomp):
                        for a in range(d):
                            grad_out[b - lo, c, a] = grad_in[b, c, a]

    return kernel_before


def case(dim: int, a):
    import numpy as np

    from bodies_scale import case_2d, case_3d, simulation

    d = case_2d(a.fluid, a.bodies) if dim == 2 else case_3d(a.fluid3d, a.spheres)
    sim = simulation(d)
    sim.advance(1e9, max_steps=1)
    st = sim.stepper
    be, w, nl, s = st.be, st.work, st.nl, sim.system
    lo, hi = s.nf, be.solid_end()
    args = (
        be.dimt, lo, hi, s.nf, nl.start, nl.nbr, nl.dx, s.params.h, s.v, be.fit_expo, True,
        s.solid, be.fit_solid, w.gradv,
    )  # fmt: skip
    pts = lo + np.flatnonzero(be.fit_solid[s.solid[lo:hi]])
    fitted = len(pts)
    pairs = int((nl.start[pts + 1] - nl.start[pts]).sum())
    return args, hi - lo, fitted, pairs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3], choices=[2, 3])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--calls", type=int, default=5, help="calls of each kernel per round")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--fluid", type=float, default=4e4, help="2-D fluid particles")
    ap.add_argument("--bodies", type=int, default=40, help="2-D disks")
    ap.add_argument("--fluid3d", type=float, default=6e4, help="3-D fluid particles")
    ap.add_argument("--spheres", type=int, default=10, help="3-D spheres")
    a = ap.parse_args(argv)
    os.environ["NUMBA_NUM_THREADS"] = str(a.threads)
    import numpy as np

    from rigidsph.numerics.surface_fit import fitted_gradient_kernel
    from rigidsph.solver import threadpool

    threadpool.start(threads=a.threads)
    before = _before()
    print(f"threads {a.threads}, load {os.getloadavg()[0]:.2f} at the start", flush=True)
    for dim in a.dims:
        args, n, fitted, pairs = case(dim, a)
        d = len(args[0])
        outs = {}
        for name, k in (("before", before), ("now", fitted_gradient_kernel)):
            g = np.zeros((n, d, d))
            f = np.zeros(n, np.int8)
            k(*args, g, f)  # compilation
            outs[name] = (g, f)

        def timed(k, out, args=args, calls=a.calls):
            g, f = out
            t0 = time.process_time()
            for _ in range(calls):
                k(*args, g, f)
            return (time.process_time() - t0) / calls

        rows = []
        for r in range(a.rounds):
            load = os.getloadavg()[0]
            tb = timed(before, outs["before"])
            tn = timed(fitted_gradient_kernel, outs["now"])
            rows.append((tb, tn, tb / tn))
            print(
                f"{dim}-D round {r + 1}: load {load:.2f}; CPU ms per call: before "
                f"{1e3 * tb:.2f}, now {1e3 * tn:.2f}; ratio {tb / tn:.2f}",
                flush=True,
            )
        (gb, fb), (gn, fn) = outs["before"], outs["now"]
        gm, fm = np.zeros_like(gn), np.zeros_like(fn)
        before(*args, gm, fm, True)
        mirrored = np.array_equal(gm, gn) and np.array_equal(fm, fn)
        scale = float(np.abs(gb).max())
        diff = float(np.abs(gn - gb).max()) / scale if scale > 0 else 0.0
        tb = statistics.median(x[0] for x in rows)
        tn = statistics.median(x[1] for x in rows)
        ratio = statistics.median(x[2] for x in rows)
        print(
            f"{dim}-D: {fitted} fitted points, {pairs} pairs ({pairs / max(fitted, 1):.0f} per "
            f"point); median CPU ms per call before {1e3 * tb:.2f}, now {1e3 * tn:.2f}; median "
            f"ratio {ratio:.2f}; largest difference {diff:.2e} of the largest gradient; flags "
            f"{'identical' if np.array_equal(fb, fn) else 'differ'} "
            f"({int(fn.sum())} singular); the kernel before with its upper triangle mirrored: "
            f"{'bit for bit the same' if mirrored else 'DIFFERS'}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
