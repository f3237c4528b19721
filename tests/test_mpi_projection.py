"""benchmarks/mpi_projection.py: the halo of a cube against a count of lattice points, and
the projected efficiency falling with the number of ranks."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "mpi_projection.py"


@pytest.fixture(scope="module")
def proj():
    spec = importlib.util.spec_from_file_location("mpi_projection", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _lattice_halo(m: int, rho: float, offset) -> int:
    """The points of the unit lattice shifted by ``offset`` that lie outside the cube
    [0, m)³ and within ``rho`` (Euclidean) of it."""
    k = math.ceil(rho) + 1
    axis = [np.arange(-k, m + k) + o for o in offset]
    x, y, z = np.meshgrid(*axis, indexing="ij")
    d2 = np.zeros(x.shape)
    for c in (x, y, z):
        g = np.maximum(np.maximum(-c, c - m), 0.0)  # the distance to [0, m] along the axis
        d2 += g * g
    inside = (x >= 0) & (x < m) & (y >= 0) & (y < m) & (z >= 0) & (z < m)
    return int(np.count_nonzero(~inside & (d2 <= rho * rho)))


@pytest.mark.parametrize("m", [6, 14])
def test_halo_of_a_cube_is_the_lattice_count(proj, m):
    """Averaged over the cube's offset against the lattice (an 8³ grid of offsets, the
    count on a lattice 8 times finer), the points within r = 2.86 δ of a cube of m³ points
    are the shell's volume, Steiner's 6 s² r + 3π s r² + (4π/3) r³, to 1 % (0.4 %); a single
    offset (the faces midway between lattice planes) is within 5 % (1–2 %); the box reach,
    (s + 2r)³ − s³, counts more."""
    rho, g = 2.86, 8
    offsets = (np.arange(g) + 0.5) / g
    counts = [_lattice_halo(m, rho, (a, b, c)) for a in offsets for b in offsets for c in offsets]
    mean = float(np.mean(counts))
    model = proj.halo_particles(m**3, rho)
    assert abs(mean / model - 1.0) < 0.01, (mean, model)
    single = _lattice_halo(m, rho, (0.5, 0.5, 0.5))
    assert abs(single / model - 1.0) < 0.05, (single, model)
    assert proj.halo_box(m**3, rho) > max(mean, single)


def test_efficiency_falls_with_ranks(proj):
    """At each N the efficiency of the default inputs falls with K (the halo's share and the
    messages grow), stays in (0, 1], and the table prints a row per N and K."""
    p = dict(proj.DEFAULTS)
    for N in (1e7, 1e8, 1e9):
        eff = [proj.project(N, K, p)["efficiency"] for K in (10, 100, 1000)]
        assert all(0.0 < e <= 1.0 for e in eff)
        assert eff[0] > eff[1] > eff[2], eff
    assert proj.project(1e8, 1, p)["efficiency"] == pytest.approx(1.0)
    text = proj.table(p, [1e7, 1e8, 1e9], [10, 100, 1000])
    rows = [r for r in text.splitlines() if r.startswith("| 1e")]
    assert len(rows) == 9
    by_n = {}
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        by_n.setdefault(cells[0], []).append(float(cells[8]))
    assert all(e[0] > e[1] > e[2] for e in by_n.values()), by_n


def test_measured_inputs(proj):
    """The inputs taken from a 2-D scaling JSON: bytes per halo particle scaled to 3-D
    (29/21 float64), messages per partner from the RCB run; the cost stays the 3-D default."""
    data = {
        "dim": 2,
        "runs": [
            {"ranks": 1, "particles": 100, "seconds_per_step": 1e-4, "threads": 1},
            {"ranks": 2, "particles": 100, "decomposition": "rcb", "partners_mean": 1.0,
             "bytes_per_halo_particle_per_step": 168.0, "exchange_bytes_per_step": 1000.0,
             "migration_bytes_per_step": 60.0, "messages_per_step": 18.2},
        ],
    }  # fmt: skip
    got = proj.from_measured(data)
    assert "cost" not in got
    assert got["bytes_per_halo"] == pytest.approx(232.0)
    assert got["migration_share"] == pytest.approx(0.06)
    assert got["messages_per_partner"] == pytest.approx(9.1)
