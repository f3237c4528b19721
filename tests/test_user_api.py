"""The user layer for notebooks and batch jobs: figures without pyplot, units and legends,
case warnings through `warnings` and run.json, `rigidsph.run`'s folder, `rigidsph.load`,
progress lines for log files, docs/notebook.md executed, and `rigidsph info`'s rate table.

Runs are tiny (a 578-particle settling disk for a few steps, 96-particle Poiseuille flow for
four) on one Numba thread.
"""

from __future__ import annotations

import io
import json
import math
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import rigidsph
from rigidsph import cli
from rigidsph.io.case import Case
from rigidsph.io.errors import CaseWarning
from rigidsph.io.output import bodies_columns, read_bodies_csv, read_pvd, read_run_json
from rigidsph.solver import progress as pg
from tiny_cases import settle_toml

ROOT = Path(__file__).resolve().parents[1]
SETTLE_TOML = settle_toml(name="settle_api", end=0.001, snapshot_interval=0.0005)
# bundled Poiseuille flow made tiny (96 particles, 4 steps); output.interval > time.end warns
TINY_POISEUILLE = {
    "resolution.dx": 1e-4,
    "domain.upper": [8e-4, 1e-3],
    "time.end": 0.01,
    "output.interval": 0.02,
    "output.plot": False,
    "case.name": "tiny_pois",
}

pytestmark = pytest.mark.usefixtures("one_numba_thread")


def _run_folder(root: Path) -> Path:
    try:
        from test_output import make_run_folder
    except ImportError:  # tests collected as a package
        from tests.test_output import make_run_folder
    return make_run_folder(root)


@pytest.fixture(scope="module")
def settle_toml(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("case") / "settle_api.toml"
    p.write_text(SETTLE_TOML, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def settled(settle_toml, tmp_path_factory) -> Path:
    """A finished tiny run through the Python API (3 snapshots, 6 rows)."""
    out = tmp_path_factory.mktemp("settled") / "run"
    rigidsph.run(Case.from_toml(settle_toml), out=out)
    return out


# ------------------------------------------------------------------------------------ plots
def test_plotting_changes_no_backend_and_imports_no_pyplot(tmp_path):
    """In a fresh process whose backend is `pdf`: importing rigidsph and drawing and saving
    every plot of a run folder leave the backend as it was, and pyplot is never imported."""
    out = _run_folder(tmp_path)
    code = textwrap.dedent(
        f"""
        import sys
        import matplotlib
        matplotlib.use("pdf")
        import rigidsph
        from rigidsph.io.plots import plot_run
        figures = plot_run({str(out)!r})
        assert rigidsph.load({str(out)!r}).plot()
        print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules, len(figures))
        """
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["pdf", "False", "5"]
    assert len(list((out / "plots").glob("*.png"))) == 5


def _draw(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()


def test_figures_have_units_on_every_axis_and_legends_inside(tmp_path):
    from matplotlib.figure import Figure

    from rigidsph.io.plots import plot_run

    out = _run_folder(tmp_path)
    figures = plot_run(out, save=False)
    assert not (out / "plots").exists()  # save=False writes nothing
    assert sorted(figures) == [
        "forces.png",
        "pressure_last.png",
        "speed_last.png",
        "trajectories.png",
        "velocities.png",
    ]
    unit = re.compile(r"\[[^\]]+\]$")
    for name, fig in figures.items():
        assert isinstance(fig, Figure), name
        _draw(fig)
        xlabels = []
        for ax in fig.axes:
            assert unit.search(ax.get_ylabel()), (name, ax.get_ylabel())
            if ax.get_xlabel():
                assert unit.search(ax.get_xlabel()), (name, ax.get_xlabel())
                xlabels.append(ax.get_xlabel())
            leg = ax.get_legend()
            if leg is not None:
                box, frame = leg.get_window_extent(), ax.get_window_extent()
                assert box.x0 >= frame.x0 - 1 and box.x1 <= frame.x1 + 1, name
                assert box.y0 >= frame.y0 - 1 and box.y1 <= frame.y1 + 1, name
        assert xlabels, name


def test_reference_legend_names_the_publication_only(tmp_path):
    """The legend shows `reference.label`; `reference.source` — in runs made before
    docs/method.md replaced METHOD.md it named that file — is not drawn."""
    from rigidsph.io.plots import velocities_figure

    out = _run_folder(tmp_path)
    info = read_run_json(out / "run.json")
    info["case"]["reference"]["label"] = "Glowinski et al. (2001), FEM"
    info["case"]["reference"]["source"] = "METHOD.md §9 (read off the paper's figure)"
    (out / "run.json").write_text(json.dumps(info), encoding="utf-8")
    fig = rigidsph.load(out).plot()["velocities.png"]
    texts = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    assert "Glowinski et al. (2001), FEM, disk" in texts  # two moving bodies: which one
    assert not any("METHOD" in t or ".md" in t for t in texts), texts
    # the bundled case A: its label names the publications
    case = Case.from_toml("single_disk")
    fig = velocities_figure({"disk": read_bodies_csv(out / "bodies.csv")["disk"]}, case.resolved)
    texts = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    assert case.resolved["reference"]["label"] in texts
    assert "Hashemi" in case.resolved["reference"]["label"]


def test_plot_snapshot_returns_the_figure_and_saves_when_asked(tmp_path):
    from matplotlib.figure import Figure

    from rigidsph.io.plots import plot_snapshot

    out = _run_folder(tmp_path)
    vtu = out / "snapshots" / "particles_00000.vtu"
    fig = plot_snapshot(vtu, "speed")
    assert isinstance(fig, Figure) and not list(tmp_path.glob("*.png"))
    plot_snapshot(vtu, "pressure", tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_paper_case_plots_label_their_axes_with_units(tmp_path, monkeypatch):
    """validation/paper_cases.py: the case-B motion axes and the pressure maps' axes."""
    import matplotlib
    from matplotlib.figure import Figure

    from rigidsph.io.output import SnapshotWriter

    sys.path.insert(0, str(ROOT / "validation"))
    try:
        import paper_cases
    finally:
        sys.path.remove(str(ROOT / "validation"))
    assert all(re.search(r"\((m|m/s)\)$", v) for v in paper_cases.B_MOTION_LABELS.values())
    g = np.stack(np.meshgrid(np.linspace(0, 0.02, 20), np.linspace(0, 0.06, 60)), -1)
    x = g.reshape(-1, 2)
    solid = np.where(x[:, 0] == 0, 0.0, -1.0)
    SnapshotWriter(tmp_path, 2).write(0, 0.3, x, {"pressure": x[:, 1], "solid": solid})
    saved = []
    original = Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    backend = matplotlib.get_backend()
    monkeypatch.setattr(Figure, "savefig", savefig)
    try:
        assert paper_cases._pressure_plot(tmp_path, 0.3, tmp_path / "p.png", "t", 0.02 / 19)
    finally:
        matplotlib.use(backend)
    ax, cax = saved[0].axes
    assert (ax.get_xlabel(), ax.get_ylabel(), cax.get_ylabel()) == ("x (m)", "y (m)", "P (Pa)")


# --------------------------------------------------------------------------------- warnings
def test_case_warnings_are_python_warnings_recorded_in_run_json(tmp_path, monkeypatch):
    """`rigidsph.run` emits the case's warnings as CaseWarning (attributed to the caller),
    records them in run.json, and writes into runs/<case name> by default."""
    monkeypatch.chdir(tmp_path)
    case = Case.from_toml("poiseuille", overrides=TINY_POISEUILLE)
    assert any("output.interval" in w for w in case.warnings)
    with pytest.warns(CaseWarning, match=r"output\.interval = 0\.02 s is longer") as record:
        rigidsph.run(case)
    assert record[0].filename == __file__
    assert issubclass(rigidsph.CaseWarning, UserWarning)
    info = json.loads((tmp_path / "runs" / "tiny_pois" / "run.json").read_text("utf-8"))
    assert info["warnings"] == case.warnings and info["status"] == "finished"
    assert not (tmp_path / "runs" / "case").exists()


def test_cli_prints_a_case_warning_once(tmp_path, capsys):
    sets = [f"--set={k}={json.dumps(v).lower()}" for k, v in TINY_POISEUILLE.items()]
    sets = [s.replace('"tiny_pois"', "tiny_cli") for s in sets]
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        rc = cli.main(["run", "poiseuille", "--out", str(tmp_path / "r"), "--quiet", *sets])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert err.count("warning: output.interval = 0.02 s") == 1, err
    assert "CaseWarning" not in err
    assert not [w for w in record if issubclass(w.category, CaseWarning)]
    assert read_run_json(tmp_path / "r" / "run.json")["warnings"][0].startswith("output.interval")


def test_a_case_without_warnings_records_an_empty_list(settled):
    assert read_run_json(settled / "run.json")["warnings"] == []


# ----------------------------------------------------------------------------- rigidsph.load
def test_load_gives_case_history_and_lazy_snapshots(settled):
    pd = pytest.importorskip("pandas")
    run = rigidsph.load(settled)
    info = read_run_json(settled / "run.json")
    assert run.case == info["case"] and run.case["case"]["name"] == "settle_api"
    assert run.status == "finished" and run.name == "settle_api" and run.bodies == ["disk"]
    df = run.history
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == bodies_columns(2) and set(df["body"]) == {"disk"}
    ref = read_bodies_csv(settled / "bodies.csv")["disk"]
    assert len(df) == len(ref["time"]) == 6
    for col in ("time", "y", "vy", "fy_viscous"):
        assert np.array_equal(df[col].to_numpy(), ref[col]), col
    assert np.array_equal(run.body("disk")["vy"], ref["vy"])
    # snapshots: (time, snapshot) in time order, each read only when its arrays are used
    snaps = run.snapshots
    pvd = read_pvd(settled / "snapshots" / "particles.pvd")
    assert len(snaps) == len(pvd) == 3
    assert np.array_equal(snaps.times, [t for t, _ in pvd])
    t, snap = snaps[-1]
    assert snap._data is None  # not read yet
    assert t == pvd[-1][0] and snap.time == t
    n = info["particles"]
    assert snap.x.shape == (n, 2) and snap.x.dtype == np.float64
    assert snap["velocity"].shape == (n, 2) and snap["pressure"].shape == (n,)
    assert {"velocity", "pressure", "density", "solid", "speed"} <= set(snap.keys())
    assert int(snap.fluid.sum()) == info["fluid_particles"]
    t0, first = snaps[0]
    assert t0 == 0.0 and np.all(first["velocity"] == 0.0)
    assert snaps.at(0.0004)[0] == pytest.approx(0.0005, rel=0.2)
    assert [s.path.name for _, s in snaps[1:]] == [e[1] for e in pvd[1:]]
    with pytest.raises(KeyError, match="no field 'nope'"):
        snap["nope"]


def test_load_without_pandas_gives_the_arrays(settled, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    hist = rigidsph.load(settled).history
    ref = read_bodies_csv(settled / "bodies.csv")
    assert set(hist) == {"disk"} and all(
        np.array_equal(hist["disk"][c], ref["disk"][c]) for c in ref["disk"]
    )


def test_load_refuses_what_is_not_a_run_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such run folder"):
        rigidsph.load(tmp_path / "nothing")
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        rigidsph.load(tmp_path)


# ---------------------------------------------------------------------------------- progress
class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_progress_measures_from_the_end_of_the_first_step():
    """The first step (compilation) takes 10 s, the next two 1 s each: the rate and the ETA
    are those of the compiled steps; the lines say "compiling" before the first ends."""
    clock, out = Clock(), io.StringIO()
    p = pg.Progress(0.0, 1.0, 1000, every=0.5, mode="lines", stream=out, clock=clock)
    assert p.status() == "compiling"
    clock.now = 10.0
    p.step(0.1, 1, 1e-3)
    assert p.status() == "compiled, measuring"
    for k in (2, 3):
        clock.now += 1.0
        p.step(0.1 * k, k, 1e-3)
    assert p.rate() == pytest.approx(2000 / 2.0)  # 2 steps × 1000 particles in 2 s
    assert p.eta() == pytest.approx(0.7 * 2.0 / 0.2)  # 0.7 s left at 0.1 s per second
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "progress: t = 0 / 1 s (0.0 %), step 0, compiling"
    assert lines[1] == "progress: t = 0.1 / 1 s (10.0 %), step 1, compiled, measuring"
    assert lines[2] == (
        "progress: t = 0.2 / 1 s (20.0 %), step 2, 1e3 particle-steps/s, ETA 0:00:08"
    )
    assert lines[3].endswith("step 3, 1e3 particle-steps/s, ETA 0:00:07")
    assert lines[-1].endswith("step 3, 1e3 particle-steps/s, elapsed 0:00:12")


def test_progress_lines_come_every_n_seconds_only():
    clock, out = Clock(), io.StringIO()
    p = pg.Progress(0.0, 1.0, 10, every=30, mode="lines", stream=out, clock=clock)
    for k in range(1, 100):
        clock.now = k  # a step per second
        p.step(k / 100, k)
    assert len(out.getvalue().splitlines()) == 1 + 3  # the start, then at 30, 60 and 90 s


def test_progress_bar_says_compiling_first():
    out = io.StringIO()
    p = pg.Progress(0.0, 1.0, 10, mode="bar", stream=out)
    assert "compiling" in out.getvalue()
    p.close()


def test_progress_mode_and_period(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert pg.default_mode(io.StringIO()) == "lines" and pg.default_mode(Tty()) == "bar"
    monkeypatch.delenv(pg.ENV_EVERY, raising=False)
    assert pg.progress_every() == 30.0
    monkeypatch.setenv(pg.ENV_EVERY, "5")
    assert pg.progress_every() == 5.0 and pg.progress_every("2.5") == 2.5
    monkeypatch.setenv(pg.ENV_EVERY, "soon")
    with pytest.raises(ValueError, match="RIGIDSPH_PROGRESS_EVERY"):
        pg.progress_every()
    assert pg.hms(3725) == "1:02:05" and pg.hms(90000).startswith("1 days")


def test_cli_progress_lines_in_a_log(settle_toml, tmp_path, capsys):
    """stderr captured (not a terminal): plain progress lines with the throughput and the ETA,
    no carriage returns, no bar."""
    out = tmp_path / "log_run"
    args = ["run", str(settle_toml), "--out", str(out), "--progress-every", "1e-9"]
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "|" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("progress: ")]
    assert lines[0].endswith("step 0, compiling")
    pattern = re.compile(
        r"^progress: t = \S+ / 0\.001 s \(\d+\.\d %\), step \d+, "
        r"[\d.e]+ particle-steps/s, ETA \d+:\d\d:\d\d$"
    )
    assert sum(bool(pattern.match(ln)) for ln in lines) >= 3, err
    assert re.search(r"step \d+, [\d.e]+ particle-steps/s, elapsed \d+:\d\d:\d\d$", lines[-1])
    assert cli.main(["run", str(settle_toml), "--progress-every", "0"]) == 2
    assert "--progress-every" in capsys.readouterr().err


# ------------------------------------------------------------------------------- notebook page
def test_notebook_page_executes(tmp_path, monkeypatch):
    """docs/notebook.md's python blocks, in order, in an empty folder."""
    from matplotlib.figure import Figure

    text = (ROOT / "docs" / "notebook.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__notebook__"}
    for k, block in enumerate(blocks):
        exec(compile(block, f"docs/notebook.md, block {k + 1}", "exec"), ns)  # noqa: S102
    assert (tmp_path / "runs" / "single_disk" / "run.json").exists()
    assert isinstance(ns["run"], rigidsph.io.results.Run)
    assert isinstance(ns["fig"], Figure) and isinstance(ns["figures"]["velocities.png"], Figure)
    try:
        import pandas as pd
    except ImportError:
        return
    assert isinstance(ns["df"], pd.DataFrame) and len(ns["disk"]) >= 2


# -------------------------------------------------------------------------------- rigidsph info
def test_info_rate_table_is_the_one_of_performance_md():
    """cli.THROUGHPUT_BY_SIZE against docs/performance.md's "Throughput by size" table."""
    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    section = text.split("### Throughput by size", 1)[1].split("\n### ", 1)[0]
    date = cli.THROUGHPUT_SOURCE.rsplit(", ", 1)[1]
    assert cli.THROUGHPUT_SOURCE.startswith("docs/performance.md, ") and date in section
    rows = re.findall(r"^\| ([\d ]+) \| ([\d.e]+) \| ([\d.e]+) \| ([\d.]+)× \|", section, re.M)
    table = tuple((int(n.replace(" ", "")), float(r1), float(s)) for n, r1, _, s in rows)
    assert table == cli.THROUGHPUT_BY_SIZE


def test_assumed_throughput_interpolates_in_log_size():
    (n0, r0, s0), (n1, r1, s1), (n2, r2, s2) = cli.THROUGHPUT_BY_SIZE
    assert cli.assumed_throughput(n1, 1) == pytest.approx(r1)
    assert cli.assumed_throughput(n2, 1) == pytest.approx(r2)
    assert cli.assumed_throughput(math.sqrt(n0 * n1), 1) == pytest.approx((r0 + r1) / 2)
    assert cli.assumed_throughput(100, 1) == r0 and cli.assumed_throughput(1e8, 1) == r2
    assert cli.assumed_throughput(n1, 2) == pytest.approx(r1 * s1 / 2)
    assert cli.assumed_throughput(n1, 4) == cli.assumed_throughput(n1, 2)
    assert cli.assumed_throughput(n0, 2) == r0  # a measured 2.05× counts as 2×


def test_info_3d_rate_table_is_the_one_of_performance_md():
    """estimates.THROUGHPUT_BY_SIZE_3D, SPEEDUP_3D and BYTES_PER_PARTICLE_3D against
    docs/performance.md's "3-D throughput by size" table and its stated speed-up."""
    from rigidsph import estimates as es

    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    section = text.split("### 3-D throughput by size", 1)[1].split("\n### ", 1)[0]
    date = es.THROUGHPUT_SOURCE_3D.rsplit(", ", 1)[1]
    assert es.THROUGHPUT_SOURCE_3D.startswith("docs/performance.md, ") and date in section
    rows = re.findall(r"^\| ([\d ]+) \| ([\d.e]+) \|", section, re.M)
    table = tuple((int(n.replace(" ", "")), float(r1)) for n, r1 in rows)
    assert table == es.THROUGHPUT_BY_SIZE_3D
    assert f"`rigidsph info` assumes {es.SPEEDUP_3D}× on two threads" in section
    assert f"{es.BYTES_PER_PARTICLE_3D} bytes per particle" in section


def test_info_uses_the_3d_rate_for_a_3d_case():
    from rigidsph import estimates as es

    (n0, r0), *_, (n1, r1) = es.THROUGHPUT_BY_SIZE_3D
    assert cli.assumed_throughput(n0, 1, 3) == pytest.approx(r0)
    assert cli.assumed_throughput(1e9, 1, 3) == pytest.approx(r1)
    assert cli.assumed_throughput(n1, 2, 3) == pytest.approx(r1 * min(es.SPEEDUP_3D / 2, 1))
    info = cli.case_info(Case.from_toml("duct"), 1)
    n = info["particles"]["total"]
    assert info["rate_per_thread"] == cli.assumed_throughput(n, 1, 3)
    assert info["rate_source"] == es.THROUGHPUT_SOURCE_3D
    assert info["memory_bytes"] == n * es.BYTES_PER_PARTICLE_3D
    assert info["wall_time_s"] == pytest.approx(n * info["steps"] / info["rate_per_thread"])
    assert cli.case_info(Case.from_toml("single_disk"), 1)["rate_source"] == cli.THROUGHPUT_SOURCE


def test_info_prints_the_rate_it_assumes(capsys):
    assert cli.main(["info", "single_disk", "--threads", "2"]) == 0
    out = capsys.readouterr().out
    info = cli.case_info(Case.from_toml("single_disk"), 2)
    rate = cli.assumed_throughput(info["particles"]["total"], 2)
    m = re.search(
        r"^throughput\s+assumes (\S+) particle-steps/s per thread at this size "
        r"\(docs/performance\.md, (\d{4}-\d\d-\d\d)\)$",
        out,
        re.M,
    )
    assert m, out
    assert float(m.group(1)) == pytest.approx(rate, rel=5e-3)
    assert info["wall_time_s"] == pytest.approx(
        info["particles"]["total"] * info["steps"] / (2 * rate)
    )


def test_sweep_recipe_collects_the_runs(settled, tmp_path, monkeypatch):
    """docs/cases.md, "Parameter sweeps and batch jobs": its Python block on two task folders
    (copies of a tiny run) and a log file beside them."""
    import shutil

    pytest.importorskip("pandas")
    text = (ROOT / "docs" / "cases.md").read_text(encoding="utf-8")
    section = text.split("## Parameter sweeps and batch jobs", 1)[1]
    (block,) = re.findall(r"^```python\n(.*?)^```", section, re.S | re.M)
    for task in ("0", "1"):
        shutil.copytree(settled, tmp_path / "runs" / "sweep" / task)
    (tmp_path / "runs" / "sweep" / "0.log").write_text("progress: ...\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__sweep__"}
    exec(compile(block, "docs/cases.md, sweeps", "exec"), ns)  # noqa: S102
    table = ns["table"]
    assert list(table["task"]) == ["0", "1"] and set(table["status"]) == {"finished"}
    assert np.all(table["density"] == 1250.0) and np.all(table["warnings"] == 0)
