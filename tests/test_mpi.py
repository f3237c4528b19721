"""Runs over several MPI ranks (rigidsph.parallel) against the single-process run.

The decompositions' pieces (recursive coordinate bisection, RCB, and slabs) are tested on one
process; the runs launch ``mpiexec -n K rigidsph run`` (K = 2, 3, 4, oversubscribed on a small
machine) on 2-D and 3-D cases with free bodies, walls and a periodic axis cut by the
decomposition (in 2-D a free ellipse in contact with the bottom wall across a cut,
lubrication on, and a prescribed turning disk), and compare bodies.csv, the final
checkpoint's fields and the last snapshot with a single-process run of the same case: equal
to round-off. The cases set ``numerics.resort_interval`` beyond their step count, so that the
single-process particle order stays the initial one, which is the global order a decomposed
run gathers its outputs in (a re-sort changes the order, not the values).
``RIGIDSPH_DECOMPOSITION`` picks slabs where a test says so; RCB is the default.

Largest differences measured (relative to each quantity's largest magnitude; ``python
tests/test_mpi.py`` prints them): 3-D, 1 process vs 2 ranks (RCB) and 4 (slabs): bodies.csv
8.2e-15 and 7.6e-15, final fields and last snapshot 1.5e-12 and 1.4e-12; 3-D vs 3 ranks by
RCB (an uneven split across two axes): bodies.csv 6.7e-15, fields 6.9e-13; square 2-D vs
4 ranks, RCB (2 × 2 boxes) and slabs: bodies.csv 1.1e-13 and 1.3e-13, fields 3.7e-13 and
4.0e-13 (halo particles, all ranks: 553 and 667); 2-D over 2 ranks (slabs) resumed on 4
(RCB): bodies.csv 4.2e-13, fields 5.3e-14; static ghosts over 2 ranks: bodies.csv 2.1e-13,
fields 5.9e-13. The tolerance is 1e-10.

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


def _box_distance_brute(x, lo, hi, period):
    """The distance of points (in the domain along periodic axes) from a box [lo, hi] (±inf:
    open), the nearest of the periodic images."""
    shifts = []
    for a in range(x.shape[1]):
        shifts.append(np.array([-period[a], 0.0, period[a]]) if period[a] > 0 else np.zeros(1))
    best = np.full(x.shape[0], np.inf)
    for s in np.array(np.meshgrid(*shifts, indexing="ij")).reshape(x.shape[1], -1).T:
        y = x + s
        g = np.maximum(np.maximum(lo - y, y - hi), 0.0)
        best = np.minimum(best, np.sqrt((g * g).sum(1)))
    return best


def test_rcb_boxes_tile_the_domain_and_balance_the_counts():
    """RCB over 2…7 ranks of a 2-D domain (periodic along x, walls along y) with the
    particles crowded to one corner: the boxes tile the domain, every particle (and points a
    little outside the walls, or across the periodic sides) is owned by the one box that
    holds it, the counts are balanced to within the bins' resolution, and a rank's halo is
    exactly the points within the reach of its box (the minimum image across x)."""
    rng = np.random.default_rng(3)
    lower, upper, box = np.zeros(2), np.array([2.0, 1.0]), np.array([2.0, 0.0])
    x = np.column_stack([2.0 * rng.uniform(0, 1, 12000) ** 2, rng.uniform(0, 1, 12000) ** 2])
    probe = np.column_stack([rng.uniform(-2.0, 4.0, 3000), rng.uniform(-0.05, 1.05, 3000)])
    for ranks in range(2, 8):
        d = dc.make("rcb", lower, upper, box, ranks, 0.02, 0.03)
        d.check()
        d.place(x)
        b = d.boxes()
        assert np.isclose(np.prod(b[:, :, 1] - b[:, :, 0], axis=1).sum(), 2.0)
        assert np.all(b[:, :, 1] - b[:, :, 0] >= 0.03 * (1 - 1e-12))
        per = np.bincount(d.owner(x), minlength=ranks)
        assert per.sum() == x.shape[0] and dc.imbalance(per) < 1.01, (ranks, per)
        own = d.owner(probe)
        wrapped = probe.copy()
        wrapped[:, 0] = np.mod(wrapped[:, 0], 2.0)
        clamped = np.clip(wrapped, lower, np.nextafter(upper, 0))  # the walls' sides open
        inside = np.all(
            (clamped[:, None] >= b[None, :, :, 0]) & (clamped[:, None] < b[None, :, :, 1]), 2
        )
        assert np.all(inside.sum(1) == 1) and np.array_equal(inside.argmax(1), own)
        for r in range(ranks):
            lo, hi = b[r, :, 0].copy(), b[r, :, 1].copy()
            lo[1] = -np.inf if lo[1] == 0.0 else lo[1]  # open towards the walls
            hi[1] = np.inf if hi[1] == 1.0 else hi[1]
            brute = _box_distance_brute(wrapped, lo, hi, box) <= 0.03
            assert np.array_equal(d.near(probe, r), brute), (ranks, r)
            # a point of rank q's box near rank r's: r and q are neighbours
            for q in np.unique(own[brute & (own != r)]):
                assert q in d.partners(r), (ranks, r, q)


def test_rcb_neighbours_across_periodic_sides_edges_and_corners():
    # 4 ranks along a periodic axis 4 long: slabs [0,1) … [3,4); rank 0 meets 1 and, across
    # the periodic side, 3
    d = dc.make("rcb", np.zeros(2), np.array([4.0, 1.0]), np.array([4.0, 0.0]), 4, 0.05, 0.1)
    d.place(np.column_stack([np.linspace(0, 4, 4001)[:-1] + 5e-4, np.full(4000, 0.5)]))
    assert [c["axis"] for c in d.record()["cuts"]] == [0, 0, 0]
    assert d.neighbours() == [[1, 3], [0, 2], [1, 3], [0, 2]]
    # 3-D, 16 ranks over 2 × 1 × 1 (4 × 2 × 2 boxes): a corner box meets the 7 boxes around
    # its corner, through faces, edges and the corner itself; 11 with the x axis periodic
    g = (np.arange(20) + 0.5) / 20
    x = np.array(np.meshgrid(2 * g, g, g, indexing="ij")).reshape(3, -1).T
    for box, count in ((np.zeros(3), 7), (np.array([2.0, 0.0, 0.0]), 11)):
        d = dc.make("rcb", np.zeros(3), np.array([2.0, 1.0, 1.0]), box, 16, 0.05, 0.05)
        d.place(x)
        b = d.boxes()
        assert np.allclose(b[:, :, 1] - b[:, :, 0], 0.5, atol=0.06)  # cuts on the grid
        corner = int(np.flatnonzero(np.all(b[:, :, 0] == 0.0, axis=1))[0])
        assert len(d.partners(corner)) == count
        assert all(corner in d.partners(q) for q in d.partners(corner))  # symmetric


def test_rcb_refuses_boxes_thinner_than_the_reach():
    d = dc.make("rcb", np.zeros(2), np.array([0.0025, 0.002]), np.array([0.0025, 0.0]), 5,
                0.00065, 0.000715)  # fmt: skip
    with pytest.raises(ValueError, match=r"5 MPI ranks need boxes at least 0.000715 m wide.*"
                                         r"along axis 1: at most 4 ranks fit"):  # fmt: skip
        d.check()
    assert (
        dc.chosen_kind({}) == "rcb" and dc.chosen_kind({dc.ENV_DECOMPOSITION: "Slabs"}) == "slabs"
    )
    with pytest.raises(ValueError, match="RIGIDSPH_DECOMPOSITION = 'cubes'"):
        dc.chosen_kind({dc.ENV_DECOMPOSITION: "cubes"})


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


def _env(decomposition: str | None = None) -> dict:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    for var in ("PMI_SIZE", "PMI_RANK", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", dc.ENV_DECOMPOSITION):
        env.pop(var, None)  # a test run under a launcher must not pass it on
    if decomposition is not None:
        env[dc.ENV_DECOMPOSITION] = decomposition
    return env


def _rigidsph(ranks: int, *args, check: bool = True,
              decomposition: str | None = None) -> subprocess.CompletedProcess:  # fmt: skip
    env = _env(decomposition)
    cmd = [sys.executable, "-m", "rigidsph.cli", *args]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=ROOT)
    if check:
        assert res.returncode == 0, res.stdout + res.stderr
    return res


def _run(tmp: Path, text: str, ranks: int, name: str, *sets: str,
         decomposition: str | None = None) -> Path:  # fmt: skip
    case = tmp / f"{name}.toml"
    case.write_text(text)
    out = tmp / name
    _rigidsph(ranks, "run", str(case), "--out", str(out), "--quiet", *sets,
              decomposition=decomposition)  # fmt: skip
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
    # messages to the partners alone: per exchange, at most one per rank and RCB neighbour
    sent, per = mpi["exchange_messages_per_step"], mpi["halo_exchanges_per_step"]
    pairs = sum(map(len, mpi["neighbours"])) if "neighbours" in mpi else ranks * (ranks - 1)
    assert 0 < sent <= per * pairs and mpi["migration_messages_per_step"] > 0


@needs_mpi
def test_3d_over_2_and_4_ranks(tmp_path):
    """The 3-D case (a free sphere, box walls, a periodic axis cut by the slabs) over 2 ranks
    (RCB, the default) and 4 (slabs) against one process: bodies.csv, the final fields and
    the last snapshot."""
    one = _run(tmp_path, CASE_3D, 1, "one")
    # over 4 ranks the other writers: one VTKHDF file of snapshots, bodies.h5 beside the CSV
    other = ("--set", "output.format=vtkhdf", "--set", "output.body_history=both")
    for ranks in (2, 4):
        many = _run(tmp_path, CASE_3D, ranks, f"ranks{ranks}", *(other if ranks == 4 else ()),
                    decomposition="slabs" if ranks == 4 else None)  # fmt: skip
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
    """The 2-D case (contact and lubrication across a cut, a prescribed body) run over 2 ranks
    (slabs) to t = 0.00075 s, resumed on 4 ranks (RCB) to 0.0015 s, against one process that stops and
    resumes at the same time (the step that ends a run is cut to reach its end exactly, so
    the time steps are those of a stopped run): bodies.csv, the final fields and the last
    snapshot equal to round-off; the outputs written once, by rank 0."""
    one = _run(tmp_path, CASE_2D.format(end=0.00075), 1, "one")
    _rigidsph(1, "resume", str(one), "--set", "time.end=0.0015", "--quiet")
    assert np.abs(_checkpoint(one)["f_fc"]).max() > 0.0  # the ellipse's contact acts (and
    # its lubrication, M27: −1.2e-3 N at t = 0.3 ms, not in the checkpoint)
    split = _run(tmp_path, CASE_2D.format(end=0.00075), 2, "split", decomposition="slabs")
    _rigidsph(4, "resume", str(split), "--set", "time.end=0.0015", "--quiet")  # RCB: 2 × 2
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


SQUARE_2D = CASE_2D.format(end=0.0005).replace("[0.008, 0.005]", "[0.008, 0.008]")
BOXES_3D = CASE_3D.replace("[0.0048, 0.0024, 0.0024]", "[0.0036, 0.0036, 0.0024]").replace(
    "[0.0023, 0.0012, 0.0012]", "[0.0017, 0.0018, 0.0012]"
)


def _mpi_block(path: Path) -> dict:
    import json

    return json.loads((path / "run.json").read_text())["mpi"]


@needs_mpi
def test_2d_rcb_over_4_ranks_against_slabs(tmp_path):
    """A square 2-D domain (periodic along x) over 4 ranks, RCB (2 × 2 boxes, the bodies across
    the cuts) and slabs, against one process: bodies.csv and the final fields equal to
    round-off; RCB's halo (run.json ``mpi.halo_particles``) smaller than the slabs'."""
    one = _run(tmp_path, SQUARE_2D, 1, "one")
    rcb = _run(tmp_path, SQUARE_2D, 4, "rcb")
    slabs = _run(tmp_path, SQUARE_2D, 4, "slabs", decomposition="slabs")
    for many in (rcb, slabs):
        assert _largest_bodies_difference(one, many) <= TOL
        assert _largest_field_difference(one, many) <= TOL
        _check_run_json(one, many, 4)
    m, ms = _mpi_block(rcb), _mpi_block(slabs)
    assert m["decomposition"] == "rcb" and ms["decomposition"] == "slabs"
    assert [(c["axis"], c["ranks"]) for c in m["cuts"]] == [(0, [0, 4]), (1, [0, 2]), (1, [2, 4])]
    b = np.array(m["boxes"])
    assert b.shape == (4, 2, 2) and np.isclose(np.prod(b[:, :, 1] - b[:, :, 0], 1).sum(), 6.4e-5)
    assert sum(m["halo_particles"]) < 0.9 * sum(ms["halo_particles"])


@needs_mpi
def test_3d_rcb_over_3_ranks(tmp_path):
    """A 3-D case over 3 ranks by RCB (one box, then two across another axis: an uneven split,
    the sphere in all three) against one process: bodies.csv, the final fields, the snapshot."""
    one = _run(tmp_path, BOXES_3D, 1, "one")
    three = _run(tmp_path, BOXES_3D, 3, "three")
    assert _largest_bodies_difference(one, three) <= TOL
    assert _largest_field_difference(one, three) <= TOL
    assert _snapshot_difference(one, three) <= TOL
    _check_run_json(one, three, 3)
    m = _mpi_block(three)
    assert [(c["axis"], c["ranks"]) for c in m["cuts"]] == [(0, [0, 3]), (1, [1, 3])]
    assert m["neighbours"] == [[1, 2], [0, 2], [0, 1]]


MIGRATION_SCRIPT = """\
import sys
import numpy as np
from rigidsph.io.case import Case
from rigidsph.parallel import decomposition as dc
from rigidsph.parallel.root import simulation_class

sim = simulation_class()(Case.from_toml(sys.argv[1]).resolved, None)
st, s = sim.stepper, sim.system
ex, pr, ax = st.ex, s.params, 0  # axis 0: the longest, the first cut of either kind
assert st.dec.kind == sys.argv[2], st.dec.kind
lo, length = pr.lower[ax], pr.upper[ax] - pr.lower[ax]
placed = st.rebalances
# crowd every particle towards the lower end of the cut axis (all local rows alike, so that
# the halo copies stay their owners'), then migrate: the cuts must move
s.x[:, ax] = lo + np.maximum(s.x[:, ax] - lo, 0.0) ** 1.5 / length**0.5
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
    assert st.imbalance_max > 1.3 and st.imbalance_last < 1.05, (st.imbalance_max, st.imbalance_last)
    for k in before:  # migration moves particles between ranks, never changes them
        assert np.array_equal(before[k], after[k]), k
    gx = after["x"]
    seen = np.zeros(gx.shape[0], int)
    for r, (gid, x, p, own) in enumerate(parts):
        seen[gid[own]] += 1
        assert np.array_equal(x, gx[gid]), r  # halo rows hold their owners' positions
        assert np.array_equal(p, 1000.0 + gid), r  # and, after an exchange, their values
        inside = st.dec.owner(gx) == r
        assert np.array_equal(np.sort(gid[own]), np.flatnonzero(inside)), r
        near = st.dec.near(gx, r)
        assert np.array_equal(np.sort(gid), np.flatnonzero(near | inside)), r  # the whole halo
    assert np.all(seen == 1)  # every particle owned once
    print("migration ok", st.imbalance_max, st.imbalance_last)
"""


@needs_mpi
@pytest.mark.parametrize("kind", ["rcb", "slabs"])
def test_migration_rebalance_and_halos(tmp_path, kind):
    """After the particles crowd to one end (imbalance > 1.3), one `distribute` over 3 ranks
    moves the cuts (imbalance < 1.05), keeps every particle unchanged and owned once by the
    rank whose box (RCB: one and two boxes either side of the first cut) or slab holds it,
    gives each rank exactly the particles within h + skin of its box as halo, and an
    exchange refreshes every halo row from its owner."""
    case = tmp_path / "case.toml"
    case.write_text(CASE_2D.format(end=0.001))
    script = tmp_path / "migrate.py"
    script.write_text(MIGRATION_SCRIPT)
    res = subprocess.run(
        [_mpiexec(), "-n", "3", sys.executable, str(script), str(case), kind],
        env=_env(kind), capture_output=True, text=True, timeout=300, cwd=ROOT,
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
@pytest.mark.parametrize(
    "kind, ranks, message",
    [
        ("slabs", 4, "4 MPI ranks need slabs at least"),
        ("rcb", 5, "5 MPI ranks need boxes at least 0.000715 m wide"),
    ],
)
def test_more_ranks_than_boxes_is_refused(tmp_path, kind, ranks, message):
    """h = 2.6 dx = 0.65 mm: three slabs (at least h wide) fit along 2.5 mm, four do not;
    RCB boxes (at least h + skin = 0.715 mm wide) fit 2 × 2 in 2.5 × 2 mm, five do not."""
    case = tmp_path / "short.toml"
    text = CASE_2D.format(end=0.0005).replace("[0.008, 0.005]", "[0.0025, 0.002]")
    case.write_text(text.split("[[bodies]]")[0] + "[numerics]" + text.split("[numerics]")[1])
    res = _rigidsph(ranks, "run", str(case), "--out", str(tmp_path / "short"), check=False,
                    decomposition=kind)  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    assert message in res.stderr + res.stdout
    if kind == "rcb":
        assert "at most 4 ranks fit" in res.stderr + res.stdout


if __name__ == "__main__":  # the largest differences quoted in the module docstring
    import tempfile

    def _report(label, one, many, snapshot=True):
        text = f"{label}: bodies.csv {_largest_bodies_difference(one, many):.2g}"
        text += f", fields {_largest_field_difference(one, many):.2g}"
        if snapshot:
            text += f", snapshot {_snapshot_difference(one, many):.2g}"
        print(text, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        one = _run(tmp, CASE_3D, 1, "one3")
        for ranks, kind in ((2, "rcb"), (4, "slabs")):
            many = _run(tmp, CASE_3D, ranks, f"ranks{ranks}_3", decomposition=kind)
            _report(f"3-D, {ranks} ranks ({kind})", one, many)
        one = _run(tmp, BOXES_3D, 1, "box_one")
        _report("3-D boxes, 3 ranks (rcb)", one, _run(tmp, BOXES_3D, 3, "box_three"))
        one = _run(tmp, SQUARE_2D, 1, "square_one")
        for kind in ("rcb", "slabs"):
            many = _run(tmp, SQUARE_2D, 4, f"square_{kind}", decomposition=kind)
            halo = sum(_mpi_block(many)["halo_particles"])
            _report(f"2-D square, 4 ranks ({kind}, {halo} halo particles)", one, many, False)
        one = _run(tmp, CASE_2D.format(end=0.00075), 1, "stop_one")
        _rigidsph(1, "resume", str(one), "--set", "time.end=0.0015", "--quiet")
        split = _run(tmp, CASE_2D.format(end=0.00075), 2, "stop_split", decomposition="slabs")
        _rigidsph(4, "resume", str(split), "--set", "time.end=0.0015", "--quiet")
        _report("2-D, 2 ranks (slabs) resumed on 4 (rcb)", one, split)
        text = CASE_2D.format(end=0.0005).replace(
            "[numerics]", '[numerics]\nboundary = "static_ghost"'
        )
        one, two = _run(tmp, text, 1, "ghost_one"), _run(tmp, text, 2, "ghost_two")
        _report("2-D static ghosts, 2 ranks (rcb)", one, two, False)
