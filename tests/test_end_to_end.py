"""The user layer with the REAL solver: ``rigidsph run/resume/info`` and ``rigidsph.run``.

Tiny cases only: a disk settling in a narrow closed channel (578 particles, 65 steps) and
start-up Poiseuille flow at dx = 1e-4 (96 particles, 40 steps). Runs use one Numba thread,
except where the thread count itself is under test.
"""

from __future__ import annotations

import filecmp
import json
import math
import re
from pathlib import Path

import meshio
import numba
import numpy as np
import pytest

import rigidsph
from rigidsph import cli
from rigidsph.io.case import Case
from rigidsph.io.checkpoint import load_checkpoint
from rigidsph.io.errors import CaseError, SimulationError
from rigidsph.io.output import bodies_columns, read_bodies_csv
from rigidsph.solver import simulation
from rigidsph.solver.integrator import Stepper
from rigidsph.solver.runs import resume_run, run_case
from rigidsph.solver.simulation import DENSITY_BAND, Interrupted, Simulation
from rigidsph.solver.timestep import stable_dt
from tiny_cases import settle_toml as tiny_toml

ROOT = Path(__file__).resolve().parents[1]

SETTLE_TOML = tiny_toml(description="a disk settling in a narrow closed channel (end-to-end test)")
PLOTS = ("trajectories.png", "velocities.png", "forces.png", "pressure_last.png", "speed_last.png")


pytestmark = pytest.mark.usefixtures("one_numba_thread")


@pytest.fixture(scope="module")
def settle_toml(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("case") / "settle.toml"
    p.write_text(SETTLE_TOML, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def reference(settle_toml, tmp_path_factory) -> Path:
    """An uninterrupted CLI run of the settling case, one thread, with plots."""
    out = tmp_path_factory.mktemp("ref") / "run"
    rc = cli.main(
        [
            "run",
            str(settle_toml),
            "--out",
            str(out),
            "--threads",
            "1",
            "--quiet",
            "--set",
            "output.plot=true",
        ]
    )
    assert rc == 0
    return out


def _same_file(a: Path, b: Path) -> bool:
    return filecmp.cmp(a, b, shallow=False)


def _assert_same_outputs(a: Path, b: Path) -> None:
    assert _same_file(a / "bodies.csv", b / "bodies.csv")
    snaps = sorted(p.name for p in (a / "snapshots").iterdir())
    assert snaps == sorted(p.name for p in (b / "snapshots").iterdir())
    for name in snaps:
        assert _same_file(a / "snapshots" / name, b / "snapshots" / name), name
    ka, ma = load_checkpoint(a / "checkpoint.h5")
    kb, mb = load_checkpoint(b / "checkpoint.h5")
    assert set(ka) == set(kb)
    for k in ka:
        assert np.array_equal(ka[k], kb[k]), k
    assert ma["t"] == mb["t"] and ma["step"] == mb["step"]


# ----------------------------------------------------------------------------- rigidsph run
def test_cli_run_writes_all_outputs(reference):
    out = reference
    # bodies.csv: exact header, one row per output time, finite, a settling disk
    header = (out / "bodies.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header.split(",") == bodies_columns(2)
    assert header.split(",")[:11] == [
        "time",
        "body",
        "x",
        "y",
        "theta",
        "vx",
        "vy",
        "omega",
        "fx",
        "fy",
        "torque",
    ]
    hist = read_bodies_csv(out / "bodies.csv")
    assert list(hist) == ["disk"]
    h = hist["disk"]
    assert h["time"][0] == 0.0 and h["time"][-1] == pytest.approx(0.004, rel=1e-12)
    # a row at the first step on or after each multiple of output.interval (and at the end)
    k = np.arange(len(h["time"]))
    assert len(k) == 21 and np.all(np.diff(h["time"]) > 0)
    assert np.all(h["time"][:-1] >= 0.0002 * k[:-1] * (1 - 1e-9))
    assert np.all(h["time"][:-1] < 0.0002 * k[:-1] + 1e-4)  # dt ≈ 6e-5 s
    for col in bodies_columns(2)[2:]:
        assert np.all(np.isfinite(h[col])), col
    assert h["vy"][-1] < -1e-3 and h["y"][-1] < 0.005  # it falls
    assert np.allclose(h["fx"], h["fx_pressure"] + h["fx_viscous"], rtol=0, atol=1e-15)
    assert np.allclose(h["fy"], h["fy_pressure"] + h["fy_viscous"], rtol=0, atol=1e-15)
    assert np.allclose(h["torque"], h["torque_pressure"] + h["torque_viscous"], rtol=0, atol=1e-18)
    # run.json
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["particle_steps_per_second"] > 0
    assert info["status"] == "finished" and "error" not in info
    # the phases are disjoint parts of the timed loop, whose wall time is the throughput's
    ph = info["phase_seconds"]
    assert {"neighbours", "correction_velocity", "pressure_pass", "checks", "output"} <= set(ph)
    assert 0 < sum(ph.values()) <= info["wall_time_s"]
    assert info["particle_steps_per_second"] == pytest.approx(
        info["particles"] * info["steps"] / info["wall_time_s"], rel=1e-9
    )
    assert info["steps"] > 0 and info["time"] == pytest.approx(0.004, rel=1e-12)
    assert info["threads"] == 1
    # the threads' wait policy (solver.threadpool); on one thread the guard changes nothing
    assert set(info["thread_wait"]) == {
        "policy",
        "wait",
        "reason",
        "threading_layer",
        "wait_applies",
    }
    assert info["thread_wait"]["threading_layer"] == "omp"  # preferred (solver.threadpool)
    assert info["thread_wait"]["wait_applies"] is True
    assert info["thread_wait"]["wait"] in ("spin", "sleep", "user")
    assert info["thread_changes"] == []
    assert info["case"]["bodies"][0]["name"] == "disk"
    n = info["particles"]
    # one surface layer on the box (perimeter 0.024 m) and on the disk, fluid at dx = 2.5e-4
    n_fluid = (0.004 * 0.008 - math.pi * 0.001**2) / 2.5e-4**2
    n_surf = (0.024 + 2 * math.pi * 0.001) / 2.5e-4
    assert abs(info["fluid_particles"] - n_fluid) <= 0.05 * n_fluid
    assert abs(n - info["fluid_particles"] - n_surf) <= 0.1 * n_surf
    # snapshots readable by meshio, with the documented fields; the .pvd lists them
    vtus = sorted((out / "snapshots").glob("particles_*.vtu"))
    assert len(vtus) == 5  # t = 0, 1, 2, 3, 4 ms
    for p in vtus:
        m = meshio.read(p)
        assert m.points.shape[0] == n
        for field in ("velocity", "pressure", "density", "solid", "speed"):
            assert field in m.point_data, (p.name, field)
            assert np.all(np.isfinite(m.point_data[field]))
        solid = m.point_data["solid"]
        assert int(np.count_nonzero(solid < 0)) == info["fluid_particles"]
    assert (out / "snapshots" / "particles.pvd").read_text().count(".vtu") == len(vtus)
    # checkpoint of the final state
    arrays, meta = load_checkpoint(out / "checkpoint.h5")
    assert meta["t"] == pytest.approx(0.004, rel=1e-12) and meta["step"] == info["steps"]
    assert arrays["p_x"].shape == (n, 2)
    # plots
    for name in PLOTS:
        png = out / "plots" / name
        assert png.stat().st_size > 1000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_run_poiseuille_tiny(tmp_path, capsys):
    """Bundled Poiseuille case at dx = 1e-4 (box widened to 8 dx), 40 steps: outputs exist and
    the velocity profile of the last snapshot matches the start-up series (docs/validation.md)."""
    out = tmp_path / "pois"
    rc = cli.main(
        [
            "run",
            str(ROOT / "cases" / "poiseuille.toml"),
            "--out",
            str(out),
            "--set",
            "resolution.dx=1e-4",
            "--set",
            "domain.upper=[8e-4,1e-3]",
            "--set",
            "time.end=0.1",
            "--set",
            "output.interval=0.01",
            "--set",
            "output.snapshot_interval=0.05",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "done: t = 0.1 s in 40 steps" in cap.out
    # no bodies: bodies.csv holds the header only
    assert (out / "bodies.csv").read_text(encoding="utf-8") == ",".join(bodies_columns(2)) + "\n"
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["particle_steps_per_second"] > 0 and info["steps"] == 40
    load_checkpoint(out / "checkpoint.h5")
    # the field plots; the body plots only where a run has bodies
    for name in PLOTS:
        png = out / "plots" / name
        if name.startswith(("pressure", "speed")):
            assert png.stat().st_size > 1000
        else:
            assert not png.exists(), name
    vtus = sorted((out / "snapshots").glob("particles_*.vtu"))
    assert len(vtus) == 3
    m = meshio.read(vtus[-1])
    f = m.point_data["solid"] < 0
    y = m.points[f, 1]
    u = m.point_data["velocity"][f, 0]
    L, nu, F, t = 1e-3, 1e-6, 2e-4, 0.1
    k = np.arange(200)[:, None]
    ue = F * y * (L - y) / (2 * nu) - (
        4
        * F
        * L**2
        / (nu * np.pi**3 * (2 * k + 1) ** 3)
        * np.sin((2 * k + 1) * np.pi * y / L)
        * np.exp(-((2 * k + 1) ** 2) * np.pi**2 * nu * t / L**2)
    ).sum(0)
    assert np.abs(u - ue).max() <= 0.03 * ue.max()  # measured 0.64 %
    assert np.abs(m.point_data["velocity"][f, 1]).max() <= 1e-3 * ue.max()


# ------------------------------------------------------------------ threads under contention
@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_run_under_contention_goes_on_with_one_thread(reference, settle_toml, tmp_path, monkeypatch, capsys):  # fmt: skip
    """The `auto` guard (solver.threadpool), told at every check that the run's threads
    wait for a CPU: the two-thread run goes on with one thread, says so and lists the change
    in run.json; its bodies.csv is byte-identical to the one-thread reference (no result
    depends on the number of threads); and the process gets its threads back at the end."""
    from rigidsph.solver import threadpool

    class Contended:
        available = True

        def waiting(self):
            return 1.0

    class Guard(threadpool.ContentionGuard):
        CHECK_S = 0.0

        def __init__(self, get_threads, set_threads):
            super().__init__(get_threads, set_threads, monitor=Contended(), idle=lambda: 0.0)
            self.active = True  # as `auto` when it chose to spin

    monkeypatch.setattr(simulation, "ContentionGuard", Guard)
    before = numba.get_num_threads()
    out = tmp_path / "contended"
    run_case(Case.from_toml(settle_toml), out, threads=2, quiet=False)
    text = capsys.readouterr().out
    assert "1.00 threads waited for a CPU; now 1 thread(s)" in text
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["threads"] == 2  # the run's own count; when it ran on fewer: thread_changes
    assert [c["threads"] for c in info["thread_changes"]] == [1]  # and never back: 0 idle
    assert 0.0 < info["thread_changes"][0]["time"] <= 0.004 * (1 + 1e-9)
    assert info["threads_waiting_for_cpu"] == 1.0
    assert "1 thread change(s), in run.json" in text
    assert filecmp.cmp(out / "bodies.csv", reference / "bodies.csv", shallow=False)
    assert numba.get_num_threads() == 2
    numba.set_num_threads(before)


# ------------------------------------------------------------------ interruption and resume
def test_interrupted_and_resumed_run_is_byte_identical(reference, settle_toml, tmp_path):
    case = Case.from_toml(settle_toml)
    out = tmp_path / "b"
    with pytest.raises(Interrupted):
        run_case(case, out, threads=1, quiet=True, stop_after_steps=23)
    _, meta = load_checkpoint(out / "checkpoint.h5")
    assert meta["step"] == 23 and 0 < meta["t"] < 0.004

    def status():
        return json.loads((out / "run.json").read_text(encoding="utf-8"))["status"]

    assert status() == "interrupted"
    # interrupted twice: a resumed run can itself be interrupted and resumed
    with pytest.raises(Interrupted):
        resume_run(out, threads=1, quiet=True, stop_after_steps=19)
    assert load_checkpoint(out / "checkpoint.h5")[1]["step"] == 42
    assert status() == "interrupted"
    resume_run(out, threads=1, quiet=True)
    assert status() == "finished"
    _assert_same_outputs(reference, out)


def test_sigterm_checkpoints_like_ctrl_c(reference, settle_toml, tmp_path, monkeypatch):
    """SIGTERM (a batch scheduler's time limit) ends the run after the current step with a
    checkpoint and status "interrupted", as Ctrl-C does; the resumed run is the reference."""
    import os
    import signal

    out = tmp_path / "term"
    before = signal.getsignal(signal.SIGTERM)
    _inject_after_step(monkeypatch, 15, lambda system: os.kill(os.getpid(), signal.SIGTERM))
    with pytest.raises(Interrupted):
        run_case(Case.from_toml(settle_toml), out, threads=1, quiet=True)
    assert load_checkpoint(out / "checkpoint.h5")[1]["step"] == 15
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["status"] == "interrupted" and info["steps"] == 15
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is restored
    monkeypatch.undo()
    resume_run(out, threads=1, quiet=True)
    _assert_same_outputs(reference, out)


def test_resume_may_change_contact_only_where_it_acts_nowhere(reference, settle_toml, tmp_path):
    """The settling disk is 1 mm (4 dx) from the side walls: resuming with a contact range of
    0.9 mm changes nothing (byte-identical outputs, the change recorded in run.json); a range
    of 1.5 mm would act at the checkpoint and is refused with a message naming the keys."""
    out = tmp_path / "e"
    with pytest.raises(Interrupted):
        run_case(Case.from_toml(settle_toml), out, threads=1, quiet=True, stop_after_steps=23)
    with pytest.raises(CaseError, match=r"contact\.distance.: 0\.0015.*not zero at the checkpoint"):
        resume_run(out, threads=1, quiet=True, overrides={"contact.distance": 1.5e-3})
    resume_run(out, threads=1, quiet=True, overrides={"contact.distance": 9e-4})
    assert _same_file(reference / "bodies.csv", out / "bodies.csv")
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["case"]["contact"]["distance"] == 9e-4
    t23 = info["resumed_with"][0]["time"]
    assert info["resumed_with"] == [{"time": t23, "set": {"contact.distance": 9e-4}}]
    assert 0 < t23 < 0.004


def test_cli_interrupt_and_resume_is_byte_identical(
    reference, settle_toml, tmp_path, monkeypatch, capsys
):
    """The CLI run stops after 17 steps as after Ctrl-C (exit 130, a hint to resume);
    ``rigidsph resume`` then finishes it, byte-identical to the uninterrupted run."""
    out = tmp_path / "c"
    orig_run = Simulation.run

    def run_17(self, *args, **kwargs):  # run_case passes stop_after_steps=None
        kwargs["stop_after_steps"] = 17
        return orig_run(self, *args, **kwargs)

    with monkeypatch.context() as mp:
        mp.setattr(Simulation, "run", run_17)
        rc = cli.main(
            [
                "run",
                str(settle_toml),
                "--out",
                str(out),
                "--threads",
                "1",
                "--set",
                "output.plot=true",
            ]
        )
    cap = capsys.readouterr()
    assert rc == 130, cap.err
    assert f"rigidsph resume {out}" in cap.err
    assert "Traceback" not in cap.out + cap.err
    assert not (out / "plots").exists()  # plots only at the end of a run
    rc = cli.main(["resume", str(out), "--threads", "1", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    _assert_same_outputs(reference, out)
    for name in PLOTS:
        assert (out / "plots" / name).exists()


def test_thread_count_does_not_change_results(reference, settle_toml, tmp_path, capsys):
    """--threads 1 (the reference) and the default thread count give identical files."""
    default = int(numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(default)  # what a fresh process would use
    try:
        rc = cli.main(["run", str(settle_toml), "--out", str(tmp_path / "d"), "--quiet"])
        info = json.loads((tmp_path / "d" / "run.json").read_text(encoding="utf-8"))
    finally:
        numba.set_num_threads(1)
    assert rc == 0, capsys.readouterr().err
    assert info["threads"] == default
    _assert_same_outputs(reference, tmp_path / "d")


def test_resort_returns_the_permutation_it_applied_to_every_particle_array(settle_toml):
    """`ParticleSystem.resort` (parallel, through reused buffers) moves every particle array
    as ``a[perm]`` would, keeps fluid before solid, and returns that permutation."""
    from rigidsph.solver.system import PARTICLE_ARRAYS

    sim = Simulation(Case.from_toml(settle_toml).resolved, None)
    s = sim.system
    rng = np.random.default_rng(2)
    shuffle = np.concatenate([rng.permutation(s.nf), s.nf + rng.permutation(s.n - s.nf)])
    for k in PARTICLE_ARRAYS:  # a shuffled state, so that the re-sort has work to do
        a = getattr(s, k)
        a[...] = a[shuffle]
    for scratch in (None, sim.stepper.work.v0):  # its own buffer, then the one the stepper lends
        before = {k: getattr(s, k).copy() for k in PARTICLE_ARRAYS}
        perm = s.resort(scratch=scratch)
        assert np.array_equal(np.sort(perm[: s.nf]), np.arange(s.nf))
        assert np.array_equal(np.sort(perm[s.nf :]), np.arange(s.nf, s.n))
        assert not np.array_equal(perm, np.arange(s.n))
        for k in PARTICLE_ARRAYS:
            assert np.array_equal(getattr(s, k), before[k][perm]), k
        for k in PARTICLE_ARRAYS:  # shuffle again for the second round
            a = getattr(s, k)
            a[...] = a[shuffle]


def test_carrying_the_candidates_over_a_resort_changes_no_result(settle_toml, monkeypatch):
    """A re-sort renames the neighbour search's candidates (`NeighbourSearch.permute`)
    instead of forcing a cell search. Against the same run with the search forced at every
    re-sort (``permute`` a no-op), every particle and body value agrees bit for bit, with
    fewer cell searches."""
    case = Case.from_toml(settle_toml, overrides={"numerics.resort_interval": 3})

    def run(carry: bool):
        sim = Simulation(case.resolved, None)
        if not carry:
            monkeypatch.setattr(sim.stepper.search, "permute", lambda perm, version: None)
        sim.advance(1.0, max_steps=40)
        monkeypatch.undo()
        s = sim.system
        state = [s.x, s.v, s.rho, s.p, s.vol, s.solids.center, s.solids.velocity]
        return [a.copy() for a in state], sim.stepper.search

    carried, with_carry = run(True)
    searched, without = run(False)
    for a, b in zip(carried, searched, strict=True):
        assert np.array_equal(a, b)
    assert with_carry.carried == 13 and without.carried == 0  # re-sorts at steps 3, 6, …, 39
    assert with_carry.searches < without.searches


# -------------------------------------------------------------------- instability detection
def _blowup_case(tmp_path: Path) -> Case:
    toml = tiny_toml(end=0.006, checkpoint_interval=0.0005)
    p = tmp_path / "blowup.toml"
    p.write_text(toml, encoding="utf-8")
    return Case.from_toml(p)


def _too_large_dt(factor: float):
    orig = Simulation.dt

    def dt(self):
        return factor * orig(self)

    return dt


def test_real_blowup_is_diagnosed_and_last_checkpoint_is_good(tmp_path, monkeypatch):
    """Four times the stable time step (the case validation rejects such a fixed dt, so the
    solver's automatic dt is scaled): the run blows up within a few ms and stops with a
    SimulationError naming the time, the particle, its position; the last checkpoint holds a
    sane earlier state from which the run (with the proper dt) resumes to the end."""
    case = _blowup_case(tmp_path)
    out = tmp_path / "blow"
    monkeypatch.setattr(Simulation, "dt", _too_large_dt(4.0))
    sim = Simulation(case.resolved, out)
    with pytest.raises(SimulationError) as err:
        sim.run(quiet=True)
    msg = str(err.value)
    m = re.search(
        r"unstable at t = (\S+) s \(step (\d+)\): .* particle (\d+) at \((\S+), (\S+)\) m", msg
    )
    assert m, msg
    t_fail, step, i = float(m.group(1)), int(m.group(2)), int(m.group(3))
    assert t_fail == pytest.approx(sim.t, rel=1e-5) and step == sim.step_count
    assert i < sim.system.nf
    assert float(m.group(4)) == pytest.approx(sim.system.x[i, 0], rel=1e-5)
    assert float(m.group(5)) == pytest.approx(sim.system.x[i, 1], rel=1e-5)
    assert "latest checkpoint" in msg
    # the last good checkpoint
    arrays, meta = load_checkpoint(out / "checkpoint.h5")
    assert 0 < meta["t"] < t_fail and meta["step"] < step
    nf = int(np.count_nonzero(arrays["p_solid"] < 0))
    for k in ("p_x", "p_v", "p_rho", "p_p", "s_center", "s_velocity"):
        assert np.all(np.isfinite(arrays[k])), k
    assert np.abs(arrays["p_rho"][:nf] / 1000.0 - 1).max() <= DENSITY_BAND
    # bodies.csv ends at the last output before the failure; run.json exists
    h = read_bodies_csv(out / "bodies.csv")["disk"]
    assert h["time"][-1] <= t_fail
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["status"] == "failed" and info["error"] == f"SimulationError: {msg}"
    monkeypatch.undo()
    resume_run(out, threads=1, quiet=True)
    assert load_checkpoint(out / "checkpoint.h5")[1]["t"] == pytest.approx(0.006, rel=1e-12)


def test_cli_blowup_exit_code_1_without_traceback(tmp_path, monkeypatch, capsys):
    case = _blowup_case(tmp_path)
    out = tmp_path / "blow_cli"
    monkeypatch.setattr(Simulation, "dt", _too_large_dt(4.0))
    rc = cli.main(["run", str(case.source), "--out", str(out), "--threads", "1", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 1
    assert cap.err.startswith("error: unstable at t = ")
    assert "particle" in cap.err and "Traceback" not in cap.out + cap.err
    _, meta = load_checkpoint(out / "checkpoint.h5")
    assert meta["t"] > 0


def _inject_after_step(monkeypatch, at_step: int, action):
    orig = Stepper.step
    count = {"n": 0}

    def step(self, dt, t):
        orig(self, dt, t)
        count["n"] += 1
        if count["n"] == at_step:
            action(self.sys)

    monkeypatch.setattr(Stepper, "step", step)


def test_nan_velocity_names_particle_position_and_time(tmp_path, monkeypatch):
    case = _blowup_case(tmp_path)

    def poison(system):
        system.v[7, 1] = np.nan

    _inject_after_step(monkeypatch, 12, poison)
    sim = Simulation(case.resolved, tmp_path / "nan")
    with pytest.raises(SimulationError) as err:
        sim.run(quiet=True)
    msg = str(err.value)
    assert sim.step_count == 12
    x = sim.system.x[7]
    assert f"unstable at t = {sim.t:.6g} s (step 12): non-finite velocity or density" in msg
    assert f"particle 7 at ({x[0]:.6g}, {x[1]:.6g}) m" in msg
    assert "nan" in msg


def test_penetration_names_the_body(tmp_path, monkeypatch):
    case = _blowup_case(tmp_path)

    def push_inside(system):
        sol = system.solids
        k = sol.body_indices()[0]
        system.x[3] = sol.center[k] + [1e-4, 0.0]

    _inject_after_step(monkeypatch, 20, push_inside)  # the penetration check runs every 10
    sim = Simulation(case.resolved, tmp_path / "pen")
    with pytest.raises(SimulationError) as err:
        sim.run(quiet=True)
    msg = str(err.value)
    assert "inside body 'disk'" in msg and "particle 3 at" in msg
    assert f"(step {sim.step_count})" in msg and sim.step_count == 20


# ------------------------------------------------------------------------------ Python API
def test_python_api_run_returns_arrays_per_body(reference, settle_toml, tmp_path):
    case = rigidsph.Case.from_toml(settle_toml)
    hist = rigidsph.run(case, out=tmp_path / "api", threads=1)
    assert set(hist) == {"disk"}
    cols = [c for c in bodies_columns(2) if c != "body"]
    assert set(hist["disk"]) == set(cols)
    for c in cols:
        a = hist["disk"][c]
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
        assert len(a) == len(hist["disk"]["time"])
    ref = read_bodies_csv(reference / "bodies.csv")["disk"]
    for c in cols:
        assert np.array_equal(hist["disk"][c], ref[c]), c
    assert _same_file(reference / "bodies.csv", tmp_path / "api" / "bodies.csv")


# ------------------------------------------------------------------------------ rigidsph info
def test_cli_info_single_disk(capsys):
    rc = cli.main(["info", str(ROOT / "cases" / "single_disk.toml"), "--threads", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.strip()}
    # particles: fluid fills the 2 x 6 cm box minus the disk at dx = 2.5e-4
    m = re.search(r"fluid ~ ([\d,]+), boundary ~ ([\d,]+), total ~ ([\d,]+)", lines["particles"])
    assert m, out
    fluid, boundary, total = (int(g.replace(",", "")) for g in m.groups())
    expect_fluid = (0.02 * 0.06 - math.pi * 0.00125**2) / 2.5e-4**2
    assert abs(fluid - expect_fluid) <= 0.01 * expect_fluid
    # boundary: one layer on the box (perimeter 0.16 m) and the disk (2πR)
    expect_b = (0.16 + 2 * math.pi * 0.00125) / 2.5e-4
    assert abs(boundary - expect_b) <= 0.05 * expect_b
    assert total == fluid + boundary
    # time step: acoustic, cfl 0.25, U = settling estimate sqrt(2 g R (ρs/ρf − 1))
    u = math.sqrt(2 * 9.81 * 0.00125 * 0.25)
    dt = stable_dt(2.5e-4, 1.0, u, 1e-5, 0.25)
    assert dt == pytest.approx(0.25 * 2.5e-4 / (1.0 + u), rel=1e-12)
    assert re.search(
        rf"^time step\s+{dt:.4g} s \(automatic, cfl 0.25, acoustic limit\)$", out, re.M
    ), out
    steps = math.ceil(0.8 / dt - 1e-9)
    assert re.search(rf"^steps\s+{steps:,} to t = 0.8 s$", out, re.M), out
    mem = re.search(r"memory\s+~ ([\d.]+) MiB", out)
    assert mem and float(mem.group(1)) == pytest.approx(total * 2048 / 2**20, rel=2e-3)
    assert "wall time" in out and "on 1 thread(s)" in out


def test_simulation_module_exports():
    # the names this file relies on: the time loop, and the runs started from outside it
    from rigidsph.solver import runs

    for name in ("Simulation", "Interrupted", "CHECKPOINT", "DENSITY_BAND"):
        assert hasattr(simulation, name)
    for name in ("run_case", "resume_run", "Interrupted", "load_history"):
        assert hasattr(runs, name)
