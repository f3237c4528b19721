"""Force and torque on a body against an exact Stokes flow (docs/validation.md, forces on
bodies; the studies: ``python validation/body_forces.py couette`` and ``... array``).

Circular Couette flow: a disk of radius R1 = 2 mm turning at Ω = 1 rad/s inside a fixed
circular wall of radius R2 = 4 mm, Re = 0.4, at (R2 − R1)/δ = 12.5. Exact torque on the
rotor T = −4πμΩR1²R2²/(R2² − R1²), on the wall −T.

Tolerances from the convergence study (docs/validation.md): with the fitted surface
gradient (M20) the rotor torque is +0.25 % off at 12.5 spacings, +0.008 % at 25 and
+0.058 % at 37.5; the tolerance 0.5 % is twice the measured error at 12.5 and half the
1 % goal at that resolution. With the paper's B-corrected gradient the same run is −4.96 % off (first
order: −2.37 % at 25), so the test fails on the previous traction.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.usefixtures("one_numba_thread")

VALIDATION = Path(__file__).resolve().parents[1] / "validation"


@pytest.fixture(scope="module")
def study():
    sys.path.insert(0, str(VALIDATION))
    try:
        import body_forces

        yield body_forces
    finally:
        sys.path.remove(str(VALIDATION))


def test_couette_torque_within_half_a_percent(study):
    err = study.couette_torque(12.5, "fitted")
    print(f"rotor {100 * err['rotor']:+.3f} %, wall {100 * err['wall']:+.3f} %")
    assert abs(err["rotor"]) < 5e-3


def test_corrected_gradient_reproduces_the_first_order_torque(study):
    """The switch numerics.surface_gradient = "corrected" gives the paper's traction: the
    first-order torque error (measured −4.96 %; the window −6 % to −4 % holds it and
    excludes the fitted +0.25 %)."""
    err = study.couette_torque(12.5, "corrected")
    assert -0.06 < err["rotor"] < -0.04


def test_fluid_volume_is_the_region_it_fills(study):
    """M22: the fluid particles' volumes add up to the fluid's area (exact: L² − πR² for the
    periodic array, π(R2² − R1²) for the annulus) to 1e-3; the lattice's N δ^d alone falls
    short by 5.4 % in the array at D/δ = 12 (measured), which this tolerance rejects."""
    import math

    from rigidsph.io.case import Case
    from rigidsph.solver.system import build_system

    s = build_system(Case.from_dict(study.array_case(24, "fitted")).resolved)
    area = 0.004**2 * 0.8
    assert abs(s.vol[: s.nf].sum() / area - 1) < 1e-3
    assert s.nf * (0.004 / 24) ** 2 / area - 1 < -0.05  # what the lattice alone gives
    s = build_system(Case.from_dict(study.couette_case(12.5, "fitted")).resolved)
    assert abs(s.vol[: s.nf].sum() / (math.pi * (0.004**2 - 0.002**2)) - 1) < 1e-3


def test_exact_pressure_shares_of_the_container_drags(study):
    """The exact splits that validation/body_forces.py ``split`` and validation/sphere3d.py
    compare the traction's parts with (docs/validation.md): a cylinder translating at the
    centre of a cylindrical container of twice its radius, pressure 7/10 of the drag; a sphere
    in a spherical container of twice its radius, 0.4946; an unbounded sphere (λ → 0), 1/3
    (Stokes 1851: the pressure drag 2πμaU of 6πμaU)."""
    sys.path.insert(0, str(VALIDATION))
    try:
        import sphere3d
    finally:
        sys.path.remove(str(VALIDATION))
    assert abs(study.annulus_pressure_share(2.0) - 0.7) < 1e-12
    assert abs(sphere3d.pressure_share(0.5) - 0.4946236559) < 1e-9
    assert abs(sphere3d.pressure_share(1e-3) - 1 / 3) < 1e-8


@pytest.mark.parametrize("traction, normal_weight", [("flux", 0.5), ("stress", 1.0)])
def test_viscous_traction_forms(study, traction, normal_weight):
    """numerics.viscous_traction (M21): the viscous load is the tangential part plus the
    normal part 2μ(g·n)n Δs weighted by ½ ("flux", μ(∇V − W)·n) or 1 ("stress",
    μ(∇V + ∇Vᵀ)·n), to round-off, on the periodic array after 0.01 s."""
    sys.path.insert(0, str(VALIDATION))
    try:
        from traction_split import traction_parts
    finally:
        sys.path.remove(str(VALIDATION))
    from rigidsph.io.case import Case
    from rigidsph.solver.simulation import Simulation

    case = study.array_case(24, "fitted", end=0.01)
    case["numerics"]["viscous_traction"] = traction
    sim = Simulation(Case.from_dict(case).resolved, None)
    sim.advance(0.01)
    k = sim.system.solids.names.index("disk")
    parts = traction_parts(sim, k)
    viscous = sim.stepper.loads.force_viscous[k]
    expected = parts["tangential"] + normal_weight * parts["normal"]
    assert abs(parts["normal"][0]) > 1e-3 * abs(viscous[0])  # the two forms differ here
    assert abs(viscous - expected).max() < 1e-12 * abs(viscous).max()


def test_array_drag_balances_the_body_force_with_the_flux_traction(study):
    """The fixed periodic array at L/δ = 24 (D/δ = 12.1): the drag against the exact momentum
    balance Σ m g. Measured (``python validation/body_forces.py split``): +0.87 % with the
    flux traction (the default), +2.11 % with the Newtonian stress form, and between −0.22 %
    and +0.80 % (flux) over L/δ = 28–48. The tolerance 1.2 % is the largest flux error over
    L/δ = 24–48 with a margin of a third, and rejects the stress form."""
    err = study.array_drag(24, "fitted")
    print(f"balance {100 * err['balance']:+.2f} %, K {100 * err['sangani']:+.2f} %")
    assert abs(err["balance"]) < 0.012
