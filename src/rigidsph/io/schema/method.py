"""The keys of the method and its output: ``[resolution]``, ``[time]``, ``[numerics]``,
``[contact]`` and ``[output]`` (see ``rigidsph.io.schema``)."""

from __future__ import annotations

from rigidsph.io.schema.model import INVALID, Default, Key, Section


def _after_end(fraction: int) -> Default:
    """A time interval of end/fraction (unknown while time.end is invalid)."""

    def fn(ctx, out):
        end = ctx.get("end", INVALID)
        return INVALID if end is INVALID else end / fraction

    return Default(f"`end/{fraction}`", fn)


RESOLUTION = Section(
    "resolution",
    (
        Key(
            "dx",
            "number",
            "initial particle spacing δ",
            unit="m",
            gt=0.0,
            valid="see the resolution checks below",
            param="dx",
        ),
        Key(
            "h_factor",
            "number",
            "kernel support radius h = h_factor · dx",
            unit="h/dx",
            default=2.6,
            ge=2.0,
            le=4.0,
        ),
    ),
)


TIME = Section(
    "time",
    (
        Key("end", "number", "end time", unit="s", gt=0.0),
        Key(
            "cfl",
            "number",
            "α of Δt = α min(δ/(V_max + c), δ²/ν)",
            default=0.25,
            gt=0.0,
            le=1.0,
            param="cfl",
        ),
        Key(
            "dt",
            "number",
            "fixed time step",
            unit="s",
            default=0.0,
            ge=0.0,
            zero="automatic",
            valid="if > 0, at most the stable Δt (below) and at most `end`",
            param="dt_fixed",
        ),
    ),
)


NUMERICS = Section(
    "numerics",
    (
        Key(
            "boundary",
            "choice",
            "solid-boundary method: the paper's single boundary layer, or the "
            "static-ghost baseline",
            default="single_layer",
            choices=("single_layer", "static_ghost"),
            param="boundary",
        ),
        Key(
            "modified_continuity",
            "boolean",
            "add the pressure-smoothing term to the continuity equation",
            default=True,
            param="modified_continuity",
        ),
        Key(
            "continuity_filter",
            "number",
            "factor on the time step Δt that scales the pressure-smoothing term of the "
            "modified continuity equation (M9); 1 is the paper's. Larger values damp the "
            "growing mode of 3-D single-layer walls under gravity (docs/validation.md, "
            "hydrostatic tank in 3-D)",
            default=1.0,
            gt=0.0,
            le=4.0,
            valid="above 4 the term itself goes unstable (8 stopped the 3-D tank within 24 steps)",
            param="continuity_filter",
            legacy=1.0,
        ),
        Key(
            "shifting",
            "boolean",
            "particle shifting against clustering",
            default=True,
            param="shifting",
        ),
        Key(
            "shifting_beta",
            "number",
            "β of the shifting displacement",
            default=0.02,
            ge=0.0,
            le=0.2,
            param="beta",
        ),
        Key(
            "shifting_walls",
            "choice",
            "shifting next to walls: `full` is the paper's displacement (M17); `tangential` "
            "drops, for a fluid particle with wall neighbours (box walls and fixed surfaces; "
            "bodies keep the full displacement, which fills the space a moving body leaves "
            "behind), the part of the displacement towards the walls. One layer of surface "
            "particles stands for the half-space behind it, so the full displacement pushes "
            "the fluid towards single-layer walls wherever the flow is slow (docs/method.md, "
            "M17)",
            default="full",
            choices=("full", "tangential"),
            param="shifting_walls",
            legacy="full",
        ),
        Key(
            "jitter",
            "number",
            "random displacement of the initial lattice",
            unit="fraction of dx",
            default=0.05,
            ge=0.0,
            le=0.3,
        ),
        Key(
            "seed",
            "integer",
            "seed of the random generator (jitter)",
            default=12345,
            ge=0,
            lt=2**63,
        ),
        Key(
            "ghost_layers",
            "integer",
            "layers of static ghosts behind each surface",
            default=3,
            ge=1,
            le=5,
            valid="with `static_ghost` at least `h_factor`",
        ),
        Key(
            "resort_interval",
            "integer",
            "steps between re-sorting particles by cell (memory locality)",
            unit="steps",
            default=20,
            ge=1,
            param="resort_interval",
        ),
        Key(
            "neighbour_skin",
            "number",
            "Verlet skin of the neighbour search: the cell search finds the candidates "
            "within h + skin and is repeated only when a particle has moved more than "
            "skin/2 relative to the common motion of all particles (a re-sort renames "
            "the candidates, no search); every step keeps the candidates within h. The "
            "pairs are exactly those of a search at every step, each row in ascending "
            "particle index, so results differ from `0` (a cell search every step, rows "
            "in cell order) by round-off only. Ignored (0) where a periodic length does "
            "not exceed 2 (h + skin). A run resolved before the key existed (an old "
            "checkpoint) keeps `0`",
            unit="fraction of h",
            default=0.1,
            ge=0.0,
            le=1.0,
            param="neighbour_skin",
            legacy=0.0,
        ),
        Key(
            "volume_conservation",
            "boolean",
            "keep the fluid's total volume Σ m/ρ equal to the volume of the region it "
            "fills by a uniform rescaling of the fluid densities after each step (M26): "
            "the corrected continuity equation does not conserve it, and a closed tank's "
            "pressure level drifts without it (docs/method.md). A run resolved before the "
            "key existed keeps `false`",
            default=True,
            param="volume_conservation",
            legacy=False,
        ),
        Key(
            "wall_pressure_solid_neighbours",
            "boolean",
            "single-layer wall-pressure rule (M11): `false` sums over the fluid "
            "neighbours only, with B rebuilt from them (exact for linear pressure, "
            "explicit, stable); `true` uses the full B and the other surface particles' "
            "previous pressures (a Jacobi sweep; unstable on curved bodies, see "
            "docs/method.md)",
            default=False,
            param="wall_pressure_solid_neighbours",
        ),
        Key(
            "surface_gradient",
            "choice",
            "velocity gradient at surface particles in the single-layer force and "
            'torque: `"fitted"` fits a cubic Taylor polynomial to the neighbours by '
            "weighted least squares (exact for cubic fields; torque on a turning disk "
            '+0.25 % off at 12.5 spacings across the gap), `"corrected"` uses the '
            "one-sided B-corrected gradient, the paper's traction (exact for linear "
            "fields only; first order, −4.96 % there) — docs/method.md, M20–M21. A run "
            'resolved before the key existed (an old checkpoint) keeps `"corrected"`',
            default="fitted",
            choices=("fitted", "corrected"),
            param="surface_gradient",
            legacy="corrected",
        ),
        Key(
            "viscous_traction",
            "choice",
            'viscous part of the surface traction on solids (M21): `"stress"` is the '
            'Newtonian stress μ(∇V + ∇Vᵀ)·n; `"flux"` is μ(∇V − W)·n, the flux through '
            "the surface of the momentum equation's viscous term μ∇²V (M7), so that the "
            "force on a body is what its surface passes to the fluid. The two are equal "
            "for an incompressible flow; they differ by μ (∂u_n/∂n) n, which vanishes in "
            "the exact flow and which the discrete flow carries as an error (docs/method.md, "
            'M21). A run resolved before the key existed keeps `"stress"`',
            default="flux",
            choices=("stress", "flux"),
            param="viscous_traction",
            legacy="stress",
        ),
    ),
)


CONTACT = Section(
    "contact",
    (
        Key("enabled", "boolean", "use the contact force", default=True, param="contact_enabled"),
        Key(
            "range",
            "number",
            "ε = range · dx (3 dx ≈ h: the fluid in a gap narrower than the kernel "
            "support is not resolved; with 1 dx the case-A disk overran the last fluid "
            "particles under it at t = 0.755 s and the run stopped)",
            unit="multiple of dx",
            default=3.0,
            gt=0.0,
        ),
        Key(
            "distance",
            "number",
            "ε in metres; when > 0 it replaces `range` · dx, so the contact law stays "
            "the same when dx changes (a convergence study should fix it: with ε = 3 dx "
            "the case-A disk at dx = 1e-4 m came within 2.2 dx of the wall and a fluid "
            "particle squeezed in the gap blew up at t = 0.772 s)",
            unit="m",
            default=0.0,
            ge=0.0,
            zero="range × dx",
        ),
        Key(
            "stiffness",
            "number",
            "k; 0 means 10 × the buoyant weight of the body over ε",
            unit="N/m per unit depth",
            default=0.0,
            ge=0.0,
            zero="automatic",
            param="contact_k",
        ),
        Key(
            "impact_barrier",
            "boolean",
            "decelerate a free body that approaches another solid or a wall within ε so "
            "that it stops before the gap falls below `stop_gap` (docs/method.md, M28): "
            "only the part of that deceleration that the fluid, contact and lubrication "
            "forces do not already give; without it a fast impact runs through the contact "
            "law into a gap without fluid particles, and the run stops. Acts with the "
            "contact force (`enabled`). A run resolved before the key existed keeps `false`",
            default=True,
            param="impact_barrier",
            legacy=False,
        ),
        Key(
            "stop_gap",
            "number",
            "g_stop, the surface gap at which the impact barrier has stopped an approach "
            "(2 dx: below it fewer than two layers of fluid particles lie in the gap, and a "
            "heavy disk arriving at 0.1 m/s made the fluid there blow up at 1.5 dx); at most "
            "two thirds of the contact range ε, within which the barrier acts (a larger "
            "value is held there). With `lubrication` on, give it below `lubrication_gap` "
            "(for example 0.5), or the barrier keeps the bodies out of the gaps where the "
            "lubrication force acts",
            unit="multiple of dx",
            default=2.0,
            gt=0.0,
            le=10.0,
            param="stop_gap",
        ),
        Key(
            "lubrication",
            "boolean",
            "add the squeeze-film force of the lubrication solution (cylinders in 2-D, "
            "spheres in 3-D) between a free body and another solid or a wall when their "
            "surface gap is below `lubrication_gap`, less its value at that gap, which "
            "the fluid resolves (docs/method.md, M27); independent of `enabled`",
            default=False,
            param="lubrication",
        ),
        Key(
            "lubrication_gap",
            "number",
            "h_res, the gap below which the fluid no longer resolves the squeeze flow and "
            "the lubrication force acts (2 dx: fewer than two fluid layers lie in the gap, "
            "and the kernel support h = 2.6 dx spans it)",
            unit="multiple of dx",
            default=2.0,
            gt=0.0,
            le=10.0,
            param="lubrication_gap",
        ),
        Key(
            "lubrication_min_gap",
            "number",
            "h_min: below this gap (and at overlap) the lubrication coefficient keeps its "
            "value at h_min, so that the force stays finite (0.01 dx: two decades below "
            "the default `lubrication_gap`; at or above `lubrication_gap` no lubrication "
            "force acts)",
            unit="multiple of dx",
            default=0.01,
            gt=0.0,
            le=1.0,
            param="lubrication_min_gap",
        ),
    ),
)


OUTPUT = Section(
    "output",
    (
        Key(
            "interval",
            "number",
            "time between rows of `bodies.csv`",
            unit="s",
            default=_after_end(200),
            gt=0.0,
            valid="above `end` gives a warning",
        ),
        Key(
            "snapshot_interval",
            "number",
            "time between particle snapshots (in `format`)",
            unit="s",
            default=_after_end(20),
            ge=0.0,
            zero="none",
        ),
        Key(
            "format",
            "choice",
            'format of the particle snapshots, both opened by ParaView: `"vtu"` writes a '
            "file per snapshot, `snapshots/particles_NNNNN.vtu`, and the collection "
            '`snapshots/particles.pvd`; `"vtkhdf"` writes every snapshot into one file, '
            "`snapshots/particles.vtkhdf` (a temporal VTKHDF unstructured grid, HDF5, "
            "gzip-compressed; ParaView 5.12 or later), for runs with many snapshots or "
            "many particles. Each holds the points (3-D; z = 0 in 2-D) and the point "
            "fields velocity, pressure, density, speed, solid, kind and normal",
            default="vtu",
            choices=("vtu", "vtkhdf"),
        ),
        Key(
            "body_history",
            "choice",
            'file of the body history (a row per body per `interval`): `"csv"` writes '
            '`bodies.csv` (text, 17 significant digits); `"hdf5"` writes `bodies.h5` (HDF5: '
            "a `time` dataset, the `body` names and a (times, bodies) dataset per column "
            "of `bodies.csv`, chunked and gzip-compressed: 110 against 368 bytes per body row "
            "in a run of 100 disks), "
            'for runs of many bodies; `"both"` writes both, with the same values. '
            "`rigidsph.io.results.load_body_history` reads either as a pandas DataFrame",
            default="csv",
            choices=("csv", "hdf5", "both"),
        ),
        Key(
            "checkpoint_interval",
            "number",
            "simulated time between checkpoints (for `rigidsph resume`)",
            unit="s",
            default=_after_end(10),
            ge=0.0,
            zero="none",
        ),
        Key(
            "checkpoints_kept",
            "integer",
            "checkpoints kept in the run folder: `checkpoint.h5` the newest, "
            "`checkpoint.1.h5` the one before it, and so on; `rigidsph resume` falls back "
            "to an older one where the newest is damaged",
            default=2,
            ge=1,
        ),
        Key("plot", "boolean", "write the PNG plots at the end of the run", default=True),
    ),
)
