"""Particle shifting next to single-layer walls (docs/method.md, M17, ``numerics.shifting_walls``).

``tangential`` removes, for a fluid particle with solid neighbours, the part of the shifting
displacement towards each solid neighbour (along its normal into the fluid), one neighbour
after the other in pair order. On a box the normals are orthogonal, so after the sweep the
displacement has no part towards any wall; ``full`` (the default, the paper's) is unchanged.
The configuration is the one that stopped the ten Cate run with full shifting: a fluid
particle between the wall and the first fluid layer, which the fluid behind it pushes towards
the wall harder than the single wall layer pushes back.
"""

from __future__ import annotations

import numpy as np
import pytest

from rigidsph.io.case import Case
from rigidsph.physics.bodies import WALL
from rigidsph.solver.integrator import Stepper
from rigidsph.solver.system import build_system

pytestmark = pytest.mark.usefixtures("one_numba_thread")


def _duct():
    """The bundled duct (walls at y = 0, a and z = 0, a; periodic in x, 8 dx long) at 10
    across, on its lattice (no jitter)."""
    ov = {"resolution.dx": 1e-4, "domain.upper": [8e-4, 1e-3, 1e-3]}
    r = Case.from_toml("duct", overrides=ov).resolved
    s = build_system(r)
    return s, Stepper(s, None)


def _displacements(s, st, moved: dict[int, np.ndarray]) -> dict[str, np.ndarray]:
    """δr of every fluid particle for each mode, at unit coefficient, with the particles in
    ``moved`` placed at the given positions first."""
    for i, xi in moved.items():
        s.x[i] = xi
    w = st.work
    nl = st.search.build(s.x, w.shift, s.sort_count)
    geom = w.shift.copy()
    x0, v0, rho0 = s.x.copy(), s.v.copy(), s.rho.copy()
    w.gradv[...] = 0.0
    w.gradp[...] = 0.0
    out = {}
    for mode in ("full", "tangential"):
        s.params.shifting_walls = mode
        w.shift[...] = geom
        st.be.shift(w, nl, 1.0)
        out[mode] = w.shift[: s.nf].copy()
        s.x[...], s.v[...], s.rho[...] = x0, v0, rho0
    out["nl"] = nl
    return out


def _first_layer_particle(s, near: np.ndarray) -> int:
    x = s.x[: s.nf]
    return int(np.argmin(((x - near) ** 2).sum(1)))


def test_tangential_shifting_drops_the_part_towards_a_face():
    """Beside the face y = 0: ``full`` moves the squeezed particle towards the wall
    (δr_y < 0); ``tangential`` gives δr_y = 0 exactly and the same δr_x, δr_z (the face's
    normals are exactly ŷ, so the projection touches nothing else); particles without solid
    neighbours are moved identically by both."""
    s, st = _duct()
    dx = s.params.dx
    k = _first_layer_particle(s, np.array([4.5e-4, 0.5 * dx, 5e-4]))  # the first layer, mid-face
    far = _first_layer_particle(s, np.array([4.5e-4, 5e-4, 5e-4]))  # the duct's centre
    xi = s.x[k].copy()
    xi[1] = 0.3 * dx  # between the wall (y = 0) and the first layer (0.5 dx)
    xk = s.x[k].copy()
    xk[1] = 0.55 * dx
    moved = {far: xi, k: xk}
    d = _displacements(s, st, moved)
    full, tang = d["full"][far], d["tangential"][far]
    assert full[1] < 0.0, full  # towards the wall: what made the ten Cate run stop
    assert tang[1] == 0.0
    assert tang[0] == full[0] and tang[2] == full[2]
    # a particle with no solid neighbour (the duct's centre region) keeps its displacement
    nl = d["nl"]
    centre = np.flatnonzero(
        (np.abs(s.x[: s.nf, 1] - 5e-4) < 2e-4) & (np.abs(s.x[: s.nf, 2] - 5e-4) < 2e-4)
    )
    for i in centre:
        assert np.all(nl.nbr[nl.start[i] : nl.start[i + 1]] < s.nf)
    assert np.array_equal(d["full"][centre], d["tangential"][centre])


def test_tangential_shifting_points_away_from_every_wall_at_an_edge():
    """Next to the edge y = z = 0: after the sweep δr·n_j ≥ 0 for every solid neighbour j
    (faces ŷ, ẑ and the edge's bisector), to round-off; ``full`` points into a wall."""
    s, st = _duct()
    dx = s.params.dx
    far = _first_layer_particle(s, np.array([4.5e-4, 5e-4, 5e-4]))
    corner = _first_layer_particle(s, np.array([4.5e-4, 0.5 * dx, 0.5 * dx]))
    xc = s.x[corner].copy()
    xc[1:] = (0.3 * dx, 0.45 * dx)  # pushes the particle below it towards the wall z = 0
    xi = s.x[corner].copy()
    xi[1:] = 0.3 * dx
    d = _displacements(s, st, {far: xi, corner: xc})
    nl = d["nl"]
    js = nl.nbr[nl.start[far] : nl.start[far + 1]]
    normals = s.normal[js[js >= s.nf]]
    assert normals.shape[0] > 0
    full, tang = d["full"][far], d["tangential"][far]
    assert (normals @ full).min() < 0.0
    assert (normals @ tang).min() >= -1e-15 * np.linalg.norm(full)


def test_bodies_keep_the_full_shifting():
    """Case A (2-D, a disk in a channel): a fluid particle whose solid neighbours are all the
    disk's is shifted alike by both modes, bit for bit, although the full displacement of
    some of them points into the disk (the rule acts on walls only: behind a moving body the
    full displacement fills the space it leaves, docs/method.md, M17)."""
    r = Case.from_toml("single_disk").resolved
    s = build_system(r)
    st = Stepper(s, None)
    d = _displacements(s, st, {})
    nl = d["nl"]
    kind = s.solids.kind[s.solid]
    body_only, into_body = 0, 0
    for i in range(s.nf):
        js = nl.nbr[nl.start[i] : nl.start[i + 1]]
        sj = js[js >= s.nf]
        if sj.size == 0 or np.any(kind[sj] == WALL):
            continue
        body_only += 1
        assert np.array_equal(d["full"][i], d["tangential"][i])
        into_body += bool((s.normal[sj] @ d["full"][i]).min() < 0.0)
    assert body_only > 0 and into_body > 0, (body_only, into_body)
