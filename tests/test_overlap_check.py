"""The overlap check (Simulation.check, physics.contact.Contact.overlaps): a free body that
overlaps another body or a wall by more than OVERLAP·δ stops the run with a diagnosis naming
both, their positions, the depth and the time, the last checkpoint kept; a contact within the
law's range does not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rigidsph.io.case import Case
from rigidsph.io.checkpoint import load_latest
from rigidsph.io.errors import SimulationError
from rigidsph.solver.runs import run_case
from rigidsph.solver.simulation import OVERLAP, Interrupted, Simulation
from tiny_cases import settle_toml

pytestmark = pytest.mark.usefixtures("one_numba_thread")

DX = 2.5e-4
R = 0.001
TWO = """\
[[bodies]]
name = "left"
shape = "disk"
radius = 0.001
center = [0.0025, 0.005]
density = 1250.0
{left}
[[bodies]]
name = "right"
shape = "disk"
radius = 0.001
center = [0.0055, 0.005]
density = 1250.0
"""


def _sim(tmp_path, left: str = "", **kw) -> Simulation:
    p = tmp_path / "two.toml"
    p.write_text(settle_toml(upper=(0.008, 0.008), bodies=TWO.format(left=left), **kw))
    return Simulation(Case.from_toml(p).resolved, tmp_path / "run")


def _body(sim: Simulation, name: str) -> int:
    return sim.system.solids.names.index(name)


def _set_gap(sim: Simulation, gap: float) -> None:
    """Move the right disk along x to surface gap ``gap`` from the left one."""
    sol = sim.system.solids
    sol.center[_body(sim, "right")] = sol.center[_body(sim, "left")] + np.array([2 * R + gap, 0])


def test_overlap_beyond_the_law_stops_naming_both_bodies(tmp_path):
    sim = _sim(tmp_path)
    sim.t, sim.step_count = 0.0125, 7
    _set_gap(sim, -0.3e-3)
    with pytest.raises(SimulationError) as err:
        sim.check()
    msg = str(err.value)
    for part in ("'left'", "'right'", "overlaps", "by 0.0003 m", "t = 0.0125 s", "step 7",
                 "(0.0025, 0.005) m", "(0.0042, 0.005) m", "checkpoint"):  # fmt: skip
        assert part in msg, (part, msg)


@pytest.mark.parametrize("gap", [2 * DX, 0.0, -0.9 * OVERLAP * DX])
def test_contact_within_the_law_passes(tmp_path, gap):
    sim = _sim(tmp_path)
    sim.step_count = 1  # not a step of the fluid-inside check (the fluid was not moved)
    _set_gap(sim, gap)
    sim.check()  # within ε, touching, or a shallow overlap the law pushes back


def test_overlap_with_a_box_wall_names_the_side(tmp_path):
    sim = _sim(tmp_path)
    sol = sim.system.solids
    sol.center[_body(sim, "left"), 1] = R - 0.2e-3  # 0.2 mm below the bottom wall's plane
    with pytest.raises(SimulationError) as err:
        sim.check()
    msg = str(err.value)
    assert "'left'" in msg and "the box side y = 0" in msg and "0.0002 m" in msg, msg


def test_a_run_stops_at_an_overlap_and_keeps_its_checkpoint(tmp_path):
    """A run interrupted after 12 steps (its checkpoint written), continued with the right disk
    moved 0.3 mm into the left one: the first step stops it with the diagnosis; the
    checkpoint stays, run.json says why."""
    p = tmp_path / "two.toml"
    p.write_text(settle_toml(upper=(0.008, 0.008), bodies=TWO.format(left="")))
    out = tmp_path / "run"
    with pytest.raises(Interrupted):
        run_case(Case.from_toml(p), out, threads=1, quiet=True, stop_after_steps=12)
    arrays, meta, _, _ = load_latest(out / "checkpoint.h5")
    before = (out / "checkpoint.h5").read_bytes()
    sim = Simulation(meta["case"], out)
    sim.restore(arrays, meta)
    _set_gap(sim, -0.3e-3)
    with pytest.raises(SimulationError, match=r"body 'left' at .* overlaps body 'right' at"):
        sim.run(quiet=True, resume_meta=meta)
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "overlaps" in info["error"]
    assert info["steps"] == 13
    assert (out / "checkpoint.h5").read_bytes() == before
