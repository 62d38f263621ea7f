"""The hand-written kinematics (gelshell.shell.fastforms) against the JAX AD reference.

The numba path differentiates the forms f(x) by hand and chains the material through
the thickness points (docs/theory.md#kernels-and-linear-solvers); the JAX AD kernels of
gelshell.shell.model stay the reference. Checked here: the forms, their Jacobian and the
contracted second derivative per element for every slot kind (interior, free, mirror,
half-turn) and both variants; the assembled energy, gradient and tangent of whole models
(a capsule quarter with a symmetry plane, a half-turn cut and free hole edges; an Ogden
plate); the tangent against finite differences of the gradient; chunked assembly.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

pytest.importorskip("numba")

from gelshell._jax import jax_x64  # noqa: E402
from gelshell.materials import Hydrogel, Ogden  # noqa: E402
from gelshell.mesh import SurfaceMesh  # noqa: E402
from gelshell.shell import fastforms as ff  # noqa: E402
from gelshell.shell import model as smod  # noqa: E402
from gelshell.shell.model import Section, ShellModel  # noqa: E402
from gelshell.shell.stencil import FREE, INTERIOR, MIRROR, ROTATION  # noqa: E402

from meshes import grid  # noqa: E402

jax = jax_x64()
import jax.numpy as jnp  # noqa: E402

RTOL = 1e-9


def _random_elements(m: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """m curved stencils with random slot kinds (all four), signs, planes and axes, and
    a random state (positions and edge angles)."""
    xy = np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 0.9], [1.1, 1.0], [-0.7, 0.6], [0.6, -0.8]])
    z = 0.3 * xy[:, 0] ** 2 + 0.2 * xy[:, 1] ** 2 - 0.15 * xy[:, 0] * xy[:, 1]
    X = np.column_stack([xy, z])[None] + 0.05 * rng.normal(size=(m, 6, 3))
    kind = rng.integers(0, 4, size=(m, 3))
    kind[:4] = [[INTERIOR] * 3, [FREE] * 3, [MIRROR] * 3, [ROTATION] * 3]
    sign = rng.choice([-1.0, 1.0], size=(m, 3))
    pp = rng.normal(size=(m, 3, 3))
    pn = rng.normal(size=(m, 3, 3))
    pn /= np.linalg.norm(pn, axis=-1, keepdims=True)
    x = np.concatenate([0.05 * rng.normal(size=(m, 18)), 0.3 * rng.normal(size=(m, 3))], 1)
    return x, X, sign, kind, pp, pn


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-element max relative difference, over the axes after the first."""
    ax = tuple(range(1, a.ndim))
    return np.abs(a - b).max(axis=ax) / np.abs(b).max(axis=ax)


@pytest.mark.parametrize("variant", ["sin", "tan"])
def test_forms_jacobian_and_hessian_match_ad(variant: str) -> None:
    rng = np.random.default_rng(3)
    m = 80
    x, X, sign, kind, pp, pn = _random_elements(m, rng)
    forms, _ = smod._split_energy_fns(Hydrogel, 4, variant)
    lam = rng.normal(size=(m, 6))
    hphi = rng.normal(size=(m, 6, 6))
    hphi = hphi + hphi.transpose(0, 2, 1)

    def contracted(xx, lm, *ka):
        return jax.hessian(lambda z: jnp.dot(lm, forms(z, *ka)))(xx)

    # one jitted AD reference (run op by op, JAX compiled each primitive: ~15 s idle)
    @jax.jit
    def reference(x, lam, *ka):
        return (jax.vmap(forms)(x, *ka), jax.vmap(jax.jacfwd(forms))(x, *ka),
                jax.vmap(contracted)(x, lam, *ka))

    f_ad, J_ad, H_ad = (np.array(a) for a in reference(x, lam, X, sign, kind, pp, pn))
    H_ad += np.einsum("mka,mkl,mlb->mab", J_ad, hphi, J_ad)
    g_ad = np.einsum("mka,mk->ma", J_ad, lam)

    # the numba kernels gather element DOFs from a global vector through a DOF map
    u = x.reshape(-1)
    dmap = np.arange(m * 21).reshape(m, 21)
    ids = rng.permutation(m)
    f, J = np.empty((m, 6)), np.empty((m, 6, 21))
    ff.forms_jacobian(u, dmap, X, sign, kind, pp, pn, ids, variant == "tan", f, J, 4)
    g, H = np.empty((m, 21)), np.empty((m, 21, 21))
    ff.element_hessians(u, dmap, X, sign, kind, pp, pn, ids, variant == "tan", lam[ids],
                        hphi[ids], g, H, 4)
    assert np.abs(f_ad).min() > 1e-3 and np.abs(H_ad).max() > 1e-1
    assert _rel(f, f_ad[ids]).max() <= RTOL
    assert _rel(J, J_ad[ids]).max() <= RTOL
    assert _rel(g, g_ad[ids]).max() <= RTOL
    for k in (INTERIOR, FREE, MIRROR, ROTATION):
        sel = (kind[ids] == k).any(axis=1)
        assert sel.sum() >= 4
        assert _rel(H[sel], H_ad[ids][sel]).max() <= RTOL, k
    # the unused gathered far vertex of free and mirror slots gets exactly nothing
    for i in range(3):
        dead = np.isin(kind[ids, i], (FREE, MIRROR))
        cols = slice(9 + 3 * i, 12 + 3 * i)
        assert np.all(J[dead][:, :, cols] == 0.0) and np.all(H[dead][:, cols] == 0.0)


@pytest.mark.parametrize("variant", ["sin", "tan"])
def test_forms_alone_are_those_of_forms_jacobian_to_the_bit(variant: str) -> None:
    """The forms-only kernel (energies, tangents) repeats forms_jacobian's operations: the
    same f bit for bit, for every slot kind, and f is not a trivial one (checked against
    the AD reference)."""
    rng = np.random.default_rng(5)
    m = 60
    x, X, sign, kind, pp, pn = _random_elements(m, rng)
    u, dmap, ids = x.reshape(-1), np.arange(m * 21).reshape(m, 21), rng.permutation(m)
    f, J, f0 = np.empty((m, 6)), np.empty((m, 6, 21)), np.empty((m, 6))
    ff.forms_jacobian(u, dmap, X, sign, kind, pp, pn, ids, variant == "tan", f, J, 3)
    ff.forms(u, dmap, X, sign, kind, pp, pn, ids, variant == "tan", f0, 3)
    np.testing.assert_array_equal(f0, f)
    forms, _ = smod._split_energy_fns(Hydrogel, 4, variant)
    f_ad = np.array(jax.jit(jax.vmap(forms))(x, X, sign, kind, pp, pn))
    assert _rel(f0, f_ad[ids]).max() <= RTOL


@pytest.fixture(scope="module")
def quarter():
    """The capsule's shear quarter: a symmetry plane (mirror slots), a half-turn cut
    (rotation slots), free hole edges and interior slots, with its constraints."""
    from gelshell.bcs import Displacement, HalfTurn, Symmetry, build_constraints
    from gelshell.geometry import generate

    mesh = generate("capsule-quarter", size=0.14, load_cap=0.45)
    bcs = [Symmetry("sym_y", (0, 1, 0)), HalfTurn("sym_z", (0.0, 1.0, 0.0)),
           Displacement.prescribed("top", x=0.03, z=0.0)]
    mirror, amap = build_constraints(mesh, bcs)
    return mesh, mirror, amap


def _pair(model: ShellModel) -> ShellModel:
    """The same model on the JAX AD kernels (shares stencils, pattern and groups)."""
    ref = copy.copy(model)
    ref._fast = None
    ref.kernels = "jax"
    return ref


def _state(model: ShellModel, rng: np.random.Generator, scale: float) -> np.ndarray:
    u = scale * rng.normal(size=model.n_dof)
    u[3 * model.n_vertices:] *= 10.0  # edge angles of order 10 scale
    return u


@pytest.mark.parametrize("variant", ["sin", "tan"])
def test_model_energy_gradient_tangent_match_ad(quarter, variant: str) -> None:
    mesh, mirror, _ = quarter
    model = ShellModel(mesh, Section(0.03, Hydrogel(1.0, 2.17, 1e-3)), mirror_edges=mirror,
                       variant=variant)
    assert model.kernels == "numba"
    kinds = set(np.unique(model.stencils.slot_kind).tolist())
    assert kinds == {INTERIOR, FREE, MIRROR, ROTATION}
    ref = _pair(model)
    rng = np.random.default_rng(11)
    # the undamaged reference state (zero energy and force), then a damaged deformed one
    # (within round-off of C = I with p < 1 the split density's eigen-gap floor gives
    # spurious forces; the model pins elements exactly at rest to their reference forms,
    # tested in test_damaged_reference_state_is_force_free)
    for scale, p in ((0.0, None), (0.01, rng.uniform(0.2, 1.0, mesh.n_triangles))):
        u = _state(model, rng, scale)
        E, g, K = model.energy_gradient_hessian(u, p)
        E0, g0, K0 = ref.energy_gradient_hessian(u, p)
        if scale == 0:  # stress-free: both forces vanish to round-off
            gs = 1e-15 * abs(K0).max()  # K times a unit length
            assert np.abs(g0).max() <= gs and np.abs(g).max() <= gs
        else:
            gs = np.abs(g0).max()
            assert np.abs(g - g0).max() <= RTOL * gs
        assert abs(E - E0) <= (RTOL * abs(E0) if scale else gs)
        assert abs(K - K0).max() <= RTOL * abs(K0).max()
        assert np.array_equal(K.indices, K0.indices) and np.array_equal(K.indptr, K0.indptr)
        Eg, gg = model.energy_gradient(u, p)
        assert (Eg == E if scale else abs(Eg - E) <= gs)
        assert np.abs(gg - g).max() <= (1.0 if scale == 0 else 1e-12) * gs
        es = RTOL * abs(E0) if scale else gs  # energy: zero to round-off at the reference
        assert abs(model.energy(u, p) - E0) <= es
        assert np.abs(model.element_energies(u, p) - ref.element_energies(u, p)).max() <= es


def test_tangent_is_the_derivative_of_the_gradient(quarter) -> None:
    """Directional finite differences of the (numba) gradient against K v. Undamaged
    (p = 1): the tension/compression split makes the damaged density only C1 where a
    stretch crosses 1, which a difference across the kink would see."""
    mesh, mirror, _ = quarter
    model = ShellModel(mesh, Section(0.03, Hydrogel(1.0, 2.17, 1e-3)), mirror_edges=mirror)
    rng = np.random.default_rng(5)
    u = _state(model, rng, 0.01)
    p = None
    _, _, K = model.energy_gradient_hessian(u, p)
    v = rng.normal(size=model.n_dof)
    eps = 1e-7  # central differences: the error is ~600 eps^2 here (measured down to 1e-7)
    fd = (model.energy_gradient(u + eps * v, p)[1]
          - model.energy_gradient(u - eps * v, p)[1]) / (2 * eps)
    Kv = K @ v
    assert np.abs(fd - Kv).max() <= 1e-6 * np.abs(Kv).max()
    # and the gradient is the derivative of the energy
    dE = (model.energy(u + eps * v, p) - model.energy(u - eps * v, p)) / (2 * eps)
    g = model.energy_gradient(u, p)[1]
    assert abs(dE - g @ v) <= 1e-6 * np.abs(g).sum() * np.abs(v).max()


def test_ogden_plate_and_chunks(monkeypatch) -> None:
    """Another material through the thickness-point chain, and an assembly split into
    several chunks gives the one-chunk result."""
    pts, tri = grid(12, 10, 1.0, 0.8, jitter=0.2, seed=2)
    mesh = SurfaceMesh(pts, tri)
    sec = Section(0.05, Ogden(mu=0.7, kappa=3.0, alpha=5.5), n_gauss=3)
    model = ShellModel(mesh, sec)
    ref = _pair(model)
    rng = np.random.default_rng(8)
    u = _state(model, rng, 0.02)
    E, g, K = model.energy_gradient_hessian(u)
    E0, g0, K0 = ref.energy_gradient_hessian(u)
    assert abs(E - E0) <= RTOL * abs(E0)
    assert np.abs(g - g0).max() <= RTOL * np.abs(g0).max()
    assert abs(K - K0).max() <= RTOL * abs(K0).max()
    monkeypatch.setattr(smod, "CHUNK", 70)
    chunked = ShellModel(mesh, sec)
    assert len(chunked._groups[0].chunks) == -(-mesh.n_triangles // 70)
    E1, g1, K1 = chunked.energy_gradient_hessian(u)
    assert abs(E1 - E) <= 1e-13 * abs(E)
    assert np.abs(g1 - g).max() <= 1e-13 * np.abs(g).max()
    assert abs(K1 - K).max() <= 1e-13 * abs(K).max()


def test_kernel_choice_and_bucket() -> None:
    pts, tri = grid(2, 2)
    with pytest.raises(ValueError, match="kernels"):
        ShellModel(SurfaceMesh(pts, tri), Section(0.1), kernels="fortran")
    assert ShellModel(SurfaceMesh(pts, tri), Section(0.1), kernels="jax").kernels == "jax"
    for m in (1, 256, 257, 1000, 2344, 11121, 16384, 100_000):
        b = smod._bucket(m)
        assert b >= m and (b <= 256 or b <= 1.13 * m or m <= 512)
    parts = smod._chunks(np.arange(40_000))
    assert len(parts) == 3 and max(map(len, parts)) <= smod.CHUNK
    assert np.array_equal(np.concatenate(parts), np.arange(40_000))


@pytest.mark.xfail(strict=True, reason="known bug, in the material density, not the kernels: "
                   "on this curved quarter at u = 0 with p < 1 the JAX AD kernels and the "
                   "numba path both give element forces of 4.9e-4 (identical); see "
                   "docs/theory.md#kernels-and-linear-solvers")
def test_damaged_reference_state_is_force_free(quarter) -> None:
    """At u = 0 the shell is stress-free whatever its damage: the element forces must
    vanish. Elements at rest take their reference forms bit for bit (the hand-written forms
    differ from them by ~1e-17, which on the capsule eighth alone made forces of ~7e-4);
    a force of the same size remains on this mesh in both kernels (strict xfail: the test
    tells when the material is fixed)."""
    mesh, mirror, _ = quarter
    model = ShellModel(mesh, Section(0.03, Hydrogel(1.0, 2.17, 1e-3)), mirror_edges=mirror)
    u = np.zeros(model.n_dof)
    for pv in (0.9, 0.5, 0.0):
        p = np.full(mesh.n_triangles, pv)
        _, g = model.energy_gradient(u, p)
        _, gh, K = model.energy_gradient_hessian(u, p)
        gs = 1e-15 * abs(K).max()
        assert np.abs(g).max() <= gs and np.abs(gh).max() <= gs


def test_a_gradient_at_the_same_u_reuses_its_forms_with_the_same_bits(quarter,
                                                                     monkeypatch) -> None:
    """The forms and Jacobians of the last gradient are reused for a gradient at the same
    u (another phase field: the staggered iteration's pair of gradients), recomputed
    when u changes, even in place; the results are those of a model that keeps nothing,
    bit for bit."""
    mesh, mirror, _ = quarter
    sec = Section(0.03, Hydrogel(1.0, 2.17, 1e-3))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    fresh = ShellModel(mesh, sec, mirror_edges=mirror)
    rng = np.random.default_rng(8)
    u = _state(model, rng, 0.01)
    p1, p2 = (rng.uniform(0.2, 1.0, mesh.n_triangles) for _ in range(2))
    calls = []
    inner = model._chunk_forms
    monkeypatch.setattr(model, "_chunk_forms", lambda *a, **k: calls.append(1) or inner(*a, **k))
    model.energy_gradient(u, p1)
    n1 = len(calls)
    E2, g2 = model.energy_gradient(u.copy(), p2)
    assert len(calls) == n1  # reused
    E2f, g2f = fresh.energy_gradient(u, p2)
    assert E2 == E2f and np.array_equal(g2, g2f)
    u[5] += 1e-3  # in place: the same array object, other values
    E3, g3 = model.energy_gradient(u, p2)
    assert len(calls) == 2 * n1
    fresh._kept_forms = None
    E3f, g3f = fresh.energy_gradient(u, p2)
    assert E3 == E3f and np.array_equal(g3, g3f) and not np.array_equal(g3, g2)
