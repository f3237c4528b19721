"""The validation scripts' bookkeeping: run-folder names, case B's events and the run
comparison (validation/paper_cases.py, validation/compare_runs.py), on synthetic histories
whose answers are known exactly."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

VALIDATION = Path(__file__).resolve().parents[1] / "validation"


@pytest.fixture(scope="module")
def scripts():
    sys.path.insert(0, str(VALIDATION))
    try:
        import compare_runs
        import paper_cases

        yield paper_cases, compare_runs
    finally:
        sys.path.remove(str(VALIDATION))


def test_run_folder_tags(scripts):
    pc, _ = scripts
    assert pc.run_folder("A", 1e-4).name == "A_10000"
    assert pc.run_folder("B", 8e-5, mu=0.005, cfl=0.5).name == "B_12500_mu0.005_cfl0.5"
    assert pc.run_folder("A", 2.5e-4, ghost=True).name == "A_4000_ghost"


def test_cfl_sibling(scripts, tmp_path):
    pc, _ = scripts
    (tmp_path / "B_8000_mu0.005").mkdir()
    (tmp_path / "B_8000_mu0.005" / "run.json").write_text("{}")
    assert pc._cfl_sibling(tmp_path / "B_8000_mu0.005_cfl0.5") == tmp_path / "B_8000_mu0.005"
    assert pc._cfl_sibling(tmp_path / "B_8000_mu0.005") is None  # α = 0.25 itself
    assert pc._cfl_sibling(tmp_path / "A_10000_cfl0.5") is None  # no sibling run


def _disk(t, x, y, vy):
    return {"time": t, "x": x, "y": y, "vx": np.zeros_like(t), "vy": vy}


def test_b_events_synthetic(scripts):
    """Two disks of radius 1 mm: the gap closes linearly from 3 mm to 0.1 mm, then the upper
    disk passes the lower one sideways. The events are at known output times."""
    pc, _ = scripts
    t = np.linspace(0.0, 1.0, 101)  # outputs every 0.01 s
    lo_y = 0.05 - 0.02 * t
    gap = np.where(t < 0.5, 3e-3 - (2.9e-3 / 0.5) * t, 1e-4)
    up_x = np.full_like(t, 0.01)
    up_y = lo_y + 0.002 + gap
    late = t >= 0.8  # from 0.8 s the upper disk is beside and then below the lower one
    up_x[late] = 0.01 + 0.0025
    up_y[late] = lo_y[late] - 1e-4
    speed_up = np.where(np.isclose(t, 0.3), 0.048, 0.02)
    hist = {
        "lower": _disk(t, np.full_like(t, 0.01), lo_y, np.full_like(t, -0.02)),
        "upper": _disk(t, up_x, up_y, -speed_up),
    }
    info = {"case": {"contact": {"distance": 5e-4}, "resolution": {"dx": 1e-4}}}
    ev = pc.b_events(hist, info)
    assert ev["eps"] == 5e-4
    assert ev["peak"] == pytest.approx(0.048, abs=1e-15)
    assert t[ev["k_peak"]] == pytest.approx(0.3, abs=1e-12)
    # gap < 5e-4 m first where 3e-3 - 5.8e-3 t < 5e-4, t > 0.431 s: the output at 0.44 s
    assert t[ev["touch"][0]] == pytest.approx(0.44, abs=1e-12)
    assert t[ev["swap"][0]] == pytest.approx(0.8, abs=1e-12)
    # the smallest gap: 0.1 mm while the disks touch (0.5 s ≤ t < 0.8 s); beside each other
    # from 0.8 s the gap is hypot(2.5, 0.1) mm − 2 mm = 0.502 mm
    assert ev["gap"][ev["k_min_gap"]] == pytest.approx(1e-4, rel=1e-9)
    assert 0.5 - 1e-12 <= t[ev["k_min_gap"]] < 0.8
    assert ev["gap"][-1] == pytest.approx(np.hypot(2.5e-3, 1e-4) - 2e-3, rel=1e-9)
    # a contact range in δ (no distance in metres): ε = range × dx
    info_range = {"case": {"contact": {"distance": 0.0, "range": 3.0}, "resolution": {"dx": 1e-4}}}
    assert pc.b_events(hist, info_range)["eps"] == pytest.approx(3e-4, rel=1e-15)


def test_differences_known_offset(scripts):
    """Run B = run A with v_y shifted by 1e-5 m/s and y by 2e-6 m: the comparison returns
    exactly those offsets (A is interpolated linearly at B's times, here the same times)."""
    _, cr = scripts
    t = np.linspace(0.0, 0.5, 51)
    vy = -0.05 * (1.0 - np.exp(-t / 0.05))
    a = _disk(t, np.full_like(t, 0.01), 0.04 + np.cumsum(vy) * 0.01, vy)
    b = _disk(t, a["x"], a["y"] + 2e-6, vy + 1e-5)
    d = cr.differences(a, b, until=0.5, at=0.25)
    assert d["max_dvy"] == pytest.approx(1e-5, rel=1e-9)
    assert d["max_dpos"] == pytest.approx(2e-6, rel=1e-9)
    va = np.interp(0.25, t, vy)
    assert d["rel_v_at"] == pytest.approx(100 * ((va + 1e-5) / va - 1), rel=1e-12)
    # ``until`` restricts the window: before 0.1 s only the first 11 outputs count
    b2 = _disk(t, a["x"], a["y"], np.where(t > 0.1 + 1e-9, vy + 1e-3, vy + 1e-6))
    assert cr.differences(a, b2, until=0.1)["max_dvy"] == pytest.approx(1e-6, rel=1e-9)


def test_b_events_tumbling_growth(scripts):
    """A lateral offset growing as 1e-5 m · e^{(t − 0.3 s)/0.08 s} while the disks touch (up to
    1.5 mm, beyond the fitted range): the fit returns the e-folding time 0.08 s (exact for an
    exponential, to round-off), and the offset at the first kissing output."""
    pc, _ = scripts
    t = np.linspace(0.0, 1.0, 201)  # outputs every 5 ms
    lateral = np.minimum(1e-5 * np.exp((t - 0.3) / 0.08), 1.5e-3)  # (beside each other later)
    gap = np.where(t < 0.3, 1e-3, 1e-4)  # touching (gap < ε = 3e-4 m) from 0.3 s
    lo_y = 0.05 - 0.02 * t
    up_x = 0.01 + lateral
    up_y = lo_y + np.sqrt((0.002 + gap) ** 2 - lateral**2)
    hist = {
        "lower": _disk(t, np.full_like(t, 0.01), lo_y, np.full_like(t, -0.02)),
        "upper": _disk(t, up_x, up_y, np.full_like(t, -0.02)),
    }
    info = {"case": {"contact": {"distance": 3e-4}, "resolution": {"dx": 1e-4}}}
    ev = pc.b_events(hist, info)
    assert t[ev["touch"][0]] == pytest.approx(0.3, abs=1e-12)
    assert ev["offset_at_kiss"] == pytest.approx(1e-5, rel=1e-9)
    assert ev["efold"] == pytest.approx(0.08, rel=1e-9)
    # no kissing: neither quantity is defined
    far = {"case": {"contact": {"distance": 1e-5}, "resolution": {"dx": 1e-4}}}
    ev_far = pc.b_events(hist, far)
    assert np.isnan(ev_far["offset_at_kiss"]) and np.isnan(ev_far["efold"])


def test_default_cfl_is_not_tagged(scripts):
    """α = 0.25 is the cases' own value: asking for it names the same folder as not asking."""
    pc, _ = scripts
    assert pc.run_folder("B", 1.25e-4, mu=0.005, cfl=0.25) == pc.run_folder("B", 1.25e-4, mu=0.005)


def test_swap_comparison(scripts):
    """The sentence states the measured shift, calls equal only what one output interval
    cannot separate, and claims nothing when a run has not swapped."""
    pc, _ = scripts
    moved = pc.swap_comparison(0.790, 0.845, 0.25, 0.005)
    assert "moves by -0.055 s" in moved
    same = pc.swap_comparison(0.790, 0.795, 0.25, 0.005)
    assert "the same tumbling time" in same and "moves" not in same
    none = pc.swap_comparison(0.675, None, 0.25, 0.005)
    assert "no comparison" in none and "not within the run" in none
