"""Outputs of 3-D runs: VTU snapshots and their collection, the VTKHDF series
(``output.format = "vtkhdf"``), ``rigidsph.load`` of either, the plots (plane sections; no
body plots without bodies), and checkpoint and resume byte for byte in 3-D."""

from __future__ import annotations

import filecmp
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest

import rigidsph
from rigidsph import cli
from rigidsph.io.case import Case
from rigidsph.io.checkpoint import load_checkpoint
from rigidsph.io.output import (
    VTKHDFSeries,
    read_pvd,
    read_snapshot,
    snapshot_entries,
    snapshot_writer,
    write_run_json,
)
from rigidsph.io.plots import flow_axis, plot_run, section_mask, section_planes
from rigidsph.solver.runs import resume_run, run_case
from rigidsph.solver.simulation import Interrupted

pytestmark = pytest.mark.usefixtures("one_numba_thread")

# a square duct along x (walls on its four long sides, periodic in x), 8 spacings each way:
# 512 fluid particles, 10 steps of 2.5 ms, a snapshot every 2 steps, a checkpoint every 4
DUCT = """\
[case]
name = "duct3"
dimension = 3

[domain]
lower = [0.0, 0.0, 0.0]
upper = [8.0e-4, 8.0e-4, 8.0e-4]
periodic = [true, false, false]
walls = ["bottom", "top", "back", "front"]

[fluid]
viscosity = 1.0e-3
sound_speed = 5.0e-3
body_force = [2.0e-4, 0.0, 0.0]

[gravity]
acceleration = [0.0, 0.0, 0.0]

[resolution]
dx = 1.0e-4

[time]
end = 0.025

[numerics]
jitter = 0.0

[output]
interval = 0.005
snapshot_interval = 0.005
checkpoint_interval = 0.01
plot = false
"""


def _case(tmp_path_factory, fmt: str = "vtu") -> Case:
    p = tmp_path_factory.mktemp("case") / "duct3.toml"
    p.write_text(DUCT, encoding="utf-8")
    return Case.from_toml(p, overrides={"output.format": fmt})


@pytest.fixture(scope="module")
def vtu_run(tmp_path_factory) -> Path:
    """An uninterrupted 3-D run with VTU snapshots."""
    out = tmp_path_factory.mktemp("vtu") / "run"
    run_case(_case(tmp_path_factory), out, threads=1, quiet=True)
    return out


@pytest.fixture(scope="module")
def vtkhdf_run(tmp_path_factory) -> Path:
    """The same run with its snapshots in one VTKHDF file."""
    out = tmp_path_factory.mktemp("vtkhdf") / "run"
    run_case(_case(tmp_path_factory, "vtkhdf"), out, threads=1, quiet=True)
    return out


def _same(a: Path, b: Path) -> bool:
    return filecmp.cmp(a, b, shallow=False)


def _h5_contents(path: Path) -> dict:
    """Every dataset (as an array) and attribute of an HDF5 file, by name."""
    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            for k, v in obj.attrs.items():
                out[f"{name}@{k}"] = np.asarray(v)
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj.dtype, obj[()])

        f.visititems(visit)
    return out


# ------------------------------------------------------------------------- VTU snapshots
def test_vtu_snapshots_in_3d(vtu_run):
    """Points with three coordinates, 3-component velocity and normals, the particle kinds,
    the times in the files and in the .pvd collection."""
    pvd = vtu_run / "snapshots" / "particles.pvd"
    entries = read_pvd(pvd)
    assert [name for _, name in entries] == [f"particles_{k:05d}.vtu" for k in range(6)]
    np.testing.assert_allclose([t for t, _ in entries], np.arange(6) * 0.005, atol=1e-12)
    assert ET.parse(pvd).getroot().get("type") == "Collection"
    for t, name in entries:
        m = meshio.read(vtu_run / "snapshots" / name)
        n = len(m.points)
        assert m.points.shape == (n, 3) and np.ptp(m.points[:, 2]) > 5e-4
        assert [c.type for c in m.cells] == ["vertex"] and len(m.cells[0].data) == n
        assert float(m.field_data["TimeValue"][0]) == t
        pd = m.point_data
        assert {"velocity", "pressure", "density", "speed", "solid", "kind", "normal"} <= set(pd)
        assert pd["velocity"].shape == (n, 3) and pd["normal"].shape == (n, 3)
        fluid = pd["solid"] < 0
        assert fluid.sum() == 512
        assert set(np.unique(pd["kind"][fluid])) == {0}
        assert set(np.unique(pd["kind"][~fluid])) == {1}  # walls only
        np.testing.assert_allclose(np.linalg.norm(pd["normal"][~fluid], axis=1), 1.0)
        assert not pd["normal"][fluid].any()
        # the normals point into the fluid: +y on the bottom wall (diagonal on its edges)
        on_bottom = ~fluid & (m.points[:, 1] < 1e-12)
        assert on_bottom.any() and np.all(pd["normal"][on_bottom][:, 1] > 0.7)
        np.testing.assert_allclose(pd["speed"], np.linalg.norm(pd["velocity"], axis=1))


def test_load_reads_3d_vtu_snapshots(vtu_run):
    run = rigidsph.load(vtu_run)
    assert run.dim == 3 and len(run.snapshots) == 6 and run.bodies == []
    t, snap = run.snapshots[-1]
    assert t == pytest.approx(0.025) and snap.time == t
    assert snap.x.shape[1] == 3 and snap["velocity"].shape == (len(snap.x), 3)
    assert snap["normal"].shape == (len(snap.x), 3) and snap.fluid.sum() == 512
    assert snap["velocity"][snap.fluid, 0].mean() > 0  # the flow along the duct


# ------------------------------------------------------------------------ VTKHDF series
def test_vtkhdf_series_holds_what_the_vtu_files_hold(vtu_run, vtkhdf_run):
    """The series has one step per VTU snapshot with the same points, fields and times, and
    the layout of a temporal VTKHDF unstructured grid."""
    snaps = vtkhdf_run / "snapshots"
    assert sorted(p.name for p in snaps.iterdir()) == ["particles.vtkhdf"]
    series = snaps / "particles.vtkhdf"
    entries = read_pvd(vtu_run / "snapshots" / "particles.pvd")
    for k, (t, name) in enumerate(entries):
        m = meshio.read(vtu_run / "snapshots" / name)
        s = read_snapshot(series, k)
        assert s.time == t
        np.testing.assert_array_equal(s.points, m.points)
        assert set(s.point_data) == set(m.point_data)
        for field, a in m.point_data.items():
            np.testing.assert_array_equal(s.point_data[field], a, err_msg=field)
    with h5py.File(series, "r") as f:
        root = f["VTKHDF"]
        assert root.attrs["Type"] == b"UnstructuredGrid" and list(root.attrs["Version"]) == [2, 0]
        steps = root["Steps"]
        assert int(steps.attrs["NSteps"]) == 6 and steps["Values"].dtype == np.float64
        n = int(root["NumberOfPoints"][0])
        assert list(root["NumberOfPoints"]) == [n] * 6 == list(root["NumberOfCells"])
        assert list(steps["PointOffsets"]) == [k * n for k in range(6)]
        assert list(steps["PartOffsets"]) == list(range(6))
        assert root["Points"].shape == (6 * n, 3) and root["Offsets"].shape == (6 * (n + 1),)
        assert set(root["Types"][()]) == {1}  # VTK_VERTEX
        assert root["PointData/velocity"].shape == (6 * n, 3)
        assert list(steps["PointDataOffsets/pressure"]) == list(steps["PointOffsets"])
    run = rigidsph.load(vtkhdf_run)
    assert len(run.snapshots) == 6
    t, snap = run.snapshots[-1]
    assert snap.step == 5 and snap.x.shape[1] == 3 and snap.time == t
    assert snap["normal"].shape[1] == 3


@pytest.mark.parametrize("dim", [2, 3])
def test_vtkhdf_series_truncates_and_continues(tmp_path, dim):
    """Steps after a checkpoint are dropped and the series continues from there; steps may
    differ in particle count; 2-D points and vectors are padded to 3 components."""
    rng = np.random.default_rng(dim)
    w = snapshot_writer(tmp_path, dim, "vtkhdf")
    assert isinstance(w, VTKHDFSeries) and w.steps == 0
    w.truncate(0)  # nothing written yet: nothing to do
    xs = []
    for k, n in enumerate((4, 4, 6)):
        x = rng.random((n, dim))
        xs.append(x)
        w.write(k, 0.1 * k, x, {"velocity": -x, "pressure": x[:, 0], "solid": np.zeros(n)})
    with pytest.raises(ValueError, match="snapshot 5 cannot follow"):
        w.write(5, 0.5, xs[0], {"velocity": -xs[0], "pressure": xs[0][:, 0], "solid": np.zeros(4)})
    with pytest.raises(ValueError, match="fields"):
        w.write(3, 0.3, xs[0], {"velocity": -xs[0]})
    w.truncate(1)
    assert VTKHDFSeries(tmp_path, dim).steps == 1
    x = rng.random((5, dim))
    w.write(1, 0.25, x, {"velocity": -x, "pressure": x[:, 0], "solid": np.ones(5)})
    s0, s1 = read_snapshot(w.path, 0), read_snapshot(w.path)
    assert (s0.time, s1.time) == (0.0, 0.25)
    np.testing.assert_array_equal(s0.points[:, :dim], xs[0])
    np.testing.assert_array_equal(s1.points[:, :dim], x)
    assert s1.points.shape == (5, 3) and s1.point_data["velocity"].shape == (5, 3)
    if dim == 2:
        assert not s1.points[:, 2].any() and not s1.point_data["velocity"][:, 2].any()
    np.testing.assert_array_equal(s1.point_data["solid"], np.ones(5))
    assert [(t, p.name, k) for t, p, k in snapshot_entries(tmp_path)] == [
        (0.0, "particles.vtkhdf", 0),
        (0.25, "particles.vtkhdf", 1),
    ]
    with h5py.File(w.path, "r") as f:
        assert f["VTKHDF/Points"].shape == (9, 3) and f["VTKHDF/Offsets"].shape == (11,)
        assert list(f["VTKHDF/Steps/PointOffsets"]) == [0, 4]


def test_damaged_series_is_named_and_can_be_moved_away(tmp_path):
    """A series cut short (a run killed while writing it) stops a resume with a message naming
    it; moved away, the resumed run starts a new file at the snapshot it continues from."""
    from rigidsph.io.errors import SimulationError

    w = VTKHDFSeries(tmp_path, 3)
    x = np.arange(12.0).reshape(4, 3)
    for k in range(3):
        w.write(k, 0.1 * k, x, {"pressure": x[:, 0]})
    data = w.path.read_bytes()
    w.path.write_bytes(data[: len(data) // 2])
    with pytest.raises(SimulationError, match="particles.vtkhdf cannot be read.*move it away"):
        w.truncate(2)
    with pytest.raises(SimulationError, match="cannot be read"):
        snapshot_entries(tmp_path)
    w.path.rename(tmp_path / "old.vtkhdf")
    w.truncate(2)  # no file: nothing to drop
    w.write(2, 0.2, x, {"pressure": x[:, 0]})
    w.write(3, 0.3, x + 1, {"pressure": x[:, 0]})
    with h5py.File(w.path, "r") as f:
        assert int(f.attrs["first_snapshot"]) == 2
    assert [(t, k) for t, _, k in snapshot_entries(tmp_path)] == [(0.2, 0), (0.3, 1)]
    w.truncate(3)  # snapshots 0-2 kept: the file's first step
    assert w.steps == 1
    w.truncate(1)  # before the file's first snapshot: empty, starting afresh at snapshot 1
    assert w.steps == 0
    w.write(1, 0.1, x, {"pressure": x[:, 0]})
    assert read_snapshot(w.path).time == 0.1


def test_snapshots_read_by_vtk(tmp_path, vtu_run):
    """VTK's own readers (those ParaView uses; VTK is optional here) read a 3-D VTU snapshot
    with its vectors and time, and find the steps, times, points and fields of a series."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    xml = vtk.vtkXMLUnstructuredGridReader()
    xml.SetFileName(str(vtu_run / "snapshots" / "particles_00005.vtu"))
    xml.Update()
    grid = xml.GetOutput()
    assert grid.GetNumberOfCells() == grid.GetNumberOfPoints() > 512
    assert grid.GetCellType(0) == vtk.VTK_VERTEX and grid.GetBounds()[5] == pytest.approx(8e-4)
    pd = grid.GetPointData()
    assert pd.GetArray("normal").GetNumberOfComponents() == 3
    assert pd.GetArray("velocity").GetNumberOfComponents() == 3
    assert vtk_to_numpy(grid.GetFieldData().GetArray("TimeValue"))[0] == pytest.approx(0.025)

    w = VTKHDFSeries(tmp_path, 3)
    x = np.arange(12.0).reshape(4, 3)
    for k in range(3):
        w.write(k, 0.5 * k, x + k, {"velocity": x * k, "pressure": x[:, 0] + k})
    r = vtk.vtkHDFReader()
    r.SetFileName(str(w.path))
    r.UpdateInformation()
    assert r.GetNumberOfSteps() == 3
    r.SetStep(2)
    r.Update()
    grid = r.GetOutput()
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), x + 2)
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPointData().GetArray("velocity")), 2 * x)


# ---------------------------------------------------------------- checkpoint and resume
@pytest.mark.parametrize("fmt", ["vtu", "vtkhdf"])
def test_interrupted_3d_run_resumes_bit_for_bit(fmt, vtu_run, vtkhdf_run, tmp_path_factory):
    """Interrupted after 5 steps (its checkpoint at step 4 was overtaken by the one the
    interruption writes) and resumed: bodies.csv and the VTU snapshots byte-identical, the
    VTKHDF series identical in every dataset, to the uninterrupted run."""
    reference = vtu_run if fmt == "vtu" else vtkhdf_run
    out = tmp_path_factory.mktemp(f"resume_{fmt}") / "run"
    case = _case(tmp_path_factory, fmt)
    with pytest.raises(Interrupted):
        run_case(case, out, threads=1, quiet=True, stop_after_steps=5)
    _, meta = load_checkpoint(out / "checkpoint.h5")
    assert meta["step"] == 5 and meta["case"]["case"]["dimension"] == 3
    resume_run(out, threads=1, quiet=True)
    assert _same(out / "bodies.csv", reference / "bodies.csv")
    names = sorted(p.name for p in (reference / "snapshots").iterdir())
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == names
    if fmt == "vtu":
        for name in names:
            assert _same(out / "snapshots" / name, reference / "snapshots" / name), name
    else:
        a = _h5_contents(out / "snapshots" / "particles.vtkhdf")
        b = _h5_contents(reference / "snapshots" / "particles.vtkhdf")
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], tuple):
                assert a[key][0] == b[key][0], key
                np.testing.assert_array_equal(a[key][1], b[key][1], err_msg=key)
            else:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_resume_after_the_series_went_past_the_checkpoint(vtkhdf_run, tmp_path_factory):
    """A run killed after snapshots it had not checkpointed: resume drops those steps."""
    out = tmp_path_factory.mktemp("killed") / "run"
    with pytest.raises(Interrupted):
        run_case(_case(tmp_path_factory, "vtkhdf"), out, threads=1, quiet=True, stop_after_steps=5)
    # as if killed later: the series holds steps the checkpoint (step 5) does not know of
    ref = read_snapshot(vtkhdf_run / "snapshots" / "particles.vtkhdf", 4)
    w = VTKHDFSeries(out, 3)
    assert w.steps == 3
    w.write(3, 0.015, ref.points, {k: v for k, v in ref.point_data.items()})
    resume_run(out, threads=1, quiet=True)
    assert VTKHDFSeries(out, 3).steps == 6
    last = read_snapshot(out / "snapshots" / "particles.vtkhdf")
    np.testing.assert_array_equal(
        last.points, read_snapshot(vtkhdf_run / "snapshots" / "particles.vtkhdf").points
    )


# -------------------------------------------------------------------------------- plots
def test_plots_of_a_3d_run(vtkhdf_run, capsys):
    """`rigidsph plot` on a 3-D run without bodies: no body plots; pressure and speed as two
    plane sections (the duct's cross-section y–z, then x–y) with units and a colour bar, the
    markers a spacing wide."""
    assert cli.main(["plot", str(vtkhdf_run)]) == 0
    assert sorted(p.name for p in (vtkhdf_run / "plots").iterdir()) == [
        "pressure_last.png",
        "speed_last.png",
    ]
    figures = plot_run(vtkhdf_run, save=False)
    assert sorted(figures) == ["pressure_last.png", "speed_last.png"]
    for name, fig in figures.items():
        axes = fig.get_axes()
        assert len(axes) == 3  # two sections and the colour bar
        assert [(a.get_xlabel(), a.get_ylabel()) for a in axes[:2]] == [
            ("y [mm]", "z [mm]"),  # mm: the duct is 0.8 mm wide
            ("x [mm]", "y [mm]"),
        ]
        assert axes[2].get_ylabel() in ("pressure [Pa]", "|velocity| [m/s]"), name
        assert "x = " in axes[0].get_title() and "z = " in axes[1].get_title()
        assert "t = 0.025 s" in fig._suptitle.get_text()
        for ax in axes[:2]:
            fluid = ax.collections[1]
            assert len(fluid.get_offsets()) == 64  # one layer of 8 × 8
            w = ax.get_window_extent().width * 72 / fig.dpi  # the axes' width in points
            lo, hi = ax.get_xlim()
            assert fluid.get_sizes()[0] == pytest.approx((w * 0.1 / (hi - lo)) ** 2)


def test_section_choice():
    """The cross-section is normal to the mean flow; the slab is one lattice layer."""
    assert section_planes(0) == [(1, 2, 0), (0, 1, 2)]
    assert section_planes(2) == [(0, 1, 2), (0, 2, 1)]
    v = np.zeros((8, 3))
    v[:, 2] = 1.0
    fluid = np.ones(8, dtype=bool)
    assert flow_axis({"velocity": v}, fluid) == 2
    assert flow_axis({"velocity": np.zeros((8, 3))}, fluid, {"fluid": {"body_force": [0, 1, 0]}})
    assert flow_axis({"velocity": np.zeros((8, 3))}, fluid) == 0
    z = (np.arange(10) + 0.5) * 0.1  # layers at 0.05, 0.15, ...; the mid-plane 0.5 between two
    pts = np.zeros((10, 3))
    pts[:, 2] = z
    mask, c = section_mask(pts, 2, np.ones(10, dtype=bool), 0.1, 0.5)
    assert mask.sum() == 1 and c == pytest.approx(z[mask][0])


def test_no_body_plots_without_bodies_in_2d(tmp_path):
    """A 2-D run without bodies (bodies.csv: the header only) gets its snapshot plots only."""
    from rigidsph.io.output import BodiesCSV, SnapshotWriter

    BodiesCSV(tmp_path / "bodies.csv", 2, []).close()
    write_run_json(tmp_path / "run.json", {"case": {"case": {"dimension": 2}}})
    x = np.random.default_rng(1).random((20, 2))
    SnapshotWriter(tmp_path, 2).write(0, 0.0, x, {"pressure": x[:, 0], "velocity": x})
    assert sorted(plot_run(tmp_path)) == ["pressure_last.png", "speed_last.png"]
    assert not (tmp_path / "plots" / "trajectories.png").exists()


def test_3d_plots_change_no_backend(vtu_run):
    """Plotting a 3-D run in a fresh process leaves the backend alone, without pyplot."""
    code = textwrap.dedent(
        f"""
        import sys
        import matplotlib
        matplotlib.use("pdf")
        from rigidsph.io.plots import plot_run
        figures = plot_run({str(vtu_run)!r}, save=False)
        print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules, len(figures))
        """
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["pdf", "False", "2"]
