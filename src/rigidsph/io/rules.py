"""Checks that tie several keys of one section together, run after the section's keys are
converted (``rigidsph.io.validate.resolve_table``).

Each rule takes ``(r, raw, ctx, problems, warnings)``: the case resolved so far, the section
as given (its table, or its list of tables), the resolution context (``dim``, ``end``), the
:class:`~rigidsph.io.validate.Problems` collector and the warnings list. A rule records every
problem it finds and skips a check whose inputs are invalid (reported already).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

import numpy as np

from rigidsph.io.errors import CaseError
from rigidsph.io.expressions import compile_expression, evaluate_checked
from rigidsph.io.schema import AXES, SECTIONS, SUPPORTED_DIMENSIONS, sides
from rigidsph.io.validate import INVALID, Problems, ok


def check_dimension(dim: Any) -> CaseError | None:
    """The error of an unsupported ``case.dimension`` (every vector depends on it)."""
    if dim is INVALID or dim in SUPPORTED_DIMENSIONS:
        return None
    valid = " or ".join(str(d) for d in SUPPORTED_DIMENSIONS)
    return CaseError(f"must be {valid}", "case.dimension", dim)


def _only_in_2d(r: dict, ctx: dict, problems: Problems, section: str, instead: str) -> bool:
    """Report a 2-D-only section given in a 3-D case; True if it was (the section's other
    checks are then skipped)."""
    if ctx["dim"] == 2 or not r[section]:
        return False
    problems.report(
        f"is not available in {ctx['dim']}-D cases ({instead}; {len(r[section])} given)", section
    )
    return True


def _given(raw: Any, key: str) -> Any:
    """The value given for ``key`` in a raw table (None when absent)."""
    return raw.get(key) if isinstance(raw, dict) else None


def domain_rule(r: dict, raw: Any, ctx: dict, problems: Problems, warnings: list[str]) -> None:
    d = r["domain"]
    dim = ctx["dim"]
    lower, upper = d["lower"], d["upper"]
    if ok(lower, upper):
        for k in range(dim):
            if upper[k] <= lower[k]:
                problems.report(
                    f"must be > domain.lower componentwise ({AXES[k]}: {upper[k]:g} <= "
                    f"{lower[k]:g})",
                    "domain.upper",
                    upper,
                )
                break
    periodic, listed = d["periodic"], d["walls"]
    if not ok(periodic, listed):
        return
    names = sides(dim)
    walls: list[str] = []
    bad = False
    for s in listed:
        axis = names.index(s) // 2
        if s in walls:
            problems.report(f"side {s!r} is listed twice", "domain.walls", listed)
            bad = True
        elif periodic[axis]:
            problems.report(
                f"side {s!r} is on the periodic {AXES[axis]} axis and cannot carry a wall "
                f"(set domain.periodic[{axis}] = false or remove the wall)",
                "domain.walls",
                listed,
            )
            bad = True
        else:
            walls.append(s)
    for i, s in enumerate(names):
        if not periodic[i // 2] and s not in walls:
            problems.report(
                f"side {s!r} of the non-periodic {AXES[i // 2]} axis has no wall; open "
                f"boundaries are not supported (add {s!r} to domain.walls or make the axis "
                "periodic)",
                "domain.walls",
                listed,
            )
            bad = True
    d["walls"] = [s for s in names if s in walls]  # canonical order
    wv = d["wall_velocity"]
    if bad or not ok(wv):
        return
    raw_wv = _given(raw, "wall_velocity") or {}
    for side, vec in wv.items():
        key = f"domain.wall_velocity.{side}"
        if side not in walls:
            problems.report(
                f"side {side!r} has no wall (domain.walls = {d['walls']})", key, raw_wv[side]
            )
            continue
        axis = names.index(side) // 2
        if vec[axis] != 0.0:
            problems.report(
                f"a wall velocity must be tangential: its {AXES[axis]} component must be 0",
                key,
                vec,
            )


def curves_rule(r: dict, raw: Any, ctx: dict, problems: Problems, warnings: list[str]) -> None:
    if _only_in_2d(r, ctx, problems, "curves", "curves are 2-D walls; 3-D walls are box sides"):
        return
    lo, hi = r["domain"]["lower"], r["domain"]["upper"]
    box = ok(lo, hi)
    if box:
        lo, hi = np.asarray(lo), np.asarray(hi)
    for i, c in enumerate(r["curves"]):
        path = f"curves.{i}"
        if c["type"] == "polyline":
            pts = c.get("points", INVALID)
            if not ok(pts):
                continue
            p = np.asarray(pts)
            closed = c["closed"] is True
            seg = np.linalg.norm(np.diff(np.vstack([p, p[:1]]) if closed else p, axis=0), axis=1)
            if np.any(seg == 0.0):
                problems.report(
                    "has repeated consecutive points (a zero-length segment)",
                    f"{path}.points",
                    pts,
                )
            if box and (np.any(p < lo - 1e-12 * (hi - lo)) or np.any(p > hi + 1e-12 * (hi - lo))):
                problems.report("has points outside the domain box", f"{path}.points", pts)
        elif c["type"] == "arc":
            a0, a1 = c["start_angle"], c["end_angle"]
            if ok(a0, a1):
                span = abs(a1 - a0)
                if span == 0.0 or span > 2 * math.pi * (1 + 1e-12):
                    problems.report(
                        "end_angle - start_angle must be non-zero and at most 2 pi in magnitude",
                        f"{path}.end_angle",
                        a1,
                    )
            ce = c["center"]
            if box and ok(ce) and (np.any(np.asarray(ce) < lo) or np.any(np.asarray(ce) > hi)):
                problems.report("arc centre must lie inside the domain box", f"{path}.center", ce)


def bodies_rule(r: dict, raw: Any, ctx: dict, problems: Problems, warnings: list[str]) -> None:
    from rigidsph.physics.placement import body_shape
    from rigidsph.physics.shapes import rotation_matrix

    if _only_in_2d(r, ctx, problems, "bodies", "3-D rigid bodies are not supported yet"):
        return
    seen: dict[str, int] = {}
    entries = raw if isinstance(raw, list) else []
    for i, b in enumerate(r["bodies"]):
        path = f"bodies.{i}"
        given = entries[i] if i < len(entries) and isinstance(entries[i], dict) else {}
        name = b["name"]
        if ok(name):
            if name in seen:
                problems.report(
                    f"duplicate body name (also bodies.{seen[name]}); names must be unique",
                    f"{path}.name",
                    name,
                )
            else:
                seen[name] = i
        shape = b["shape"]
        size_keys = [k.name for k in BODIES.keys if k.only and k.only[0] == "shape" and k.name in b]
        if ok(shape) and size_keys:
            size = f"{path}.{size_keys[0]}"
            if ok(*(b[k] for k in size_keys)):
                try:
                    s = body_shape(b)
                except ArithmeticError:
                    problems.report(
                        f"is too large: the {shape}'s area or moment of inertia overflows",
                        size,
                        b[size_keys[0]],
                    )
                except ValueError as exc:
                    why = str(exc.__cause__ or exc)
                    # the size key the message names first (a capsule's length, ...)
                    at = min(size_keys, key=lambda k: (why.find(k) % (len(why) + 1), k))
                    problems.report(why, f"{path}.{at}", b[at])
                else:
                    off = np.asarray(s.offset, dtype=float)
                    far = float(np.linalg.norm(off)) > 1e-12 * float(s.bounding_radius)
                    if shape == "polygon" and far and ok(b["center"], b["angle"]):
                        # body frame = area centroid at the origin (rigidsph.physics.shapes)
                        b["vertices"] = (np.asarray(b["vertices"], dtype=float) - off).tolist()
                        turn = rotation_matrix(b["angle"]) @ off
                        b["center"] = (np.asarray(b["center"]) + turn).tolist()
                        warnings.append(
                            f"{size}: polygon vertices of body {name!r} re-centred on their area "
                            f"centroid; its centre is now {[float(f'{c:.12g}') for c in b['center']]}"
                        )
        _motion(b, given, path, ctx, problems)


def _motion(b: dict, given: dict, path: str, ctx: dict, problems: Problems) -> None:
    """The initial velocity of a fixed or prescribed body (0, or the prescribed motion at
    t = 0; a given one must equal it) and the prescribed motion finite on [0, end]."""
    motion = b["motion"]
    if motion not in ("fixed", "prescribed"):
        return
    dim = ctx["dim"]
    v0: Any = [0.0] * dim
    w0: Any = 0.0
    if motion == "prescribed":
        pv, pw = b["prescribed_velocity"], b["prescribed_angular_velocity"]
        end = ctx.get("end", INVALID)
        if ok(pv, pw) and ok(end):
            tt = np.linspace(0.0, end, 201)
            with problems.guard():
                for k, e in enumerate(pv):
                    evaluate_checked(
                        compile_expression(e, "", ("t",)), f"{path}.prescribed_velocity[{k}]", t=tt
                    )
                evaluate_checked(
                    compile_expression(pw, "", ("t",)), f"{path}.prescribed_angular_velocity", t=tt
                )
        if ok(pv, pw):
            v0 = [float(compile_expression(e, "", ("t",))(t=0.0)) for e in pv]
            w0 = float(compile_expression(pw, "", ("t",))(t=0.0))
        else:
            v0 = w0 = INVALID
    fixed = motion == "fixed"
    vel, om = b["velocity"], b["angular_velocity"]
    if ok(v0) and ok(vel) and given.get("velocity") is not None:
        what = "0 for a fixed body" if fixed else "prescribed_velocity at t = 0"
        if not np.allclose(vel, v0, rtol=1e-12, atol=1e-15):
            problems.report(f"must equal {what} ({v0}); leave it out", f"{path}.velocity", vel)
    if ok(w0) and ok(om) and given.get("angular_velocity") is not None:
        what = "0 for a fixed body" if fixed else "prescribed_angular_velocity at t = 0"
        if not math.isclose(om, w0, rel_tol=1e-12, abs_tol=1e-15):
            problems.report(
                f"must equal {what} ({w0}); leave it out", f"{path}.angular_velocity", om
            )
    b["velocity"] = [float(x) for x in v0] if ok(v0) else INVALID
    b["angular_velocity"] = float(w0) if ok(w0) else INVALID


def output_rule(r: dict, raw: Any, ctx: dict, problems: Problems, warnings: list[str]) -> None:
    interval, end = r["output"]["interval"], ctx.get("end", INVALID)
    if ok(interval, end) and interval > end:
        warnings.append(
            f"output.interval = {interval:g} s is longer than time.end = {end:g} s: bodies.csv "
            "will have very few rows"
        )


def reference_rule(r: dict, raw: Any, ctx: dict, problems: Problems, warnings: list[str]) -> None:
    ref = r["reference"]
    if ref is None:
        return
    body = ref["body"]
    if ok(body) and problems.clean("bodies"):
        names = [b["name"] for b in r["bodies"]]
        if body not in names:
            near = difflib.get_close_matches(body, names, n=1)
            dym = f"; did you mean {near[0]!r}?" if near else ""
            problems.report(
                f"names no body (bodies: {', '.join(names) or 'none'}){dym}",
                "reference.body",
                body,
            )
    t, values = ref["t"], ref["values"]
    if ok(t, values) and len(values) != len(t):
        problems.report(
            f"has {len(values)} values for {len(t)} times in reference.t",
            "reference.values",
            values,
        )


BODIES = SECTIONS["bodies"]

RULES = {
    "domain": domain_rule,
    "curves": curves_rule,
    "bodies": bodies_rule,
    "output": output_rule,
    "reference": reference_rule,
}
