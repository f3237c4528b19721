"""3-D case files: the bundled 3-D cases resolve, and every 2-D check gives the same quality of
message in 3-D (the key, the value, what would be valid)."""

from __future__ import annotations

import pytest

from rigidsph.io.case import Case, bundled_case_file
from rigidsph.io.errors import CaseError


def _duct(overrides: dict) -> Case:
    return Case.from_toml(bundled_case_file("duct"), overrides=overrides)


@pytest.mark.parametrize("name", ["duct", "beltrami"])
def test_bundled_3d_cases_resolve(name):
    r = Case.from_toml(bundled_case_file(name)).resolved
    assert r["case"]["dimension"] == 3
    assert len(r["domain"]["lower"]) == len(r["domain"]["upper"]) == 3
    assert len(r["fluid"]["initial_velocity"]) == 3


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        (
            "domain.walls",
            ["bottom", "top", "left"],
            "side 'left' is on the periodic x axis and cannot carry a wall",
        ),
        (
            "domain.walls",
            ["bottom", "top", "back"],
            "side 'front' of the non-periodic z axis has no wall",
        ),
        (
            "domain.wall_velocity",
            {"front": [0.0, 0.0, 1e-5]},
            "domain.wall_velocity.front = [0.0, 0.0, 1e-05]: a wall velocity must be "
            "tangential: its z component must be 0",
        ),
        (
            "fluid.body_force",
            [1.0, 0.0],
            "fluid.body_force = [1.0, 0.0]: expected 3 numbers [x, y, z], got 2",
        ),
        (
            "domain.periodic",
            [True, False],
            "domain.periodic = [True, False]: expected 3 booleans (one per axis), got 2",
        ),
        (
            "fluid.initial_velocity",
            ["w", "0", "0"],
            "fluid.initial_velocity[0] = 'w': unknown name 'w' (allowed names: x, y, z, t, pi)",
        ),
        (
            "resolution.dx",
            3e-4,
            "is too coarse: the domain is only 3.33 dx across the z axis (need at least 8, "
            "dx <= 0.000125 m)",
        ),
    ],
)
def test_3d_errors_name_key_value_and_what_is_valid(key, value, message):
    with pytest.raises(CaseError) as err:
        _duct({key: value})
    assert message in str(err.value)


def test_back_and_front_are_not_sides_of_a_2d_box():
    with pytest.raises(CaseError) as err:
        Case.from_toml(
            bundled_case_file("poiseuille"), overrides={"domain.walls": ["bottom", "top", "front"]}
        )
    assert str(err.value).endswith(
        "domain.walls[2] = 'front': must be one of 'left', 'right', 'bottom', 'top'"
    )


def test_3d_single_layer_under_gravity_warns_of_the_known_instability():
    # docs/validation.md, "Hydrostatic tank in 3-D": the mode grows ×1.007 per step at 10³
    tank = {
        "case.dimension": 3,
        "domain.lower": [0.0, 0.0, 0.0],
        "domain.upper": [0.01, 0.01, 0.01],
        "gravity.acceleration": [0.0, -9.81, 0.0],
        "resolution.dx": 1e-3,
    }

    def warned(overrides: dict) -> bool:
        case = Case.from_toml(bundled_case_file("hydrostatic"), overrides=tank | overrides)
        return any("3-D single-layer walls have a mode that grows" in w for w in case.warnings)

    assert warned({})
    assert warned({"numerics.continuity_filter": 4.0})  # the setting is both keys
    assert not warned({"numerics.boundary": "static_ghost"})
    # the setting that holds the tank at rest (python validation/tank3d_mode.py --filter)
    assert not warned({"numerics.continuity_filter": 4.0, "resolution.h_factor": 2.3})
    assert not any("grows" in w for w in _duct({}).warnings)  # no gravity
