"""Run outputs: the per-body time series, particle snapshots and the run description.

Files in a run folder::

    bodies.csv                  one row per body per output time (BodiesCSV)
    bodies.h5                   the same values in HDF5, ``output.body_history = "hdf5"`` or
                                ``"both"`` (BodiesHDF5, through h5py)
    snapshots/particles_NNNNN.vtu   particle snapshots, ``output.format = "vtu"`` (SnapshotWriter,
                                through meshio)
    snapshots/particles.pvd     ParaView collection of the VTU snapshots with their times
    snapshots/particles.vtkhdf  all snapshots in one file, ``output.format = "vtkhdf"``
                                (VTKHDFSeries, through h5py)
    run.json                    case (resolved), solver info, timings (write_run_json)
    case.toml                   the resolved case (rigidsph.io.runfolder.write_case_toml)
    checkpoint.h5, checkpoint.1.h5, ...   the newest checkpoints (rigidsph.io.checkpoint)

Snapshot field names understood by :mod:`rigidsph.io.plots`: ``pressure``, ``velocity`` (n × dim),
``density``, ``speed`` and ``solid`` (index of the solid a particle belongs to, −1 for fluid; or
``kind``: 0 = fluid). Points and vectors are written with 3 components in 2-D and 3-D (z = 0 in
2-D); :func:`read_snapshot` reads a snapshot of either format back.
"""

from __future__ import annotations

import csv
import json
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

AXES = ("x", "y", "z")


def bodies_columns(dim: int) -> list[str]:
    """Column names of ``bodies.csv`` for a ``dim``-dimensional run (``time`` and ``body`` first).

    2-D: ``time, body, x, y, theta, vx, vy, omega, fx, fy, torque, fx_pressure, fy_pressure,
    fx_viscous, fy_viscous, torque_pressure, torque_viscous``.

    3-D: position ``x y z``, orientation quaternion ``qw qx qy qz`` (body → world), ``vx vy vz``,
    the angular velocity ``wx wy wz`` (world frame), ``fx fy fz``, the torque about the centroid
    ``tx ty tz`` and the pressure/viscous splits ``f?_pressure``, ``f?_viscous``,
    ``t?_pressure``, ``t?_viscous``.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    ax = AXES[:dim]
    cols = ["time", "body", *ax]
    if dim == 2:
        rot, omega, torque = ["theta"], ["omega"], ["torque"]
    else:
        rot = ["qw", "qx", "qy", "qz"]
        omega = [f"w{a}" for a in ax]
        torque = [f"t{a}" for a in ax]
    cols += rot
    cols += [f"v{a}" for a in ax]
    cols += omega
    cols += [f"f{a}" for a in ax]
    cols += torque
    cols += [f"f{a}_pressure" for a in ax]
    cols += [f"f{a}_viscous" for a in ax]
    if dim == 2:
        cols += ["torque_pressure", "torque_viscous"]
    else:
        cols += [f"t{a}_pressure" for a in ax]
        cols += [f"t{a}_viscous" for a in ax]
    return cols


def _fmt(v: float) -> str:
    return format(float(v), ".17g")


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class BodiesCSV:
    """Writer of ``bodies.csv``: one line per body per output time.

    ``BodiesCSV(path, dim, names)`` starts a new file (header only, truncating any old one);
    ``BodiesCSV(path, dim, names, resume=True)`` reopens an existing file for appending after
    checking its header (use :meth:`truncate` to drop rows written after the checkpoint).

    Floats are written with ``format(v, '.17g')``, which round-trips float64 exactly, so a resumed
    run reproduces the file byte for byte. ``rows_written`` counts data lines (``nbodies`` per
    :meth:`append`).
    """

    def __init__(
        self, path: str | os.PathLike, dim: int, body_names: Sequence[str], resume: bool = False
    ):
        self.path = Path(path)
        self.dim = dim
        self.body_names = [str(n) for n in body_names]
        self.columns = bodies_columns(dim)
        self.header = ",".join(self.columns)
        if resume:
            lines = self._read_lines()
            if not lines or lines[0] != self.header:
                raise ValueError(f"{self.path}: header does not match a {dim}-D bodies.csv")
            self.rows_written = len(lines) - 1
            self._fh = open(self.path, "a", encoding="utf-8", newline="", buffering=1)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # line-buffered: a row per output time, so `tail -f bodies.csv` follows a run
            self._fh = open(self.path, "w", encoding="utf-8", newline="", buffering=1)
            self._fh.write(self.header + "\n")
            self._fh.flush()
            self.rows_written = 0

    @property
    def ncols(self) -> int:
        """Number of numeric columns per body row (all columns except ``time`` and ``body``)."""
        return len(self.columns) - 2

    def _read_lines(self) -> list[str]:
        with open(self.path, encoding="utf-8", newline="") as fh:
            text = fh.read()
        lines = text.split("\n")
        # keep only complete lines (a crash may leave a partial last line)
        if lines and lines[-1] == "":
            lines.pop()
        elif lines:
            lines.pop()
        return lines

    def append(self, time: float, rows: np.ndarray) -> None:
        """Write one line per body: ``rows`` has shape (nbodies, ncols) in column order."""
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim == 1 and len(self.body_names) == 1:
            rows = rows[None, :]
        if rows.shape != (len(self.body_names), self.ncols):
            raise ValueError(
                f"rows must have shape ({len(self.body_names)}, {self.ncols}), got {rows.shape}"
            )
        t = _fmt(time)
        out = []
        for name, row in zip(self.body_names, rows, strict=True):
            out.append(",".join([t, name, *(_fmt(v) for v in row)]) + "\n")
        self._fh.write("".join(out))
        self.rows_written += len(out)

    def flush(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def truncate(self, nrows: int) -> None:
        """Keep the header and the first ``nrows`` data lines; later appends follow them."""
        self._fh.flush()
        lines = self._read_lines()
        if nrows < 0 or nrows > len(lines) - 1:
            raise ValueError(f"{self.path}: cannot keep {nrows} rows, file has {len(lines) - 1}")
        self._fh.close()
        _atomic_write_text(self.path, "".join(line + "\n" for line in lines[: nrows + 1]))
        self._fh = open(self.path, "a", encoding="utf-8", newline="", buffering=1)
        self.rows_written = nrows

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self) -> BodiesCSV:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_bodies_csv(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """Read ``bodies.csv`` into ``{body name: {column: float array}}`` (``time`` included).

    Bodies appear in the order of their first row; a partial last line is ignored.
    """
    path = Path(path)
    with open(path, encoding="utf-8", newline="") as fh:
        text = fh.read()
    lines = text.split("\n")
    if lines and lines[-1] != "":
        lines.pop()  # incomplete last line
    reader = csv.reader(line for line in lines if line)
    try:
        header = next(reader)
    except StopIteration:
        raise ValueError(f"{path}: empty file") from None
    if header[:2] != ["time", "body"]:
        raise ValueError(f"{path}: not a bodies.csv (header starts {header[:2]})")
    numeric = [c for c in header if c != "body"]
    rows: dict[str, list[list[float]]] = {}
    for rec in reader:
        if len(rec) != len(header):
            continue
        name = rec[1]
        rows.setdefault(name, []).append([float(v) for i, v in enumerate(rec) if i != 1])
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, data in rows.items():
        arr = np.array(data, dtype=np.float64).reshape(-1, len(numeric))
        out[name] = {c: arr[:, j].copy() for j, c in enumerate(numeric)}
    return out


class BodiesHDF5:
    """Writer of ``bodies.h5``, the compact body history (``output.body_history``): the values
    of ``bodies.csv`` in HDF5, through h5py.

    The file holds ``time`` (times,), ``body`` (the body names, (bodies,)) and one dataset of
    shape (times, bodies) per numeric column of ``bodies.csv`` (:func:`bodies_columns`), all
    float64, chunked and gzip-compressed (with the shuffle filter); its root's attributes
    ``columns`` (the columns of ``bodies.csv``) and ``dim``. :meth:`append` buffers a row of
    every body per output time; the buffer is written, growing the datasets, when it holds
    ``chunk`` times and on :meth:`flush` (before every checkpoint and at the end of a run),
    the file closed after each write so that it is complete between writes.

    The same interface as :class:`BodiesCSV`: ``resume=True`` continues an existing file
    (checking its columns and bodies), :meth:`truncate` keeps the first ``ntimes`` output times
    (those of the checkpoint being resumed), so that a resumed run holds the same values as an
    uninterrupted one. ``rows_written`` counts rows as bodies.csv does (bodies per time),
    ``times_written`` the output times. A file that cannot be read raises
    :class:`~rigidsph.io.errors.SimulationError` naming it.
    """

    FILENAME = "bodies.h5"
    CHUNK_VALUES = 1 << 12  # values per chunk of a column: chunk rows = this / bodies

    def __init__(
        self, path: str | os.PathLike, dim: int, body_names: Sequence[str], resume: bool = False
    ):
        self.path = Path(path)
        self.dim = dim
        self.body_names = [str(n) for n in body_names]
        self.columns = bodies_columns(dim)
        self.numeric = self.columns[2:]
        nb = max(len(self.body_names), 1)
        self.chunk = max(1, min(1024, self.CHUNK_VALUES // nb))
        self._times: list[float] = []
        self._rows: list[np.ndarray] = []
        if resume and self.path.exists():
            with _open_h5(self.path, "r") as f:
                self._check(f)
                self.times_written = int(f["time"].shape[0])
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._create()
            self.times_written = 0

    @property
    def rows_written(self) -> int:
        return (self.times_written + len(self._times)) * len(self.body_names)

    def _create(self) -> None:
        import h5py

        tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        nb = len(self.body_names)
        with h5py.File(tmp, "w", fs_strategy="fsm", fs_persist=True) as f:
            f.attrs["columns"] = np.array(self.columns, dtype=h5py.string_dtype())
            f.attrs["dim"] = np.int64(self.dim)
            f.create_dataset("body", data=np.array(self.body_names, dtype=h5py.string_dtype()))
            opts = {"compression": "gzip", "shuffle": True}
            f.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64,
                             chunks=(self.chunk,), **opts)  # fmt: skip
            for c in self.numeric:
                f.create_dataset(c, shape=(0, nb), maxshape=(None, nb), dtype=np.float64,
                                 chunks=(self.chunk, max(nb, 1)), **opts)  # fmt: skip
        os.replace(tmp, self.path)

    def _check(self, f) -> None:
        cols = [str(c) for c in np.asarray(f.attrs.get("columns", [])).astype(str)]
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["body"][...]]
        if cols != self.columns or names != self.body_names:
            raise ValueError(
                f"{self.path}: its columns or bodies are not those of this {self.dim}-D run "
                f"({len(names)} bodies, {len(cols)} columns; the run has "
                f"{len(self.body_names)} bodies, {len(self.columns)} columns)"
            )

    def append(self, time: float, rows: np.ndarray) -> None:
        """Buffer one output time: ``rows`` (nbodies, ncols) in column order."""
        rows = np.asarray(rows, dtype=np.float64)
        nb = len(self.body_names)
        if rows.ndim == 1 and nb == 1:
            rows = rows[None, :]
        if rows.shape != (nb, len(self.numeric)):
            raise ValueError(f"rows must have shape ({nb}, {len(self.numeric)}), got {rows.shape}")
        self._times.append(float(time))
        self._rows.append(rows.copy())
        if len(self._times) >= self.chunk:
            self._write()

    def _write(self) -> None:
        if not self._times:
            return
        block = np.stack(self._rows)  # (times, bodies, columns)
        with _open_h5(self.path, "a") as f:
            k = int(f["time"].shape[0])
            m = len(self._times)
            f["time"].resize(k + m, axis=0)
            f["time"][k:] = np.asarray(self._times)
            for j, c in enumerate(self.numeric):
                f[c].resize(k + m, axis=0)
                f[c][k:] = block[:, :, j]
        self.times_written += m
        self._times, self._rows = [], []

    def flush(self) -> None:
        self._write()

    def truncate(self, ntimes: int) -> None:
        """Keep the first ``ntimes`` output times; later appends follow them."""
        self._times, self._rows = [], []
        if ntimes < 0 or ntimes > self.times_written:
            raise ValueError(
                f"{self.path}: cannot keep {ntimes} output times, file has {self.times_written}"
            )
        if ntimes == self.times_written:
            return
        with _open_h5(self.path, "a") as f:
            for c in ("time", *self.numeric):
                f[c].resize(ntimes, axis=0)
        self.times_written = int(ntimes)

    def close(self) -> None:
        self._write()

    def __enter__(self) -> BodiesHDF5:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _open_h5(path: Path, mode: str):
    """A body history opened with h5py; a damaged one raises SimulationError naming it."""
    import h5py

    from rigidsph.io.errors import SimulationError

    try:
        return h5py.File(path, mode)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise SimulationError(f"{path} cannot be read as a body history ({exc})") from None


def read_bodies_h5(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """Read ``bodies.h5`` into ``{body name: {column: float array}}`` (``time`` included), as
    :func:`read_bodies_csv` reads ``bodies.csv``."""
    with _open_h5(Path(path), "r") as f:
        cols = [str(c) for c in np.asarray(f.attrs["columns"]).astype(str)]
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["body"][...]]
        time = np.asarray(f["time"][...], dtype=np.float64)
        data = {c: np.asarray(f[c][...], dtype=np.float64) for c in cols[2:]}
    return {
        name: {"time": time.copy(), **{c: data[c][:, b].copy() for c in cols[2:]}}
        for b, name in enumerate(names)
    }


def read_body_history(out_dir: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """The body history of a run folder, ``{body name: {column: float array}}``: ``bodies.h5``
    where the run wrote it (``output.body_history``), else ``bodies.csv``."""
    out_dir = Path(out_dir)
    h5 = out_dir / BodiesHDF5.FILENAME
    if h5.exists():
        return read_bodies_h5(h5)
    return read_bodies_csv(out_dir / "bodies.csv")


class BodyHistory:
    """The body history writers that ``output.body_history`` (``"csv"``, ``"hdf5"`` or
    ``"both"``) asks for, in ``out_dir``, with the interface of each: :meth:`append`,
    :meth:`flush`, :meth:`truncate` (to ``ntimes`` output times), ``rows_written`` and
    ``times_written``."""

    def __init__(self, out_dir, dim: int, body_names, mode: str = "csv", resume: bool = False):
        if mode not in ("csv", "hdf5", "both"):
            raise ValueError(f"output.body_history = {mode!r}: valid are 'csv', 'hdf5', 'both'")
        out_dir = Path(out_dir)
        self.nbodies = len(body_names)
        self.writers: list = []
        if mode in ("csv", "both"):
            self.writers.append(BodiesCSV(out_dir / "bodies.csv", dim, body_names, resume))
        if mode in ("hdf5", "both") and self.nbodies:
            self.writers.append(BodiesHDF5(out_dir / BodiesHDF5.FILENAME, dim, body_names, resume))
        self.times_written = 0

    @property
    def rows_written(self) -> int:
        return self.times_written * self.nbodies

    def append(self, time: float, rows: np.ndarray) -> None:
        for w in self.writers:
            w.append(time, rows)
        self.times_written += 1

    def flush(self) -> None:
        for w in self.writers:
            w.flush()

    def truncate(self, ntimes: int) -> None:
        for w in self.writers:
            w.truncate(ntimes * self.nbodies if isinstance(w, BodiesCSV) else ntimes)
        self.times_written = int(ntimes)

    def close(self) -> None:
        for w in self.writers:
            w.close()


def snapshot_arrays(x, fields: dict, dim: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The points (n, 3) and point fields of a snapshot as both writers store them: positions
    and (n, dim) vectors padded to 3 components (z = 0 in 2-D), booleans as uint8."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != dim:
        raise ValueError(f"positions must have shape (n, {dim}), got {x.shape}")
    n = x.shape[0]
    points = np.zeros((n, 3))
    points[:, :dim] = x
    point_data = {}
    for name, arr in fields.items():
        arr = np.asarray(arr)
        if arr.shape[0] != n:
            raise ValueError(f"field {name!r} has {arr.shape[0]} values for {n} particles")
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        if arr.ndim == 2 and arr.shape[1] == dim < 3:
            arr = np.hstack([arr, np.zeros((n, 3 - dim), dtype=arr.dtype)])
        point_data[name] = np.ascontiguousarray(arr)
    return points, point_data


class SnapshotWriter:
    """Particle snapshots ``snapshots/particles_{index:05d}.vtu`` plus ``particles.pvd``.

    ``write(index, time, x, fields)`` writes a VTU file through meshio (points padded to 3-D,
    one vertex cell per particle, every field as point data, binary zlib-compressed; the time is
    added as field data ``TimeValue``) and rewrites the ParaView collection so it is valid after every snapshot.
    Vector fields of shape (n, dim) are padded to 3 components for ParaView.
    An existing collection is read on construction, so a resumed run continues it; call
    :meth:`truncate` to drop snapshots written after the checkpoint being resumed.
    """

    def __init__(self, out_dir: str | os.PathLike, dim: int):
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / "snapshots"
        self.dim = dim
        self.pvd_path = self.dir / "particles.pvd"
        self.entries: dict[int, tuple[float, str]] = {}
        if self.pvd_path.exists():
            for time, fname in read_pvd(self.pvd_path):
                idx = _index_from_name(fname)
                if idx is not None:
                    self.entries[idx] = (time, fname)

    @staticmethod
    def filename(index: int) -> str:
        return f"particles_{index:05d}.vtu"

    def write(self, index: int, time: float, x: np.ndarray, fields: dict[str, np.ndarray]) -> Path:
        import meshio

        points, point_data = snapshot_arrays(x, fields, self.dim)
        n = points.shape[0]
        cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
        mesh = meshio.Mesh(points, cells, point_data=point_data)
        self.dir.mkdir(parents=True, exist_ok=True)
        fname = self.filename(index)
        path = self.dir / fname
        tmp = self.dir / f".{fname}.tmp{os.getpid()}.vtu"
        try:
            meshio.write(tmp, mesh, file_format="vtu")
            _add_time_value(tmp, float(time))
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self.entries[int(index)] = (float(time), fname)
        self._write_pvd()
        return path

    def truncate(self, count: int) -> None:
        """Forget (and delete) snapshots with index >= ``count``."""
        for idx in [i for i in self.entries if i >= count]:
            _, fname = self.entries.pop(idx)
            try:
                (self.dir / fname).unlink()
            except FileNotFoundError:
                pass
        if self.dir.exists():
            self._write_pvd()

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for idx in sorted(self.entries):
            time, fname = self.entries[idx]
            ET.SubElement(
                coll, "DataSet", timestep=repr(float(time)), group="", part="0", file=fname
            )
        ET.indent(root)
        text = ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
        _atomic_write_text(self.pvd_path, text)


class VTKHDFSeries:
    """All particle snapshots of a run in one file, ``snapshots/particles.vtkhdf``: a temporal
    ``UnstructuredGrid`` of the VTKHDF format (VTK's HDF5 layout, read by ParaView's own
    reader), written through h5py.

    Each :meth:`write` appends one time step: the points (padded to 3-D), one vertex cell per
    particle and every field as point data (vectors padded to 3 components), and its time to
    ``Steps/Values``; ``Steps`` holds each step's offsets into these datasets. The datasets are
    chunked and gzip-compressed, so the file grows by appending; it is closed after every
    snapshot, so it is complete between snapshots. The same interface as
    :class:`SnapshotWriter`: an existing file is continued, :meth:`truncate` drops the steps
    written after the checkpoint being resumed. The file's steps are the run's snapshots from
    index ``first_snapshot`` (an attribute of the file's root, outside the ``VTKHDF`` group: 0,
    unless a damaged file was moved away and the run resumed), in order. A file that cannot be
    read raises :class:`~rigidsph.io.errors.SimulationError` naming it.
    """

    FILENAME = "particles.vtkhdf"
    VERSION = (2, 0)  # the VTKHDF version whose features the file uses (temporal data)
    VERTEX = 1  # VTK_VERTEX
    CHUNK_ROWS = 1 << 16
    _COUNTS = ("NumberOfPoints", "NumberOfCells", "NumberOfConnectivityIds")
    _STEP_ARRAYS = (
        "Values",
        "PartOffsets",
        "NumberOfParts",
        "PointOffsets",
        "CellOffsets",
        "ConnectivityIdOffsets",
    )

    def __init__(self, out_dir: str | os.PathLike, dim: int):
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / "snapshots"
        self.dim = dim
        self.path = self.dir / self.FILENAME

    @property
    def steps(self) -> int:
        """The number of time steps in the file (0 where there is none)."""
        if not self.path.exists():
            return 0
        with self._open("r") as f:
            return int(f["VTKHDF/Steps"].attrs["NSteps"])

    def _open(self, mode: str):
        return _open_vtkhdf(self.path, mode)

    def _dataset(self, group, name: str, data: np.ndarray) -> None:
        """Append ``data`` along the first axis of ``group[name]``, created where missing."""
        if name not in group:
            chunk = (min(self.CHUNK_ROWS, max(len(data), 1)), *data.shape[1:])
            group.create_dataset(
                name,
                data=data,
                maxshape=(None, *data.shape[1:]),
                chunks=chunk,
                compression="gzip",
                shuffle=True,
            )
            return
        ds = group[name]
        if ds.shape[1:] != data.shape[1:] or ds.dtype != data.dtype:
            raise ValueError(
                f"{self.path}: {name} holds {ds.dtype} of shape (*, {ds.shape[1:]}), "
                f"a step brings {data.dtype} of shape (*, {data.shape[1:]})"
            )
        k = ds.shape[0]
        ds.resize(k + len(data), axis=0)
        ds[k:] = data

    def write(self, index: int, time: float, x: np.ndarray, fields: dict[str, np.ndarray]) -> Path:
        """Append snapshot ``index`` (the next one: the file's ``first_snapshot`` plus its
        steps) at ``time`` as the file's next step."""
        for name in fields:
            if "/" in name or "." in name:
                raise ValueError(f"field {name!r}: VTKHDF array names cannot hold '/' or '.'")
        points, point_data = snapshot_arrays(x, fields, self.dim)
        n = points.shape[0]
        self.dir.mkdir(parents=True, exist_ok=True)
        with self._open("a") as f:
            if "VTKHDF" not in f:
                f.attrs["first_snapshot"] = np.int64(index)
                root = f.create_group("VTKHDF")
                root.attrs["Version"] = np.array(self.VERSION, dtype=np.int64)
                kind = "UnstructuredGrid"
                root.attrs.create("Type", kind.encode("ascii"), dtype=f"S{len(kind)}")
                for g in ("PointData", "CellData", "FieldData"):
                    root.create_group(g)
                steps = root.create_group("Steps")
                steps.attrs["NSteps"] = np.int64(0)
                steps.create_group("PointDataOffsets")
                for g in ("CellDataOffsets", "FieldDataOffsets"):
                    steps.create_group(g)
            root, steps = f["VTKHDF"], f["VTKHDF/Steps"]
            nsteps = int(steps.attrs["NSteps"])
            first = int(f.attrs.get("first_snapshot", 0))
            if int(index) != first + nsteps:
                raise ValueError(
                    f"{self.path} holds snapshots {first} to {first + nsteps - 1}: "
                    f"snapshot {index} cannot follow"
                )
            have = set(root["PointData"])
            if nsteps and have != set(point_data):
                raise ValueError(
                    f"{self.path}: the steps hold the fields {sorted(have)}, "
                    f"this one {sorted(point_data)}"
                )
            p0 = int(root["Points"].shape[0]) if "Points" in root else 0
            c0 = p0  # one vertex cell, one connectivity id per particle
            ids = np.arange(n, dtype=np.int64)
            self._dataset(root, "Points", points)
            self._dataset(root, "Types", np.full(n, self.VERTEX, dtype=np.uint8))
            self._dataset(root, "Connectivity", ids)
            self._dataset(root, "Offsets", np.arange(n + 1, dtype=np.int64))
            for name in self._COUNTS:
                self._dataset(root, name, np.array([n], dtype=np.int64))
            for name, arr in point_data.items():
                self._dataset(root["PointData"], name, arr)
                self._dataset(steps["PointDataOffsets"], name, np.array([p0], dtype=np.int64))
            step = {
                "Values": np.array([time], dtype=np.float64),
                "PartOffsets": np.array([nsteps], dtype=np.int64),
                "NumberOfParts": np.array([1], dtype=np.int64),
                "PointOffsets": np.array([p0], dtype=np.int64),
                "CellOffsets": np.array([c0], dtype=np.int64),
                "ConnectivityIdOffsets": np.array([c0], dtype=np.int64),
            }
            for name, value in step.items():
                self._dataset(steps, name, value)
            steps.attrs["NSteps"] = np.int64(nsteps + 1)
        return self.path

    def truncate(self, count: int) -> None:
        """Keep the snapshots with index < ``count``; later writes follow them."""
        if not self.path.exists():
            return
        with self._open("a") as f:
            root, steps = f["VTKHDF"], f["VTKHDF/Steps"]
            nsteps = int(steps.attrs["NSteps"])
            keep = max(0, min(int(count) - int(f.attrs.get("first_snapshot", 0)), nsteps))
            if keep == 0:
                f.attrs["first_snapshot"] = np.int64(count)  # empty: it starts afresh there
            if keep == nsteps:
                return
            npts = root["NumberOfPoints"][:keep]
            total = int(npts.sum())
            for name in ("Points", "Types", "Connectivity"):
                root[name].resize(total, axis=0)
            root["Offsets"].resize(total + keep, axis=0)
            for name in self._COUNTS:
                root[name].resize(keep, axis=0)
            for ds in root["PointData"].values():
                ds.resize(total, axis=0)
            for name in self._STEP_ARRAYS:
                steps[name].resize(keep, axis=0)
            for ds in steps["PointDataOffsets"].values():
                ds.resize(keep, axis=0)
            steps.attrs["NSteps"] = np.int64(keep)


def _open_vtkhdf(path: Path, mode: str):
    """A VTKHDF series opened with h5py; a damaged one raises SimulationError naming it."""
    import h5py

    from rigidsph.io.errors import SimulationError

    try:
        f = h5py.File(path, mode)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise SimulationError(
            f"{path} cannot be read ({exc}); move it away to go on: a resumed run then "
            f"writes its later snapshots into a new {path.name}"
        ) from None
    if mode != "r" or "VTKHDF/Steps" in f:
        return f
    f.close()
    raise SimulationError(f"{path} is not a VTKHDF time series (no VTKHDF/Steps group)")


def snapshot_writer(
    out_dir: str | os.PathLike, dim: int, fmt: str = "vtu"
) -> SnapshotWriter | VTKHDFSeries:
    """The snapshot writer of ``output.format`` ``fmt``: ``"vtu"`` (a VTU file per snapshot and
    the .pvd collection) or ``"vtkhdf"`` (one VTKHDF file)."""
    if fmt == "vtu":
        return SnapshotWriter(out_dir, dim)
    if fmt == "vtkhdf":
        return VTKHDFSeries(out_dir, dim)
    raise ValueError(f"unknown snapshot format {fmt!r} (valid: 'vtu', 'vtkhdf')")


@dataclass(frozen=True)
class SnapshotData:
    """One snapshot as read back: ``points`` (n, 3), ``point_data`` ``{name: array}`` (vectors
    with 3 components), ``time`` (s; None where the file does not say)."""

    points: np.ndarray
    point_data: dict[str, np.ndarray]
    time: float | None


def read_snapshot(path: str | os.PathLike, step: int | None = None) -> SnapshotData:
    """A snapshot of either format: a VTU file (through meshio; ``step`` ignored) or step
    ``step`` of a VTKHDF series (the last one when ``step`` is None; negative from the end)."""
    path = Path(path)
    if path.suffix == ".vtkhdf":
        return _read_vtkhdf_step(path, step)
    import meshio

    mesh = meshio.read(path)
    pdata = {name: np.asarray(a) for name, a in mesh.point_data.items()}
    tv = mesh.field_data.get("TimeValue")
    time = float(np.ravel(tv)[0]) if tv is not None and np.size(tv) else None
    return SnapshotData(np.asarray(mesh.points, dtype=np.float64), pdata, time)


def _read_vtkhdf_step(path: Path, step: int | None) -> SnapshotData:
    with _open_vtkhdf(path, "r") as f:
        root, steps = f["VTKHDF"], f["VTKHDF/Steps"]
        nsteps = int(steps.attrs["NSteps"])
        k = nsteps - 1 if step is None else int(step)
        if k < 0:
            k += nsteps
        if not 0 <= k < nsteps:
            raise IndexError(f"{path} holds {nsteps} steps, not step {step}")
        part = int(steps["PartOffsets"][k])
        n = int(root["NumberOfPoints"][part])
        p0 = int(steps["PointOffsets"][k])
        points = np.asarray(root["Points"][p0 : p0 + n], dtype=np.float64)
        pdata = {}
        for name, ds in root["PointData"].items():
            offsets = steps["PointDataOffsets"].get(name)
            o = int(offsets[k]) if offsets is not None else p0
            pdata[name] = np.asarray(ds[o : o + n])
        time = float(steps["Values"][k])
    return SnapshotData(points, pdata, time)


def vtkhdf_times(path: str | os.PathLike) -> list[float]:
    """The times of the steps of a VTKHDF series, in step order."""
    with _open_vtkhdf(Path(path), "r") as f:
        steps = f["VTKHDF/Steps"]
        return [float(t) for t in steps["Values"][: int(steps.attrs["NSteps"])]]


def snapshot_entries(out_dir: str | os.PathLike) -> list[tuple[float, Path, int | None]]:
    """The snapshots of a run folder in time order, whichever format was written:
    ``(time, file, step)`` with ``step`` the step in a VTKHDF series (None for a VTU file)."""
    snap = Path(out_dir) / "snapshots"
    series = snap / VTKHDFSeries.FILENAME
    entries: list[tuple[float, Path, int | None]] = []
    if series.exists():
        entries += [(t, series, k) for k, t in enumerate(vtkhdf_times(series))]
    pvd = snap / "particles.pvd"
    if pvd.exists():
        try:
            listed = read_pvd(pvd)
        except ET.ParseError:
            listed = []
        entries += [(t, snap / name, None) for t, name in listed if (snap / name).exists()]
    return sorted(entries, key=lambda e: e[0])


def _add_time_value(path: Path, time: float) -> None:
    """Insert ``<FieldData><DataArray Name="TimeValue">`` into a VTU file written by meshio.

    meshio 5.3 reads VTU field data but does not write it; ParaView and meshio.read both accept
    this block (one Float64 tuple, written with 17 significant digits so it round-trips).
    """
    tree = ET.parse(path)
    grid = tree.getroot().find("UnstructuredGrid")
    if grid is None:
        raise ValueError(f"{path}: no UnstructuredGrid element")
    fd = ET.Element("FieldData")
    da = ET.SubElement(
        fd,
        "DataArray",
        type="Float64",
        Name="TimeValue",
        NumberOfTuples="1",
        format="ascii",
    )
    da.text = format(time, ".17g")
    grid.insert(0, fd)
    tree.write(path, encoding="utf-8", xml_declaration=True)


def _index_from_name(fname: str) -> int | None:
    stem = Path(fname).stem
    if stem.startswith("particles_"):
        try:
            return int(stem[len("particles_") :])
        except ValueError:
            return None
    return None


def read_pvd(path: str | os.PathLike) -> list[tuple[float, str]]:
    """``[(time, file name), ...]`` of a ParaView collection, in file order."""
    root = ET.parse(path).getroot()
    out = []
    for ds in root.iter("DataSet"):
        out.append((float(ds.get("timestep", "nan")), ds.get("file", "")))
    return out


def last_snapshot(out_dir: str | os.PathLike) -> Path | None:
    """Path of the latest particle snapshot of a run folder (a VTU file, or the VTKHDF series,
    whose last step it is: :func:`read_snapshot` reads that by default), or None."""
    snap = Path(out_dir) / "snapshots"
    entries = snapshot_entries(out_dir)
    if entries:
        return entries[-1][1]
    files = sorted(snap.glob("particles_*.vtu"))
    return files[-1] if files else None


def _to_jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, set | frozenset | tuple):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def dumps_json(obj: Any, indent: int | None = 2) -> str:
    """``json.dumps`` that also converts NumPy scalars/arrays and paths."""
    return json.dumps(obj, indent=indent, default=_to_jsonable)


def write_run_json(path: str | os.PathLike, info: dict) -> None:
    """Write ``info`` as indented JSON (NumPy types converted), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_text(path, dumps_json(info) + "\n")


def read_run_json(path: str | os.PathLike) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)
