"""Command line: the bad-case corpus, run/resume plumbing, cases, info, plot."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest

from rigidsph import cli
from rigidsph.io.case import Case
from rigidsph.io.errors import SimulationError

HERE = Path(__file__).parent
GOOD = HERE / "good_case.toml"
BAD = sorted((HERE / "bad_cases").glob("*.toml"))


def _header(path: Path) -> tuple[str, str]:
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    assert lines[1].startswith("# key: "), f"{path.name}: second line must be '# key: ...'"
    return lines[0][len("# expect: ") :].strip(), lines[1][len("# key: ") :].strip()


def test_corpus_is_large_enough():
    assert len(BAD) >= 24


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_case_rejected(path, capsys, monkeypatch):
    # the solver must never be reached
    fake = types.ModuleType("rigidsph.solver.runs")

    def run_case(*a, **k):  # pragma: no cover - reaching it is the failure
        raise AssertionError("solver called for a bad case")

    fake.run_case = run_case
    monkeypatch.setitem(sys.modules, "rigidsph.solver.runs", fake)
    expect, key = _header(path)
    rc = cli.main(["run", str(path), "--out", "/nonexistent/never"])
    out, err = capsys.readouterr()
    assert rc == 2, err
    assert err.startswith("error: ")
    assert expect in err, err
    assert key in err, err
    assert "Traceback" not in out + err


# ------------------------------------------------------------------------------------- run
@pytest.fixture
def fake_solver(monkeypatch):
    calls: dict = {}
    mod = types.ModuleType("rigidsph.solver.runs")

    def run_case(case, out_dir, threads=None, quiet=False, **options):
        calls["run"] = (case, Path(out_dir), threads, quiet)
        calls["run_options"] = options
        if calls.get("raise"):
            raise calls["raise"]
        return {"steps": 10, "wall_time_s": 0.5, "arrays": [1, 2]}

    def resume_run(out_dir, threads=None, quiet=False, overrides=None, **options):
        calls["resume"] = (Path(out_dir), threads, quiet, overrides)
        if calls.get("raise"):
            raise calls["raise"]
        return {"steps": 20}

    class Interrupted(Exception):
        pass

    mod.run_case = run_case
    mod.resume_run = resume_run
    mod.Interrupted = Interrupted
    calls["Interrupted"] = Interrupted
    monkeypatch.setitem(sys.modules, "rigidsph.solver.runs", mod)
    return calls


def test_run_default_out_and_overrides(fake_solver, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["run", str(GOOD), "--set", "resolution.dx=2e-4", "--set", "time.end=0.02"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    case, out_dir, threads, quiet = fake_solver["run"]
    assert out_dir == Path("runs") / "good"
    assert case.resolved["resolution"]["dx"] == 2e-4 and case.resolved["time"]["end"] == 0.02
    assert threads is None and quiet is False
    assert "results in runs/good" in out


def test_run_threads_quiet_out(fake_solver, tmp_path, capsys):
    rc = cli.main(["run", str(GOOD), "--out", str(tmp_path / "o"), "--threads", "1", "--quiet"])
    out, _ = capsys.readouterr()
    assert rc == 0 and out == ""
    assert fake_solver["run"][1:] == (tmp_path / "o", 1, True)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", str(GOOD), "--threads", "0"], "--threads must be between 1 and"),
        (["run", str(GOOD), "--threads", "100000"], "--threads must be between 1 and"),
        (["run", str(GOOD), "--set", "resolution.dx"], "--set expects KEY=VALUE"),
        (["run", str(GOOD), "--set", "resolution.dxx=1e-4"], "did you mean resolution.dx"),
        (["run", str(GOOD), "--set", "bodies.disc.density=1"], "did you mean 'disk'"),
        (["run", "no_such_case"], "no such case file or bundled case"),
        (["run", str(HERE)], "is a folder"),
        (["run"], "required: CASE"),
        (["frobnicate"], "invalid choice"),
        ([], "required"),
        (["run", str(GOOD), "--threads", "two"], "invalid int value"),
    ],
)
def test_usage_errors_exit_2(fake_solver, argv, message, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    assert rc == 2
    assert message in err, err
    assert "Traceback" not in err
    assert "run" not in fake_solver


def test_run_failure_exit_1(fake_solver, capsys, tmp_path):
    fake_solver["raise"] = SimulationError("particles left the domain at t = 0.1 s: reduce dt")
    rc = cli.main(["run", str(GOOD), "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 1 and "error: particles left the domain" in err and "Traceback" not in err


def test_run_interrupted_exit_130(fake_solver, capsys, tmp_path):
    fake_solver["raise"] = KeyboardInterrupt()
    rc = cli.main(["run", str(GOOD), "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 130 and "interrupted" in err and "resume" not in err  # no checkpoint yet
    (tmp_path / "checkpoint.h5").write_bytes(b"")
    fake_solver["raise"] = fake_solver["Interrupted"]()  # the solver's own, after checkpointing
    rc = cli.main(["run", str(GOOD), "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 130 and f"rigidsph resume {tmp_path}" in err and "Traceback" not in err
    rc = cli.main(["resume", str(tmp_path), "--quiet"])
    assert rc == 130


def test_resume(fake_solver, tmp_path, capsys):
    rc = cli.main(["resume", str(tmp_path), "--set", "time.end=1.5", "--quiet"])
    assert rc == 0
    assert fake_solver["resume"] == (tmp_path, None, True, {"time.end": "1.5"})
    assert cli.main(["resume", str(tmp_path / "missing")]) == 2
    assert "no such run folder" in capsys.readouterr().err


def test_help_and_version(capsys):
    assert cli.main(["--help"]) == 0
    assert "run" in capsys.readouterr().out
    assert cli.main(["run", "--help"]) == 0
    assert "--set" in capsys.readouterr().out
    assert cli.main(["--version"]) == 0


# ------------------------------------------------------------------------------------- cases/info
def test_cases_lists_bundled(monkeypatch, tmp_path, capsys, fake_solver):
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "alpha.toml").write_text(GOOD.read_text())
    (tmp_path / "cases" / "beta.toml").write_text('[case]\ndescription = "second  case"\n')
    (tmp_path / "cases" / "broken.toml").write_text("[case\n")
    monkeypatch.setattr(cli, "_cases_dir", lambda: tmp_path / "cases")
    assert cli.main(["cases"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("alpha ") and "half-disk obstacle" in lines[0]
    assert lines[1].split() == ["beta", "second", "case"]
    assert lines[2].startswith("broken") and "unreadable" in lines[2]
    # a bundled case is found by name
    assert cli.main(["run", "alpha", "--quiet", "--out", str(tmp_path / "o")]) == 0
    assert fake_solver["run"][0].name == "good"
    assert cli.main(["run", "alpah"]) == 2
    assert "did you mean 'alpha'" in capsys.readouterr().err


def test_cases_real_package(capsys):
    assert cli.main(["cases"]) == 0
    names = cli.bundled_cases()
    out = capsys.readouterr().out
    for n in names:
        assert n in out


def test_info(capsys):
    rc = cli.main(["info", str(GOOD), "--threads", "2"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    for word in ("particles", "fluid ~", "boundary ~", "0.00065 m", "time step", "steps", "memory"):
        assert word in out, word
    assert "wall time" in out and "2 thread(s)" in out
    info = cli.case_info(Case.from_toml(GOOD), 1)
    assert info["h"] == pytest.approx(2.6 * 2.5e-4)
    assert info["steps"] == pytest.approx(0.05 / info["dt"], abs=1)
    assert info["memory_bytes"] == info["particles"]["total"] * 2048
    rate = cli.assumed_throughput(info["particles"]["total"], 1)
    assert info["rate_per_thread"] == rate
    assert info["wall_time_s"] == pytest.approx(info["particles"]["total"] * info["steps"] / rate)
    assert "assumes " in out and "particle-steps/s per thread at this size" in out


def test_info_of_a_3d_case_lists_its_surfaces(capsys):
    # the bundled pipe: a 1 mm cylinder along x, dx = 5e-5 m (10 dx radius), box 0.4 x 1 x 1 mm
    rc = cli.main(["info", "pipe"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "0.0004 x 0.001 x 0.001 m; walls: none; periodic: x" in out
    assert "surface 0   cylinder along x, fluid inside, radius 0.0005 m = 10 dx" in out
    # the estimate of the boundary particles is the area over dx^2: 2 pi R L / dx^2 = 502.7
    # (the layout has 8 rings of round(2 pi R / dx) = 63)
    assert "boundary ~ 503," in out


def test_info_with_override_and_bad_case(capsys):
    assert cli.main(["info", str(GOOD), "--set", "time.dt=1e-5"]) == 0
    assert "(fixed)" in capsys.readouterr().out
    assert cli.main(["info", str(BAD[0])]) == 2


# ------------------------------------------------------------------------------------- plot
def test_plot_command(tmp_path, capsys):
    try:
        from test_output import make_run_folder
    except ImportError:  # tests collected as a package
        from tests.test_output import make_run_folder

    out = make_run_folder(tmp_path, with_snapshot=False)
    assert cli.main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert any(p.endswith("velocities.png") for p in printed)
    assert cli.main(["plot", str(tmp_path / "none")]) == 2
    (tmp_path / "empty").mkdir()
    assert cli.main(["plot", str(tmp_path / "empty")]) == 2
    assert "bodies.csv" in capsys.readouterr().err
