"""The particle system: structure-of-arrays state built from a resolved case (docs/method.md, M2).

Particles are stored as [fluid | solid]: ``nf`` fluid particles first, then the particles of
the solids — ONE surface layer per solid for the single-layer method (M10, M11), or the static
ghost layers for the baseline (M23). Arrays are (N, d) or (N,), float64, dimension-generic;
the bodies' rotational state has the shapes of their orientation type (physics.bodies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..io.expressions import compile_expression
from ..io.schema import param_values, stored_value
from ..numerics.indexing import permute_rows
from ..numerics.neighbours import cell_sort_order
from ..physics import bodies as bd
from ..physics.bodies import body_orientation, body_rate, equivalent_radius, shape_volume
from ..physics.fluid import eos_density, eos_pressure
from ..physics.geometry import build_particles
from ..physics.shapes import make_shape, to_body
from ..physics.surfaces import surface_wall
from ..physics.walls import arc_wall, box_walls, polyline_wall
from .boundary import make_boundary

# per-particle arrays that are permuted together when particles are re-sorted by cell
PARTICLE_ARRAYS = (
    "x",
    "v",
    "rho",
    "p",
    "mass",
    "vol",
    "solid",
    "normal",
    "ds",
    "body_x",
    "body_n",
    "wall_v",
    "accel",
)


@dataclass
class Params:
    """Physical and numerical constants of a run (all SI), built from a resolved case by
    `_params_from_case`: the fields a case key names (``Key.param`` in rigidsph.io.schema,
    where its unit, default and range are declared) and h, box, contact_eps derived from them."""

    dim: int
    dx: float
    h: float
    rho0: float
    mu: float
    c: float
    p0: float
    gravity: np.ndarray
    gravity_in_fluid: bool
    body_force: np.ndarray
    boundary: str
    modified_continuity: bool
    continuity_filter: float  # factor on Δt in the modified continuity term (M9)
    shifting: bool
    beta: float
    shifting_walls: str  # "full" (the paper's M17) or "tangential" near solids
    cfl: float
    dt_fixed: float
    resort_interval: int
    box: np.ndarray  # periodic lengths (0 = not periodic), length dim
    lower: np.ndarray
    upper: np.ndarray
    contact_enabled: bool
    contact_eps: float
    contact_k: float
    wall_pressure_solid_neighbours: bool
    surface_gradient: str  # ∇V of the traction: "fitted" (M20) or "corrected" (s5)
    viscous_traction: str  # "stress" μ(∇V + ∇Vᵀ)·n or "flux" μ∇V·n (M21)
    neighbour_skin: float  # Verlet skin of the neighbour search, a fraction of h
    volume_conservation: bool  # keep Σ m/ρ of the fluid at its region's volume (M26)
    lubrication: bool  # the squeeze-film force below the resolved gap (M27)
    lubrication_gap: float  # h_res / δ
    lubrication_min_gap: float  # h_min / δ
    impact_barrier: bool  # stop approaches before the stop gap (M28)
    stop_gap: float  # g_stop / δ

    @property
    def nu(self) -> float:
        return self.mu / self.rho0

    @property
    def geff(self) -> np.ndarray:
        """Gravity in the fluid equations: g when it acts on the fluid, else 0 (M7)."""
        return self.gravity if self.gravity_in_fluid else np.zeros(self.dim)


class ParticleSystem:
    """All particle arrays plus the solids table."""

    def __init__(self, params: Params, nf: int, arrays: dict, solids: bd.Solids, boundary):
        self.params = params
        self.boundary = boundary  # the boundary method (solver.boundary), chosen once
        self.nf = nf
        for k in PARTICLE_ARRAYS:
            setattr(self, k, np.ascontiguousarray(arrays[k]))
        self.solids = solids
        self.n = self.x.shape[0]
        self.sort_count = 0  # reorderings of the particle arrays (resort), for the search

    # ------------------------------------------------------------ particle groups
    @property
    def fluid(self) -> slice:
        """The fluid particles: ``x[system.fluid]``."""
        return slice(0, self.nf)

    @property
    def solid_particles(self) -> slice:
        """The particles of the solids (surface layers or ghosts), walls and bodies."""
        return slice(self.nf, self.n)

    def particles_of(self, solid: int) -> np.ndarray:
        """Indices of the particles of solid ``solid`` (in the current ordering)."""
        return self.nf + np.flatnonzero(self.solid[self.nf :] == solid)

    # ----------------------------------------------------------------- ordering
    def resort(self, scratch: np.ndarray | None = None) -> np.ndarray:
        """Reorder fluid and solid particles by cell (each group kept contiguous); returns
        the permutation (new index k = old index perm[k]), for the neighbour search
        (`numerics.neighbours.NeighbourSearch.permute`). ``scratch``: a C-contiguous array
        of at least the bytes of the largest particle array, free to overwrite (the
        stepper lends one that each step rewrites, so that re-sorting adds no memory);
        without it one is allocated."""
        h = self.params.h
        box = self.params.box
        nf = self.nf
        perm = np.empty(self.n, dtype=np.int64)
        perm[:nf] = cell_sort_order(self.x[:nf], h, box)
        if self.n > nf:
            perm[nf:] = nf + cell_sort_order(self.x[nf:], h, box)
        need = max(getattr(self, k).nbytes for k in PARTICLE_ARRAYS)
        if scratch is None or scratch.nbytes < need or not scratch.flags.c_contiguous:
            scratch = np.empty(need, dtype=np.uint8)
        raw = scratch.reshape(-1).view(np.uint8)
        for k in PARTICLE_ARRAYS if self.n else ():
            a = getattr(self, k)
            rows = a.reshape(self.n, -1)  # a view: the arrays are C-contiguous
            tmp = raw[: a.nbytes].view(a.dtype).reshape(rows.shape)
            permute_rows(rows, perm, tmp)
        self.sort_count += 1
        return perm

    def arrays(self) -> dict:
        return {k: getattr(self, k) for k in PARTICLE_ARRAYS}

    def eos(self, lo: int, hi: int, volume: bool = False) -> None:
        """P = P0 + c² (ρ − ρ0) (s4) for particles [lo, hi); with ``volume`` also ω = m/ρ."""
        pr = self.params
        _eos_kernel(
            lo, hi, pr.p0, pr.c * pr.c, pr.rho0, self.rho, self.p, volume, self.mass, self.vol
        )


@njit(cache=True, parallel=True)
def _eos_kernel(lo, hi, p0, c2, rho0, rho, p, volume, mass, vol):
    for i in prange(lo, hi):
        p[i] = eos_pressure(rho[i], p0, c2, rho0)
        if volume:
            vol[i] = mass[i] / rho[i]


def _params_from_case(r: dict) -> Params:
    """Params of the resolved case ``r``: every field a case key names (``Key.param`` of
    rigidsph.io.schema; a key missing from ``r``, a case resolved before the key existed as an
    old checkpoint stores it, takes the value the schema declares for that) plus h, box and
    contact_eps derived from the case."""
    v = param_values(r)
    periodic = np.asarray(stored_value(r, "domain", "periodic"), bool)
    return Params(
        **v,
        h=float(stored_value(r, "resolution", "h_factor")) * v["dx"],
        box=np.where(periodic, v["upper"] - v["lower"], 0.0),
        contact_eps=_contact_range(
            {k: stored_value(r, "contact", k) for k in ("distance", "range")}, v["dx"]
        ),
    )


def _contact_range(con: dict, dx: float) -> float:
    """ε of the contact law (M14): ``distance`` in metres if given, else range × dx."""
    dist = float(con["distance"])
    return dist if dist > 0.0 else float(con["range"]) * dx


def build_system(r: dict) -> ParticleSystem:
    """Lay out particles and solids for the resolved case dict ``r`` (Case.resolved)."""
    pr = _params_from_case(r)
    dim, dx = pr.dim, pr.dx
    dom = r["domain"]
    boundary = make_boundary(pr.boundary, r["numerics"])
    layers = boundary.ghost_layers

    # ---- walls: the box sides, then extra curves (2-D) and surfaces (3-D)
    walls = []
    wall_names = []
    sides = list(dom.get("walls", []))
    if sides:
        wall_velocity = {k: list(v) for k, v in (dom.get("wall_velocity") or {}).items()}
        walls.append(box_walls(pr.lower, pr.upper, sides, dx, velocities=wall_velocity))
        wall_names.append("walls")
    for k, cv in enumerate(r.get("curves", []) or []):
        vel = tuple(cv.get("velocity", [0.0] * dim))
        if cv["type"] == "polyline":
            walls.append(
                polyline_wall(
                    cv["points"],
                    dx,
                    fluid_side=cv.get("fluid_side", "left"),
                    closed=bool(cv.get("closed", False)),
                    velocity=vel,
                )
            )
        else:
            walls.append(
                arc_wall(
                    cv["center"],
                    cv["radius"],
                    cv["start_angle"],
                    cv["end_angle"],
                    dx,
                    fluid_side=cv.get("fluid_side", "inside"),
                    velocity=vel,
                )
            )
        wall_names.append(f"curve{k}")
    for k, sf in enumerate(r.get("surfaces", []) or []):  # 3-D fixed surfaces
        walls.append(surface_wall(sf, pr.lower, pr.upper, sides, dx))
        wall_names.append(f"surface{k}")

    # ---- bodies
    body_specs = list(r.get("bodies", []) or [])
    shapes = [make_shape(b) for b in body_specs]
    rot = bd.rotation_type(dim)
    placed = [
        (s, np.asarray(b["center"], float), body_orientation(b, dim))
        for s, b in zip(shapes, body_specs, strict=True)
    ]

    lay = build_particles(
        pr.lower,
        pr.upper,
        list(dom["periodic"]),
        dx,
        walls,
        placed,
        float(r["numerics"]["jitter"]),
        int(r["numerics"]["seed"]),
        layers,
    )

    nw = len(walls)
    S = nw + len(body_specs)
    names = wall_names + [b["name"] for b in body_specs]
    kind = np.zeros(S, dtype=np.int8)
    center = np.zeros((S, dim))
    orientation = rot.identity(S)
    velocity = np.zeros((S, dim))
    rshape = (S,) if rot.rate_components == 1 else (S, rot.rate_components)
    omega = np.zeros(rshape)
    mass = np.zeros(S)
    nr = rot.rate_components
    inertia = np.zeros((S, nr, nr))  # body frame; 2-D: the polar moment as a 1×1 tensor
    volume = np.zeros(S)
    radius = np.zeros(S)
    prescribed: list = [None] * S
    shape_list: list = [None] * S
    for k, (b, shp) in enumerate(zip(body_specs, shapes, strict=True)):
        s = nw + k
        kind[s] = bd.MOTION_CODES[b.get("motion", "free")]
        center[s] = b["center"]
        orientation[s] = placed[k][2]
        rho_s = float(b.get("density") or pr.rho0)
        volume[s] = shape_volume(shp)
        mass[s] = rho_s * volume[s]
        inertia[s] = np.reshape(shp.inertia(rho_s), (nr, nr))
        radius[s] = equivalent_radius(volume[s], dim)
        shape_list[s] = shp
        if kind[s] == bd.FREE:
            velocity[s] = b.get("velocity", [0.0] * dim)
            omega[s] = body_rate(b.get("angular_velocity"), nr)
        elif kind[s] == bd.PRESCRIBED:
            fns = [
                compile_expression(e, f"bodies.{b['name']}.prescribed_velocity", ("t",))
                for e in b["prescribed_velocity"]
            ]
            rate = b.get("prescribed_angular_velocity")
            rate = ["0"] * nr if rate is None else [rate] if isinstance(rate, str) else list(rate)
            om = [
                compile_expression(e, f"bodies.{b['name']}.prescribed_angular_velocity", ("t",))
                for e in rate
            ]
            prescribed[s] = (fns, om)
            # the state at t = 0 (the first step's trapezoidal rule starts from it)
            velocity[s] = [float(f(t=0.0)) for f in fns]
            omega[s] = body_rate([float(f(t=0.0)) for f in om], nr)
    solids = bd.Solids(
        names,
        kind,
        center,
        orientation,
        velocity,
        omega,
        np.zeros((S, dim)),
        np.zeros(rshape),
        mass,
        inertia,
        volume,
        radius,
        shape_list,
        prescribed,
        rot,
    )

    # ---- particle arrays
    nf = lay.fluid_x.shape[0]
    sa = boundary.solid_arrays(lay, dx, dim)
    sx, sv, ssol, sn, sds, svol = (sa[k] for k in ("x", "v", "solid", "normal", "ds", "vol"))
    ns = sx.shape[0]
    n = nf + ns
    x = np.vstack([lay.fluid_x, sx]) if ns else lay.fluid_x.copy()
    solid = np.concatenate([np.full(nf, -1, np.int32), np.asarray(ssol, np.int32)])
    normal = np.vstack([np.zeros((nf, dim)), sn]) if ns else np.zeros((nf, dim))
    ds = np.concatenate([np.zeros(nf), sds])
    wall_v = np.vstack([np.zeros((nf, dim)), sv]) if ns else np.zeros((nf, dim))
    vol = np.concatenate([lay.fluid_volume, svol])  # fluid: the region's volume shared (M22)
    body_x = np.zeros((n, dim))
    body_n = np.zeros((n, dim))
    for s in range(nw, S):
        m = solid == s
        body_x[m] = to_body(x[m], center[s], orientation[s])
        body_n[m] = to_body(normal[m], np.zeros(dim), orientation[s])

    # ---- initial fields
    v = np.zeros((n, dim))
    fl = r["fluid"]
    coords = {
        "x": x[:nf, 0],
        "y": x[:nf, 1] if dim > 1 else 0.0,
        "z": x[:nf, 2] if dim > 2 else 0.0,
    }
    for a, e in enumerate(fl["initial_velocity"]):
        f = compile_expression(e, f"fluid.initial_velocity[{a}]", ("x", "y", "z", "t"))
        v[:nf, a] = f(**coords, t=0.0)
    p_init = np.full(n, pr.p0)
    f = compile_expression(fl["initial_pressure"], "fluid.initial_pressure", ("x", "y", "z", "t"))
    p_init[:nf] += f(**coords, t=0.0)
    if pr.gravity_in_fluid:
        # hydrostatic start consistent with the equation of state: dP/dz = ρ(P) g with
        # ρ = ρ0 + (P − P0)/c² gives P − P0 = ρ0 c² (exp(g·(x − x_top)/c²) − 1), x_top the
        # domain side opposite to g (P = P0 there)
        ref = np.where(pr.gravity < 0, pr.upper, pr.lower)
        c2 = pr.c * pr.c
        p_init += pr.rho0 * c2 * np.expm1(((x - ref) @ pr.gravity) / c2)
    rho = eos_density(p_init, pr.p0, pr.c**2, pr.rho0)
    mass = rho * vol
    arrays = dict(
        x=x,
        v=v,
        rho=rho,
        p=p_init,
        mass=mass,
        vol=vol,
        solid=solid,
        normal=normal,
        ds=ds,
        body_x=body_x,
        body_n=body_n,
        wall_v=wall_v,
        accel=np.zeros((n, dim)),
    )
    system = ParticleSystem(pr, nf, arrays, solids, boundary)
    if pr.contact_enabled and pr.contact_k <= 0.0:
        # automatic stiffness: 10 × buoyant weight / ε (M14: "of the order of the
        # buoyant weight over ε"; 1× let the case-A disk reach the bottom wall)
        gmag = float(np.linalg.norm(pr.gravity))
        system.contact_k = np.where(
            kind == bd.FREE,
            10.0 * np.abs(solids.mass - pr.rho0 * volume) * gmag / pr.contact_eps,
            0.0,
        )
    else:
        system.contact_k = np.full(S, pr.contact_k)
    system.resort()
    return system
