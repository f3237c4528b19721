"""Assembly of the initial particle set (docs/method.md, M2, M22, M23).

:func:`build_particles` lays the fluid lattice lower + (i + ½)dx over the domain, cuts it by the walls and
bodies, jitters it (seeded, M2) and collects the single boundary layer of every solid (M2, M10) and,
optionally, the static ghosts (M23).

Rules (constructive solid geometry)
-----------------------------------
* Fluid: a lattice point is kept when its signed distance to every body and every wall curve is at least
  ``clearance·dx`` (clearance = 0.5: a lattice point half a cell from a box wall is kept).
* Jitter: each fluid particle moves by a uniform draw in [−jitter·dx, jitter·dx] per component; a draw
  that would bring it closer than ``(clearance − jitter)·dx`` to a body or wall curve, or outside the
  domain on a non-periodic axis, is re-drawn (up to 20 times, then the particle stays on its lattice
  site). Periodic axes wrap into [lower, upper).
* Surface particles: a body's particles outside the domain on a non-periodic axis, strictly inside another
  body or strictly behind a wall are removed (this makes a half-disk obstacle out of a disk centred on a
  wall); a wall's particles strictly inside a body or strictly behind another wall are removed.
* Ghosts: a body's ghosts outside the domain on a non-periodic axis, strictly behind a wall, or strictly
  inside a body listed EARLIER are removed; a wall's ghosts strictly behind an earlier wall are removed.
  Wall ghosts inside a body are KEPT: behind a wall they are the only ghosts there (e.g. inside the part
  of the half-disk obstacle beyond the wall, whose own ghosts were removed as outside the domain).
  Every point of solid space near the fluid is thus covered by exactly one owner's ghosts.
* "Strictly" means by more than 1e-9·dx; body distances use the minimum image on periodic axes.
* Body particles are left at their continuous (unwrapped) positions; only fluid is wrapped.
* Initial velocities: walls carry their prescribed velocity; bodies start at rest (zero).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .packing import near_pairs
from .shapes import Shape, rotate, to_body, to_world
from .walls import WallParticles, lattice_counts

__all__ = ["ParticleLayout", "build_particles", "fluid_lattice", "body_signed_distance"]

_STRICT = 1e-9  # "strictly inside/outside": by more than this fraction of dx
_MAX_REDRAW = 20


@dataclass(eq=False)
class ParticleLayout:
    """Initial particle set. Solid indices: walls 0..nw−1 in the order given, bodies nw..nw+nb−1."""

    fluid_x: np.ndarray  # (nf, d)
    fluid_volume: np.ndarray  # (nf,): the fluid region's volume shared equally (M22)
    surf_x: np.ndarray  # (ns, d) boundary particles on every solid surface (M2)
    surf_normal: np.ndarray  # (ns, d) unit, into the fluid
    surf_ds: np.ndarray  # (ns,)
    surf_velocity: np.ndarray  # (ns, d)
    surf_solid: np.ndarray  # (ns,) int32
    dx: float
    domain_lower: np.ndarray
    domain_upper: np.ndarray
    periodic: np.ndarray  # (d,) bool
    n_walls: int
    n_bodies: int
    ghost_x: np.ndarray | None = None  # (ng, d) static ghosts (M23)
    ghost_volume: np.ndarray | None = None
    ghost_velocity: np.ndarray | None = None
    ghost_solid: np.ndarray | None = None

    @property
    def dim(self) -> int:
        return self.fluid_x.shape[1]

    @property
    def n_fluid(self) -> int:
        return self.fluid_x.shape[0]

    @property
    def n_surf(self) -> int:
        return self.surf_x.shape[0]

    @property
    def n_ghost(self) -> int:
        return 0 if self.ghost_x is None else self.ghost_x.shape[0]


def fluid_lattice(lower, upper, dx: float) -> np.ndarray:
    """The full lattice lower + (i + ½)dx, exactly round(L/dx) points per axis (ValueError otherwise)."""
    lower = np.asarray(lower, dtype=np.float64)
    counts = lattice_counts(lower, upper, dx)
    axes = [lower[a] + (np.arange(counts[a]) + 0.5) * dx for a in range(lower.size)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lower.size)


def body_signed_distance(
    shape: Shape,
    center,
    angle,
    pts: np.ndarray,
    lower=None,
    upper=None,
    periodic=None,
    cutoff: float | None = None,
) -> np.ndarray:
    """Signed distance (world points) to a placed body, minimum image on periodic axes.

    With ``cutoff``, points farther than ``bounding_radius + cutoff`` from the centre get the cheap
    lower bound |r| − bounding_radius (> cutoff) instead of the exact value.
    """
    rel = np.asarray(pts, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    if periodic is not None and np.any(periodic):
        length = np.asarray(upper, dtype=np.float64) - np.asarray(lower, dtype=np.float64)
        per = np.asarray(periodic, dtype=bool)
        rel[:, per] -= length[per] * np.round(rel[:, per] / length[per])
    r = np.linalg.norm(rel, axis=1)
    out = r - shape.bounding_radius
    near = np.ones(r.size, dtype=bool) if cutoff is None else r <= shape.bounding_radius + cutoff
    if near.any():
        out[near] = shape.signed_distance(to_body(rel[near], np.zeros(rel.shape[1]), angle))
    return out


def _outside_domain(pts, lower, upper, periodic, tol) -> np.ndarray:
    bad = (pts < lower - tol) | (pts > upper + tol)
    return np.any(bad[:, ~periodic], axis=1)


SUBCELLS = 8  # samples per axis of a lattice cell cut by a surface (fluid_region_volume)


def fluid_region_volume(cells, gap, keep, dx: float, clearance_fn) -> float:
    """The volume of the fluid region (docs/method.md, M22), from the lattice cells: a cell
    whose centre is more than √d/2·dx from every solid lies wholly in the fluid; a cell closer
    to a surface is sampled at SUBCELLS^d points (midpoints of its sub-cells) and counted by
    the fraction of them with positive clearance. ``cells``: all lattice centres, ``gap``:
    their clearance from the solids, ``keep``: those that carry a fluid particle.

    The particles are laid only at centres at least δ/2 from a surface, so Σ δ^d over them
    falls short of the fluid's volume by about a third of δ times the wetted area of every
    curved surface (5.4 % of the fluid in a periodic cell at area fraction 0.2 with D/δ = 12);
    the solver gives each fluid particle the volume (and mass) of this function's total
    divided by their number, so that the fluid's mass and momentum are those of the region
    it fills. Box walls and flat walls on lattice lines cut no cell: there it is N δ^d."""
    d = cells.shape[1]
    cut = gap < 0.5 * math.sqrt(d) * dx
    volume = float(np.count_nonzero(keep & ~cut)) * dx**d
    if not cut.any():
        return volume
    m = SUBCELLS
    offs = (np.arange(m) + 0.5) / m - 0.5
    sub = np.stack(np.meshgrid(*([offs] * d), indexing="ij"), axis=-1).reshape(-1, d) * dx
    centres = cells[cut]
    chunk = max(1, 200_000 // sub.shape[0])
    inside = 0
    for a in range(0, centres.shape[0], chunk):
        pts = (centres[a : a + chunk, None, :] + sub[None, :, :]).reshape(-1, d)
        inside += int(np.count_nonzero(clearance_fn(pts) > 0.0))
    return volume + inside * (dx / m) ** d


def build_particles(
    domain_lower,
    domain_upper,
    periodic,
    dx: float,
    walls: Sequence[WallParticles] = (),
    bodies: Sequence[tuple[Shape, Sequence[float], float]] = (),
    jitter: float = 0.0,
    seed: int = 0,
    ghost_layers: int | None = None,
    clearance: float = 0.5,
) -> ParticleLayout:
    """Build the initial particle set (see the module docstring for the rules).

    ``periodic``: a bool or one bool per axis. ``bodies``: (shape, center, angle) with ``center`` the
    world position of the shape's centroid. ``ghost_layers``: None/0 for the single-layer method
    (M10, M11), else the number of static-ghost layers (M23; 3 in the paper).
    """
    dx = float(dx)
    if not (dx > 0.0 and math.isfinite(dx)):
        raise ValueError(f"dx must be positive and finite, got {dx}")
    lower = np.asarray(domain_lower, dtype=np.float64).ravel()
    upper = np.asarray(domain_upper, dtype=np.float64).ravel()
    d = lower.size
    if upper.size != d:
        raise ValueError("domain_lower and domain_upper must have the same length")
    per = np.broadcast_to(np.asarray(periodic, dtype=bool), (d,)).copy()
    if not (0.0 <= jitter < clearance):
        raise ValueError(f"jitter must satisfy 0 <= jitter < clearance = {clearance}, got {jitter}")
    for w in walls:
        if w.dim != d:
            raise ValueError(f"wall of dimension {w.dim} in a {d}-D domain")
    for shape, _, _ in bodies:
        if shape.dim != d:
            raise ValueError(f"body of dimension {shape.dim} in a {d}-D domain")
    tol = _STRICT * dx
    nw, nb = len(walls), len(bodies)

    def body_sd(i: int, pts: np.ndarray, cutoff: float | None = None) -> np.ndarray:
        shape, c, ang = bodies[i]
        return body_signed_distance(shape, c, ang, pts, lower, upper, per, cutoff)

    # the bodies' bounding circles, for the broad phases below (none on periodic axes, where
    # every body is measured: minimum images)
    centres = np.array([np.asarray(c, dtype=np.float64) for _, c, _ in bodies]).reshape(nb, d)
    bounds = np.array([shape.bounding_radius for shape, _, _ in bodies])
    broad = nb > 1 and not per.any()

    def min_clearance(pts: np.ndarray) -> np.ndarray:
        """Smallest signed distance to any body or wall curve (exact within 3 dx of a body;
        beyond, a lower bound above 3 dx, or inf). Each body is measured only at the points
        near its bounding circle (a cell grid, physics.packing.near_pairs), which it gives
        the values it gives them among all the points."""
        out = np.full(pts.shape[0], np.inf)
        cutoff = 3.0 * dx
        if broad and len(pts):
            pairs = near_pairs(pts, 0.0, centres, bounds, reach=cutoff + dx)
            pairs = pairs[np.lexsort((pairs[:, 0], pairs[:, 1]))]  # by body, then point
            ids, first = np.unique(pairs[:, 1], return_index=True)
            for i, lo, hi in zip(ids, first, [*first[1:], len(pairs)][: len(ids)], strict=True):
                at = pairs[lo:hi, 0]
                out[at] = np.minimum(out[at], body_sd(int(i), pts[at], cutoff=cutoff))
        else:
            for i in range(nb):
                out = np.minimum(out, body_sd(i, pts, cutoff=cutoff))
        for w in walls:
            out = np.minimum(out, w.distance_to_walls(pts))
        return out

    def overlapping(ib: int) -> list[int]:
        """The bodies other than ib whose bounding circles come within a spacing of its own
        (all of them on periodic axes): the only ones that can hold one of its points."""
        if not broad:
            return [i for i in range(nb) if i != ib]
        return [i for i in near_of.get(ib, ()) if i != ib]

    near_of: dict[int, list[int]] = {}
    if broad:
        for i, j in near_pairs(centres, bounds, reach=dx + tol).tolist():
            near_of.setdefault(i, []).append(j)
            near_of.setdefault(j, []).append(i)
        for v in near_of.values():
            v.sort()

    # ---- fluid lattice, cut by solids --------------------------------------------------------
    fluid = fluid_lattice(lower, upper, dx)
    gap0 = min_clearance(fluid)
    keep = gap0 >= clearance * dx - tol
    fluid_vol = fluid_region_volume(fluid, gap0, keep, dx, min_clearance) / max(int(keep.sum()), 1)
    fluid, gap0 = fluid[keep], gap0[keep]

    # ---- seeded jitter ----------------------------------------------------------------------
    if jitter > 0.0 and fluid.shape[0]:
        rng = np.random.default_rng(seed)
        amp = jitter * dx
        disp = rng.uniform(-amp, amp, size=fluid.shape)
        min_gap = (clearance - jitter) * dx
        # only particles whose worst-case displacement (√d · amp) can reach min_gap need checking
        at_risk = np.flatnonzero(gap0 - math.sqrt(d) * amp < min_gap + tol)
        bnd = np.flatnonzero(
            np.any(
                ((fluid - lower < amp + min_gap) | (upper - fluid < amp + min_gap))[:, ~per], axis=1
            )
        )
        at_risk = np.union1d(at_risk, bnd)
        todo = at_risk
        for _ in range(_MAX_REDRAW):
            if todo.size == 0:
                break
            trial = fluid[todo] + disp[todo]
            bad = min_clearance(trial) < min_gap
            bad |= _outside_domain(trial, lower + min_gap, upper - min_gap, per, 0.0)
            todo = todo[bad]
            disp[todo] = rng.uniform(-amp, amp, size=(todo.size, d))
        disp[todo] = 0.0
        fluid = fluid + disp
        length = upper - lower
        fluid[:, per] = lower[per] + np.mod(fluid[:, per] - lower[per], length[per])

    # ---- surface particles with CSG -----------------------------------------------------------
    sx, sn, sds, sv, ssolid = [], [], [], [], []
    for iw, w in enumerate(walls):
        x = w.x
        ok = np.ones(x.shape[0], dtype=bool)
        for i in range(nb):
            ok &= body_sd(i, x) >= -tol
        for jw, other in enumerate(walls):
            if jw != iw:
                ok &= other.distance_to_walls(x) >= -tol
        sx.append(x[ok])
        sn.append(w.normal[ok])
        sds.append(w.ds[ok])
        sv.append(w.velocity[ok])
        ssolid.append(np.full(int(ok.sum()), iw, dtype=np.int32))
    for ib, (shape, c, ang) in enumerate(bodies):
        p, n, ds = shape.surface(dx)
        x = to_world(p, c, ang)
        ok = ~_outside_domain(x, lower, upper, per, tol)
        for i in overlapping(ib):
            ok &= body_sd(i, x) >= -tol
        for w in walls:
            ok &= w.distance_to_walls(x) >= -tol
        sx.append(x[ok])
        sn.append(rotate(n, ang)[ok])
        sds.append(ds[ok])
        sv.append(np.zeros((int(ok.sum()), d)))
        ssolid.append(np.full(int(ok.sum()), nw + ib, dtype=np.int32))

    def cat(parts, shape_tail):
        return np.concatenate(parts) if parts else np.empty((0, *shape_tail))

    layout = ParticleLayout(
        fluid_x=fluid,
        fluid_volume=np.full(fluid.shape[0], fluid_vol),
        surf_x=cat(sx, (d,)),
        surf_normal=cat(sn, (d,)),
        surf_ds=cat(sds, ()),
        surf_velocity=cat(sv, (d,)),
        surf_solid=cat(ssolid, ()).astype(np.int32),
        dx=dx,
        domain_lower=lower,
        domain_upper=upper,
        periodic=per,
        n_walls=nw,
        n_bodies=nb,
    )

    # ---- static ghosts (M23) --------------------------------------------------------------------
    if ghost_layers:
        gx, gvol, gv, gs = [], [], [], []
        for iw, w in enumerate(walls):
            p, vol, vel = w.ghosts(dx, ghost_layers)
            ok = np.ones(p.shape[0], dtype=bool)
            for jw in range(iw):
                ok &= walls[jw].distance_to_walls(p) >= -tol
            gx.append(p[ok])
            gvol.append(vol[ok])
            gv.append(vel[ok])
            gs.append(np.full(int(ok.sum()), iw, dtype=np.int32))
        for ib, (shape, c, ang) in enumerate(bodies):
            p, vol = shape.ghosts(dx, ghost_layers)
            x = to_world(p, c, ang)
            ok = ~_outside_domain(x, lower, upper, per, tol)
            for i in overlapping(ib):
                if i < ib:
                    ok &= body_sd(i, x) >= -tol
            for w in walls:
                ok &= w.distance_to_walls(x) >= -tol
            gx.append(x[ok])
            gvol.append(vol[ok])
            gv.append(np.zeros((int(ok.sum()), d)))
            gs.append(np.full(int(ok.sum()), nw + ib, dtype=np.int32))
        layout.ghost_x = cat(gx, (d,))
        layout.ghost_volume = cat(gvol, ())
        layout.ghost_velocity = cat(gv, (d,))
        layout.ghost_solid = cat(gs, ()).astype(np.int32)
    return layout
