"""A finished (or running) run folder, for Python: ``rigidsph.load(run_dir)``.

::

    run = rigidsph.load("runs/single_disk")
    run.case                      # the resolved case (dict), as run.json holds it
    run.info                      # all of run.json (status, throughput, warnings, ...)
    run.history                   # bodies.csv: a pandas DataFrame (else {body: {column: array}})
    load_body_history(run_dir)    # the same DataFrame from bodies.h5 or bodies.csv
    t, snap = run.snapshots[-1]   # the last snapshot, read on first access (VTU or VTKHDF)
    snap.x, snap["pressure"]      # positions (n, dim) and fields as NumPy arrays
    run.plot()                    # the plots as matplotlib Figures ({file name: Figure})

Nothing is read before it is asked for, and snapshots are read one at a time, so a folder of
many large snapshots loads at once.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rigidsph.io.output import (
    BodiesHDF5,
    bodies_columns,
    read_bodies_h5,
    read_body_history,
    read_run_json,
    read_snapshot,
    snapshot_entries,
)


class Snapshot:
    """One particle snapshot, read on first access: a VTU file (``step`` None) or step
    ``step`` of the VTKHDF series ``path`` (io.output.read_snapshot).

    ``x``: positions, (n, dim); ``fields``: ``{name: array}`` (``velocity`` (n, dim),
    ``pressure``, ``density``, ``speed``, ``solid``: the index of the solid a particle belongs
    to, −1 for fluid; ``kind``: 0 fluid, 1 wall, 2 body; ``normal`` (n, dim): the surface
    normal of a solid particle); ``snap["pressure"]`` is ``snap.fields["pressure"]``;
    ``fluid``: the mask of the fluid particles; ``time``: the simulated time (s).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        time: float | None = None,
        dim: int = 2,
        step: int | None = None,
    ):
        self.path = Path(path)
        self._time = time
        self.dim = int(dim)
        self.step = step
        self._data: tuple[np.ndarray, dict[str, np.ndarray], float | None] | None = None

    def _read(self) -> tuple[np.ndarray, dict[str, np.ndarray], float | None]:
        if self._data is None:
            data = read_snapshot(self.path, self.step)
            d = self.dim
            x = data.points[:, :d].copy()
            fields = {}
            for name, a in data.point_data.items():
                # vectors were padded to 3 components for ParaView (io.output)
                fields[name] = a[:, :d].copy() if a.ndim == 2 and a.shape[1] == 3 else a
            self._data = (x, fields, data.time)
        return self._data

    @property
    def time(self) -> float | None:
        if self._time is None:
            self._time = self._read()[2]
        return self._time

    @property
    def x(self) -> np.ndarray:
        return self._read()[0]

    @property
    def fields(self) -> dict[str, np.ndarray]:
        return self._read()[1]

    @property
    def fluid(self) -> np.ndarray:
        f = self.fields
        if "solid" in f:
            return np.asarray(f["solid"]).ravel() < 0
        return np.ones(len(self.x), dtype=bool)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(
                f"{self.path.name}: no field {name!r} (have {sorted(self.fields)})"
            ) from None

    def keys(self):
        return self.fields.keys()

    def plot(self, field: str = "pressure", case: dict | None = None):
        """The snapshot coloured by ``field`` (or ``"speed"``) as a matplotlib Figure."""
        from rigidsph.io.plots import snapshot_figure

        return snapshot_figure(self.path, field, case=case, step=self.step)

    def __repr__(self) -> str:
        step = f", step={self.step}" if self.step is not None else ""
        t = f", t={self._time:g} s" if self._time is not None else ""
        return f"Snapshot({self.path.name!r}{step}{t})"


class Snapshots(Sequence):
    """The snapshots of a run as a sequence of ``(time, Snapshot)``, in time order, whichever
    ``output.format`` wrote them: the VTU files of ``snapshots/particles.pvd`` (files listed
    there but missing are left out) or the steps of ``snapshots/particles.vtkhdf``. Indexing
    creates the Snapshot; its data are read when its arrays are first asked for."""

    def __init__(self, run_dir: str | os.PathLike, dim: int = 2):
        self.dir = Path(run_dir) / "snapshots"
        self.dim = dim
        self.entries = snapshot_entries(run_dir)

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        t, path, step = self.entries[k]
        return t, Snapshot(path, time=t, dim=self.dim, step=step)

    def __iter__(self) -> Iterator[tuple[float, Snapshot]]:
        for k in range(len(self)):
            yield self[k]

    @property
    def times(self) -> np.ndarray:
        return np.array([e[0] for e in self.entries], dtype=np.float64)

    def at(self, time: float) -> tuple[float, Snapshot]:
        """The snapshot nearest to ``time``."""
        if not self.entries:
            raise IndexError(f"{self.dir}: no snapshots")
        return self[int(np.argmin(np.abs(self.times - time)))]

    def __repr__(self) -> str:
        return f"Snapshots({len(self)} in {str(self.dir)!r})"


def _history_frame(path: Path):
    """bodies.csv as a pandas DataFrame (rows in file order; a partial last line ignored)."""
    import pandas as pd

    text = path.read_text(encoding="utf-8")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a running job may be writing the last line
    return pd.read_csv(io.StringIO(text), dtype={"body": str})


def load_body_history(run_dir: str | os.PathLike):
    """The body history of run folder ``run_dir`` as a pandas DataFrame with the columns of
    ``bodies.csv`` (``time``, ``body``, ``x``, ``y``, …) and its rows (one per body per output
    time, time-major, the bodies in their order): read from ``bodies.h5`` where the run wrote
    it (``output.body_history = "hdf5"`` or ``"both"``), else from ``bodies.csv``. The values
    are those of ``bodies.csv`` exactly (it writes 17 significant digits). pandas'
    ``read_hdf`` is not needed (nor PyTables): the file is read with h5py."""
    import pandas as pd

    run_dir = Path(run_dir)
    h5 = run_dir / BodiesHDF5.FILENAME
    if not h5.exists():
        csv = run_dir / "bodies.csv"
        if not csv.exists():
            raise FileNotFoundError(f"{run_dir} holds no body history (bodies.h5, bodies.csv)")
        return _history_frame(csv)
    hist = read_bodies_h5(h5)
    names = list(hist)
    if not names:
        dim = int(read_run_json(run_dir / "run.json")["case"]["case"].get("dimension", 2))
        return pd.DataFrame({c: [] for c in bodies_columns(dim)})
    cols = [c for c in next(iter(hist.values())) if c != "time"]
    t = hist[names[0]]["time"]
    frame = {
        "time": np.repeat(t, len(names)),
        "body": np.tile(np.array(names, dtype=object), len(t)),
    }
    for c in cols:
        frame[c] = np.stack([hist[n][c] for n in names], axis=1).ravel()
    return pd.DataFrame(frame)


class Run:
    """A run folder (see the module's docstring): ``path``, ``info`` (run.json), ``case`` (the
    resolved case), ``status``, ``warnings``, ``history``, ``bodies``, ``snapshots``,
    :meth:`body` and :meth:`plot`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"no such run folder: {self.path}")
        run_json = self.path / "run.json"
        csv = self.path / "bodies.csv"
        h5 = self.path / BodiesHDF5.FILENAME
        if not run_json.exists() and not csv.exists() and not h5.exists():
            raise FileNotFoundError(f"{self.path} is not a run folder (no run.json, no bodies.csv)")
        self.info: dict[str, Any] = read_run_json(run_json) if run_json.exists() else {}
        self._history = None
        self._arrays = None
        self._snapshots = None

    @property
    def case(self) -> dict:
        """The resolved case the run ran (every key, defaults filled)."""
        return self.info.get("case") or {}

    @property
    def name(self) -> str:
        return str((self.case.get("case") or {}).get("name", self.path.name))

    @property
    def dim(self) -> int:
        return int((self.case.get("case") or {}).get("dimension", 2))

    @property
    def status(self) -> str | None:
        return self.info.get("status")

    @property
    def warnings(self) -> list[str]:
        return list(self.info.get("warnings", []))

    @property
    def history(self):
        """bodies.csv: a pandas DataFrame (columns ``time``, ``body``, ``x``, ``y``, …, one row
        per body per output time) when pandas is installed, else ``{body: {column: array}}``
        (:meth:`arrays`)."""
        if self._history is None:
            try:
                import pandas  # noqa: F401
            except ImportError:
                self._history = self.arrays()
            else:
                self._history = load_body_history(self.path)
        return self._history

    def arrays(self) -> dict[str, dict[str, np.ndarray]]:
        """bodies.csv (or bodies.h5) as ``{body: {column: float array}}`` (with or without
        pandas)."""
        if self._arrays is None:
            self._arrays = read_body_history(self.path)
        return self._arrays

    @property
    def bodies(self) -> list[str]:
        return list(self.arrays())

    def body(self, name: str) -> dict[str, np.ndarray]:
        """The columns of one body as arrays."""
        hist = self.arrays()
        if name not in hist:
            raise KeyError(f"no body {name!r} in {self.path / 'bodies.csv'} (have {list(hist)})")
        return hist[name]

    @property
    def snapshots(self) -> Snapshots:
        if self._snapshots is None:
            self._snapshots = Snapshots(self.path, dim=self.dim)
        return self._snapshots

    def plot(self, save: bool = False) -> dict:
        """The run's plots as matplotlib Figures, ``{file name: Figure}``
        (:func:`rigidsph.io.plots.plot_run`; written to ``plots/`` with ``save=True``)."""
        from rigidsph.io.plots import plot_run

        return plot_run(self.path, save=save)

    def __repr__(self) -> str:
        status = f", status={self.status!r}" if self.status else ""
        return f"Run({str(self.path)!r}, case={self.name!r}{status})"


def load(run_dir: str | os.PathLike) -> Run:
    """The run in folder ``run_dir`` (:class:`Run`)."""
    return Run(run_dir)
