"""Runs over several MPI ranks (rigidsph.parallel) against the single-process run.

The decomposition's pieces are tested on one process; the runs launch ``mpiexec -n K
rigidsph run`` (K = 2, 4, oversubscribed on a small machine) on a 2-D and a 3-D case with free
bodies, walls and a periodic axis cut by the slabs (in 2-D a free ellipse in contact with the
bottom wall across a cut, lubrication on, and a prescribed turning disk), and compare bodies.csv, the final
checkpoint's fields and the last snapshot with a single-process run of the same case: equal
to round-off. The cases set ``numerics.resort_interval`` beyond their step count, so that the
single-process particle order stays the initial one, which is the global order a decomposed
run gathers its outputs in (a re-sort changes the order, not the values).

Largest differences measured (relative to each quantity's largest magnitude; ``python
tests/test_mpi.py`` prints them): 3-D, 1 process vs 2 and 4 ranks: bodies.csv 8.2e-15 and
7.6e-15, final fields and last snapshot 1.5e-12 and 1.4e-12; 2-D vs 2 and 4 ranks:
bodies.csv 3.5e-13 and 7.8e-14, fields 5.0e-14 and 4.1e-14; 2-D over 2 ranks resumed on 4:
bodies.csv 8.6e-13, fields 1.0e-13; static ghosts over 2 ranks: bodies.csv 2.1e-13, fields
5.9e-13. The tolerance is 1e-10.

Skipped, with the reason, where mpi4py or mpiexec is missing (``pip install "rigidsph[mpi]"``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rigidsph.parallel import decomposition as dc

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-10  # relative to each quantity's largest magnitude

CASE_2D = """\
[case]
name = "mpi2d"

[domain]
lower = [0.0, 0.0]
upper = [0.008, 0.005]
periodic = [true, false]

[fluid]
viscosity = 0.01
sound_speed = 1.0

[resolution]
dx = 2.5e-4

[time]
end = {end}

[[bodies]]
name = "ellipse"
shape = "ellipse"
semi_axes = [0.0015, 0.001]
center = [0.004, 0.0014]
angle = 0.2
density = 1250.0
velocity = [0.002, 0.0]

[[bodies]]
name = "rotor"
shape = "disk"
radius = 0.001
center = [0.0065, 0.0036]
motion = "prescribed"
density = 1000.0
prescribed_velocity = ["-0.01", "0.0"]
prescribed_angular_velocity = "20.0"

[numerics]
resort_interval = 1000000

[contact]
lubrication = true

[output]
interval = 0.00025
snapshot_interval = 0.00075
checkpoint_interval = 0.00075
plot = false
"""

CASE_3D = """\
[case]
name = "mpi3d"
dimension = 3

[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.0048, 0.0024, 0.0024]
periodic = [true, false, false]

[fluid]
viscosity = 0.01
sound_speed = 1.0

[resolution]
dx = 2.0e-4

[time]
end = 0.0004

[[bodies]]
name = "ball"
shape = "sphere"
radius = 0.0008
center = [0.0023, 0.0012, 0.0012]
density = 1250.0
velocity = [0.002, 0.0, 0.0]
angular_velocity = [0.0, 0.0, 1.0]

[numerics]
resort_interval = 1000000

[output]
interval = 0.0001
snapshot_interval = 0.0004
checkpoint_interval = 0.0004
plot = false
"""


# ------------------------------------------------------------- one process
def test_weighted_cuts_balance_the_counts():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(0, 1, 3000), rng.uniform(0, 0.25, 3000)])  # dense left
    counts = dc.histogram(x, 0.0, 1.0)
    cuts = dc.weighted_cuts(counts, 0.0, 1.0, 4, 0.05)
    per = np.bincount(dc.owner(x, cuts, 0.0), minlength=4)
    assert cuts[0] == 0.0 and cuts[-1] == 1.0 and np.all(np.diff(cuts) >= 0.05)
    assert dc.imbalance(per) < 1.01  # bins of 1/4096: within a bin's share


def test_too_many_ranks_for_the_axis_is_refused():
    with pytest.raises(ValueError, match=r"5 MPI ranks need slabs at least 0.25 m wide.*at most 4"):
        dc.weighted_cuts(np.ones(8), 0.0, 1.0, 5, 0.25)


def test_periodic_owner_and_halo():
    cuts = np.array([0.0, 0.5, 1.0])
    assert list(dc.owner(np.array([-0.1, 0.2, 0.7, 1.05]), cuts, 1.0)) == [1, 0, 1, 0]
    x = np.array([0.02, 0.3, 0.52, 0.97])
    # rank 0's slab [0, 0.5) with reach 0.05 across the periodic end: 0.52 and 0.97
    near = dc.near_slab(x, 0.0, 0.5, 0.05, 1.0, True, False)
    assert list(near) == [True, True, True, True]
    assert list(dc.near_slab(x, 0.5, 1.0, 0.05, 1.0, False, True)) == [True, False, True, True]
    # not periodic: the end slabs are open outwards
    assert list(dc.near_slab(np.array([-1.0, 0.6]), 0.0, 0.5, 0.05, 0.0, True, False)) == [
        True,
        False,
    ]


def test_one_process_does_not_import_mpi4py():
    """Without a launcher (or with one rank) a run is the single-process one and mpi4py is
    never imported, installed or not."""
    code = (
        "import sys; from rigidsph.parallel import world; "
        "from rigidsph.parallel.root import simulation_class; "
        "from rigidsph.solver.simulation import Simulation; "
        "assert world() is None and simulation_class() is Simulation; "
        "assert 'mpi4py' not in sys.modules; print('single')"
    )
    env = {**os.environ, "PMI_SIZE": "1"}
    for var in ("OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        env.pop(var, None)
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert res.returncode == 0 and "single" in res.stdout, res.stderr


def test_launched_without_mpi4py_says_how_to_install_it():
    code = (
        "import sys; sys.modules['mpi4py'] = None\n"  # as if not installed
        "from rigidsph.parallel import world\n"
        "try:\n    world()\nexcept RuntimeError as exc:\n    print(exc)\n"
    )
    env = {**os.environ, "PMI_SIZE": "2"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert "one of 2 MPI ranks but mpi4py is not installed" in res.stdout, res.stderr
    assert 'pip install "rigidsph[mpi]"' in res.stdout


# ---------------------------------------------------------------- MPI runs
def _mpiexec() -> str | None:
    exe = Path(sys.executable).with_name("mpiexec")
    return str(exe) if exe.exists() else shutil.which("mpiexec")


def _mpi_missing() -> str | None:
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return 'mpi4py is not installed (pip install "rigidsph[mpi]")'
    if _mpiexec() is None:
        return "no mpiexec on PATH or beside the Python executable"
    return None


needs_mpi = pytest.mark.skipif(_mpi_missing() is not None, reason=str(_mpi_missing()))


def _env() -> dict:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    for var in ("PMI_SIZE", "PMI_RANK", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        env.pop(var, None)  # a test run under a launcher must not pass it on
    return env


def _rigidsph(ranks: int, *args, check: bool = True) -> subprocess.CompletedProcess:
    env = _env()
    cmd = [sys.executable, "-m", "rigidsph.cli", *args]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=ROOT)
    if check:
        assert res.returncode == 0, res.stdout + res.stderr
    return res


def _run(tmp: Path, text: str, ranks: int, name: str, *sets: str) -> Path:
    case = tmp / f"{name}.toml"
    case.write_text(text)
    out = tmp / name
    _rigidsph(ranks, "run", str(case), "--out", str(out), "--quiet", *sets)
    return out


def _bodies(path: Path) -> dict:
    import pandas as pd

    df = pd.read_csv(path / "bodies.csv")
    return {c: df[c].to_numpy(float) for c in df.columns if c != "body"}


def _family(col: str) -> str:
    """Columns compared on one scale: position, orientation, velocity, rate, force, torque."""
    if col in ("x", "y", "z"):
        return "x"
    if col == "theta" or col.startswith("q"):
        return "q"
    if col.startswith("v"):
        return "v"
    if col == "omega" or col in ("wx", "wy", "wz"):
        return "w"
    if col.startswith("f"):
        return "f"
    if col.startswith("t") and col != "time":
        return "t"
    return col


def _largest_bodies_difference(a: Path, b: Path) -> float:
    A, B = _bodies(a), _bodies(b)
    assert A.keys() == B.keys() and all(A[k].shape == B[k].shape for k in A)
    scale: dict = {}
    for k, v in A.items():
        scale[_family(k)] = max(scale.get(_family(k), 0.0), float(np.abs(v).max()))
    return max(float(np.abs(A[k] - B[k]).max()) / max(scale[_family(k)], 1e-300) for k in A)


def _checkpoint(path: Path) -> dict:
    from rigidsph.io.checkpoint import load_latest

    arrays, meta, _, _ = load_latest(path / "checkpoint.h5")
    return arrays


def _largest_field_difference(a: Path, b: Path) -> float:
    A, B = _checkpoint(a), _checkpoint(b)
    worst = 0.0
    for k in ("p_x", "p_v", "p_rho", "p_p", "p_vol", "p_normal", "f_dv1", "s_center", "s_omega"):
        x, y = np.asarray(A[k], float), np.asarray(B[k], float)
        assert x.shape == y.shape, k
        worst = max(worst, float(np.abs(x - y).max()) / max(float(np.abs(x).max()), 1e-300))
    for k in ("p_solid", "p_mass", "p_ds"):  # what no step changes: identical
        assert np.array_equal(A[k], B[k]), k
    return worst


def _snapshot_difference(a: Path, b: Path) -> float:
    import rigidsph

    (ta, sa), (tb, sb) = rigidsph.load(a).snapshots[-1], rigidsph.load(b).snapshots[-1]
    assert ta == tb and sa.x.shape == sb.x.shape
    worst = float(np.abs(sa.x - sb.x).max() / np.abs(sa.x).max())
    for f in ("pressure", "velocity"):
        fa, fb = np.asarray(sa[f]), np.asarray(sb[f])
        worst = max(worst, float(np.abs(fa - fb).max() / max(np.abs(fa).max(), 1e-300)))
    return worst


def _check_run_json(one: Path, many: Path, ranks: int) -> None:
    import json

    mpi = json.loads((many / "run.json").read_text())["mpi"]
    assert mpi["ranks"] == ranks and len(mpi["owned_particles"]) == ranks
    total = json.loads((one / "run.json").read_text())["particles"]
    assert sum(mpi["owned_particles"]) == total
    assert 1.0 <= mpi["imbalance_max"] < 1.1 and mpi["exchange_bytes_per_step"] > 0


@needs_mpi
def test_3d_over_2_and_4_ranks(tmp_path):
    """The 3-D case (a free sphere, box walls, a periodic axis cut by the slabs) over 2 and 4
    ranks against one process: bodies.csv, the final fields and the last snapshot."""
    one = _run(tmp_path, CASE_3D, 1, "one")
    # over 4 ranks the other writers: one VTKHDF file of snapshots, bodies.h5 beside the CSV
    other = ("--set", "output.format=vtkhdf", "--set", "output.body_history=both")
    for ranks in (2, 4):
        many = _run(tmp_path, CASE_3D, ranks, f"ranks{ranks}", *(other if ranks == 4 else ()))
        assert _largest_bodies_difference(one, many) <= TOL
        assert _largest_field_difference(one, many) <= TOL
        assert _snapshot_difference(one, many) <= TOL
        _check_run_json(one, many, ranks)
    assert (many / "snapshots" / "particles.vtkhdf").is_file() and (many / "bodies.h5").is_file()
    import pandas as pd

    from rigidsph.io.results import load_body_history

    h5, csv = load_body_history(many), pd.read_csv(many / "bodies.csv")  # (bodies.h5 first)
    assert np.array_equal(h5["vx"].to_numpy(), csv["vx"].to_numpy())


@needs_mpi
def test_2d_over_2_ranks_resumed_on_4(tmp_path):
    """The 2-D case (contact and lubrication across a cut, a prescribed body) run over 2 ranks to
    t = 0.00075 s, resumed on 4 ranks to 0.0015 s, against one process that stops and
    resumes at the same time (the step that ends a run is cut to reach its end exactly, so
    the time steps are those of a stopped run): bodies.csv, the final fields and the last
    snapshot equal to round-off; the outputs written once, by rank 0."""
    one = _run(tmp_path, CASE_2D.format(end=0.00075), 1, "one")
    _rigidsph(1, "resume", str(one), "--set", "time.end=0.0015", "--quiet")
    assert np.abs(_checkpoint(one)["f_fc"]).max() > 0.0  # the ellipse's contact acts (and
    # its lubrication, M27: −1.2e-3 N at t = 0.3 ms, not in the checkpoint)
    split = _run(tmp_path, CASE_2D.format(end=0.00075), 2, "split")
    _rigidsph(4, "resume", str(split), "--set", "time.end=0.0015", "--quiet")
    assert _largest_bodies_difference(one, split) <= TOL
    assert _largest_field_difference(one, split) <= TOL
    assert _snapshot_difference(one, split) <= TOL
    _check_run_json(one, split, 4)
    names = sorted(p.name for p in split.iterdir())
    assert "bodies.csv" in names and names == sorted(p.name for p in one.iterdir())


@needs_mpi
def test_static_ghosts_over_two_ranks(tmp_path):
    """The static-ghost boundary (ghost densities by the continuity equation, the force on a
    body from its ghosts' pair forces, M24) over 2 ranks against one process."""
    text = CASE_2D.format(end=0.0005).replace("[numerics]", '[numerics]\nboundary = "static_ghost"')
    one = _run(tmp_path, text, 1, "one")
    two = _run(tmp_path, text, 2, "two")
    assert _largest_bodies_difference(one, two) <= TOL
    assert _largest_field_difference(one, two) <= TOL


MIGRATION_SCRIPT = """\
import sys
import numpy as np
from rigidsph.io.case import Case
from rigidsph.parallel import decomposition as dc
from rigidsph.parallel.root import simulation_class

sim = simulation_class()(Case.from_toml(sys.argv[1]).resolved, None)
st, s = sim.stepper, sim.system
ex, pr, ax = st.ex, s.params, st.axis
lo, length = pr.lower[ax], pr.upper[ax] - pr.lower[ax]
placed = st.rebalances
# crowd every particle towards the lower end of the cut axis (all local rows alike, so that
# the halo copies stay their owners'), then migrate: the slabs must move
s.x[:, ax] = lo + (s.x[:, ax] - lo) ** 2 / length
before = sim.gather_global({"x": s.x, "p": s.p})
st.distribute(st.owned())
after = sim.gather_global({"x": s.x, "p": s.p})
# every owned row's p set from its global id, then one exchange: the halo rows must follow
s.p[st.owned_rows()] = 1000.0 + st.gid[st.owned_rows()]
ex.exchange(st.plan, s.p)
rows = np.arange(s.n)
owned = np.zeros(s.n, bool)
owned[st.owned_rows()] = True
parts = ex.gather((st.gid, s.x.copy(), s.p.copy(), owned))
if ex.rank == 0:
    assert st.rebalances == placed + 1, (placed, st.rebalances)
    assert st.imbalance_max > 1.5 and st.imbalance_last < 1.05, (st.imbalance_max, st.imbalance_last)
    for k in before:  # migration moves particles between ranks, never changes them
        assert np.array_equal(before[k], after[k]), k
    gx = after["x"]
    seen = np.zeros(gx.shape[0], int)
    for r, (gid, x, p, own) in enumerate(parts):
        seen[gid[own]] += 1
        assert np.array_equal(x, gx[gid]), r  # halo rows hold their owners' positions
        assert np.array_equal(p, 1000.0 + gid), r  # and, after an exchange, their values
        inside = dc.owner(gx[:, ax], st.cuts, st.period) == r
        assert np.array_equal(np.sort(gid[own]), np.flatnonzero(inside)), r
        near = dc.near_slab(gx[:, ax], st.cuts[r], st.cuts[r + 1], st.reach, st.period,
                            r == 0, r == ex.size - 1)
        assert np.array_equal(np.sort(gid), np.flatnonzero(near | inside)), r  # the whole halo
    assert np.all(seen == 1)  # every particle owned once
    print("migration ok", st.imbalance_max, st.imbalance_last)
"""


@needs_mpi
def test_migration_rebalance_and_halos(tmp_path):
    """After the particles crowd to one end (imbalance > 1.5), one `distribute` over 3 ranks
    moves the slab cuts (imbalance < 1.05), keeps every particle unchanged and owned once by
    the rank whose slab holds it, gives each rank exactly the particles within h + skin of
    its slab as halo, and an exchange refreshes every halo row from its owner."""
    case = tmp_path / "case.toml"
    case.write_text(CASE_2D.format(end=0.001))
    script = tmp_path / "migrate.py"
    script.write_text(MIGRATION_SCRIPT)
    res = subprocess.run(
        [_mpiexec(), "-n", "3", sys.executable, str(script), str(case)],
        env=_env(), capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0 and "migration ok" in res.stdout, res.stdout + res.stderr


ONE_RANK_FAILS = """\
import sys
from pathlib import Path
from rigidsph.io.case import Case
from rigidsph.parallel.root import simulation_class

sim = simulation_class()(Case.from_toml(sys.argv[1]).resolved, Path(sys.argv[2]))
check = sim.check


def failing_check():
    check()
    if sim.ex.rank == 1 and sim.step_count == 3:
        raise RuntimeError("a failure on rank 1 alone")


sim.check = failing_check
sim.run(quiet=True)
"""


@needs_mpi
def test_a_failure_on_one_rank_ends_all(tmp_path):
    """An exception on one rank alone (not a diagnosis every rank makes) aborts every rank
    instead of leaving the others waiting at their next exchange."""
    case = tmp_path / "case.toml"
    case.write_text(CASE_2D.format(end=0.001))
    script = tmp_path / "fail.py"
    script.write_text(ONE_RANK_FAILS)
    res = subprocess.run(
        [_mpiexec(), "-n", "2", sys.executable, str(script), str(case), str(tmp_path / "out")],
        env=_env(), capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode != 0  # and within the timeout: the other rank did not wait on
    out = res.stdout + res.stderr  # (the launcher may drop a rank's last lines as it ends it)
    assert "aborting all 2 ranks" in out or "MPI_Abort" in out, out


@needs_mpi
def test_more_ranks_than_slabs_is_refused(tmp_path):
    case = tmp_path / "short.toml"
    # h = 2.6 dx = 0.65 mm: three slabs fit along 2.5 mm, four do not
    text = CASE_2D.format(end=0.0005).replace("[0.008, 0.005]", "[0.0025, 0.002]")
    case.write_text(text.split("[[bodies]]")[0] + "[numerics]" + text.split("[numerics]")[1])
    res = _rigidsph(4, "run", str(case), "--out", str(tmp_path / "short"), check=False)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "4 MPI ranks need slabs at least" in res.stderr + res.stdout


if __name__ == "__main__":  # the largest differences quoted in the module docstring
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for dim in (2, 3):
            text = CASE_2D.format(end=0.0015) if dim == 2 else CASE_3D
            one = _run(tmp, text, 1, f"one{dim}")
            for ranks in (2, 4):
                many = _run(tmp, text, ranks, f"ranks{ranks}_{dim}")
                print(
                    f"{dim}-D, {ranks} ranks: bodies.csv {_largest_bodies_difference(one, many):.2g}"
                    f", fields {_largest_field_difference(one, many):.2g}"
                    f", snapshot {_snapshot_difference(one, many):.2g}"
                )
        one = _run(tmp, CASE_2D.format(end=0.00075), 1, "stop_one")
        _rigidsph(1, "resume", str(one), "--set", "time.end=0.0015", "--quiet")
        split = _run(tmp, CASE_2D.format(end=0.00075), 2, "stop_split")
        _rigidsph(4, "resume", str(split), "--set", "time.end=0.0015", "--quiet")
        print(
            f"2-D, 2 ranks resumed on 4: bodies.csv {_largest_bodies_difference(one, split):.2g}"
            f", fields {_largest_field_difference(one, split):.2g}"
            f", snapshot {_snapshot_difference(one, split):.2g}"
        )
        text = CASE_2D.format(end=0.0005).replace(
            "[numerics]", '[numerics]\nboundary = "static_ghost"'
        )
        one, two = _run(tmp, text, 1, "ghost_one"), _run(tmp, text, 2, "ghost_two")
        print(
            f"2-D static ghosts, 2 ranks: bodies.csv {_largest_bodies_difference(one, two):.2g}"
            f", fields {_largest_field_difference(one, two):.2g}"
        )
