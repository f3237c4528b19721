"""Consistent SPH operators of docs/method.md, M3–M6 (rigidsph.operators) — exactness and convergence.

* exactness: ⟨∇u⟩ for linear u (relative error ≤ 1e-9), ⟨∇·v⟩ for linear v, ⟨∇²u⟩ for
  quadratic u (≤ 1e-7 relative to the size of the Hessian) at EVERY particle of jittered
  lattices cut by walls, corners and holes that carry one layer of surface particles, 2-D/3-D;
* B and B̂ against an independent dense NumPy evaluation of s6 and s15, and → I in the
  interior of a regular lattice up to the kernel's lattice-sum error;
* convergence orders for sin(3x)cos(2y)[cos z] in the interior, next to a wall, on jittered
  lattices, and for sin(2πx/L) in a periodic box;
* singular neighbourhoods raise SingularNeighbourhoodError naming the particles, never NaN;
* hypothesis property tests of exactness on random walled lattices.

Every test draws its own cloud with its own seed. h = 2.6 δ and volumes δ^d throughout.
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from rigidsph.numerics.kernel import kernel_derivative
from rigidsph.numerics.neighbours import find_neighbours
from rigidsph.operators import (
    SingularNeighbourhoodError,
    correction_tensors,
    derivatives,
    divergence,
    gradient,
    laplacian,
)

HF = 2.6  # h / δ (M1)
GRAD_TOL = 1e-9  # relative error of ⟨∇u⟩ for linear u
LAP_TOL = 1e-7  # error of ⟨∇²u⟩ for quadratic u, relative to the Hessian's Frobenius norm


pytestmark = pytest.mark.usefixtures("one_numba_thread")


# =========================================================================== clouds
def lattice(lo, hi, delta):
    """Regular lattice {k δ} ∩ [lo, hi] (per axis)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [
        np.arange(math.ceil(a / delta - 1e-9), math.floor(b / delta + 1e-9) + 1) * delta
        for a, b in zip(lo, hi, strict=True)
    ]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, lo.size)


def jittered_box(rng, dim, n, delta, jitter):
    """n^d lattice at (k + ½) δ, each particle displaced uniformly in [−jitter, jitter]^d δ."""
    x = lattice([0.0] * dim, [(n - 1) * delta] * dim, delta) + 0.5 * delta
    return x + rng.uniform(-jitter, jitter, x.shape) * delta


def in_box(p, lo, hi):
    return np.all((p >= lo) & (p <= hi), axis=1)


def clip_surface(s, n, delta):
    """Surface particles within [δ, (n − 1) δ]: the walls end inside the fluid box, whose edges
    are free (truncated supports without a surface layer)."""
    return s[in_box(s, delta, (n - 1) * delta)]


def wall_2d(rng, jitter, theta, delta=0.05, n=24):
    """Straight wall through p0 at angle θ, fluid on its left; one line of surface particles
    on the wall at spacing δ (clipped to the fluid's box)."""
    x = jittered_box(rng, 2, n, delta, jitter)
    p0 = np.array([0.5, 0.37]) * n * delta
    t = np.array([math.cos(theta), math.sin(theta)])
    nrm = np.array([-t[1], t[0]])
    x = x[(x - p0) @ nrm >= 0.5 * delta]
    k = np.arange(-2 * n, 2 * n + 1)
    s = p0 + k[:, None] * delta * t
    s = clip_surface(s, n, delta)
    return np.vstack([x, s]), len(x)


def corner_2d(rng, jitter, theta, angle=0.5 * math.pi, delta=0.05, n=24):
    """Two walls meeting at a corner c (directions θ and θ + angle), fluid between them; a line
    of surface particles on each wall, the corner particle included once."""
    x = jittered_box(rng, 2, n, delta, jitter)
    c = np.array([0.31, 0.27]) * n * delta
    t1 = np.array([math.cos(theta), math.sin(theta)])
    t2 = np.array([math.cos(theta + angle), math.sin(theta + angle)])
    n1 = np.array([-t1[1], t1[0]])  # into the fluid from wall 1
    n2 = np.array([t2[1], -t2[0]])  # into the fluid from wall 2
    x = x[((x - c) @ n1 >= 0.5 * delta) & ((x - c) @ n2 >= 0.5 * delta)]
    k = np.arange(0, 3 * n)
    s = np.vstack([c + k[:, None] * delta * t1, c + k[1:, None] * delta * t2])
    s = clip_surface(s, n, delta)
    return np.vstack([x, s]), len(x)


def hole_2d(rng, jitter, delta=0.05, n=24, radius=0.2):
    """Circular hole of radius R with a ring of surface particles on the circle (spacing ≈ δ)."""
    x = jittered_box(rng, 2, n, delta, jitter)
    c = np.array([0.52, 0.47]) * n * delta
    x = x[np.linalg.norm(x - c, axis=1) >= radius + 0.5 * delta]
    m = round(2 * math.pi * radius / delta)
    phi = 2 * math.pi * (np.arange(m) + rng.random()) / m
    s = c + radius * np.column_stack([np.cos(phi), np.sin(phi)])
    return np.vstack([x, s]), len(x)


def plane_3d(rng, jitter, normal, delta=0.1, n=12):
    """Cube lattice cut by a plane wall; a square lattice of surface particles on the plane."""
    x = jittered_box(rng, 3, n, delta, jitter)
    p0 = np.array([0.5, 0.45, 0.4]) * n * delta
    nrm = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(nrm, u)
    x = x[(x - p0) @ nrm >= 0.5 * delta]
    k = np.arange(-2 * n, 2 * n + 1) * delta
    a, b = np.meshgrid(k, k, indexing="ij")
    s = p0 + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v
    s = clip_surface(s, n, delta)
    return np.vstack([x, s]), len(x)


def fibonacci_sphere(m, rng):
    i = np.arange(m) + 0.5
    z = 1.0 - 2.0 * i / m
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i + 2 * math.pi * rng.random()
    rr = np.sqrt(1.0 - z * z)
    return np.column_stack([rr * np.cos(phi), rr * np.sin(phi), z])


def sphere_3d(rng, jitter, delta=0.1, n=12, radius=0.3):
    """Spherical hole with surface particles on a Fibonacci sphere (spacing ≈ δ)."""
    x = jittered_box(rng, 3, n, delta, jitter)
    c = np.array([0.52, 0.47, 0.5]) * n * delta
    x = x[np.linalg.norm(x - c, axis=1) >= radius + 0.5 * delta]
    m = round(4 * math.pi * radius**2 / delta**2)
    s = c + radius * fibonacci_sphere(m, rng)
    return np.vstack([x, s]), len(x)


def cut_clouds():
    """(id, builder(rng, jitter) -> (x, n_fluid), δ, dim)."""
    return [
        ("wall2d-aligned", lambda r, j: wall_2d(r, j, 0.0), 0.05, 2),
        ("wall2d-inclined", lambda r, j: wall_2d(r, j, 0.37), 0.05, 2),
        ("corner2d-right", lambda r, j: corner_2d(r, j, 0.21), 0.05, 2),
        ("corner2d-aligned", lambda r, j: corner_2d(r, j, 0.0), 0.05, 2),
        ("corner2d-obtuse", lambda r, j: corner_2d(r, j, 0.1, angle=0.7 * math.pi), 0.05, 2),
        ("hole2d", hole_2d, 0.05, 2),
        ("plane3d-aligned", lambda r, j: plane_3d(r, j, [0.0, 0.0, 1.0]), 0.1, 3),
        ("plane3d-inclined", lambda r, j: plane_3d(r, j, [0.25, -0.35, 1.0]), 0.1, 3),
        ("sphere3d", sphere_3d, 0.1, 3),
    ]


CUTS = cut_clouds()
CUT_IDS = [c[0] for c in CUTS]


# =========================================================================== exact fields
def linear_field(rng, dim):
    a = rng.normal()
    c = rng.normal(size=dim)
    return (lambda x: a + x @ c), c


def quadratic_field(rng, dim):
    a = rng.normal()
    c = rng.normal(size=dim)
    q = rng.normal(size=(dim, dim))
    q = 0.5 * (q + q.T)
    return (lambda x: a + x @ c + np.einsum("ni,ij,nj->n", x, q, x)), q


def grad_rel_error(x, vol, h, f, c, box=None):
    g = gradient(x, vol, f(x), h, box)
    return float(np.max(np.linalg.norm(g - c, axis=1)) / np.linalg.norm(c))


def lap_rel_error(x, vol, h, f, q, box=None):
    lap = laplacian(x, vol, f(x), h, box)
    exact = 2.0 * np.trace(q)
    scale = 2.0 * np.linalg.norm(q)
    return float(np.max(np.abs(lap - exact)) / scale)


# =========================================================================== exactness
@pytest.mark.parametrize("jitter", [0.1, 0.3])
@pytest.mark.parametrize("cut", CUTS, ids=CUT_IDS)
def test_gradient_exact_for_linear_fields_on_cut_clouds(cut, jitter):
    name, build, delta, dim = cut
    rng = np.random.default_rng([11, CUT_IDS.index(name), int(10 * jitter)])
    x, nf = build(rng, jitter)
    assert len(x) > nf > 0  # fluid and surface particles
    vol = np.full(len(x), delta**dim)
    worst = 0.0
    for _ in range(3):
        f, c = linear_field(rng, dim)
        worst = max(worst, grad_rel_error(x, vol, HF * delta, f, c))
    assert worst <= GRAD_TOL, f"{name}: max relative gradient error {worst:.2e}"


@pytest.mark.parametrize("jitter", [0.1, 0.3])
@pytest.mark.parametrize("cut", CUTS, ids=CUT_IDS)
def test_laplacian_exact_for_quadratic_fields_on_cut_clouds(cut, jitter):
    name, build, delta, dim = cut
    rng = np.random.default_rng([12, CUT_IDS.index(name), int(10 * jitter)])
    x, nf = build(rng, jitter)
    vol = np.full(len(x), delta**dim)
    worst = 0.0
    for _ in range(3):
        f, q = quadratic_field(rng, dim)
        worst = max(worst, lap_rel_error(x, vol, HF * delta, f, q))
    assert worst <= LAP_TOL, f"{name}: max relative Laplacian error {worst:.2e}"


@pytest.mark.parametrize("cut", CUTS, ids=CUT_IDS)
def test_divergence_exact_for_linear_vector_fields(cut):
    name, build, delta, dim = cut
    rng = np.random.default_rng([13, CUT_IDS.index(name)])
    x, _ = build(rng, 0.25)
    vol = np.full(len(x), delta**dim)
    a = rng.normal(size=(dim, dim))
    b = rng.normal(size=dim)
    v = x @ a.T + b
    div = divergence(x, vol, v, HF * delta)
    err = np.max(np.abs(div - np.trace(a))) / np.linalg.norm(a)
    assert err <= GRAD_TOL, f"{name}: divergence error {err:.2e}"
    # the full velocity gradient too: ⟨∇v⟩[i, k, a] = ∂v_k/∂x_a = A[k, a]
    gv = gradient(x, vol, v, HF * delta)
    assert np.max(np.abs(gv - a)) / np.linalg.norm(a) <= GRAD_TOL


@pytest.mark.parametrize("cut", CUTS, ids=CUT_IDS)
def test_derivatives_in_one_sweep_are_bitwise_the_separate_calls(cut):
    """operators.derivatives computes B, B̂, ∇f and ∇²f in one sweep over the pairs: the same
    arithmetic as gradient() and laplacian(), so the same bits — and therefore exact for
    quadratic fields on every cut cloud too (checked directly)."""
    name, build, delta, dim = cut
    rng = np.random.default_rng([61, CUT_IDS.index(name)])
    x, _ = build(rng, 0.3)
    vol = np.full(len(x), delta**dim)
    h = HF * delta
    quad, q = quadratic_field(rng, dim)
    f = np.column_stack([quad(x), np.sin(x @ rng.normal(size=dim)), x[:, 0] ** 3])
    g, lap = derivatives(x, vol, f, h)
    assert np.array_equal(g, gradient(x, vol, f, h))
    assert np.array_equal(lap, laplacian(x, vol, f, h))
    gs, ls = derivatives(x, vol, f[:, 0], h)
    assert gs.shape == (len(x), dim) and ls.shape == (len(x),)
    assert np.array_equal(gs, g[:, 0, :]) and np.array_equal(ls, lap[:, 0])
    err = np.max(np.abs(ls - 2.0 * np.trace(q))) / (2.0 * np.linalg.norm(q))
    assert err <= LAP_TOL


@pytest.mark.parametrize("dim", [2, 3])
def test_vector_inputs_equal_componentwise_calls(dim):
    rng = np.random.default_rng([14, dim])
    delta = 0.05 if dim == 2 else 0.1
    x, _ = wall_2d(rng, 0.2, 0.3) if dim == 2 else plane_3d(rng, 0.2, [0.1, 0.2, 1.0])
    vol = np.full(len(x), delta**dim)
    h = HF * delta
    k = 4
    f = np.column_stack([np.sin(x @ rng.normal(size=dim)) for _ in range(k)])
    g = gradient(x, vol, f, h)
    lap = laplacian(x, vol, f, h)
    assert g.shape == (len(x), k, dim) and lap.shape == (len(x), k)
    for q in range(k):
        np.testing.assert_allclose(g[:, q, :], gradient(x, vol, f[:, q], h), rtol=1e-14, atol=1e-13)
        np.testing.assert_allclose(lap[:, q], laplacian(x, vol, f[:, q], h), rtol=1e-14, atol=1e-12)
    v = f[:, :dim]
    gv = gradient(x, vol, v, h)
    np.testing.assert_allclose(
        divergence(x, vol, v, h), np.trace(gv, axis1=1, axis2=2), rtol=1e-14, atol=1e-13
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_results_follow_the_callers_ordering(dim):
    """Operators sort particles by cell internally: shuffling the input shuffles the output
    (checked with a non-polynomial field, for which the values differ per particle)."""
    rng = np.random.default_rng([15, dim])
    x, _ = hole_2d(rng, 0.2) if dim == 2 else sphere_3d(rng, 0.2)
    delta = 0.05 if dim == 2 else 0.1
    vol = np.full(len(x), delta**dim) * rng.uniform(0.9, 1.1, len(x))
    f = np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1])
    g, lap = gradient(x, vol, f, HF * delta), laplacian(x, vol, f, HF * delta)
    b, bh = correction_tensors(x, vol, HF * delta)
    p = rng.permutation(len(x))
    np.testing.assert_allclose(
        gradient(x[p], vol[p], f[p], HF * delta), g[p], rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        laplacian(x[p], vol[p], f[p], HF * delta), lap[p], rtol=1e-10, atol=1e-10
    )
    b2, bh2 = correction_tensors(x[p], vol[p], HF * delta)
    np.testing.assert_allclose(b2, b[p], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(bh2, bh[p], rtol=1e-10, atol=1e-10)


# =========================================================================== B and B̂
def reference_corrections(x, vol, h, i):
    """Dense NumPy B_i = [Σ_j ω_j ∇W_ij ⊗ (r_j − r_i)]⁻¹ (s6) and B̂_i (symmetric) solving
    B̂_i : A_i = −I with A_abcd = Σ ω W' r e_a e_b e_c e_d + Q_abe B_ef T_fcd (s15)."""
    dim = x.shape[1]
    dx = x[i] - x
    r = np.linalg.norm(dx, axis=1)
    m = (r < h) & (np.arange(len(x)) != i)
    dx, r = dx[m], r[m]
    e = dx / r[:, None]
    wv = vol[m] * kernel_derivative(r, h, dim)
    grad_w = wv[:, None] * e  # ω_j ∇_i W_ij
    b = np.linalg.inv(np.einsum("pa,pb->ab", grad_w, -dx))
    a4 = np.einsum("p,pa,pb,pc,pd->abcd", wv * r, e, e, e, e)
    q3 = np.einsum("p,pa,pb,pc->abc", wv, e, e, e)
    t3 = np.einsum("p,pa,pb,pc->abc", wv * r * r, e, e, e)
    a4 = a4 + np.einsum("abe,ef,fcd->abcd", q3, b, t3)
    sym = list(itertools.combinations_with_replacement(range(dim), 2))
    basis = []
    for a, c in sym:
        s = np.zeros((dim, dim))
        s[a, c] = s[c, a] = 1.0
        basis.append(s)
    g = np.array([[np.einsum("ab,abcd->cd", s, a4)[c, d] for s in basis] for c, d in sym])
    rhs = np.array([-1.0 if c == d else 0.0 for c, d in sym])
    coef = np.linalg.solve(g, rhs)
    return b, sum(k * s for k, s in zip(coef, basis, strict=True))


@pytest.mark.parametrize(
    "cut", [CUTS[1], CUTS[2], CUTS[5], CUTS[7], CUTS[8]], ids=[CUT_IDS[k] for k in (1, 2, 5, 7, 8)]
)
def test_corrections_match_dense_reference(cut):
    """B and B̂ from the Numba kernel equal an independent dense evaluation of s6/s15 at
    fluid particles and surface particles (those are the ill-conditioned ones: the comparison
    is relative to |B̂|)."""
    name, build, delta, dim = cut
    rng = np.random.default_rng([16, CUT_IDS.index(name)])
    x, nf = build(rng, 0.3)
    vol = np.full(len(x), delta**dim) * rng.uniform(0.8, 1.2, len(x))
    h = HF * delta
    b, bh = correction_tensors(x, vol, h)
    pick = np.r_[rng.choice(nf, 12, replace=False), rng.choice(np.arange(nf, len(x)), 12)]
    for i in pick:
        rb, rbh = reference_corrections(x, vol, h, i)
        np.testing.assert_allclose(b[i], rb, rtol=0, atol=1e-11 * np.abs(rb).max())
        np.testing.assert_allclose(bh[i], rbh, rtol=0, atol=1e-9 * np.abs(rbh).max())
        np.testing.assert_allclose(bh[i], bh[i].T, rtol=0, atol=1e-12 * np.abs(rbh).max())


@pytest.mark.parametrize("cut", CUTS, ids=CUT_IDS)
def test_bhat_well_conditioned_next_to_walls(cut):
    """Fluid particles whose support is closed by a surface layer (not touching the free faces
    of the box) keep |B̂| = O(1) (measured ≤ 3 at 0.3δ jitter), whereas one-sided supports —
    the surface particles themselves, free faces — reach |B̂| ~ 1e2–1e5."""
    name, build, delta, dim = cut
    rng = np.random.default_rng([31, CUT_IDS.index(name)])
    x, nf = build(rng, 0.3)
    h = HF * delta
    _, bh = correction_tensors(x, np.full(len(x), delta**dim), h)
    side = (24 if dim == 2 else 12) * delta
    closed = (np.min(np.minimum(x, side - x), axis=1) >= h) & (np.arange(len(x)) < nf)
    assert closed.sum() > 50
    worst = np.linalg.norm(bh[closed], axis=(1, 2)).max()
    assert worst <= 5.0, f"{name}: max |B̂|_F at wall-bounded fluid particles = {worst:.1f}"


def lattice_sum_b(dim, hf):
    """Independent lattice sum: on a regular lattice M = −Σ_k δ^d W'(|k|δ) |k|δ e e = m I."""
    k = lattice([-4] * dim, [4] * dim, 1.0)
    r = np.linalg.norm(k, axis=1)
    k, r = k[(r > 0) & (r < hf)], r[(r > 0) & (r < hf)]
    m = -np.sum(kernel_derivative(r, hf, dim) * k[:, 0] ** 2 / r)
    return 1.0 / m


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("hf,bound", [(2.6, 0.03), (3.0, 0.003)])
def test_corrections_tend_to_identity_in_lattice_interior(dim, hf, bound):
    """Interior of a regular lattice: B = B̂ = b I with b − 1 the Wendland C2 lattice-sum error
    (2-D: 2.68 % at h = 2.6δ, 0.26 % at 3δ; 3-D: 2.16 %, 0.062 %). Nonzero: the correction
    matters even in a full support."""
    rng = np.random.default_rng([17, dim, int(10 * hf)])
    delta = rng.uniform(0.02, 0.2)
    n = 22 if dim == 2 else 11
    x = lattice([0] * dim, [(n - 1) * delta] * dim, delta) + rng.uniform(-5, 5, dim)
    vol = np.full(len(x), delta**dim)
    h = hf * delta
    b, bh = correction_tensors(x, vol, h)
    lo, hi = x.min(0) + h, x.max(0) - h
    inner = in_box(x, lo, hi)
    assert inner.sum() > 20
    eye = np.eye(dim)
    dev_b = np.abs(b[inner] - eye).max()
    dev_bh = np.abs(bh[inner] - eye).max()
    expected = lattice_sum_b(dim, hf)
    msg = f"dim={dim} h={hf}δ: max|B−I| = {dev_b:.4%}, max|B̂−I| = {dev_bh:.4%}"
    assert dev_b <= bound and dev_bh <= bound, msg
    assert dev_b > 1e-4 and dev_bh > 1e-4, msg + " (the correction should not vanish)"
    np.testing.assert_allclose(
        b[inner], np.broadcast_to(expected * eye, b[inner].shape), rtol=0, atol=1e-12, err_msg=msg
    )
    np.testing.assert_allclose(bh[inner], b[inner], rtol=0, atol=1e-11, err_msg=msg)


# =========================================================================== convergence
def smooth_field(x):
    """u = sin(3x) cos(2y) [cos z], its gradient and Laplacian."""
    s3, c3 = np.sin(3 * x[:, 0]), np.cos(3 * x[:, 0])
    s2, c2 = np.sin(2 * x[:, 1]), np.cos(2 * x[:, 1])
    u = s3 * c2
    g = np.column_stack([3 * c3 * c2, -2 * s3 * s2])
    if x.shape[1] == 3:
        cz, sz = np.cos(x[:, 2]), np.sin(x[:, 2])
        g = np.column_stack([g * cz[:, None], -u * sz])
        u = u * cz
        return u, g, -14.0 * u
    return u, g, -13.0 * u


def errors(x, vol, h, sel, box=None, field=smooth_field):
    u, g, lap = field(x)
    eg = np.linalg.norm(gradient(x, vol, u, h, box) - g, axis=1)[sel]
    el = np.abs(laplacian(x, vol, u, h, box) - lap)[sel]
    return np.array([eg.max(), el.max(), np.sqrt(np.mean(eg**2)), np.sqrt(np.mean(el**2))])


def orders(deltas, errs):
    """Pairwise observed orders log2(e_k / e_k+1) and the least-squares slope, per column."""
    le, ld = np.log(np.asarray(errs)), np.log(np.asarray(deltas))
    pair = (le[:-1] - le[1:]) / (ld[:-1] - ld[1:])[:, None]
    return pair, np.polyfit(ld, le, 1)[0]


def report(deltas, errs):
    pair, fit = orders(deltas, errs)
    names = ["grad max", "lap max", "grad rms", "lap rms"]
    return "; ".join(
        f"{nm}: err {np.array2string(np.asarray(errs)[:, k], precision=2)} orders "
        f"{np.array2string(pair[:, k], precision=2)} fit {fit[k]:.2f}"
        for k, nm in enumerate(names)
    )


def interior_patch(dim, delta, rho, rng=None, jitter=0.0):
    """Lattice ball around c with every particle within ρ + h + 2δ (so particles within ρ of c
    have complete supports); returns the cloud and the evaluation mask |x − c| ≤ ρ."""
    c = np.array([0.3, 0.2, 0.1][:dim])
    big = rho + HF * delta + 2 * delta
    x = lattice(c - big, c + big, delta)
    x = x[np.linalg.norm(x - c, axis=1) <= big]
    if jitter:
        x = x + rng.uniform(-jitter, jitter, x.shape) * delta
    return x, np.linalg.norm(x - c, axis=1) <= rho


def wall_strip_2d(n, rng=None, jitter=0.0):
    """Channel-wall strip periodic in x (length 2π/3: u is periodic), wall at y = 0 with a
    line of surface particles, fluid rows y = δ … ≥ 2h + δ. δ = L/n."""
    length = 2 * math.pi / 3
    delta = length / n
    rows = math.ceil(2 * HF + 1)
    xf = lattice([0, delta], [length - 0.5 * delta, rows * delta], delta)
    if jitter:
        xf = xf + rng.uniform(-jitter, jitter, xf.shape) * delta
    xs = lattice([0, 0], [length - 0.5 * delta, 0], delta)
    return np.vstack([xf, xs]), len(xf), delta, np.array([length, 0.0])


def wall_patch_3d(delta, rho, rng=None, jitter=0.0):
    """Wall z = 0 (square lattice of surface particles) under a lattice of fluid z ≥ δ; lateral
    extent ρ + h + 2δ around (x0, y0) so particles within ρ laterally have complete supports."""
    c = np.array([0.3, 0.2])
    big = rho + HF * delta + 2 * delta
    top = 2 * HF * delta + 2 * delta
    xf = lattice(np.r_[c - big, delta], np.r_[c + big, top], delta)
    if jitter:
        xf = xf + rng.uniform(-jitter, jitter, xf.shape) * delta
    xs = lattice(np.r_[c - big, 0.0], np.r_[c + big, 0.0], delta)
    x = np.vstack([xf, xs])
    lateral = np.all(np.abs(x[:, :2] - c) <= rho, axis=1)
    return x, len(xf), lateral


DELTAS = {2: [0.02, 0.01, 0.005], 3: [0.05, 0.025, 0.0125]}
RHO = {2: 0.2, 3: 0.1}


@pytest.mark.parametrize("dim", [2, 3])
def test_convergence_interior_regular_lattice(dim):
    """Interior of a regular lattice: gradient and Laplacian converge at order 2 (max norm;
    odd moments vanish by symmetry). Asserted: every pairwise order ≥ 1.8."""
    errs = []
    for d in DELTAS[dim]:
        x, sel = interior_patch(dim, d, RHO[dim])
        errs.append(errors(x, np.full(len(x), d**dim), HF * d, sel))
    pair, _ = orders(DELTAS[dim], errs)
    msg = report(DELTAS[dim], errs)
    assert np.all(pair[:, :2] >= 1.8), msg


def test_convergence_next_to_wall_regular_2d():
    """Particles within h of a wall with a surface layer (the surface particles included),
    regular lattice: max-norm orders ≥ 0.9 for gradient and Laplacian."""
    ns = [52, 104, 208]
    errs, deltas = [], []
    for n in ns:
        x, nf, d, box = wall_strip_2d(n)
        sel = x[:, 1] <= HF * d
        errs.append(errors(x, np.full(len(x), d**2), HF * d, sel, box))
        deltas.append(d)
    pair, _ = orders(deltas, errs)
    assert np.all(pair[:, :2] >= 0.9), report(deltas, errs)


def test_convergence_next_to_wall_regular_3d():
    errs = []
    for d in DELTAS[3]:
        x, nf, lateral = wall_patch_3d(d, RHO[3])
        sel = lateral & (x[:, 2] <= HF * d)
        errs.append(errors(x, np.full(len(x), d**3), HF * d, sel))
    pair, _ = orders(DELTAS[3], errs)
    assert np.all(pair[:, :2] >= 0.9), report(DELTAS[3], errs)


JITTER_CONV = 0.3  # jitter amplitude (× δ) of the convergence tests on jittered lattices


@pytest.mark.parametrize("dim", [2, 3])
def test_convergence_interior_jittered_lattice(dim):
    """Jittered lattice (0.3 δ, fixed seed): truncation error O(h) → order 1. Each resolution
    is a new random cloud, so the observed order is noisy; it is measured on the RMS error over
    the evaluation region (the max norm also grows with the number of samples of the jitter
    pattern) by a least-squares fit over the three resolutions: asserted ≥ 0.9."""
    rng = np.random.default_rng([18, dim])
    errs = []
    for d in DELTAS[dim]:
        x, sel = interior_patch(dim, d, RHO[dim] * 1.5, rng, JITTER_CONV)
        errs.append(errors(x, np.full(len(x), d**dim), HF * d, sel))
    _, fit = orders(DELTAS[dim], errs)
    assert fit[2] >= 0.9 and fit[3] >= 0.9, report(DELTAS[dim], errs)


def test_convergence_next_to_wall_jittered_2d():
    """Jittered fluid within h of a wall (fluid particles): RMS least-squares order ≥ 0.9."""
    rng = np.random.default_rng([19, 2])
    errs, deltas = [], []
    for n in [52, 104, 208]:
        x, nf, d, box = wall_strip_2d(n, rng, JITTER_CONV)
        sel = (x[:, 1] <= HF * d) & (np.arange(len(x)) < nf)
        errs.append(errors(x, np.full(len(x), d**2), HF * d, sel, box))
        deltas.append(d)
    _, fit = orders(deltas, errs)
    assert fit[2] >= 0.9 and fit[3] >= 0.9, report(deltas, errs)


def test_convergence_next_to_wall_jittered_3d():
    rng = np.random.default_rng([20, 3])
    errs = []
    for d in DELTAS[3]:
        x, nf, lateral = wall_patch_3d(d, RHO[3], rng, JITTER_CONV)
        sel = lateral & (x[:, 2] <= HF * d) & (np.arange(len(x)) < nf)
        errs.append(errors(x, np.full(len(x), d**3), HF * d, sel))
    _, fit = orders(DELTAS[3], errs)
    assert fit[2] >= 0.9 and fit[3] >= 0.9, report(DELTAS[3], errs)


def surface_errors_jittered(dim, seed):
    rng = np.random.default_rng(seed)
    errs, deltas = [], []
    if dim == 2:
        for n in [52, 104, 208]:
            x, nf, d, box = wall_strip_2d(n, rng, JITTER_CONV)
            errs.append(errors(x, np.full(len(x), d**2), HF * d, np.arange(len(x)) >= nf, box))
            deltas.append(d)
    else:
        for d in DELTAS[3]:
            x, nf, lateral = wall_patch_3d(d, RHO[3], rng, JITTER_CONV)
            errs.append(
                errors(x, np.full(len(x), d**3), HF * d, lateral & (np.arange(len(x)) >= nf))
            )
            deltas.append(d)
    return deltas, errs


@pytest.mark.parametrize("dim", [2, 3])
def test_gradient_convergence_at_surface_particles_jittered(dim):
    """The surface particles themselves under jittered fluid (their ⟨∇V⟩ gives the traction on
    a body, M19): RMS least-squares order ≥ 0.9."""
    deltas, errs = surface_errors_jittered(dim, [21, dim])
    _, fit = orders(deltas, errs)
    assert fit[0] >= 0.9 or fit[2] >= 0.9, report(deltas, errs)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "M6 as written: at a surface particle the support is one-sided and B̂ is "
        "ill-conditioned (|B̂| ≈ 115 on a regular lattice in 3-D, up to ~1e4 under 0.3δ jitter), "
        "so the O(h) truncation error is amplified and does not decrease: measured RMS "
        "least-squares orders 0.65 (2-D, errors 0.74, 3.6, 0.30) and −0.25 (3-D, errors 1.2, "
        "3.9, 1.8), max errors up to 35 and 27 for |∇²u| ≤ 13, 14. Exactness for quadratics "
        "still holds there. This is why the wall-pressure rule (M11) takes ⟨∇²V⟩_b as the "
        "kernel-weighted average of the fluid neighbours' ⟨∇²V⟩ (docs/method.md)."
    ),
)
@pytest.mark.parametrize("dim", [2, 3])
def test_laplacian_convergence_at_surface_particles_jittered(dim):
    deltas, errs = surface_errors_jittered(dim, [21, dim])
    _, fit = orders(deltas, errs)
    assert fit[3] >= 0.9, report(deltas, errs)


def periodic_field(length):
    k = 2 * math.pi / length

    def field(x):
        u = np.sin(k * x[:, 0])
        g = np.zeros_like(x)
        g[:, 0] = k * np.cos(k * x[:, 0])
        return u, g, -(k**2) * u

    return field


@pytest.mark.parametrize("dim", [2, 3])
def test_periodic_box_convergence(dim):
    """⟨∇u⟩ and ⟨∇²u⟩ of sin(2πx/L) on a fully periodic lattice (3-D: L × 6δ × 6δ, short
    periodic axes of 2.3 h) converge at order ≥ 1.8 at every particle (max norm)."""
    length = 1.0
    errs, deltas = [], []
    for n in [16, 32, 64]:
        d = length / n
        lengths = np.array([length] + [6 * d] * (dim - 1))
        x = lattice([0] * dim, lengths - 0.5 * d, d)
        x = x + np.random.default_rng([22, dim, n]).uniform(-1, 1, dim) * d  # arbitrary offset
        errs.append(
            errors(x, np.full(len(x), d**dim), HF * d, slice(None), lengths, periodic_field(length))
        )
        deltas.append(d)
    pair, _ = orders(deltas, errs)
    assert np.all(pair[:, :2] >= 1.8), report(deltas, errs)


@pytest.mark.parametrize("dim,axes", [(2, "all"), (2, "one"), (3, "all")])
def test_periodic_equals_explicit_images(dim, axes):
    """A jittered cloud in a periodic box gives the same B, B̂, gradient and Laplacian (of
    arbitrary particle values) as the non-periodic operators on the cloud tiled 3× along the
    periodic axes (central copy)."""
    rng = np.random.default_rng([23, dim, axes == "one"])
    n = 12 if dim == 2 else 7
    delta = 0.1
    x = jittered_box(rng, dim, n, delta, 0.3)
    periodic = np.ones(dim, bool) if axes == "all" else np.arange(dim) == 0
    box = np.where(periodic, n * delta, 0.0)
    vol = np.full(len(x), delta**dim) * rng.uniform(0.9, 1.1, len(x))
    f = rng.normal(size=(len(x), 2))
    h = HF * delta
    shifts = np.array(list(itertools.product(*[(0, -1, 1) if p else (0,) for p in periodic])))
    xt = np.vstack([x + s * box for s in shifts])  # shift (0, …, 0) first: the central copy
    vt, ft = np.tile(vol, len(shifts)), np.tile(f, (len(shifts), 1))
    c = slice(0, len(x))
    b, bh = correction_tensors(x, vol, h, box)
    bt, bht = correction_tensors(xt, vt, h)
    np.testing.assert_allclose(b, bt[c], rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(bh, bht[c], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        gradient(x, vol, f, h, box), gradient(xt, vt, ft, h)[c], rtol=1e-10, atol=1e-10
    )
    np.testing.assert_allclose(
        laplacian(x, vol, f, h, box), laplacian(xt, vt, ft, h)[c], rtol=1e-8, atol=1e-8
    )


# =========================================================================== singular cases
def _all_operators(x, vol, h, dim):
    f = np.ones(len(x))
    return [
        lambda: gradient(x, vol, f, h),
        lambda: divergence(x, vol, np.ones((len(x), dim)), h),
        lambda: laplacian(x, vol, f, h),
        lambda: derivatives(x, vol, f, h),
        lambda: correction_tensors(x, vol, h),
    ]


@pytest.mark.parametrize("dim", [2, 3])
def test_isolated_particle_raises(dim):
    rng = np.random.default_rng([24, dim])
    delta = 0.1
    x = jittered_box(rng, dim, 6, delta, 0.2)
    lone = rng.integers(0, len(x))
    x = np.insert(x, lone, np.full(dim, 10.0), axis=0)  # far away: no neighbours
    vol = np.full(len(x), delta**dim)
    for op in _all_operators(x, vol, HF * delta, dim):
        with pytest.raises(SingularNeighbourhoodError) as err:
            op()
        assert err.value.particles.tolist() == [lone]
        assert str(lone) in str(err.value)


@pytest.mark.parametrize("dim", [2, 3])
def test_collinear_and_coplanar_sets_raise(dim):
    """A collinear chain (2-D/3-D) and, in 3-D, a coplanar patch next to a healthy cloud: B is
    singular at exactly those particles, which the error names (in the caller's ordering)."""
    rng = np.random.default_rng([26, dim])
    delta = 0.1
    good = jittered_box(rng, dim, 6, delta, 0.2)
    t = rng.normal(size=dim)
    t /= np.linalg.norm(t)
    chain = 5.0 + np.arange(7)[:, None] * 0.8 * delta * t
    bad = [chain]
    if dim == 3:
        u, v = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
        k = np.arange(4) * 0.9 * delta
        a, b = np.meshgrid(k, k, indexing="ij")
        bad.append(-5.0 + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v)
    x = np.vstack([good, *bad])
    p = rng.permutation(len(x))
    x = x[p]
    expected = np.sort(np.nonzero(p >= len(good))[0])
    vol = np.full(len(x), delta**dim)
    for op in _all_operators(x, vol, HF * delta, dim):
        with pytest.raises(SingularNeighbourhoodError) as err:
            op()
        assert np.array_equal(np.sort(err.value.particles), expected)
    # a cloud that is entirely collinear
    line = np.arange(12)[:, None] * 0.5 * delta * t
    with pytest.raises(SingularNeighbourhoodError) as err:
        gradient(line, np.full(12, delta**dim), np.zeros(12), HF * delta)
    assert np.array_equal(np.sort(err.value.particles), np.arange(12))


def test_second_derivative_singular_only():
    """Three particles in a triangle (2 neighbours each, 2-D): B exists, so the gradient is
    exact for linear fields, but B̂ (3 unknowns) does not: the Laplacian raises, naming them."""
    rng = np.random.default_rng([28, 2])
    delta = 0.1
    good = jittered_box(rng, 2, 6, delta, 0.2)
    tri = 4.0 + np.array([[0.0, 0.0], [0.1, 0.02], [0.03, 0.11]])
    x = np.vstack([good, tri])
    vol = np.full(len(x), delta**2)
    f, c = linear_field(rng, 2)
    assert grad_rel_error(x, vol, HF * delta, f, c) <= GRAD_TOL
    with pytest.raises(SingularNeighbourhoodError, match="B̂") as err:
        laplacian(x, vol, f(x), HF * delta)
    assert np.array_equal(np.sort(err.value.particles), len(good) + np.arange(3))


@pytest.mark.parametrize("dim", [2, 3])
def test_coincident_particles_raise_not_nan(dim):
    """Two particles at the same position: e_ij = 0/0 is undefined; the operators report both
    particles instead of returning NaN."""
    rng = np.random.default_rng([29, dim])
    delta = 0.1
    x = jittered_box(rng, dim, 6, delta, 0.2)
    k = int(rng.integers(0, len(x)))
    x = np.vstack([x, x[[k]]])
    vol = np.full(len(x), delta**dim)
    for op in _all_operators(x, vol, HF * delta, dim):
        with pytest.raises(SingularNeighbourhoodError) as err:
            op()
        assert sorted(err.value.particles.tolist()) == [k, len(x) - 1]


@st.composite
def sparse_clouds(draw):
    dim = draw(st.sampled_from([2, 3]))
    n = draw(st.integers(1, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    spread = draw(st.floats(0.3, 4.0))
    x = rng.random((n, dim)) * spread
    kind = draw(st.sampled_from(["random", "collinear", "coplanar", "duplicate", "lattice"]))
    if kind == "collinear" and n > 2:
        m = n // 2
        x[:m] = x[0] + np.outer(rng.random(m), rng.normal(size=dim))
    elif kind == "coplanar" and dim == 3:
        x[:, 2] = 0.3
    elif kind == "duplicate" and n > 1:
        x[-1] = x[0]
    elif kind == "lattice":
        x = np.round(x * 4) / 4
    return x, dim


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sparse_clouds())
def test_property_never_nan(case):
    """On arbitrary (often degenerate) clouds every operator either raises
    SingularNeighbourhoodError or returns finite values."""
    x, dim = case
    vol = np.full(len(x), 0.01)
    h = 0.6
    f = np.sin(x).sum(axis=1)
    for op in (
        lambda: gradient(x, vol, f, h),
        lambda: laplacian(x, vol, f, h),
        lambda: divergence(x, vol, np.cos(x), h),
        lambda: np.stack(correction_tensors(x, vol, h)),
    ):
        try:
            out = op()
        except SingularNeighbourhoodError as err:
            assert err.particles.size > 0
            assert np.all((err.particles >= 0) & (err.particles < len(x)))
        else:
            assert np.all(np.isfinite(out))


# =========================================================================== properties
@st.composite
def walled_lattices(draw):
    dim = draw(st.sampled_from([2, 3]))
    jitter = draw(st.floats(0.0, 0.3))
    seed = draw(st.integers(0, 2**32 - 1))
    coef = draw(
        st.lists(st.floats(-3.0, 3.0), min_size=1 + dim + dim * dim, max_size=1 + dim + dim * dim)
    )
    corner = draw(st.booleans())
    theta = draw(st.floats(-0.5, 0.5))
    return dim, jitter, seed, np.array(coef), corner, theta


def small_walled_cloud(dim, rng, jitter, corner, theta, delta=0.1):
    """Small jittered lattice around a wall point p0 (a disc/ball of radius 6δ/4δ, so the
    free boundary meets the walls at right angles and leaves no thin slivers), cut by one
    wall — or by two perpendicular walls meeting at p0 (a corner in 2-D, an edge in 3-D) —
    at angle θ, each wall carrying a surface layer at spacing δ that ends δ inside the free
    boundary."""
    radius = (6.0 if dim == 2 else 4.0) * delta
    p0 = 0.3 + rng.uniform(-0.5, 0.5, dim) * delta
    x = lattice(p0 - radius - delta, p0 + radius + delta, delta)
    x = x + rng.uniform(-jitter, jitter, x.shape) * delta
    x = x[np.linalg.norm(x - p0, axis=1) <= radius]
    # orthonormal frame (columns of rot): t1, [t3,] n1. Wall 1: normal n1 through p0; in a
    # corner, wall 2: normal t1 through p0, the fluid in (x − p0)·n1 > 0, (x − p0)·t1 > 0.
    c, s_ = math.cos(theta), math.sin(theta)
    if dim == 2:
        rot = np.array([[c, -s_], [s_, c]])
    else:
        c7, s7 = math.cos(0.7 * theta), math.sin(0.7 * theta)
        rot = np.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]]) @ np.array(
            [[1.0, 0.0, 0.0], [0.0, c7, -s7], [0.0, s7, c7]]
        )
    t1, n1 = rot[:, 0], rot[:, dim - 1]
    keep = (x - p0) @ n1 >= 0.5 * delta
    if corner:
        keep &= (x - p0) @ t1 >= 0.5 * delta
    x = x[keep]
    k = np.arange(-10, 11) * delta
    a = np.repeat(k, k.size if dim == 3 else 1)
    b = np.tile(k, k.size)[:, None] * rot[:, 1] if dim == 3 else 0.0
    wall1 = p0 + a[:, None] * t1 + b
    if corner:
        wall2 = p0 + a[:, None] * n1 + b
        surf = np.vstack([wall1[a >= 0], wall2[a > 0]])  # the corner / edge line once
    else:
        surf = wall1
    surf = surf[np.linalg.norm(surf - p0, axis=1) <= radius - delta]
    return (np.vstack([x, surf]), len(x)), delta


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(walled_lattices())
@example((3, 0.0, 2000, np.linspace(-1.0, 1.0, 13), False, 0.0))  # a rim with B̂ singular
def test_property_exactness_on_random_walled_lattices(case):
    """Exact where the operators are defined: a generated cloud in which some particle's
    neighbourhood is degenerate (for example a surface particle at the rim of the wall patch
    whose neighbours lie on only two planes, so no quadratic in the normal direction can be
    fitted: B̂ is singular) is outside the property; the operators flag it
    (SingularNeighbourhoodError, tested by test_second_derivative_singular_only and the tests before it)."""
    dim, jitter, seed, coef, corner, theta = case
    rng = np.random.default_rng(seed)
    (x, nf), delta = small_walled_cloud(dim, rng, jitter, corner, theta)
    vol = np.full(len(x), delta**dim)
    h = HF * delta
    try:
        correction_tensors(x, vol, h)
    except SingularNeighbourhoodError:
        assume(False)
    a, c = coef[0], coef[1 : 1 + dim]
    q = coef[1 + dim :].reshape(dim, dim)
    q = 0.5 * (q + q.T)
    if np.linalg.norm(c) > 1e-6:
        assert grad_rel_error(x, vol, h, lambda y: a + y @ c, c) <= GRAD_TOL
    if np.linalg.norm(q) > 1e-6:
        fq = lambda y: a + y @ c + np.einsum("ni,ij,nj->n", y, q, y)  # noqa: E731
        assert lap_rel_error(x, vol, h, fq, q) <= LAP_TOL


@pytest.mark.xfail(
    strict=True,
    reason="round-off amplified near a singular neighbourhood: the rim cloud of the example "
    "above (B̂ singular, flagged) displaced by a jitter of 1.2e-7 δ is not flagged, and its "
    "Laplacian of u = z² is off by 6.3e-7 of |Hessian| (the property's tolerance is 1e-7): "
    "the singularity test of the B̂ system (a relative pivot below 1e-10) lets through a "
    "system close enough to singular to amplify round-off that far. Found by Hypothesis.",
)
def test_near_singular_rim_is_exact_to_round_off():
    dim, jitter, seed = 3, 1.192092896e-07, 604
    (x, nf), delta = small_walled_cloud(dim, np.random.default_rng(seed), jitter, False, 0.0)
    vol = np.full(len(x), delta**dim)
    h = HF * delta
    correction_tensors(x, vol, h)  # not flagged singular
    q = np.zeros((3, 3))
    q[2, 2] = 1.0
    assert lap_rel_error(x, vol, h, lambda y: y[:, 2] ** 2, q) <= LAP_TOL


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
@pytest.mark.parametrize("dim", [2, 3])
def test_threads_give_identical_results(dim):
    """Every kernel writes row i only, so 2 threads must reproduce 1 thread bit for bit
    (neighbour list, B, B̂, gradient, Laplacian) on a cloud of many work blocks."""
    rng = np.random.default_rng([30, dim])
    n = 70 if dim == 2 else 16
    delta = 1.0 / n
    x = jittered_box(rng, dim, n, delta, 0.3)
    vol = np.full(len(x), delta**dim)
    f = np.column_stack([np.sin(5 * x[:, 0]) * x[:, 1], np.cos(3 * x @ np.ones(dim))])
    h = HF * delta

    def run():
        nl = find_neighbours(x, h)
        b, bh = correction_tensors(x, vol, h)
        return (
            nl.start.copy(),
            nl.nbr.copy(),
            nl.dx.copy(),
            nl.fw.copy(),
            nl.ir2.copy(),
            b,
            bh,
            gradient(x, vol, f, h),
            laplacian(x, vol, f, h),
        )

    serial = run()
    numba.set_num_threads(2)
    try:
        parallel = run()
    finally:
        numba.set_num_threads(1)
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a, b)
