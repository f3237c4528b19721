"""Plots of a run folder, as matplotlib figures.

Every function builds a :class:`matplotlib.figure.Figure` through matplotlib's object API and
returns it: nothing here imports ``pyplot`` or changes the user's backend, so the figures show
in a notebook as they are and need no display to be saved (PNG through Agg).

``plot_run(out_dir)`` reads ``bodies.csv`` and ``run.json`` (whose ``"case"`` key holds the resolved
case, and ``"case"."reference"`` optional published data) and returns the figures by file name;
with ``save=True`` (the default: ``rigidsph plot`` and the end of a run) it writes them into
``out_dir/plots/``:

* ``trajectories.png`` — y against x for every body, with the domain box, curves and the bodies'
  initial outlines (this and the next two only where the run has bodies);
* ``velocities.png`` — vx, vy and omega against t per moving body; the reference data, when present, as
  markers on the panel of its quantity (an extra panel when the quantity is not one of these),
  labelled with ``reference.label`` (the publication; ``reference.source`` is not drawn);
* ``forces.png`` — fx, fy and torque against t per body (total solid, pressure part dashed,
  viscous part dotted);
* ``pressure_last.png`` and ``speed_last.png`` — the last particle snapshot, if any (VTU or the
  last step of a VTKHDF series), coloured by pressure and by |velocity| (:func:`plot_snapshot`);
  in 3-D two plane sections through the middle of the domain, the cross-section normal to the
  mean flow and the plane along it (:func:`section_planes`, :func:`section_mask`).

Every axis is labelled with its unit (:func:`column_label`); legends are placed inside their axes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from rigidsph.io.output import AXES, last_snapshot, read_body_history, read_run_json, read_snapshot

FIELD_ALIASES = {
    "pressure": ("pressure", "p", "P"),
    "velocity": ("velocity", "v", "vel", "V", "u"),
    "density": ("density", "rho"),
    "kind": ("kind", "type", "tag"),
}
FIELD_LABELS = {
    "pressure": "pressure [Pa]",
    "speed": "|velocity| [m/s]",
    "velocity": "|velocity| [m/s]",
    "density": "density [kg/m³]",
    "solid": "solid index [–]",
    "kind": "kind [–]",
}
DPI = 120


def _figure(figsize: tuple[float, float]):
    """A figure of matplotlib's object API (no pyplot, no backend switch)."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def column_label(column: str, dim: int = 2) -> str:
    """Axis label of a bodies.csv column with its unit, e.g. ``vy [m/s]``, ``fx [N/m]`` (2-D:
    forces per unit depth) or ``torque [N]`` (2-D: N·m per m of depth)."""
    base = column.split("_")[0]
    if column == "time":
        return "t [s]"
    if base in ("x", "y", "z"):
        unit = "m"
    elif base == "theta":
        unit = "rad"
    elif base in ("qw", "qx", "qy", "qz"):
        unit = "–"
    elif base in ("vx", "vy", "vz"):
        unit = "m/s"
    elif base in ("omega", "wx", "wy", "wz"):
        unit = "rad/s"
    elif base in ("fx", "fy", "fz"):
        unit = "N/m" if dim == 2 else "N"
    elif base in ("torque", "tx", "ty", "tz"):
        unit = "N" if dim == 2 else "N·m"
    else:
        unit = "–"
    return f"{column} [{unit}]"


def _find(data: dict, name: str) -> Any:
    for alias in FIELD_ALIASES.get(name, (name,)):
        if alias in data:
            return data[alias]
    return None


def _fluid_mask(pdata: dict, n: int) -> np.ndarray:
    """Fluid particles: ``solid < 0`` (solver convention: solid index, −1 for fluid), else
    ``kind == 0``; all particles when neither field exists."""
    if "solid" in pdata:
        return np.asarray(pdata["solid"]).ravel() < 0
    kind = _find(pdata, "kind")
    if kind is not None:
        return np.asarray(kind).ravel() == 0
    return np.ones(n, dtype=bool)


def _draw_domain(ax, case: dict | None) -> None:
    if not case:
        return
    from matplotlib.patches import Rectangle

    dom = case.get("domain", {})
    lo, hi = dom.get("lower"), dom.get("upper")
    if lo and hi and len(lo) >= 2:
        ax.add_patch(
            Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, color="k", lw=1.0)
        )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    for c in case.get("curves", []) or []:
        if c.get("type") == "polyline":
            p = np.asarray(c["points"], dtype=float)
            if c.get("closed"):
                p = np.vstack([p, p[:1]])
            ax.plot(p[:, 0], p[:, 1], "k-", lw=1.0)
        elif c.get("type") == "arc":
            th = np.linspace(c["start_angle"], c["end_angle"], 100)
            ax.plot(
                c["center"][0] + c["radius"] * np.cos(th),
                c["center"][1] + c["radius"] * np.sin(th),
                "k-",
                lw=1.0,
            )


def _body_outline(body: dict, axes: tuple[int, int] = (0, 1)) -> np.ndarray | None:
    """The closed outline of a body of the case (world frame), from its shape
    (physics.shapes: the same geometry the solver lays its particles on); in 3-D the outline
    of its projection on the plane of ``axes`` (the convex hull of its surface points)."""
    from ..physics.shapes import make_shape, to_world

    try:
        shp = make_shape(body)
        if shp.dim == 2:
            pts = shp.boundary_polygon(200)
            pts = np.vstack([pts, pts[:1]])
            return to_world(
                pts, np.asarray(body["center"][:2], float), float(body.get("angle", 0.0))
            )
        from scipy.spatial import ConvexHull

        pts = shp.boundary_points(shp.bounding_radius / 12.0)
        world = to_world(pts, np.asarray(body["center"], float), np.asarray(body["orientation"]))
        plane = world[:, list(axes)]
        ring = plane[ConvexHull(plane).vertices]
        return np.vstack([ring, ring[:1]])
    except (KeyError, TypeError, ValueError, ImportError):
        return None


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG (Agg, whatever the user's backend); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    return path


def _reference(case: dict | None) -> dict | None:
    ref = (case or {}).get("reference")
    if isinstance(ref, dict) and ref.get("t") and ref.get("values"):
        return ref
    return None


def _ref_label(ref: dict, moving: int) -> str:
    """The legend of the reference data: its label, which names the publication. The
    ``source`` (where the numbers were read: a figure, a file of an old version) is recorded
    in run.json, not drawn."""
    label = ref.get("label") or "reference"
    body = ref.get("body")
    return f"{label}, {body}" if body and moving > 1 else label


def _dim(case: dict | None) -> int:
    return int(((case or {}).get("case") or {}).get("dimension", 2))


def _legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="x-small", framealpha=0.8, **kw)


def _read_run(out_dir: Path) -> tuple[dict, dict | None]:
    csv_path = out_dir / "bodies.csv"
    if not csv_path.exists() and not (out_dir / "bodies.h5").exists():
        raise FileNotFoundError(f"{csv_path} not found (is {out_dir} a run folder?)")
    data = read_body_history(out_dir)  # bodies.h5 where the run wrote it, else bodies.csv
    run_json = out_dir / "run.json"
    info = read_run_json(run_json) if run_json.exists() else {}
    case = info.get("case") if isinstance(info, dict) else None
    return data, case


def trajectories_figure(data: dict, case: dict | None = None):
    """y against x for every body (``data``: :func:`~rigidsph.io.output.read_body_history`),
    with the domain box, its curves and the bodies' initial outlines; in 3-D the paths
    projected on the x–z and y–z planes."""
    from matplotlib.ticker import MaxNLocator

    bodies_cfg = {b.get("name"): b for b in (case or {}).get("bodies", []) or []}
    if _dim(case) == 3:
        return _trajectories_3d(data, case, bodies_cfg)
    fig = _figure((5, 6))
    ax = fig.subplots()
    _draw_domain(ax, case)
    for name, cols in data.items():
        (line,) = ax.plot(cols["x"], cols["y"], "-", lw=1.2, label=name)
        if len(cols["x"]):
            ax.plot(cols["x"][-1], cols["y"][-1], "o", color=line.get_color(), ms=3)
        outline = _body_outline(bodies_cfg.get(name, {}))
        if outline is not None:
            ax.plot(outline[:, 0], outline[:, 1], ":", color=line.get_color(), lw=0.8)
    ax.set_aspect("equal")
    ax.xaxis.set_major_locator(MaxNLocator(3, steps=[1, 2, 5, 10]))  # narrow channels
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("trajectories")
    _legend(ax)
    fig.tight_layout()
    return fig


def _trajectories_3d(data: dict, case: dict | None, bodies_cfg: dict):
    fig = _figure((8, 6))
    axes = fig.subplots(1, 2)
    dom = (case or {}).get("domain") or {}
    lo, hi = dom.get("lower"), dom.get("upper")
    for ax, (a, b) in zip(axes, ((0, 2), (1, 2)), strict=True):
        if lo and hi:
            from matplotlib.patches import Rectangle

            ax.add_patch(
                Rectangle((lo[a], lo[b]), hi[a] - lo[a], hi[b] - lo[b], fill=False, color="k")
            )
        for name, cols in data.items():
            u, w = cols["xyz"[a]], cols["xyz"[b]]
            (line,) = ax.plot(u, w, "-", lw=1.2, label=name)
            if len(u):
                ax.plot(u[-1], w[-1], "o", color=line.get_color(), ms=3)
            outline = _body_outline(bodies_cfg.get(name, {}), (a, b))
            if outline is not None:
                ax.plot(outline[:, 0], outline[:, 1], ":", color=line.get_color(), lw=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{'xyz'[a]} [m]")
        ax.set_ylabel(f"{'xyz'[b]} [m]")
    axes[0].set_title("trajectories (x–z)")
    axes[1].set_title("trajectories (y–z)")
    _legend(axes[0])
    fig.tight_layout()
    return fig


def velocities_figure(data: dict, case: dict | None = None):
    """vx, vy and omega (3-D: vx, vy, vz, wx, wy, wz) against t per moving body (fixed bodies left out), with the case's
    reference data on the panel of its quantity (an extra panel for another column)."""
    dim = _dim(case)
    ref = _reference(case)
    bodies_cfg = {b.get("name"): b for b in (case or {}).get("bodies", []) or []}
    fixed = {n for n, b in bodies_cfg.items() if b.get("motion") == "fixed"}
    moving = [n for n in data if n not in fixed]
    quantities = ["vx", "vy", "omega"] if dim == 2 else ["vx", "vy", "vz", "wx", "wy", "wz"]
    if ref and ref.get("quantity") not in quantities:
        quantities.append(ref["quantity"])
    fig = _figure((7, 2.3 * len(quantities)))
    axes = np.atleast_1d(fig.subplots(len(quantities), 1, sharex=True))
    for i, (ax, q) in enumerate(zip(axes, quantities, strict=True)):
        for name in moving:
            cols = data[name]
            if q in cols:
                # the bodies are named once, in the first panel (same colours below)
                ax.plot(cols["time"], cols[q], "-", lw=1.2, label=name if i == 0 else None)
        if ref and ref.get("quantity") == q:
            ax.plot(
                ref["t"],
                ref["values"],
                "o",
                mfc="none",
                color="k",
                ms=4,
                label=_ref_label(ref, len(moving)),
            )
        ax.set_ylabel(column_label(q, dim))
        ax.grid(alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def forces_figure(data: dict, case: dict | None = None):
    """fx, fy and torque (3-D: fx, fy, fz, tx, ty, tz) against t per body: the total on the solid (solid line), its
    pressure part (dashed) and its viscous part (dotted)."""
    from matplotlib.lines import Line2D

    dim = _dim(case)
    comps = ["fx", "fy", "torque"] if dim == 2 else ["fx", "fy", "fz", "tx", "ty", "tz"]
    fig = _figure((7, 2.3 * len(comps)))
    axes = fig.subplots(len(comps), 1, sharex=True)
    for i, (ax, q) in enumerate(zip(axes, comps, strict=True)):
        parts = set()
        for name, cols in data.items():
            if q not in cols:
                continue
            (line,) = ax.plot(cols["time"], cols[q], "-", lw=1.2, label=name if i == 0 else None)
            for suffix, style in (("pressure", "--"), ("viscous", ":")):
                key = f"{q}_{suffix}"
                if key in cols:
                    parts.add((suffix, style))
                    ax.plot(cols["time"], cols[key], style, color=line.get_color(), lw=0.9)
        ax.set_ylabel(column_label(q, dim))
        ax.grid(alpha=0.3)
        if i == 0 and data:
            handles, labels = ax.get_legend_handles_labels()
            for suffix, style in sorted(parts, reverse=True):
                handles.append(Line2D([], [], color="0.3", ls=style, lw=0.9))
                labels.append(f"{suffix} part")
            ax.legend(handles, labels, loc="best", fontsize="x-small", framealpha=0.8, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def plot_run(out_dir: str | os.PathLike, save: bool = True) -> dict:
    """The plots of a run folder: ``{file name: Figure}`` (``trajectories.png``,
    ``velocities.png``, ``forces.png`` when the run has bodies, and ``pressure_last.png``,
    ``speed_last.png`` when it has snapshots). With ``save`` each is also written to ``out_dir/plots/<file name>``."""
    out_dir = Path(out_dir)
    data, case = _read_run(out_dir)
    figures = {}
    if data:  # a run without bodies has no body plots
        figures["trajectories.png"] = trajectories_figure(data, case)
        figures["velocities.png"] = velocities_figure(data, case)
        figures["forces.png"] = forces_figure(data, case)
    snap = last_snapshot(out_dir)
    if snap is not None:
        figures["pressure_last.png"] = snapshot_figure(snap, "pressure", case=case)
        figures["speed_last.png"] = snapshot_figure(snap, "speed", case=case)
    if save:
        for name, fig in figures.items():
            save_figure(fig, out_dir / "plots" / name)
    return figures


def plot_snapshot(
    vtu_path: str | os.PathLike,
    field: str,
    png_path: str | os.PathLike | None = None,
    case: dict | None = None,
    step: int | None = None,
):
    """:func:`snapshot_figure`, also written to ``png_path`` when given; returns the Figure."""
    fig = snapshot_figure(vtu_path, field, case=case, step=step)
    if png_path is not None:
        save_figure(fig, png_path)
    return fig


def _field_values(pdata: dict, field: str, where: str | os.PathLike) -> np.ndarray:
    """The values to colour by: ``field`` (a vector field by its magnitude) or ``"speed"``."""
    if field == "speed" and "speed" in pdata:
        return np.asarray(pdata["speed"], dtype=float).ravel()
    if field == "speed":
        v = _find(pdata, "velocity")
        if v is None:
            raise KeyError(f"{where}: no velocity field for 'speed' (have {sorted(pdata)})")
        return np.linalg.norm(np.atleast_2d(np.asarray(v, dtype=float).T).T, axis=1)
    v = _find(pdata, field)
    if v is None:
        raise KeyError(f"{where}: no field {field!r} (have {sorted(pdata)})")
    v = np.asarray(v, dtype=float)
    return np.linalg.norm(v, axis=1) if v.ndim == 2 else v


def snapshot_figure(
    vtu_path: str | os.PathLike,
    field: str,
    case: dict | None = None,
    step: int | None = None,
):
    """Scatter plot of a snapshot coloured by ``field``; returns the Figure.

    ``vtu_path`` is a VTU file or a VTKHDF series (``step``: its step, the last by default).
    ``field`` is a point-data name (``pressure``, ``density``, ...; a vector field is shown by its
    magnitude) or ``"speed"`` for |velocity|. Boundary particles (``solid`` >= 0, or ``kind`` != 0)
    are drawn as small grey dots. The snapshot time goes in the title. A 3-D snapshot
    (``case.dimension = 3``, or points off the plane z = 0) is shown as two plane sections
    (:func:`_sections_figure`).
    """
    data = read_snapshot(vtu_path, step)
    pdata = data.point_data
    values = _field_values(pdata, field, vtu_path)
    fluid = _fluid_mask(pdata, len(data.points))
    z = data.points[:, 2]
    dim = _dim(case) if case else (3 if z.size and np.ptp(z) > 0 else 2)
    if dim == 3:
        return _sections_figure(data.points, pdata, values, fluid, data.time, field, case)
    pts = data.points[:, :2]
    time = data.time

    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if case and case.get("domain"):
        lo = np.minimum(lo, case["domain"]["lower"][:2])
        hi = np.maximum(hi, case["domain"]["upper"][:2])
    ext = np.maximum(hi - lo, 1e-300)
    aspect = float(ext[1] / ext[0])
    width = 6.0
    height = float(np.clip(width * aspect * 0.85, 3.0, 10.0))
    fig = _figure((width, height))
    ax = fig.subplots()
    # marker area so that particles roughly tile the axes
    n = max(1, int(fluid.sum()))
    axes_w_pts = 0.75 * width * 72.0
    spacing_pts = axes_w_pts * np.sqrt(ext[0] * ext[1] / n) / ext[0]
    size = float(np.clip(spacing_pts**2, 0.05, 40.0))
    if (~fluid).any():
        ax.scatter(pts[~fluid, 0], pts[~fluid, 1], s=size * 0.5, c="0.5", marker=".", lw=0)
    sc = ax.scatter(
        pts[fluid, 0], pts[fluid, 1], s=size, c=values[fluid], cmap="viridis", marker="s", lw=0
    )
    _draw_domain(ax, case)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="5%", pad=0.1)
    fig.colorbar(sc, cax=cax, label=FIELD_LABELS.get(field, f"{field} [–]"))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    label = "|velocity|" if field == "speed" else field
    ax.set_title(f"{label} at t = {time:.4g} s" if time is not None else label)
    fig.tight_layout()
    return fig


def flow_axis(pdata: dict, fluid: np.ndarray, case: dict | None = None) -> int:
    """The axis of the mean flow of a 3-D snapshot: that of the largest mean fluid velocity
    component where the mean flow is at least a tenth of the mean speed, else that of the
    largest component of ``fluid.body_force``, else x (0)."""
    v = _find(pdata, "velocity")
    if v is not None and fluid.any():
        v = np.asarray(v, dtype=float)[fluid][:, :3]
        mean = np.abs(v.mean(axis=0))
        speed = float(np.linalg.norm(v, axis=1).mean())
        if speed > 0 and mean.max() >= 0.1 * speed:
            return int(np.argmax(mean))
    force = ((case or {}).get("fluid") or {}).get("body_force")
    if force is not None and np.any(np.asarray(force, dtype=float) != 0):
        return int(np.argmax(np.abs(np.asarray(force, dtype=float)[:3])))
    return 0


def section_planes(axis: int) -> list[tuple[int, int, int]]:
    """The two sections of a 3-D snapshot whose mean flow is along ``axis``, as (horizontal
    axis, vertical axis, normal axis): the cross-section normal to the flow, then the plane
    of the flow and the lowest other axis (flow along x: the y–z plane, then x–y)."""
    others = [a for a in range(3) if a != axis]
    longitudinal = sorted((axis, others[0]))
    return [(others[0], others[1], axis), (longitudinal[0], longitudinal[1], others[1])]


def section_mask(
    pts: np.ndarray, normal: int, fluid: np.ndarray, dx: float, centre: float
) -> tuple[np.ndarray, float]:
    """The particles of the slab |x_normal − c| < dx/2, with ``c`` the ``normal`` coordinate
    of the fluid particle nearest to ``centre`` (one lattice layer, not the two beside a
    mid-plane that falls between layers); returns (mask, c)."""
    coord = pts[:, normal]
    ref = coord[fluid] if fluid.any() else coord
    c = float(ref[np.argmin(np.abs(ref - centre))]) if len(ref) else float(centre)
    return np.abs(coord - c) < 0.5 * dx, c


def _sections_figure(pts, pdata, values, fluid, time, field, case):
    """A 3-D snapshot as two plane sections side by side, each the particles of a slab one
    spacing thick (:func:`section_mask`) through the middle of the domain: the cross-section
    normal to the mean flow (:func:`flow_axis`; a duct along x: the y–z plane at mid-x) and the
    plane along it (x–y at mid-z), on one colour scale. Lengths in mm where the domain is
    smaller than 0.1 m, else in m."""
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    dom = (case or {}).get("domain") or {}
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if len(dom.get("lower") or []) == 3 and len(dom.get("upper") or []) == 3:
        lo = np.minimum(lo, dom["lower"])
        hi = np.maximum(hi, dom["upper"])
    ext = np.maximum(hi - lo, 1e-300)
    dx = ((case or {}).get("resolution") or {}).get("dx")
    if not dx:
        dx = float(np.prod(ext) / max(1, int(fluid.sum()))) ** (1.0 / 3.0)
    unit, scale = ("mm", 1e3) if ext.max() < 0.1 else ("m", 1.0)
    planes = section_planes(flow_axis(pdata, fluid, case))
    ratios = [float(np.clip(ext[h] / ext[v], 0.2, 5.0)) for h, v, _ in planes]
    height = 4.2
    width = float(np.clip(height * 0.8 * sum(ratios) + 1.6, 6.0, 14.0))
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(1, 2, width_ratios=ratios)
    masks = [section_mask(pts, nrm, fluid, dx, 0.5 * (lo[nrm] + hi[nrm])) for *_, nrm in planes]
    shown = np.concatenate([values[m & fluid] for m, _ in masks])
    vmin, vmax = (float(shown.min()), float(shown.max())) if shown.size else (0.0, 1.0)
    if vmax <= vmin:  # a uniform field (fluid at rest): a scale just above it, not ±0.1
        vmax = vmin + max(abs(vmin), 1.0) * 1e-12
    norm = Normalize(vmin, vmax)
    drawn = []
    for ax, (h, v, nrm), (mask, c) in zip(axes, planes, masks, strict=True):
        f, b = mask & fluid, mask & ~fluid
        solid = ax.scatter(scale * pts[b, h], scale * pts[b, v], c="0.5", marker=".", lw=0)
        sc = ax.scatter(
            scale * pts[f, h],
            scale * pts[f, v],
            c=values[f],
            cmap="viridis",
            norm=norm,
            marker="s",
            lw=0,
        )
        drawn.append((ax, h, solid, sc))
        ax.set_xlim(scale * lo[h], scale * hi[h])
        ax.set_ylim(scale * lo[v], scale * hi[v])
        ax.set_aspect("equal")
        ax.xaxis.set_major_locator(MaxNLocator(4, steps=[1, 2, 5, 10]))
        ax.yaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 5, 10]))
        ax.set_xlabel(f"{AXES[h]} [{unit}]")
        ax.set_ylabel(f"{AXES[v]} [{unit}]")
        where = f"{AXES[nrm]} = {scale * c:.4g} {unit}"
        ax.set_title(f"{AXES[h]}–{AXES[v]} plane\nat {where}", fontsize="medium")
    fig.colorbar(sc, ax=list(axes), label=FIELD_LABELS.get(field, f"{field} [–]"), shrink=0.9)
    label = "|velocity|" if field == "speed" else field
    fig.suptitle(f"{label} at t = {time:.4g} s" if time is not None else label)
    # markers a spacing wide, from the axes' width once the layout is done
    fig.draw_without_rendering()
    for ax, h, solid, sc in drawn:
        width_pts = ax.get_window_extent().width * 72.0 / fig.dpi
        size = float(np.clip((width_pts * dx / ext[h]) ** 2, 0.05, 2500.0))
        sc.set_sizes([size])
        solid.set_sizes([0.5 * size])
    return fig
