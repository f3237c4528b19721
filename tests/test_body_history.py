"""The compact body history ``bodies.h5`` (``output.body_history``): the values of bodies.csv
exactly, read back as the same pandas DataFrame, continued after an interruption to the same
content as an uninterrupted run, and smaller than bodies.csv per row.

The runs are the tiny settling disk of tests/test_run_folders.py (one Numba thread)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

import rigidsph
from rigidsph.io.case import Case
from rigidsph.io.errors import CaseError, SimulationError
from rigidsph.io.output import (
    BodiesCSV,
    BodiesHDF5,
    bodies_columns,
    read_bodies_csv,
    read_bodies_h5,
)
from rigidsph.io.results import _history_frame, load_body_history
from rigidsph.solver.runs import resume_run, run_case
from rigidsph.solver.simulation import Interrupted
from tiny_cases import settle_toml

pytestmark = pytest.mark.usefixtures("one_numba_thread")


def _case_file(root: Path, mode: str) -> Path:
    p = root / f"settle_{mode}.toml"
    text = settle_toml(end=0.002, checkpoint_interval=0.0005, extra=f'body_history = "{mode}"\n')
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def both_run(tmp_path_factory) -> Path:
    """An uninterrupted run writing bodies.csv and bodies.h5."""
    root = tmp_path_factory.mktemp("history")
    out = root / "run"
    run_case(Case.from_toml(_case_file(root, "both")), out, threads=1, quiet=True)
    return out


def _h5_content(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return {name: f[name][...] for name in f} | {"columns": list(f.attrs["columns"])}


def test_bodies_h5_holds_the_values_of_bodies_csv(both_run):
    csv = _history_frame(both_run / "bodies.csv")
    frame = load_body_history(both_run)  # read from bodies.h5
    assert list(frame.columns) == bodies_columns(2)
    assert len(frame) == len(csv) > 10
    # bodies.csv has 17 significant digits, which round-trip float64: equal, not close
    pd.testing.assert_frame_equal(frame, csv, check_exact=True)
    run = rigidsph.load(both_run)
    pd.testing.assert_frame_equal(run.history, csv, check_exact=True)
    with h5py.File(both_run / "bodies.h5", "r") as f:
        ds = f["vy"]
        assert ds.shape == (len(csv), 1) and ds.compression == "gzip" and ds.chunks is not None


def test_hdf5_only_run_reads_back_and_plots_without_csv(tmp_path, both_run):
    out = tmp_path / "run"
    run_case(Case.from_toml(_case_file(tmp_path, "hdf5")), out, threads=1, quiet=True)
    assert not (out / "bodies.csv").exists()
    pd.testing.assert_frame_equal(
        load_body_history(out), _history_frame(both_run / "bodies.csv"), check_exact=True
    )
    hist = rigidsph.load(out).arrays()
    assert np.array_equal(
        hist["disk"]["vy"], read_bodies_csv(both_run / "bodies.csv")["disk"]["vy"]
    )
    from rigidsph.io.plots import plot_run

    assert "velocities.png" in plot_run(out, save=False)


def test_resume_after_interruption_gives_the_uninterrupted_history(tmp_path, both_run):
    out = tmp_path / "run"
    case_file = _case_file(tmp_path, "both")
    with pytest.raises(Interrupted):
        run_case(Case.from_toml(case_file), out, threads=1, quiet=True, stop_after_steps=23)
    # the interrupted run went on past its checkpoint before it was killed: rows that the
    # resumed run must drop from both files
    extra = np.full((1, len(bodies_columns(2)) - 2), 7.0)
    with BodiesHDF5(out / "bodies.h5", 2, ["disk"], resume=True) as w:
        kept = w.times_written
        for k in range(3):
            w.append(1.0 + k, extra)
    with BodiesCSV(out / "bodies.csv", 2, ["disk"], resume=True) as w:
        w.append(1.0, extra)
    with h5py.File(out / "bodies.h5", "r") as f:
        assert f["time"].shape == (kept + 3,)
    resume_run(out, threads=1, quiet=True)
    ref, got = _h5_content(both_run / "bodies.h5"), _h5_content(out / "bodies.h5")
    assert sorted(got) == sorted(ref)
    for name in ref:
        assert np.array_equal(got[name], ref[name]), name
    assert (out / "bodies.csv").read_bytes() == (both_run / "bodies.csv").read_bytes()


def test_bodies_h5_is_smaller_per_row_than_csv_for_100_bodies(tmp_path):
    """100 bodies, 200 output times of smooth histories (positions drifting, forces
    fluctuating: every value with a full mantissa, as a run's are)."""
    rng = np.random.default_rng(5)
    names = [f"cloud_{i}" for i in range(100)]
    ncols = len(bodies_columns(2)) - 2
    base = rng.uniform(0.0, 0.04, (100, ncols))
    drift = rng.normal(0.0, 1e-4, (100, ncols))
    with (
        BodiesCSV(tmp_path / "bodies.csv", 2, names) as wc,
        BodiesHDF5(tmp_path / "bodies.h5", 2, names) as wh,
    ):
        for k in range(200):
            rows = base + k * drift + rng.normal(0.0, 1e-6, (100, ncols))
            wc.append(k * 0.005, rows)
            wh.append(k * 0.005, rows)
    csv_size = (tmp_path / "bodies.csv").stat().st_size
    h5_size = (tmp_path / "bodies.h5").stat().st_size
    # raw float64 is 8 bytes a value against ≈ 23 in the text: at least twice smaller
    assert h5_size < 0.5 * csv_size, (h5_size, csv_size)
    from_csv = pd.DataFrame(read_bodies_csv(tmp_path / "bodies.csv")["cloud_7"])
    from_h5 = pd.DataFrame(read_bodies_h5(tmp_path / "bodies.h5")["cloud_7"])
    assert len(from_h5) == 200
    pd.testing.assert_frame_equal(from_h5, from_csv, check_exact=True)


def test_bad_body_history_is_refused_before_the_run(tmp_path):
    text = settle_toml(extra='body_history = "parquet"\n')
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(CaseError) as err:
        Case.from_toml(p)
    msg = str(err.value)
    assert "body_history" in msg and "parquet" in msg and "hdf5" in msg


def test_damaged_bodies_h5_names_the_file(tmp_path):
    p = tmp_path / "bodies.h5"
    p.write_bytes(b"not an HDF5 file")
    with pytest.raises(SimulationError, match="bodies.h5"):
        BodiesHDF5(p, 2, ["disk"], resume=True)
