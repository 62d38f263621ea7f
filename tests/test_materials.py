"""Tests of gelshell.materials: densities, derivatives, plane stress, reference solutions.

Every check compares against something independent of the code under test: finite
differences, numpy eigen-decompositions, scipy root finding on the 3D energy, linear
elasticity, the incompressible closed forms, or a 60-digit Decimal evaluation.
"""

from __future__ import annotations

import math
import threading
from decimal import Decimal, getcontext
from functools import cache

import numpy as np
import pytest
from scipy.optimize import brentq

from gelshell._jax import jax_x64
from gelshell import materials as M

jax = jax_x64()
import jax.numpy as jnp  # noqa: E402  (after jax_x64: float64 from the first array on)


# 3D reference energies (seed eq. 1-3 and 5-6, no plane stress), written out here
# independently of the plane-stress kernels they check.
def hydrogel_W3(c, gp, params):
    """3D hydrogel energy from the three squared principal stretches c (3,): (W, Wplus)."""
    mu, chi = params[0], params[1]
    c = jnp.asarray(c)
    J = jnp.sqrt(c[0] * c[1] * c[2])
    h = c - 1.0 - jnp.log(c)
    w_plus = 0.5 * mu * jnp.sum(jnp.where(c > 1.0, h, 0.0)) + 0.5 * chi * jnp.where(
        J > 1.0, (J - 1.0) ** 2, 0.0)
    w_minus = 0.5 * mu * jnp.sum(jnp.where(c > 1.0, 0.0, h)) + 0.5 * chi * jnp.where(
        J > 1.0, 0.0, (J - 1.0) ** 2)
    return gp * w_plus + w_minus, w_plus


def ogden_W3(c, params):
    """3D Ogden energy from the three squared principal stretches c (3,)."""
    mu, kappa, alpha = params[0], params[1], params[2]
    c = jnp.asarray(c)
    lnJ = 0.5 * jnp.sum(jnp.log(c))
    J = jnp.exp(lnJ)
    lbar_a = jnp.exp(alpha * (0.5 * jnp.log(c) - lnJ / 3.0))
    return 2.0 * mu / (alpha * alpha) * (jnp.sum(lbar_a) - 3.0) + 0.5 * kappa * (J - 1.0) ** 2

HYD = M.Hydrogel()  # mu = 1, chi = 2.17
OGD = M.Ogden()  # mu = 0.1, kappa = 1, alpha = -20
HP = HYD.params()
OP = OGD.params()
GBARS = {
    "identity": np.eye(2),
    "skew": np.array([[2.0, 0.7], [0.7, 1.5]]),  # non-identity, non-orthogonal reference basis
}
# (c1, c2, theta): squared principal stretches and the angle of the principal frame
STATES = {
    "reference": (1.0, 1.0, 0.0),
    "equibiaxial_1.3": (1.69, 1.69, 0.0),
    "equibiaxial_0.7": (0.49, 0.49, 0.0),
    "biaxial": (2.0, 1.2, 0.3),
    "mixed": (1.5, 0.6, 0.4),
    "mixed_isochoric": (1.8, 0.5, 1.1),
    "large_compression": (0.25, 0.09, 0.7),
}


def f64(x: float) -> np.float64:
    return np.float64(x)


def make_g(gbar: np.ndarray, c1: float, c2: float, theta: float) -> np.ndarray:
    """Current metric g with C2 = gbar^-1 g having eigenvalues c1, c2 (frame angle theta)."""
    L = np.linalg.cholesky(gbar)
    R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    Cs = R @ np.diag([c1, c2]) @ R.T
    return L @ Cs @ L.T


def vec(g: np.ndarray) -> np.ndarray:
    """Independent components (g11, g22, g12)."""
    return np.array([g[0, 0], g[1, 1], g[0, 1]])


def mat(v):
    return jnp.array([[v[0], v[2]], [v[2], v[1]]])


@cache
def kernels() -> dict:
    """Jitted value / gradient / Hessian w.r.t. (g11, g22, g12), built once per session."""

    def hyd(gbar, v, gp, p):
        return M.hydrogel_density(gbar, mat(v), gp, p)[0]

    def hyd_plus(gbar, v, gp, p):
        return M.hydrogel_density(gbar, mat(v), gp, p)[1]

    def ogd(gbar, v, p):
        return M.ogden_density(gbar, mat(v), p)

    k = {
        "hyd": jax.jit(hyd),
        "hyd_plus": jax.jit(hyd_plus),
        "hyd_grad": jax.jit(jax.grad(hyd, argnums=1)),
        "hyd_hess": jax.jit(jax.hessian(hyd, argnums=1)),
        "ogd": jax.jit(ogd),
        "ogd_grad": jax.jit(jax.grad(ogd, argnums=1)),
        "ogd_hess": jax.jit(jax.hessian(ogd, argnums=1)),
        "hyd_lam3": jax.jit(M.hydrogel_thickness_stretch),
        "ogd_lam3": jax.jit(M.ogden_thickness_stretch),
        "hyd_W3": jax.jit(hydrogel_W3),
        "ogd_W3": jax.jit(ogden_W3),
        "hyd_dWdg": jax.jit(jax.grad(lambda gb, g, gp, p: M.hydrogel_density(gb, g, gp, p)[0], 1)),
        "hyd_vm": jax.jit(M.hydrogel_effective_stress),
        "ogd_vm": jax.jit(M.ogden_effective_stress),
    }
    return k


def material_fns(name: str, gp: float):
    """(value, grad, hess) closures on v = (g11, g22, g12) for one material."""
    k = kernels()
    if name == "hydrogel":
        return (
            lambda gb, v: float(k["hyd"](gb, v, f64(gp), HP)),
            lambda gb, v: np.asarray(k["hyd_grad"](gb, v, f64(gp), HP)),
            lambda gb, v: np.asarray(k["hyd_hess"](gb, v, f64(gp), HP)),
        )
    return (
        lambda gb, v: float(k["ogd"](gb, v, OP)),
        lambda gb, v: np.asarray(k["ogd_grad"](gb, v, OP)),
        lambda gb, v: np.asarray(k["ogd_hess"](gb, v, OP)),
    )


def fd(fun, v: np.ndarray, h: float) -> np.ndarray:
    """4th-order central differences of fun (scalar or array valued) along each component."""
    cols = []
    for i in range(v.size):
        e = np.zeros_like(v)
        e[i] = h
        cols.append(
            (-np.asarray(fun(v + 2 * e)) + 8 * np.asarray(fun(v + e)) - 8 * np.asarray(fun(v - e))
             + np.asarray(fun(v - 2 * e))) / (12 * h)
        )
    return np.stack(cols, axis=-1)


# ----------------------------------------------------------------------------------------------
# derivatives vs finite differences
# ----------------------------------------------------------------------------------------------

CASES = [("hydrogel", 1.0), ("hydrogel", 0.3), ("ogden", 1.0)]


@pytest.mark.parametrize("gbar_name", list(GBARS))
@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("material,gp", CASES)
def test_gradient_and_hessian_vs_fd(material: str, gp: float, state: str, gbar_name: str) -> None:
    if material == "hydrogel" and gp != 1.0 and state == "reference":
        pytest.skip("degraded split is only C1 at the reference state: see test_reference_finite")
    gbar = GBARS[gbar_name]
    v = vec(make_g(gbar, *STATES[state]))
    W, grad, hess = material_fns(material, gp)
    g_ad, h_ad = grad(gbar, v), hess(gbar, v)
    assert np.all(np.isfinite(g_ad)) and np.all(np.isfinite(h_ad))
    h = 1e-4 * np.abs(v).max()
    g_fd = fd(lambda x: W(gbar, x), v, h)
    h_fd = fd(lambda x: grad(gbar, x), v, h)
    scale_g = max(np.abs(g_ad).max(), 1e-3 * np.abs(h_ad).max())  # zero stress at reference
    assert np.abs(g_fd - g_ad).max() <= 1e-8 * scale_g, (g_fd, g_ad)
    assert np.abs(h_fd - h_ad).max() <= 1e-9 * np.abs(h_ad).max(), (h_fd, h_ad)
    assert np.allclose(h_ad, h_ad.T, rtol=0, atol=1e-13 * np.abs(h_ad).max())


@pytest.mark.parametrize("gbar_name", list(GBARS))
def test_reference_finite(gbar_name: str) -> None:
    """At gbar = g (repeated stretches 1): W = W+ = 0, zero stress, finite tangent, any gp."""
    gbar = GBARS[gbar_name]
    v = vec(gbar)
    for material, gp in [("hydrogel", 1.0), ("hydrogel", 0.3), ("hydrogel", 0.0), ("ogden", 1)]:
        W, grad, hess = material_fns(material, gp)
        assert W(gbar, v) == pytest.approx(0.0, abs=1e-15)
        assert np.abs(grad(gbar, v)).max() < 1e-14
        H = hess(gbar, v)
        assert np.all(np.isfinite(H))
        # W is only C1 here for gp < 1: the Hessian is a one-sided value; for gp = 0 the side
        # picked (in-plane stretch, thickness free to keep J = 1) costs nothing, so H = 0.
        assert np.abs(H).max() > 0.01 or gp == 0.0
    assert float(kernels()["hyd_plus"](gbar, v, f64(0.3), HP)) == pytest.approx(0.0, abs=1e-15)


def test_reference_with_roundoff_gap() -> None:
    """Reference state reached through round-off (s ~ 1e-33, not 0): tangent still elastic.

    A mixed-branch evaluation there would give Hessian terms h'(c1) d''(s) ~ eps/d = O(1) noise.
    """
    gbar = GBARS["skew"]
    rng = np.random.default_rng(5)
    H_lin = linear_plane_stress_hessian(gbar, HYD.mu, HYD.chi)
    Ho_lin = linear_plane_stress_hessian(gbar, OGD.mu, OGD.kappa - 2 * OGD.mu / 3)
    n_gap = 0
    for _ in range(20):
        Q = rng.normal(size=(2, 2)) + 2.0 * np.eye(2)
        Qi = np.linalg.inv(Q)
        g = Q.T @ (Qi.T @ gbar @ Qi) @ Q  # = gbar up to round-off
        g = 0.5 * (g + g.T)
        _, s, _, _ = M._sym_inplane(gbar, g)
        n_gap += float(s) > 0.0
        H = np.asarray(kernels()["hyd_hess"](gbar, vec(g), f64(1.0), HP))
        assert np.abs(H - H_lin).max() <= 1e-8 * np.abs(H_lin).max()
        H3 = np.asarray(kernels()["hyd_hess"](gbar, vec(g), f64(0.3), HP))
        assert np.all(np.isfinite(H3)) and np.abs(H3).max() <= 1.0001 * np.abs(H_lin).max()
        Ho = np.asarray(kernels()["ogd_hess"](gbar, vec(g), OP))
        assert np.abs(Ho - Ho_lin).max() <= 1e-8 * np.abs(Ho_lin).max()
    assert n_gap > 0  # the round-off gap really occurs


def test_full_matrix_derivative_is_symmetric_tensor_derivative() -> None:
    """jax.grad w.r.t. the (2, 2) metric: symmetric, off-diagonals = half of dW/dg12."""
    gbar = GBARS["skew"]
    g = make_g(gbar, 1.5, 0.6, 0.4)
    G = np.asarray(kernels()["hyd_dWdg"](gbar, g, f64(0.3), HP))
    gv = np.asarray(kernels()["hyd_grad"](gbar, vec(g), f64(0.3), HP))
    assert G[0, 1] == pytest.approx(G[1, 0], rel=1e-14)
    assert np.allclose([G[0, 0], G[1, 1], 2 * G[0, 1]], gv, rtol=1e-13, atol=0)


# ----------------------------------------------------------------------------------------------
# small-strain limit
# ----------------------------------------------------------------------------------------------


def linear_plane_stress_hessian(gbar: np.ndarray, mu: float, lam: float) -> np.ndarray:
    """d2W/dv2 of W = mu E:E + lam_ps/2 (tr E)^2, E = (g - gbar)/2, mixed via gbar^-1."""
    lam_ps = 2 * mu * lam / (lam + 2 * mu)  # plane-stress condensation of the 3D Lame constant
    Gi = np.linalg.inv(gbar)
    basis = [np.array([[1.0, 0], [0, 0]]), np.array([[0, 0], [0, 1.0]]),
             np.array([[0, 1.0], [1, 0]])]
    H = np.zeros((3, 3))
    for i, Ei in enumerate(basis):
        for j, Ej in enumerate(basis):
            A, B = Gi @ (Ei / 2), Gi @ (Ej / 2)
            H[i, j] = 2 * mu * np.trace(A @ B) + lam_ps * np.trace(A) * np.trace(B)
    return H


@pytest.mark.parametrize("gbar_name", list(GBARS))
def test_small_strain_limit(gbar_name: str) -> None:
    gbar = GBARS[gbar_name]
    v = vec(gbar)
    # hydrogel: shear modulus mu, Lame constant chi
    H = material_fns("hydrogel", 1.0)[2](gbar, v)
    H_lin = linear_plane_stress_hessian(gbar, HYD.mu, HYD.chi)
    assert np.allclose(H, H_lin, rtol=1e-13, atol=1e-14)
    # Ogden: 2 mu/alpha^2 normalisation gives shear modulus mu (W_iso ~ mu |dev eps|^2),
    # bulk modulus kappa, so Lame lambda = kappa - 2 mu/3
    H = material_fns("ogden", 1.0)[2](gbar, v)
    H_lin = linear_plane_stress_hessian(gbar, OGD.mu, OGD.kappa - 2 * OGD.mu / 3)
    assert np.allclose(H, H_lin, rtol=1e-12, atol=1e-14)
    # and for a positive alpha
    p = M.Ogden(mu=0.7, kappa=3.0, alpha=5.5).params()
    H = np.asarray(kernels()["ogd_hess"](gbar, v, p))
    assert np.allclose(H, linear_plane_stress_hessian(gbar, 0.7, 3.0 - 1.4 / 3), rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# split, energies, plane stress (against independent numpy / scipy evaluations)
# ----------------------------------------------------------------------------------------------


def G_unsplit(lam: np.ndarray, mu: float, chi: float) -> float:
    J = np.prod(lam)
    return 0.5 * mu * np.sum(lam**2 - 1 - 2 * np.log(lam)) + 0.5 * chi * (J - 1) ** 2


def test_split_3d_compression_and_sum() -> None:
    rng = np.random.default_rng(1)
    W3 = kernels()["hyd_W3"]
    for _ in range(50):
        c = rng.uniform(0.1, 1.0, 3)  # pure compression: all stretches <= 1, J <= 1
        W, Wp = (float(x) for x in W3(c, f64(0.2), HP))
        assert Wp == 0.0
        assert W == pytest.approx(G_unsplit(np.sqrt(c), HYD.mu, HYD.chi), rel=1e-13)
    for _ in range(50):
        c = rng.uniform(0.1, 4.0, 3)
        gp = rng.uniform(0.0, 1.0)
        W, Wp = (float(x) for x in W3(c, f64(gp), HP))
        Wm = W - gp * Wp
        G = G_unsplit(np.sqrt(c), HYD.mu, HYD.chi)
        assert Wp >= 0.0 and Wm >= -1e-15
        assert Wp + Wm == pytest.approx(G, rel=1e-12)  # W+ + W- = G
        assert float(W3(c, f64(1.0), HP)[0]) == pytest.approx(G, rel=1e-13)  # gp = 1: unsplit


def plane_stress_reference(gbar, g, W3_of_c3, lam3_hint: float) -> float:
    """Independent lambda3: root of dW3/dc3 by brentq on a central difference of the 3D energy."""

    def dW(c3: float) -> float:
        h = 1e-7 * c3
        return (W3_of_c3(c3 + h) - W3_of_c3(c3 - h)) / (2 * h)

    c3 = lam3_hint**2
    return math.sqrt(brentq(dW, 0.5 * c3, 2.0 * c3, xtol=1e-14))


@pytest.mark.parametrize("state", ["equibiaxial_1.3", "equibiaxial_0.7", "biaxial", "mixed",
                                   "mixed_isochoric", "large_compression"])
@pytest.mark.parametrize("gp", [1.0, 0.3])
def test_hydrogel_plane_stress_and_value(state: str, gp: float) -> None:
    """lambda3 makes dW3/dc3 = 0 on both branches (j2 > 1, j2 < 1); W = W3(c1, c2, lambda3^2)."""
    k = kernels()
    gbar = GBARS["skew"]
    g = make_g(gbar, *STATES[state])
    c12 = np.sort(np.linalg.eigvals(np.linalg.solve(gbar, g)).real)  # numpy, independent
    lam3 = float(k["hyd_lam3"](gbar, g, f64(gp), HP))
    W3 = lambda c3: float(k["hyd_W3"](np.array([*c12, c3]), f64(gp), HP)[0])  # noqa: E731
    c3 = lam3**2
    h = 1e-6 * c3
    dW3 = (W3(c3 + h) - W3(c3 - h)) / (2 * h)
    assert abs(dW3) < 1e-9 * HYD.mu
    assert (lam3 < 1.0) == (np.prod(c12) > 1.0)  # branch: in-plane dilatation thins the shell
    W = float(k["hyd"](gbar, vec(g), f64(gp), HP))
    Wp = float(k["hyd_plus"](gbar, vec(g), f64(gp), HP))
    W3v, W3p = (float(x) for x in k["hyd_W3"](np.array([*c12, c3]), f64(gp), HP))
    assert W == pytest.approx(W3v, rel=1e-12)
    assert Wp == pytest.approx(W3p, rel=1e-12, abs=1e-15)
    if gp == 1.0:
        lam_ref = plane_stress_reference(gbar, g, W3, lam3)
        assert lam3 == pytest.approx(lam_ref, rel=1e-8)


def test_hydrogel_inplane_compression_drives_only_thickness() -> None:
    """Under plane stress, in-plane compression gives lambda3 > 1: W+ = mu/2 h(lambda3^2) only."""
    k = kernels()
    gbar = GBARS["skew"]
    for c1, c2 in [(0.9, 0.8), (0.49, 0.49), (0.3, 0.1)]:
        g = make_g(gbar, c1, c2, 0.2)
        lam3 = float(k["hyd_lam3"](gbar, g, f64(0.3), HP))
        assert lam3 > 1.0
        Wp = float(k["hyd_plus"](gbar, vec(g), f64(0.3), HP))
        assert Wp == pytest.approx(0.5 * HYD.mu * (lam3**2 - 1 - 2 * math.log(lam3)), rel=1e-12)


@pytest.mark.parametrize("state", ["reference", "equibiaxial_1.3", "equibiaxial_0.7", "biaxial",
                                   "mixed", "large_compression"])
def test_ogden_plane_stress_and_value(state: str) -> None:
    k = kernels()
    gbar = GBARS["skew"]
    g = make_g(gbar, *STATES[state])
    c12 = np.sort(np.linalg.eigvals(np.linalg.solve(gbar, g)).real)
    lam3 = float(k["ogd_lam3"](gbar, g, OP))
    W3 = lambda c3: float(k["ogd_W3"](np.array([*c12, c3]), OP))  # noqa: E731
    c3 = lam3**2
    h = 1e-6 * c3
    assert abs((W3(c3 + h) - W3(c3 - h)) / (2 * h)) < 1e-9 * OGD.kappa
    assert float(k["ogd"](gbar, vec(g), OP)) == pytest.approx(W3(c3), rel=1e-12, abs=1e-16)
    if state != "reference":
        assert lam3 == pytest.approx(plane_stress_reference(gbar, g, W3, lam3), rel=1e-8)


@pytest.mark.parametrize("material", ["hydrogel", "ogden"])
def test_thickness_stretch_derivative(material: str) -> None:
    """d lambda3 / dg is exact (implicit-function derivative), e.g. for thickness-change output."""
    gbar = GBARS["skew"]
    if material == "hydrogel":
        f = jax.jit(lambda v: M.hydrogel_thickness_stretch(gbar, mat(v), 0.3, HP))
    else:
        f = jax.jit(lambda v: M.ogden_thickness_stretch(gbar, mat(v), OP))
    df = jax.jit(jax.grad(f))
    for state in ["mixed", "equibiaxial_1.3", "large_compression"]:
        v = vec(make_g(gbar, *STATES[state]))
        g_ad = np.asarray(df(v))
        g_fd = fd(lambda x: float(f(x)), v, 1e-4 * np.abs(v).max())
        assert np.abs(g_ad).max() > 1e-3
        assert np.abs(g_fd - g_ad).max() <= 1e-9 * np.abs(g_ad).max(), (g_fd, g_ad)


def test_ogden_newton_converged_over_wide_range() -> None:
    """The fixed-count local Newton is converged (residual at round-off) for hard states."""
    rng = np.random.default_rng(3)
    n = 2000
    c = np.exp(rng.uniform(np.log(0.05), np.log(20.0), (n, 2)))
    g = np.zeros((n, 2, 2))
    g[:, 0, 0], g[:, 1, 1] = c[:, 0], c[:, 1]
    P = np.stack([np.full(n, 0.1), np.exp(rng.uniform(np.log(1e-2), np.log(1e4), n)),
                  rng.choice([-40.0, -20.0, -5.0, 2.0, 20.0], n)], axis=1)
    lam3 = np.asarray(jax.jit(jax.vmap(M.ogden_thickness_stretch))(
        np.broadcast_to(np.eye(2), (n, 2, 2)), g, P))
    mu, kap, al = P.T
    # residual lambda3 dW/dlambda3 of the 3D energy, relative to the size of its four terms
    # (for alpha = -40 the two isochoric terms reach 1e13 and cancel; kappa J^2 - kappa J
    # cancel when kappa >> mu)
    J = np.sqrt(c[:, 0] * c[:, 1]) * lam3
    E1 = 2 * mu / (3 * al) * J ** (-al / 3)
    S2 = c[:, 0] ** (al / 2) + c[:, 1] ** (al / 2)
    vol = kap * (J - 1) * J
    res = E1 * (2 * lam3**al - S2) + vol
    rel = np.abs(res) / (np.abs(E1) * (2 * lam3**al + S2) + kap * (J * J + J))
    assert np.all(np.isfinite(lam3))
    assert rel.max() < 1e-13, rel.max()


# ----------------------------------------------------------------------------------------------
# objectivity
# ----------------------------------------------------------------------------------------------


def test_invariance_under_change_of_inplane_basis() -> None:
    rng = np.random.default_rng(7)
    k = kernels()
    gbar = GBARS["skew"]
    for state in ["reference", "equibiaxial_1.3", "mixed", "biaxial", "large_compression"]:
        g = make_g(gbar, *STATES[state])
        Q = rng.normal(size=(2, 2)) + 1.5 * np.eye(2)
        Qi = np.linalg.inv(Q)
        gb2, g2 = Q.T @ gbar @ Q, Q.T @ g @ Q
        for gp in (1.0, 0.3):
            W1 = float(k["hyd"](gbar, vec(g), f64(gp), HP))
            W2 = float(k["hyd"](gb2, vec(g2), f64(gp), HP))
            assert W2 == pytest.approx(W1, rel=1e-12, abs=1e-15)
            # the stress dW/dg is contravariant: dW/dg' = Q^-1 dW/dg Q^-T
            S1 = np.asarray(k["hyd_dWdg"](gbar, g, f64(gp), HP))
            S2 = np.asarray(k["hyd_dWdg"](gb2, g2, f64(gp), HP))
            assert np.allclose(S2, Qi @ S1 @ Qi.T, rtol=1e-11, atol=1e-14)
        W1 = float(k["ogd"](gbar, vec(g), OP))
        assert float(k["ogd"](gb2, vec(g2), OP)) == pytest.approx(W1, rel=1e-12, abs=1e-16)


# ----------------------------------------------------------------------------------------------
# Ogden power sum at and near repeated eigenvalues (60-digit reference)
# ----------------------------------------------------------------------------------------------


def _S_dec(a: Decimal, b: Decimal, c: Decimal, k: Decimal) -> Decimal:
    m, h = (a + c) / 2, (a - c) / 2
    d = (h * h + b * b).sqrt()
    return ((m + d).ln() * k).exp() + ((m - d).ln() * k).exp()


def _S_ref(abc: np.ndarray, k: float) -> tuple[float, np.ndarray, np.ndarray]:
    getcontext().prec = 60
    K = Decimal(repr(k))
    x = [Decimal(repr(float(v))) for v in abc]
    h = Decimal("1e-18")
    grad, hess = np.zeros(3), np.zeros((3, 3))

    def at(*steps: tuple[int, int]) -> Decimal:
        y = list(x)
        for i, s in steps:
            y[i] += s * h
        return _S_dec(*y, K)

    for i in range(3):
        grad[i] = float((at((i, 1)) - at((i, -1))) / (2 * h))
        for j in range(3):
            hess[i, j] = float(
                (at((i, 1), (j, 1)) - at((i, 1), (j, -1)) - at((i, -1), (j, 1))
                 + at((i, -1), (j, -1))) / (4 * h * h)
            )
    return float(_S_dec(*x, K)), grad, hess


@cache
def _power_sum_fns():
    def S(abc, k):
        a, b, c = abc[0], abc[1], abc[2]
        return M.ogden_power_sum(0.5 * (a + c), (0.5 * (a - c)) ** 2 + b * b, k)

    return jax.jit(S), jax.jit(jax.grad(S)), jax.jit(jax.hessian(S))


@pytest.mark.parametrize("k", [-20.0, -10.0, -3.3, 2.5, 10.0])
def test_ogden_power_sum_accuracy(k: float) -> None:
    """Value, gradient and Hessian accurate to ~1e-14 on both sides of the series switch."""
    S, dS, d2S = _power_sum_fns()
    m = 1.3
    for delta in [0.0, 1e-9, 1e-4, 0.03, 0.0632, 0.0633, 0.1, 0.3, 0.7]:  # switch: 0.06325
        d = m * delta
        abc = np.array([m + d * math.cos(0.74), d * math.sin(0.74), m - d * math.cos(0.74)])
        v, g, H = _S_ref(abc, k)
        assert float(S(abc, k)) == pytest.approx(v, rel=2e-14)
        assert np.abs(np.asarray(dS(abc, k)) - g).max() <= 3e-14 * np.abs(g).max()
        assert np.abs(np.asarray(d2S(abc, k)) - H).max() <= 3e-14 * np.abs(H).max()


# ----------------------------------------------------------------------------------------------
# uniaxial plane-stress tension (semi-analytic references)
# ----------------------------------------------------------------------------------------------

STRETCHES = np.array([1.05, 1.2, 1.5, 2.0, 3.0])


def test_uniaxial_hydrogel_incompressible_limit() -> None:
    p = M.Hydrogel(mu=1.0, chi=1e4).params()
    res = M.uniaxial_tension_hydrogel(STRETCHES, gp=1.0, params=p)
    P_inc = STRETCHES - STRETCHES**-2.0
    assert np.allclose(res["P11"], P_inc, rtol=1e-3, atol=0)
    assert np.allclose(res["lateral"], STRETCHES**-0.5, rtol=1e-3)
    # the compressible seed material is clearly different (the test can fail)
    res0 = M.uniaxial_tension_hydrogel(STRETCHES, gp=1.0, params=HP)
    assert np.all(np.abs(res0["P11"] / P_inc - 1) > 5e-3)


def test_uniaxial_ogden_incompressible_limit() -> None:
    """kappa -> inf: P11 -> 2 mu/alpha (l^(alpha-1) - l^(-alpha/2-1)).

    The error is O(P11/kappa), and with alpha = -20 P11 reaches 197 mu at l = 3, so kappa must
    be large against the stress, not only against mu (kappa = 1e4 mu leaves 30 % at l = 3).
    """
    mu, al = 0.1, -20.0
    l = STRETCHES
    P_inc = 2 * mu / al * (l ** (al - 1) - l ** (-al / 2 - 1))
    p = M.Ogden(mu=mu, kappa=1e4 * P_inc.max(), alpha=al).params()
    res = M.uniaxial_tension_ogden(STRETCHES, params=p)
    assert np.allclose(res["P11"], P_inc, rtol=1e-3, atol=0)
    assert np.allclose(res["lateral"], STRETCHES**-0.5, rtol=1e-3)


@pytest.mark.parametrize("gp", [1.0, 0.3])
def test_uniaxial_hydrogel_envelope_and_symmetry(gp: float) -> None:
    """P11 = dW/dlambda along the path (lateral stretches re-solved); lambda2 = lambda3."""
    h = 1e-5
    for l in [1.2, 2.0]:
        res = M.uniaxial_tension_hydrogel(l, gp=gp, params=HP)
        Wp = M.uniaxial_tension_hydrogel(l + h, gp=gp, params=HP)["W"]
        Wm = M.uniaxial_tension_hydrogel(l - h, gp=gp, params=HP)["W"]
        assert res["P11"] == pytest.approx((Wp - Wm) / (2 * h), rel=1e-7)
        assert res["lateral"] == pytest.approx(res["lambda3"], rel=1e-11)
        assert res["lateral"] < 1.0


def test_uniaxial_ogden_envelope_and_symmetry() -> None:
    h = 1e-5
    for l in [1.2, 2.0]:
        res = M.uniaxial_tension_ogden(l, params=OP)
        Wp = M.uniaxial_tension_ogden(l + h, params=OP)["W"]
        Wm = M.uniaxial_tension_ogden(l - h, params=OP)["W"]
        assert res["P11"] == pytest.approx((Wp - Wm) / (2 * h), rel=1e-7)
        assert res["lateral"] == pytest.approx(res["lambda3"], rel=1e-11)


@pytest.mark.parametrize("material,gp", CASES)
def test_uniaxial_matches_shell_density_and_stress(material: str, gp: float) -> None:
    """The shell kernels reproduce the reference: lambda3, S22 = 0, P11, sigma_vm = sigma11."""
    k = kernels()
    I = np.eye(2)
    for l1 in [1.2, 2.0]:
        if material == "hydrogel":
            res = M.uniaxial_tension_hydrogel(l1, gp=gp, params=HP)
            g = np.diag([l1**2, res["lateral"] ** 2])
            lam3 = float(k["hyd_lam3"](I, g, f64(gp), HP))
            dW = np.asarray(k["hyd_grad"](I, vec(g), f64(gp), HP))
            vm, J, lam3b = (float(x) for x in k["hyd_vm"](I, g, f64(gp), HP))
        else:
            res = M.uniaxial_tension_ogden(l1, params=OP)
            g = np.diag([l1**2, res["lateral"] ** 2])
            lam3 = float(k["ogd_lam3"](I, g, OP))
            dW = np.asarray(k["ogd_grad"](I, vec(g), OP))
            vm, J, lam3b = (float(x) for x in k["ogd_vm"](I, g, OP))
        assert lam3 == pytest.approx(res["lambda3"], rel=1e-12)
        assert lam3b == pytest.approx(lam3, rel=1e-14)
        assert abs(dW[1]) < 1e-10 * abs(dW[0])  # S22 = 2 dW/dg22 = 0
        assert 2 * l1 * dW[0] == pytest.approx(res["P11"], rel=1e-10)  # P11 = dW/dlambda1
        assert J == pytest.approx(l1 * res["lateral"] * res["lambda3"], rel=1e-13)
        assert vm == pytest.approx(res["P11"] * l1 / J, rel=1e-10)  # sigma11 = P11 F11 / J


def test_effective_stress_equibiaxial() -> None:
    """Equal principal stresses: sigma_vm = sigma; at the reference sigma_vm = 0, finite."""
    k = kernels()
    I = np.eye(2)
    lam = 1.3
    vm, J, lam3 = (float(x) for x in k["hyd_vm"](I, lam**2 * I, f64(1.0), HP))
    # sigma = (1/J) lam dW/dlam with lam dW/dlam = mu (lam^2 - 1) + chi (J - 1) J
    assert vm == pytest.approx((HYD.mu * (lam**2 - 1) + HYD.chi * (J - 1) * J) / J, rel=1e-12)
    assert J == pytest.approx(lam**2 * lam3, rel=1e-14)
    vm0 = k["hyd_vm"](I, I, f64(0.3), HP)
    assert float(vm0[0]) == 0.0 and float(vm0[1]) == 1.0
    dvm = jax.jit(jax.grad(lambda g: M.hydrogel_effective_stress(I, g, 0.3, HP)[0]))(np.eye(2))
    assert np.all(np.isfinite(np.asarray(dvm)))


# ----------------------------------------------------------------------------------------------
# batching (guards the LAPACK-in-vmap hang of jax 0.10.2, docs/theory.md#kernels-and-linear-solvers)
# ----------------------------------------------------------------------------------------------


def _random_batch(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 2, 2)) * 0.3 + np.eye(2)
    gbar = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(2)
    F = rng.normal(size=(n, 2, 2)) * 0.25 + np.eye(2)
    g = np.swapaxes(F, 1, 2) @ gbar @ F
    g[:10] = gbar[:10]  # some exact reference states
    return gbar, g


def test_vmap_3000_points_returns_and_no_lapack() -> None:
    n = 3000
    gbar, g = _random_batch(n, 11)
    gp = np.linspace(0.0, 1.0, n)
    hp = np.broadcast_to(HP, (n, 3))
    op = np.broadcast_to(OP, (n, 3))

    def hyd(gb, gg, q, p):
        return M.hydrogel_density(gb, gg, q, p)[0]

    def ogd(gb, gg, p):
        return M.ogden_density(gb, gg, p)

    fh = jax.jit(jax.vmap(lambda *a: (hyd(*a), jax.grad(hyd, 1)(*a), jax.hessian(hyd, 1)(*a))))
    fo = jax.jit(jax.vmap(lambda *a: (ogd(*a), jax.grad(ogd, 1)(*a), jax.hessian(ogd, 1)(*a))))
    for f, args in [(fh, (gbar, g, gp, hp)), (fo, (gbar, g, op))]:
        hlo = f.lower(*args).as_text().lower()
        assert "lapack" not in hlo and "custom_call" not in hlo
    out: dict = {}

    def run() -> None:
        out["h"] = [np.asarray(x) for x in fh(gbar, g, gp, hp)]
        out["o"] = [np.asarray(x) for x in fo(gbar, g, op)]

    th = threading.Thread(target=run, daemon=True)
    th.start()
    th.join(timeout=120.0)
    assert not th.is_alive(), "vmapped material kernels did not return (LAPACK hang?)"
    for key in ("h", "o"):
        W, G, H = out[key]
        assert W.shape == (n,) and G.shape == (n, 2, 2) and H.shape == (n, 2, 2, 2, 2)
        assert np.all(np.isfinite(W)) and np.all(np.isfinite(G)) and np.all(np.isfinite(H))


# ----------------------------------------------------------------------------------------------
# parameter validation
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "cls,kwargs,name",
    [
        (M.Hydrogel, {"mu": 0.0}, "mu"),
        (M.Hydrogel, {"mu": -1.0}, "mu"),
        (M.Hydrogel, {"chi": -0.1}, "chi"),
        (M.Hydrogel, {"K": 1.0}, "K"),
        (M.Hydrogel, {"K": -1e-3}, "K"),
        (M.Hydrogel, {"mu": float("nan")}, "mu"),
        (M.Ogden, {"mu": 0.0}, "mu"),
        (M.Ogden, {"kappa": 0.0}, "kappa"),
        (M.Ogden, {"alpha": 0.0}, "alpha"),
        (M.Ogden, {"alpha": float("inf")}, "alpha"),
    ],
)
def test_bad_parameters_raise(cls, kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        cls(**kwargs)


def test_params_vectors() -> None:
    assert HYD.params().dtype == np.float64 and HYD.params().shape == (3,)
    assert np.array_equal(M.Hydrogel(0.5, 1.0, 0.01).params(), [0.5, 1.0, 0.01])
    assert np.array_equal(M.Ogden(0.1, 1.0, -20.0).params(), [0.1, 1.0, -20.0])
    assert HYD.degradation(1.0) == 1.0 and HYD.degradation(0.0) == HYD.K
    M.Hydrogel(chi=0.0, K=0.0)  # limits are valid
    with pytest.raises(dataclasses_frozen_error()):
        HYD.mu = 2.0  # type: ignore[misc]


def dataclasses_frozen_error() -> type:
    import dataclasses

    return dataclasses.FrozenInstanceError


# ----------------------------------------------------------------------------------------------
# the Material protocol: registry, configuration tables, kernel functions
# ----------------------------------------------------------------------------------------------


def test_material_registry_and_fracture_flags() -> None:
    assert M.MATERIALS == {"hydrogel": M.Hydrogel, "ogden": M.Ogden}
    assert HYD.fractures and not OGD.fractures
    assert HYD.residual_stiffness == HYD.K and OGD.residual_stiffness is None
    assert isinstance(HYD, M.Material) and isinstance(OGD, M.Material)


def test_material_config_tables_round_trip_with_dataclass_defaults() -> None:
    from gelshell.config import ConfigError

    assert M.Hydrogel.from_config({"thickness": 1.0}, "parts[0]") == M.Hydrogel()
    assert M.Ogden.from_config({"mu": 0.2}, "parts[0]") == M.Ogden(mu=0.2)
    for mat in (M.Hydrogel(0.5, 1.0, 0.01), M.Ogden(0.3, 2.0, 7.0)):
        table = mat.to_config()
        assert table["material"] == mat.name
        assert type(mat).from_config(table, "parts[0]") == mat
    with pytest.raises(ConfigError, match=r"^parts\[2\].K = 1.0: must be < 1$"):
        M.Hydrogel.from_config({"K": 1.0}, "parts[2]")
    with pytest.raises(ConfigError, match=r"^parts\[0\].alpha = 0: must be non-zero$"):
        M.Ogden.from_config({"alpha": 0}, "parts[0]")
    with pytest.raises(ConfigError, match=r"^parts\[0\].Gc: not an Ogden parameter"):
        M.Ogden.from_config({"Gc": 1e-3}, "parts[0]")
    with pytest.raises(ConfigError, match=r"^parts\[0\].kappa: not a hydrogel parameter"):
        M.Hydrogel.from_config({"kappa": 1.0}, "parts[0]")


@pytest.mark.parametrize("gb", ["identity", "skew"])
def test_kernel_functions_are_the_material_densities(gb: str) -> None:
    """The protocol's kernel functions give the module functions' values bit for bit (the
    shell kernels call them instead of branching on the material)."""
    gbar = GBARS[gb]
    g = make_g(gbar, *STATES["mixed"])
    pe = 0.6
    gp = M.Hydrogel.kernel_degradation(jnp.asarray(HP), pe)
    assert float(gp) == (1.0 - HYD.K) * pe * pe + HYD.K == float(M.degradation(pe, HYD.K))
    W, Wp = M.hydrogel_density(gbar, g, gp, HP)
    assert float(M.Hydrogel.energy_density(gbar, g, gp, HP)) == float(W)
    assert float(M.Hydrogel.tensile_density(gbar, g, gp, HP)) == float(Wp) > 0.0
    assert np.array_equal(M.Hydrogel.effective_stress(gbar, g, gp, HP),
                          M.hydrogel_effective_stress(gbar, g, gp, HP))
    gpo = M.Ogden.kernel_degradation(OP, pe)
    assert float(M.Ogden.energy_density(gbar, g, gpo, OP)) == float(M.ogden_density(gbar, g, OP))
    assert float(M.Ogden.tensile_density(gbar, g, gpo, OP)) == 0.0
    assert np.array_equal(M.Ogden.effective_stress(gbar, g, gpo, OP),
                          M.ogden_effective_stress(gbar, g, OP))
