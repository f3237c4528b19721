"""rigidsph side by side with PySPH on a 3-D flow: the decaying Beltrami (ABC) flow.

    python benchmarks/pysph_beltrami.py [--nx 16 24] [--tf 0.5] --pysph PATH/TO/pysph
                                        [--json out.json]

PySPH's bundled examples have no 3-D flow with an exact solution (`pysph run` lists
taylor_green in 2-D only; its 3-D examples are dam breaks, a falling cube of inviscid fluid
and rigid bodies in tanks), so this script writes a PySPH application of its own,
`PYSPH_APP`: the 2-D taylor_green example's EDAC scheme (transport velocity, background
pressure ρc², quintic spline with h = dx, its fixed Δt = min(0.25 h/(c + U), 0.125 h²/ν)),
made 3-D — the periodic unit cube of `cases/beltrami.toml` (Re = 100: ν = 0.01, each mode's
amplitude 1, c = 25, U = √6) on the same lattice (N³ particles at cell centres, velocity
and pressure −ρ|u|²/2 of the exact solution). Install PySPH as benchmarks/pysph_compare.py
says and pass ``--pysph pysph-venv/bin/pysph``; the application runs with that
environment's ``python``.

For each N (dx = 1/N), with ``OMP_NUM_THREADS=1`` and ``NUMBA_NUM_THREADS=1``:

* **PySPH**: a run with ``--max-steps 1 --disable-output`` compiles the generated code into
  PySPH's cache (not timed); the timed run's figure is PySPH's own "Run took"
  (``cpu_time`` in the ``.info`` file: the wall time of ``solver.solve()``, setup and
  compilation excluded); particles, steps, final time and the final field are read from
  its last output file.
* **rigidsph**: ``cases/beltrami.toml`` with ``resolution.dx = 1/N`` and ``time.end = TF`` in
  a child process: a warm-up Simulation runs 2 steps (Numba's cache), then a fresh one is
  timed over ``sim.advance(TF)`` (checks and re-sorts included, no output).

Accuracy, the same way for both, at the final time t against the exact field
u(x, t) = u₀(x) e^(−4π²νt) at the particles' final positions: the largest and the RMS
velocity error relative to the exact largest speed at t (``linf``, ``rms``), and the decay
error of max_i |V_i| against e^(−4π²νt) max_i |V_i(0)| (``decay``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NU = 0.01
ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}

PYSPH_APP = r"""
import numpy as np
from numpy import pi, sin, cos
from pysph.base.nnps import DomainManager
from pysph.base.utils import get_particle_array
from pysph.base.kernels import QuinticSpline
from pysph.solver.application import Application
from pysph.sph.wc.edac import EDACScheme

L = 1.0
rho0 = 1.0
U = 6.0 ** 0.5
c0 = 25.0
p0 = c0 ** 2 * rho0


class Beltrami(Application):
    def add_user_options(self, group):
        group.add_argument("--nx", action="store", type=int, dest="nx", default=16)
        group.add_argument("--hdx", action="store", type=float, dest="hdx", default=1.0)

    def consume_user_options(self):
        self.nu = 0.01
        self.dx = L / self.options.nx
        self.h0 = self.options.hdx * self.dx
        self.dt = min(0.25 * self.h0 / (c0 + U), 0.125 * self.h0 ** 2 / self.nu)

    def create_scheme(self):
        return EDACScheme(["fluid"], [], dim=3, rho0=rho0, c0=c0, nu=None, pb=p0, h=None)

    def configure_scheme(self):
        self.scheme.configure(h=self.h0, nu=self.nu, pb=p0)
        self.scheme.configure_solver(
            kernel=QuinticSpline(dim=3), tf=1.0, dt=self.dt, pfreq=100
        )

    def create_domain(self):
        return DomainManager(
            xmin=0, xmax=L, ymin=0, ymax=L, zmin=0, zmax=L,
            periodic_in_x=True, periodic_in_y=True, periodic_in_z=True,
        )

    def create_particles(self):
        dx = self.dx
        g = np.arange(dx / 2, L, dx)
        x, y, z = (a.ravel() for a in np.meshgrid(g, g, g, indexing="ij"))
        u = sin(2 * pi * z) + cos(2 * pi * y)
        v = sin(2 * pi * x) + cos(2 * pi * z)
        w = sin(2 * pi * y) + cos(2 * pi * x)
        p = -0.5 * rho0 * (u * u + v * v + w * w)
        fluid = get_particle_array(
            name="fluid", x=x, y=y, z=z, m=rho0 * dx ** 3, h=self.h0, u=u, v=v, w=w,
            rho=rho0, p=p,
        )
        self.scheme.setup_properties([fluid])
        return [fluid]


if __name__ == "__main__":
    Beltrami().run()
"""

PYSPH_READ = r"""
import glob, json, os, sys
from pysph.solver.utils import load
d = sys.argv[1]
files = sorted(glob.glob(os.path.join(d, "beltrami_*.npz")),
               key=lambda f: int(f.rsplit("_", 1)[1].split(".")[0]))
first, last = load(files[0]), load(files[-1])
f0, fl = first["arrays"]["fluid"], last["arrays"]["fluid"]
sd = last["solver_data"]
print(json.dumps({
    "particles": int(fl.get_number_of_particles()), "steps": int(sd["count"]),
    "t_final": float(sd["t"]), "x": [fl.x.tolist(), fl.y.tolist(), fl.z.tolist()],
    "v": [fl.u.tolist(), fl.v.tolist(), fl.w.tolist()],
    "v0": [f0.u.tolist(), f0.v.tolist(), f0.w.tolist()],
}))
"""


def errors(x, v, v0, t: float) -> dict:
    """Velocity errors against the exact field at the final positions (module docstring)."""
    import numpy as np

    x, v, v0 = (np.asarray(a, float) for a in (x, v, v0))  # each (3, N)
    amp = math.exp(-4.0 * math.pi**2 * NU * t)
    tp = 2.0 * math.pi
    ex = amp * np.array(
        [
            np.sin(tp * x[2]) + np.cos(tp * x[1]),
            np.sin(tp * x[0]) + np.cos(tp * x[2]),
            np.sin(tp * x[1]) + np.cos(tp * x[0]),
        ]
    )
    speed_ex = np.sqrt((ex**2).sum(0)).max()
    err = np.sqrt(((v - ex) ** 2).sum(0))
    vmax, vmax0 = np.sqrt((v**2).sum(0)).max(), np.sqrt((v0**2).sum(0)).max()
    return {
        "linf": float(err.max() / speed_ex),
        "rms": float(np.sqrt((err**2).mean()) / speed_ex),
        "decay": float(abs(vmax - amp * vmax0) / (amp * vmax0)),
    }


def _rigidsph_child(nx: int, tf: float) -> dict:

    from rigidsph.io.case import Case
    from rigidsph.solver.simulation import Simulation

    def build():
        over = {"resolution.dx": 1.0 / nx, "time.end": tf}
        return Simulation(Case.from_toml(ROOT / "cases" / "beltrami.toml", over).resolved, None)

    warm = build()
    warm.advance(tf, max_steps=2)
    del warm
    sim = build()
    v0 = sim.system.v.copy()
    t0, c0 = time.perf_counter(), time.process_time()
    sim.advance(tf)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = sim.system.n
    r = {
        "code": "rigidsph",
        "nx": nx,
        "particles": n,
        "steps": sim.step_count,
        "t_final": float(sim.t),
        "wall_s": wall,
        "cpu_share": cpu / wall,
        "particle_steps_per_second": n * sim.step_count / wall,
    }
    r.update(errors(sim.system.x.T, sim.system.v.T, v0.T, float(sim.t)))
    return r


def run_rigidsph(nx: int, tf: float) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--nx", str(nx), "--tf", str(tf)],
        env=dict(os.environ, **ONE_THREAD),
        capture_output=True,
        text=True,
    )
    if out.returncode:
        raise RuntimeError(f"rigidsph child failed (N = {nx}):\n{out.stderr[-4000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_pysph(pysph: str, nx: int, tf: float) -> dict:
    env = dict(os.environ, **ONE_THREAD)
    py = str(Path(pysph).with_name("python"))
    base = Path(tempfile.mkdtemp(prefix=f"pysph_beltrami{nx}_"))
    try:
        app = base / "beltrami.py"
        app.write_text(PYSPH_APP)
        common = [py, str(app), "--nx", str(nx), "--tf", str(tf), "-q"]
        w = subprocess.run(
            common + ["--max-steps", "1", "--disable-output", "-d", str(base / "warm")],
            env=env, capture_output=True, text=True, cwd=base,
        )  # fmt: skip
        if w.returncode:
            raise RuntimeError(f"PySPH warm-up failed:\n{w.stdout[-2000:]}\n{w.stderr[-4000:]}")
        out_dir = base / "run"
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(
            common + ["--pfreq", str(10**9), "-d", str(out_dir)],
            env=env, capture_output=True, text=True, cwd=base,
        )  # fmt: skip
        process_wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        process_cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        info_f = out_dir / "beltrami.info"
        if not info_f.exists():
            raise RuntimeError(f"PySPH run failed:\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}")
        info = json.loads(info_f.read_text())
        rd = subprocess.run(
            [py, "-c", PYSPH_READ, str(out_dir)], env=env, capture_output=True, text=True
        )
        if rd.returncode:
            raise RuntimeError(f"reading PySPH output failed:\n{rd.stderr[-4000:]}")
        d = json.loads(rd.stdout.strip().splitlines()[-1])
        wall = float(info["cpu_time"])  # wall time of solver.solve() ("Run took")
        r = {
            "code": "PySPH",
            "nx": nx,
            "particles": d["particles"],
            "steps": d["steps"],
            "t_final": d["t_final"],
            "wall_s": wall,
            "process_wall_s": process_wall,
            # CPU of the whole process (setup included) over its wall time: how much of a
            # core it got on a shared machine
            "cpu_share": process_cpu / process_wall,
            "particle_steps_per_second": d["particles"] * d["steps"] / wall,
        }
        r.update(errors(d["x"], d["v"], d["v0"], d["t_final"]))
        return r
    finally:
        shutil.rmtree(base, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--nx", type=int, nargs="+", default=[16, 24])
    ap.add_argument("--tf", type=float, default=0.5)
    ap.add_argument("--pysph", default="pysph", help="the pysph command")
    ap.add_argument("--skip-pysph", action="store_true", help="rigidsph only")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(_rigidsph_child(a.nx[0], a.tf)))
        return 0
    rows = []
    for nx in a.nx:
        pair = {}
        for code in ("PySPH", "rigidsph"):
            if code == "PySPH" and a.skip_pysph:
                continue
            load = os.getloadavg()[0]
            r = run_pysph(a.pysph, nx, a.tf) if code == "PySPH" else run_rigidsph(nx, a.tf)
            r["load_1min"] = load
            pair[code] = r
            rows.append(r)
            ratio = ""
            if code == "rigidsph" and "PySPH" in pair:
                q = r["particle_steps_per_second"] / pair["PySPH"]["particle_steps_per_second"]
                ratio = f"  rigidsph/PySPH {q:.2f}"
            print(
                f"{code:8s} N={nx}: {r['particles']} particles, {r['steps']} steps to "
                f"t={r['t_final']:.4g}, {r['wall_s']:.1f} s, "
                f"{r['particle_steps_per_second']:.3g} particle-steps/s{ratio}; errors "
                f"linf {100 * r['linf']:.2f} %, rms {100 * r['rms']:.2f} %, decay "
                f"{100 * r['decay']:.2f} %; load {load:.2f}, CPU share {r['cpu_share']:.2f}",
                flush=True,
            )
    if a.json:
        a.json.write_text(json.dumps({"tf": a.tf, "results": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
