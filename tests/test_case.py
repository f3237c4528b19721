"""Case files: defaults, overrides, validation details (every problem in one pass) and safe
expressions. The schema and what derives from it: tests/test_schema.py."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from rigidsph import cli
from rigidsph.io.case import (
    SCHEMA,
    Case,
    apply_overrides,
    available_memory,
    estimate_flow_speed,
    estimate_particles,
    parse_override_value,
)
from rigidsph.io.errors import CaseError, CaseErrors
from rigidsph.io.expressions import compile_expression, evaluate_checked
from tiny_cases import base_case as base
from tiny_cases import with_

HERE = Path(__file__).parent
ROOT = HERE.parent
GOOD = HERE / "good_case.toml"
DOCS = ROOT / "docs" / "cases.md"
MANY = HERE / "bad_cases" / "many_problems.toml"


# ------------------------------------------------------------------------------------- defaults
def test_good_case_resolves_with_defaults():
    case = Case.from_toml(GOOD)
    r = case.resolved
    assert case.name == "good" and case.source == GOOD
    assert r["case"] == {
        "name": "good",
        "description": "test fixture: disk and ellipse settling past a half-disk obstacle",
        "dimension": 2,
    }
    assert r["domain"]["periodic"] == [False, False]
    assert r["domain"]["walls"] == ["left", "right", "bottom", "top"]
    assert r["domain"]["wall_velocity"] == {}
    assert r["curves"] == []
    f = r["fluid"]
    assert f["density"] == 1000.0 and isinstance(f["density"], float)
    assert f["background_pressure"] == 0.0
    assert f["body_force"] == [0.0, 0.0]
    assert f["initial_velocity"] == ["0", "0"] and f["initial_pressure"] == "0"
    assert r["gravity"] == {"acceleration": [0.0, -9.81], "in_fluid": False}
    assert r["resolution"] == {"dx": 2.5e-4, "h_factor": 2.6}
    assert r["time"] == {"end": 0.05, "cfl": 0.25, "dt": 0.0}
    assert r["numerics"] == {
        "boundary": "single_layer",
        "modified_continuity": True,
        "continuity_filter": 1.0,
        "shifting": True,
        "shifting_beta": 0.02,
        "shifting_walls": "full",
        "jitter": 0.05,
        "seed": 12345,
        "ghost_layers": 3,
        "resort_interval": 20,
        "neighbour_skin": 0.1,
        "volume_conservation": True,
        "wall_pressure_solid_neighbours": False,
        "surface_gradient": "fitted",
        "viscous_traction": "flux",
    }
    assert r["contact"] == {
        "enabled": True,
        "range": 3.0,
        "distance": 0.0,
        "stiffness": 0.0,
        "lubrication": False,
        "lubrication_gap": 2.0,
        "lubrication_min_gap": 0.01,
        "impact_barrier": True,
        "stop_gap": 2.0,
    }
    assert r["output"] == {
        "interval": 0.05 / 200,
        "snapshot_interval": 0.05 / 20,
        "checkpoint_interval": 0.05 / 10,
        "checkpoints_kept": 2,
        "plot": True,
        "format": "vtu",
        "body_history": "csv",
    }
    disk, ell, obst = r["bodies"]
    assert disk == {
        "name": "disk",
        "shape": "disk",
        "radius": 0.00125,
        "center": [0.012, 0.045],
        "angle": 0.0,
        "density": 1250.0,
        "motion": "free",
        "velocity": [0.0, 0.0],
        "angular_velocity": 0.0,
        "prescribed_velocity": None,
        "prescribed_angular_velocity": None,
    }
    assert ell["semi_axes"] == [0.002, 0.00125] and "radius" not in ell
    assert obst["motion"] == "fixed" and obst["density"] is None  # crosses the left wall: allowed
    assert r["reference"]["quantity"] == "vy" and r["reference"]["label"] == "Glowinski"
    assert case.warnings == []


def test_every_section_present_and_roundtrip():
    case = Case.from_toml(GOOD)
    assert set(case.resolved) == set(SCHEMA)
    again = Case.from_dict(case.resolved)
    assert again.resolved == case.resolved
    minimal = Case.from_dict(base())
    assert minimal.name == "case" and minimal.resolved["reference"] is None
    assert Case.from_dict(minimal.resolved).resolved == minimal.resolved
    assert Case.from_dict(base(), name="demo").name == "demo"


def test_ints_become_floats_and_defaults_follow_end():
    d = with_(base(), "time.end", 2)
    r = Case.from_dict(d).resolved
    assert r["time"]["end"] == 2.0 and isinstance(r["time"]["end"], float)
    assert r["output"]["interval"] == 0.01


def test_periodic_axis_gets_no_default_wall():
    d = base()
    d["domain"]["periodic"] = [True, False]
    d["bodies"] = []
    d["resolution"]["dx"] = 2.5e-4
    r = Case.from_dict(d).resolved
    assert r["domain"]["walls"] == ["bottom", "top"]


def test_couette_wall_velocity_and_prescribed_body():
    d = base()
    d["domain"]["wall_velocity"] = {"top": [1e-3, 0]}
    d["bodies"][0].update(motion="prescribed", prescribed_velocity=["0", "-0.01*(1-exp(-t/0.01))"])
    d["bodies"][0].pop("density")
    with pytest.raises(CaseError, match="bodies.0.density: missing required key"):
        Case.from_dict(d)
    d["bodies"][0]["density"] = 1100.0
    r = Case.from_dict(d).resolved
    assert r["domain"]["wall_velocity"] == {"top": [1e-3, 0.0]}
    b = r["bodies"][0]
    assert b["prescribed_angular_velocity"] == "0" and b["velocity"] == [0.0, 0.0]


def test_polygon_recentred_on_centroid():
    d = base()
    d["bodies"][0] = {
        "name": "tri",
        "shape": "polygon",
        "vertices": [[0.0, 0.0], [0.006, 0.0], [0.0, 0.006]],
        "center": [0.008, 0.03],
        "density": 1100.0,
    }
    case = Case.from_dict(d)
    b = case.resolved["bodies"][0]
    np.testing.assert_allclose(b["center"], [0.01, 0.032])
    np.testing.assert_allclose(np.mean(b["vertices"], axis=0), [0.0, 0.0], atol=1e-15)
    assert any("re-centred" in w for w in case.warnings)
    assert Case.from_dict(case.resolved).resolved == case.resolved


def test_half_disk_obstacle_on_wall_is_allowed():
    d = base()
    d["bodies"].append(
        {"name": "obst", "shape": "disk", "radius": 0.01, "center": [0.0, 0.02], "motion": "fixed"}
    )
    d["bodies"][0]["center"] = [0.01, 0.045]
    Case.from_dict(d)


def test_low_sound_speed_warns_between_5_and_10_U():
    d = with_(base(), "fluid.sound_speed", 0.6)  # U ~ 0.078 m/s
    case = Case.from_dict(d)
    assert any("below 10 U" in w for w in case.warnings)


def test_small_gap_warns():
    d = with_(base(), "bodies.0.center", [0.00125 + 1e-4, 0.04])
    case = Case.from_dict(d)
    assert any("left wall" in w for w in case.warnings)


def test_fixed_dt_below_limit_accepted():
    Case.from_dict(with_(base(), "time.dt", 1e-5))
    with pytest.raises(CaseError, match="time.dt"):
        Case.from_dict(with_(base(), "time.dt", 1e-3))


def test_bodies_overlap_across_periodic_boundary():
    d = base()
    d["domain"]["periodic"] = [True, False]
    d["bodies"][0]["center"] = [0.00125, 0.04]  # touches its periodic image partner
    d["bodies"].append(dict(d["bodies"][0], name="b", center=[0.01875, 0.04]))
    with pytest.raises(CaseError, match="overlaps"):
        Case.from_dict(d)


# ------------------------------------------------------------------------------------- overrides
def test_overrides_string_values_parsed_as_toml():
    case = Case.from_toml(GOOD, overrides={"resolution.dx": "2e-4", "time.end": 0.3})
    assert case.resolved["resolution"]["dx"] == 2e-4
    assert case.resolved["time"]["end"] == 0.3
    assert case.resolved["output"]["interval"] == pytest.approx(0.3 / 200)


def test_override_bodies_by_index_and_name():
    case = Case.from_toml(GOOD)
    c2 = case.with_overrides({"bodies.0.density": "1300", "bodies.ell.center": "[0.011, 0.034]"})
    assert c2.resolved["bodies"][0]["density"] == 1300.0
    assert c2.resolved["bodies"][1]["center"] == [0.011, 0.034]
    assert case.resolved["bodies"][0]["density"] == 1250.0  # original unchanged
    assert c2.name == "good" and c2.source == GOOD


def test_override_table_subkey_and_strings():
    d = apply_overrides(base(), {"domain.wall_velocity.top": "[1e-5, 0]", "case.name": "fine_run"})
    assert d["domain"]["wall_velocity"] == {"top": [1e-5, 0]}
    assert Case.from_dict(d).name == "fine_run"


@pytest.mark.parametrize(
    "key, message",
    [
        ("resolution.ddx", "did you mean resolution.dx"),
        ("fluids.viscosity", "did you mean [fluid]"),
        ("bodies.dsk.density", "did you mean 'disk'"),
        ("bodies.3.density", "only 1 bodies"),
        ("bodies.0.densty", "did you mean bodies.0.density"),
        ("fluid", "address a key"),
        ("resolution.dx.foo", "has no sub-keys"),
    ],
)
def test_bad_override_keys(key, message):
    with pytest.raises(CaseError) as err:
        Case.from_dict(base()).with_overrides({key: "1"})
    assert message in str(err.value) and key in str(err.value)


@pytest.mark.parametrize(
    "text, value",
    [
        ("2.5e-4", 2.5e-4),
        ("3", 3),
        ("true", True),
        ("[0.01, 0.04]", [0.01, 0.04]),
        ('"x"', "x"),
        (".5", 0.5),
        ("single_layer", "single_layer"),
        ("sin(2*pi*t)", "sin(2*pi*t)"),
    ],
)
def test_parse_override_value(text, value):
    assert parse_override_value(text) == value


# ------------------------------------------------------------------------------------- checks
@pytest.mark.parametrize(
    "path, value, message",
    [
        ("fluid.viscosity", True, "expected a number, got boolean"),
        ("fluid.density", -1.0, "must be > 0"),
        ("fluid.sound_speed", float("inf"), "finite"),
        ("time.cfl", 1.5, "must be in (0, 1]"),
        ("numerics.ghost_layers", 0, "must be in [1, 5]"),
        ("numerics.resort_interval", 0, "must be >= 1"),
        ("numerics.seed", -1, "must be in [0,"),
        ("contact.range", 0.0, "must be > 0"),
        ("contact.stiffness", -1.0, "must be >= 0"),
        ("contact.distance", -1e-4, "must be >= 0"),
        ("output.snapshot_interval", -1.0, "must be >= 0"),
        ("output.checkpoints_kept", 0, "must be >= 1"),
        ("output.checkpoints_kept", 1.5, "expected an integer, got number 1.5"),
        ("output.checkpoints_kept", True, "expected an integer"),
        ("domain.periodic", [True], "expected 2 booleans"),
        ("domain.walls", ["left", "left", "right", "top", "bottom"], "listed twice"),
        ("gravity.in_fluid", "yes", "expected true or false"),
        ("bodies.0.motion", "floating", "must be one of"),
        ("bodies.0.name", "1st", "must start with a letter"),
        ("bodies.0.velocity", [0.0, "1"], "bodies.0.velocity[1]"),
        ("case.name", "../evil", "plain file name"),
        ("fluid.initial_pressure", "1/0", "non-finite"),
        ("fluid.initial_velocity", ["9**9**9", "0"], "non-finite"),
    ],
)
def test_invalid_values(path, value, message):
    with pytest.raises(CaseError) as err:
        Case.from_dict(with_(base(), path, value))
    assert message in str(err.value)
    assert path.split(".")[0] in str(err.value)


def test_prescribed_fields_only_for_prescribed_bodies():
    with pytest.raises(CaseError, match="only for motion = 'prescribed'"):
        Case.from_dict(with_(base(), "bodies.0.prescribed_velocity", ["0", "0"]))
    d = with_(base(), "bodies.0.motion", "fixed")
    with pytest.raises(CaseError, match="must equal 0 for a fixed body"):
        Case.from_dict(with_(d, "bodies.0.velocity", [0.0, 1.0]))


def test_memory_check_uses_available_memory(monkeypatch):
    import rigidsph.io.case as case_mod

    assert available_memory() > 0
    monkeypatch.setattr(case_mod, "available_memory", lambda: 10 * 2**20)  # 10 MiB
    with pytest.raises(CaseError, match=r"about 1\.92e\+04 particles"):
        Case.from_dict(base())  # 19200 particles * 2 KB = 37.5 MiB


def test_flow_speed_estimates():
    r = Case.from_dict(base()).resolved
    u, origin = estimate_flow_speed(r)
    assert u == pytest.approx(math.sqrt(2 * 9.81 * 0.00125 * 0.25))
    assert "settling" in origin
    # plane Poiseuille (Morris et al. 1997): peak F L^2 / (8 nu) = 2.5e-5 m/s
    d = {
        "domain": {"lower": [0.0, 0.0], "upper": [1e-3, 1e-3], "periodic": [True, False]},
        "fluid": {"viscosity": 1e-3, "sound_speed": 5e-4, "body_force": [2e-4, 0.0]},
        "gravity": {"acceleration": [0.0, 0.0]},
        "resolution": {"dx": 2.5e-5},
        "time": {"end": 1.0},
    }
    u, origin = estimate_flow_speed(Case.from_dict(d).resolved)
    assert u == pytest.approx(2.5e-5) and "Poiseuille" in origin
    # Taylor-Green initial field
    d["domain"]["periodic"] = [True, True]
    d["fluid"]["body_force"] = [0.0, 0.0]
    d["fluid"]["initial_velocity"] = ["1e-4*sin(2*pi*x/1e-3)*cos(2*pi*y/1e-3)", "0"]
    u, origin = estimate_flow_speed(Case.from_dict(d).resolved)
    assert u == pytest.approx(1e-4, rel=1e-6) and "initial velocity" in origin


def test_particle_estimate():
    r = Case.from_dict(base()).resolved
    est = estimate_particles(r)
    box = 0.02 * 0.06 / 2.5e-4**2
    disk = math.pi * 0.00125**2 / 2.5e-4**2
    assert est["box"] == round(box)
    assert est["fluid"] == pytest.approx(box - disk, rel=2e-3)
    perim = 2 * (0.02 + 0.06) + 2 * math.pi * 0.00125
    assert est["boundary"] == pytest.approx(perim / 2.5e-4, rel=1e-3)


def test_docs_list_every_key():
    text = DOCS.read_text(encoding="utf-8")
    for section, keys in SCHEMA.items():
        assert re.search(rf"`\[+{section}\]+`", text), section
        for key in keys:
            assert f"`{key}`" in text, f"{section}.{key} is not documented"


# ------------------------------------------------------------------------------------- all problems
def _also(path: Path) -> list[str]:
    lines = path.read_text(encoding="utf-8").splitlines()
    return [ln[len("# also: ") :] for ln in lines if ln.startswith("# also: ")]


def test_every_problem_reported_in_one_pass():
    expected = _also(MANY)
    assert len(expected) == 7
    with pytest.raises(CaseErrors) as err:
        Case.from_toml(MANY)
    exc = err.value
    assert isinstance(exc, CaseError) and len(exc.errors) == len(expected)
    text = str(exc)
    assert text.startswith(f"{MANY}: 7 problems:\n")
    for line in expected:
        assert line in text, line
    # each problem is a CaseError naming its key (and its value where there is one)
    keys = [e.key for e in exc.errors]
    assert "fluid.viscosity" in keys and "reference.body" in keys and "resolution.dx" in keys
    assert all(e.source is None for e in exc.errors) and exc.source == str(MANY)


def test_every_problem_reported_by_the_cli(capsys):
    rc = cli.main(["info", str(MANY)])
    _, err = capsys.readouterr()
    assert rc == 2 and err.startswith("error: ") and "Traceback" not in err
    for line in _also(MANY):
        assert line in err


def test_one_problem_reads_as_before():
    with pytest.raises(CaseError) as err:
        Case.from_dict(with_(base(), "fluid.viscosity", -0.01))
    assert not isinstance(err.value, CaseErrors)
    assert str(err.value) == "fluid.viscosity = -0.01: must be > 0 (Pa s)"


def test_checks_that_need_a_bad_key_are_skipped():
    # a bad box: no "missing"/"outside the box" noise from the bodies, the dx checks or speeds
    d = with_(base(), "domain.upper", [0.0, 0.06])
    with pytest.raises(CaseError) as err:
        Case.from_dict(d)
    assert "must be > domain.lower" in str(err.value) and not isinstance(err.value, CaseErrors)
    # an unsupported dimension: nothing else is checked (every vector depends on it)
    d = with_(base(), "case.dimension", 4)
    d["fluid"]["viscosity"] = -1.0
    with pytest.raises(CaseError) as err:
        Case.from_dict(d)
    assert str(err.value) == "case.dimension = 4: must be 2 or 3"


def test_a_2d_case_read_as_3d_names_every_short_vector():
    # every vector of the 2-D base case is one number short in 3-D; each is named, with
    # the axes it needs, and the body's 2-D shape is refused in the same pass
    d = with_(base(), "case.dimension", 3)
    with pytest.raises(CaseErrors) as err:
        Case.from_dict(d)
    msg = str(err.value)
    assert "domain.lower = [0.0, 0.0]: expected 3 numbers [x, y, z], got 2" in msg
    assert "domain.upper = [0.02, 0.06]: expected 3 numbers [x, y, z], got 2" in msg
    assert "bodies.0.center = [0.01, 0.04]: expected 3 numbers [x, y, z], got 2" in msg
    assert "bodies.0.shape = 'disk': 'disk' is a 2-D shape; a 3-D case takes" in msg


def test_all_bad_overrides_reported_together():
    with pytest.raises(CaseErrors) as err:
        Case.from_dict(base()).with_overrides({"resolution.ddx": "1", "bodies.dsk.density": "2"})
    text = str(err.value)
    assert "did you mean resolution.dx" in text and "did you mean 'disk'" in text


# ------------------------------------------------------------------------------------- expressions
def test_expression_vectorised():
    f = compile_expression("1e-3*sin(2*pi*x)*cos(2*pi*y) + t**2 - abs(-z)", "k")
    x = np.linspace(0, 1, 7)
    y = np.linspace(0, 1, 7)[:, None]
    out = f(x=x, y=y, t=0.5)
    assert out.shape == (7, 7)
    np.testing.assert_allclose(
        out, 1e-3 * np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y) + 0.25, rtol=0, atol=1e-15
    )
    g = compile_expression("0", "k")
    assert g.is_constant and g(x=np.zeros((3, 4))).shape == (3, 4)
    h = compile_expression(2.5, "k", ("t",))
    assert h(t=np.arange(3)).tolist() == [2.5, 2.5, 2.5]
    assert compile_expression("sqrt(exp(log(tanh(1.0))))+tan(0)", "k")() == pytest.approx(
        math.sqrt(math.tanh(1.0))
    )
    assert compile_expression("-(+t)", "k", ("t",)).names == frozenset({"t"})


@pytest.mark.parametrize(
    "text, token",
    [
        ("__import__('os').system('true')", "__import__"),
        ("x.real", "x.real"),
        ("x[0]", "x[0]"),
        ("x if t else y", "x if t else y"),
        ("lambda: 0", "lambda"),
        ("1 < 2", "1 < 2"),
        ("sin(x, y)", "sin(x, y)"),
        ("sin(x=1)", "sin(x=1)"),
        ("'a'", "'a'"),
        ("True", "True"),
        ("1j", "1j"),
        ("x // 2", "//"),
        ("x % 2", "%"),
        ("~1", "~"),
        ("exp", "exp"),
        ("foo + 1", "foo"),
        ("[1, 2]", "[1, 2]"),
        ("", "empty"),
        ("sin(", "not a valid expression"),
        ("e", "'e'"),
    ],
)
def test_expression_rejected(text, token):
    with pytest.raises(CaseError) as err:
        compile_expression(text, "fluid.initial_pressure")
    msg = str(err.value)
    assert "fluid.initial_pressure" in msg and token in msg


def test_expression_variables_restricted_and_checked():
    with pytest.raises(CaseError, match="variable 'y' is not allowed here"):
        compile_expression("y*t", "bodies.0.prescribed_angular_velocity", ("t",))
    with pytest.raises(CaseError, match="non-finite"):
        evaluate_checked(compile_expression("log(t)", "k", ("t",)), "k", t=np.array([0.0, 1.0]))
    with pytest.raises(CaseError, match="expected an expression string"):
        compile_expression(True, "k")
    assert np.isinf(compile_expression("9**9**9", "k")())  # no big-integer hang


def test_z_is_not_a_variable_of_a_2d_case():
    with pytest.raises(CaseError) as err:
        Case.from_dict(with_(base(), "fluid.initial_pressure", "2*z"))
    assert str(err.value) == (
        "fluid.initial_pressure = '2*z': variable 'z' is not allowed here (allowed: x, y, t)"
    )
