"""Newton with line search and adaptive stepping, on a geometrically nonlinear spring chain."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from gelshell.constraints import ConstraintBuilder
from gelshell.newton import NewtonOptions, newton, solve_path


class Chain:
    """N springs in the plane, node i at (i, 0) + u; energy sum k/2 (l - 1)^2 + c/4 (l - 1)^4
    plus soft lateral ground springs kg/2 u_y^2 (a string without tension has no lateral
    stiffness; the ground springs keep the problem well posed)."""

    def __init__(self, n: int, k: float = 1.0, c: float = 10.0, kg: float = 1e-3):
        self.n, self.k, self.c, self.kg = n, k, c, kg
        self.X = np.column_stack([np.arange(n + 1.0), np.zeros(n + 1)])

    def _parts(self, u):
        x = self.X + u.reshape(-1, 2)
        d = x[1:] - x[:-1]
        l = np.linalg.norm(d, axis=1)
        return d, l

    def energy(self, u, lam=0.0):
        _, l = self._parts(u)
        s = l - 1.0
        uy = u.reshape(-1, 2)[:, 1]
        return float(np.sum(0.5 * self.k * s**2 + 0.25 * self.c * s**4)
                     + 0.5 * self.kg * np.sum(uy**2))

    def energy_gradient(self, u, lam=0.0):
        E, g, _ = self.energy_gradient_hessian(u)
        return E, g

    def energy_gradient_hessian(self, u, lam=0.0):
        d, l = self._parts(u)
        s = l - 1.0
        f = self.k * s + self.c * s**3           # dE/dl
        df = self.k + 3 * self.c * s**2          # d2E/dl2
        n_hat = d / l[:, None]
        ge = f[:, None] * n_hat                  # gradient wrt x_{i+1}
        g = np.zeros_like(self.X)
        np.add.at(g, np.arange(1, self.n + 1), ge)
        np.add.at(g, np.arange(self.n), -ge)
        I = np.eye(2)
        ke = df[:, None, None] * np.einsum("ei,ej->eij", n_hat, n_hat) + \
            (f / l)[:, None, None] * (I - np.einsum("ei,ej->eij", n_hat, n_hat))
        rows, cols, vals = [], [], []
        for e in range(self.n):
            dofs = np.r_[2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3]
            blk = np.block([[ke[e], -ke[e]], [-ke[e], ke[e]]])
            rows.append(np.repeat(dofs, 4)); cols.append(np.tile(dofs, 4)); vals.append(blk.ravel())
        K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(2 * self.n + 2,) * 2)
        g[:, 1] += self.kg * u.reshape(-1, 2)[:, 1]
        K = K + sp.diags(np.tile([0.0, self.kg], self.n + 1))
        return self.energy(u), g.ravel(), K.tocsr()


def _bc(ch, stretch):
    b = ConstraintBuilder(2 * ch.n + 2)
    b.fix([0, 1])                                  # left node fixed
    b.fix([2 * ch.n], scaled=stretch * ch.n)       # right node x = lam * stretch * N
    b.fix([2 * ch.n + 1])
    return b.build()


def test_newton_converges_quadratically_to_uniform_stretch():
    ch = Chain(8)
    amap = _bc(ch, 0.5)
    rng = np.random.default_rng(0)
    y0 = 0.05 * rng.normal(size=amap.n_free)
    res = newton(ch, amap, y0, lam=1.0, options=NewtonOptions(rtol=1e-12))
    assert res.converged, res.reason
    u = amap.expand(res.y, 1.0).reshape(-1, 2)
    x = ch.X + u
    np.testing.assert_allclose(np.diff(x[:, 0]), 1.5, rtol=1e-10)
    np.testing.assert_allclose(x[:, 1], 0.0, atol=1e-10)
    r = np.array(res.residuals)
    # quadratic convergence in the last iterations: r_{k+1} <~ C r_k^2
    k = np.nonzero(r < 1e-2)[0]
    assert len(k) >= 2
    assert r[k[1]] < 10 * r[k[0]] ** 2 + 1e-13


class Hyperbola:
    """E(x) = sqrt(1 + x^2) for each DOF: plain Newton maps x to -x^3 and diverges from |x| > 1."""

    def energy(self, u, lam=0.0):
        return float(np.sum(np.sqrt(1 + u**2)))

    def energy_gradient(self, u, lam=0.0):
        return self.energy(u), u / np.sqrt(1 + u**2)

    def energy_gradient_hessian(self, u, lam=0.0):
        return self.energy(u), u / np.sqrt(1 + u**2), sp.diags((1 + u**2) ** -1.5).tocsr()


def test_line_search_rescues_a_divergent_newton():
    amap = ConstraintBuilder(2).build()
    y0 = np.array([1.5, -1.2])
    plain = newton(Hyperbola(), amap, y0, 0.0, NewtonOptions(line_search=False, max_iter=20))
    ls = newton(Hyperbola(), amap, y0, 0.0, NewtonOptions(line_search=True, max_iter=20))
    assert not plain.converged
    assert ls.converged, ls.reason
    np.testing.assert_allclose(ls.y, 0.0, atol=1e-10)


def test_failure_is_reported_not_hidden():
    ch = Chain(4, c=200.0)
    amap = _bc(ch, 1.0)
    res = newton(ch, amap, np.zeros(amap.n_free), 1.0, NewtonOptions(max_iter=1))
    assert not res.converged
    assert "no convergence in 1 iterations" in res.reason


def test_solve_path_adapts_and_reaches_the_end():
    ch = Chain(6, c=50.0)
    amap = _bc(ch, 2.0)
    seen = []
    path = solve_path(ch, amap, lam_end=1.0, n_steps=2, callback=lambda s: seen.append(s.lam),
                      options=NewtonOptions(max_iter=6, line_search=False))
    assert path.completed, path.reason
    assert seen[-1] == pytest.approx(1.0)
    assert np.all(np.diff(seen) > 0)
    x = ch.X + amap.expand(path.steps[-1].y, 1.0).reshape(-1, 2)
    np.testing.assert_allclose(np.diff(x[:, 0]), 3.0, rtol=1e-8)


class DoubleWell:
    """E = (y0^2 - 1)^2 / 4 + a y0 y1 + y1^2 / 2 + b y1: minima near y0 = +-1, a saddle
    near y0 = 0, where the Hessian [[3 y0^2 - 1, a], [a, 1]] has a negative eigenvalue."""

    a, b = 0.1, 0.01

    def energy(self, u, lam=0.0):
        return float((u[0] ** 2 - 1) ** 2 / 4 + self.a * u[0] * u[1] + u[1] ** 2 / 2
                     + self.b * u[1])

    def energy_gradient(self, u, lam=0.0):
        g = np.array([u[0] ** 3 - u[0] + self.a * u[1], self.a * u[0] + u[1] + self.b])
        return self.energy(u), g

    def energy_gradient_hessian(self, u, lam=0.0):
        K = sp.csr_matrix(np.array([[3 * u[0] ** 2 - 1, self.a], [self.a, 1.0]]))
        return (*self.energy_gradient(u), K)


@pytest.mark.parametrize("solver", ["superlu", "pardiso"])
def test_inertia_correction_finds_a_minimum_where_newton_finds_the_saddle(solver):
    """From y0 = 0.1 (negative curvature) the plain Newton step is not a descent
    direction; it reduces the residual, so the plain iteration goes to the saddle (an
    unstable equilibrium: negative Hessian eigenvalue). The inertia correction shifts the
    tangent there and converges to a minimum (positive definite Hessian, lower energy)."""
    from gelshell.linsolve import available_solvers

    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    prob = DoubleWell()
    amap = ConstraintBuilder(2).build()
    y0 = np.array([0.1, 0.0])
    plain = newton(prob, amap, y0, 0.0, NewtonOptions(linear_solver=solver))
    fixed = newton(prob, amap, y0, 0.0, NewtonOptions(linear_solver=solver,
                                                      inertia_correction=True))
    assert plain.converged and fixed.converged
    lo = lambda y: np.linalg.eigvalsh(prob.energy_gradient_hessian(y)[2].toarray()).min()  # noqa: E731
    assert lo(plain.y) < 0 and abs(plain.y[0]) < 0.05      # the saddle
    assert lo(fixed.y) > 0 and abs(abs(fixed.y[0]) - 1) < 0.05  # a minimum
    assert prob.energy(fixed.y) < prob.energy(plain.y) - 0.2
    assert fixed.shifts >= 1 and plain.shifts == 0


class Ridge:
    """E = -y0^2 / 2 + y1^2 / 2 + y0 y1 / 10: no minimum at all near the start (negative
    curvature in y0 everywhere): the shifted Newton descends at every iteration while its
    residual grows, as past the end of an equilibrium branch."""

    def energy(self, u, lam=0.0):
        return float(-u[0] ** 2 / 2 + u[1] ** 2 / 2 + u[0] * u[1] / 10)

    def energy_gradient(self, u, lam=0.0):
        return self.energy(u), np.array([-u[0] + u[1] / 10, u[1] + u[0] / 10])

    def energy_gradient_hessian(self, u, lam=0.0):
        K = sp.csr_matrix(np.array([[-1.0, 0.1], [0.1, 1.0]]))
        return (*self.energy_gradient(u), K)


def test_stagnating_shifted_newton_gives_up_after_the_window():
    """With every tangent shifted and no iteration below the smallest residual (the
    start's), Newton with the inertia correction stops after ``stagnation`` iterations
    (default 15) instead of walking on; 0 switches the test off. The double
    well's shifted Newton, which converges, is not affected (test above)."""
    prob, amap = Ridge(), ConstraintBuilder(2).build()
    y0 = np.array([0.1, 0.0])
    opts = NewtonOptions(inertia_correction=True, max_iter=30, linear_solver="superlu")
    short = newton(prob, amap, y0, 0.0, opts)
    full = newton(prob, amap, y0, 0.0, dataclasses.replace(opts, stagnation=0))
    assert not short.converged and not full.converged
    assert short.reason.startswith("stagnated") and short.iterations == 15
    assert short.shifts == 15 and min(short.residuals) == short.residuals[0]
    # without the test it walks on until the residual has grown 1e8-fold (divergence)
    assert full.iterations > 20 and full.reason.startswith("diverged")
    assert prob.energy(short.y) < prob.energy(y0)  # it descended all along
    np.testing.assert_array_equal(short.residuals, full.residuals[:16])


def test_inertia_correction_leaves_a_convex_problem_alone():
    """On a positive definite problem (the spring chain at small stretch) the corrected
    Newton takes exactly the plain iterates: no shift."""
    ch = Chain(6)
    amap = _bc(ch, 0.05)
    y0 = np.zeros(amap.n_free)
    plain = newton(ch, amap, y0, 1.0)
    fixed = newton(ch, amap, y0, 1.0, NewtonOptions(inertia_correction=True))
    assert plain.converged and fixed.converged and fixed.shifts == 0
    assert fixed.iterations == plain.iterations
    np.testing.assert_array_equal(fixed.y, plain.y)


class MirroredWell:
    """The double well with its unknowns swapped: the negative-curvature unknown is the
    last one, whose row of the upper triangle holds only the diagonal. A shift of exactly
    1 |diag K| cancels that entry (1e-4 * 10^4 is exact), which must stay stored: an
    empty row is a singular matrix to PARDISO."""

    well = DoubleWell()

    def energy(self, u, lam=0.0):
        return self.well.energy(u[::-1])

    def energy_gradient(self, u, lam=0.0):
        E, g = self.well.energy_gradient(u[::-1])
        return E, g[::-1]

    def energy_gradient_hessian(self, u, lam=0.0):
        E, g, K = self.well.energy_gradient_hessian(u[::-1])
        return E, g[::-1], sp.csr_matrix(K.toarray()[::-1, ::-1])


@pytest.mark.parametrize("solver", ["superlu", "pardiso"])
def test_inertia_correction_with_the_negative_curvature_in_the_last_row(solver):
    from gelshell.linsolve import available_solvers

    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    prob = MirroredWell()
    amap = ConstraintBuilder(2).build()
    res = newton(prob, amap, np.array([0.0, 0.1]), 0.0,
                 NewtonOptions(linear_solver=solver, inertia_correction=True))
    assert res.converged and res.shifts >= 1
    assert abs(abs(res.y[1]) - 1) < 0.05
    assert np.linalg.eigvalsh(prob.energy_gradient_hessian(res.y)[2].toarray()).min() > 0


class TiltedWell:
    """E = y0^2 / 2 + (y1^2 - 1)^2 / 4: at (1, 0.05) the Hessian diag(1, 3 y1^2 - 1) is
    indefinite, yet the Newton direction descends (the y0 part dominates the slope)."""

    def energy(self, u, lam=0.0):
        return float(u[0] ** 2 / 2 + (u[1] ** 2 - 1) ** 2 / 4)

    def energy_gradient(self, u, lam=0.0):
        return self.energy(u), np.array([u[0], u[1] ** 3 - u[1]])

    def energy_gradient_hessian(self, u, lam=0.0):
        K = sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 3 * u[1] ** 2 - 1]]))
        return (*self.energy_gradient(u), K)


def test_inertia_correction_is_triggered_by_negative_pivots_alone():
    """A descent direction from an indefinite tangent: only the pivot count (PARDISO) can
    tell; one iteration is shifted with PARDISO and not with SuperLU, which counts no
    pivots (the iteration goes on to the saddle's neighbourhood and is shifted there)."""
    from gelshell.linsolve import available_solvers

    prob = TiltedWell()
    amap = ConstraintBuilder(2).build()
    y0 = np.array([1.0, 0.05])
    _, g, K = prob.energy_gradient_hessian(y0)
    assert float(g @ -np.linalg.solve(K.toarray(), g)) < 0  # the plain step descends
    one = NewtonOptions(max_iter=1, inertia_correction=True)
    lu = newton(prob, amap, y0, 0.0, dataclasses.replace(one, linear_solver="superlu"))
    assert lu.shifts == 0
    if "pardiso" not in available_solvers():
        pytest.skip("pardiso not installed")
    pd = newton(prob, amap, y0, 0.0, dataclasses.replace(one, linear_solver="pardiso"))
    assert pd.shifts == 1
    assert abs(pd.y[1]) > abs(lu.y[1])  # shifted: away from the saddle, not onto it


def test_modified_newton_reuses_the_tangent_and_reaches_newtons_solution():
    """The lazily re-factorised Newton: the same minimiser as newton(); a tangent cached
    from a nearby state serves a second solve without a new assembly while it contracts
    the residual; a tangent that fails (Hyperbola from |x| > 1 with a stale cache) falls
    back to newton() and still converges."""
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache, modified_newton

    ch = Chain(8)
    amap = _bc(ch, 0.5)
    y0 = 0.05 * np.random.default_rng(0).normal(size=amap.n_free)
    opts = NewtonOptions(rtol=1e-12)
    ref = newton(ch, amap, y0, 1.0, opts)
    cache = TangentCache(make_solver("superlu"))
    m = modified_newton(ch, amap, y0, 1.0, opts, cache, 0.0, rtol=1e-12, contraction=0.25)
    assert m.converged and m.reason == "residual"
    np.testing.assert_allclose(m.y, ref.y, atol=1e-9)
    assert cache.count == m.tangents >= 1 and m.r0 > 0
    # a nearby load: the cached factors are reused first
    again = modified_newton(ch, amap, m.y, 1.0 + 1e-6, opts, cache, 0.0, rtol=1e-12,
                            contraction=0.9)
    assert again.converged and again.tangents < again.iterations
    # near the saddle of the double well the fresh tangent gives no descent direction:
    # the full Newton with the inertia correction takes over and finds a minimum
    prob = DoubleWell()
    fb = modified_newton(prob, ConstraintBuilder(2).build(), np.array([0.1, 0.0]), 0.0,
                         NewtonOptions(), TangentCache(make_solver("superlu")), 0.0,
                         rtol=1e-10, contraction=0.25)
    assert fb.converged and fb.iterations >= 1, fb.reason
    assert abs(abs(fb.y[0]) - 1) < 0.05
    assert np.linalg.eigvalsh(prob.energy_gradient_hessian(fb.y)[2].toarray()).min() > 0


def test_modified_newton_takes_an_accepted_full_step_for_one_gradient():
    """An accepted full step costs one energy-and-gradient evaluation and no separate
    energy (the line search's first trial is the gradient the next iteration needs),
    until a step of the call has been halved; the iterates are those of the plain
    energy-then-gradient search."""
    from gelshell import newton as nw
    from gelshell.linsolve import make_solver

    class Counted:
        """The chain, counting the solver's energy and gradient evaluations."""

        def __init__(self, inner):
            self.inner, self.calls = inner, {"energy": 0, "energy_gradient": 0}

        def energy(self, u, lam=0.0):
            self.calls["energy"] += 1
            return self.inner.energy(u, lam)

        def energy_gradient(self, u, lam=0.0):
            self.calls["energy_gradient"] += 1
            return self.inner.energy_gradient(u, lam)

        def energy_gradient_hessian(self, u, lam=0.0):
            return self.inner.energy_gradient_hessian(u, lam)

    ch = Counted(Chain(8))
    amap = _bc(ch.inner, 0.2)
    y0 = 0.01 * np.random.default_rng(3).normal(size=amap.n_free)
    opts = NewtonOptions(rtol=1e-12)
    m = nw.modified_newton(ch, amap, y0, 1.0, opts, nw.TangentCache(make_solver("superlu")),
                           0.0, rtol=1e-12, contraction=0.25)
    assert m.converged and m.iterations >= 3
    # the start's gradient and one per accepted full step; energies only for halvings
    assert ch.calls["energy"] == 0
    assert ch.calls["energy_gradient"] == 1 + m.iterations
    # the same iterates as the energy-first search
    plain = nw._energy_backtrack
    try:
        nw._energy_backtrack = lambda *a, first_gradient=False, **k: plain(*a, **k)
        ref = nw.modified_newton(Chain(8), amap, y0, 1.0, opts,
                                 nw.TangentCache(make_solver("superlu")), 0.0, rtol=1e-12,
                                 contraction=0.25)
    finally:
        nw._energy_backtrack = plain
    assert ref.iterations == m.iterations and np.array_equal(ref.y, m.y)


def test_modified_newton_fallback_solves_to_the_callers_tolerance():
    """The full Newton that takes over from :func:`modified_newton` (here at once: the
    double well's fresh tangent at y0 = 0.1 is indefinite) stops at the tolerance asked of
    the call (rtol 1e-3), not at ``options.rtol`` (1e-8, which newton() alone reaches in
    more iterations): its iterations are those of newton() with that rtol from the same
    start, and the residual it stops at lies between the two tolerances' levels."""
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache, modified_newton

    prob, amap, y0 = DoubleWell(), ConstraintBuilder(2).build(), np.array([0.1, 0.0])
    opts = NewtonOptions(rtol=1e-8)
    r0 = float(np.linalg.norm(prob.energy_gradient(y0)[1]))
    fb = modified_newton(prob, amap, y0, 0.0, opts, TangentCache(make_solver("superlu")),
                         0.0, rtol=1e-3, contraction=0.25)
    shifted = dataclasses.replace(opts, inertia_correction=True, linear_solver="superlu")
    loose = newton(prob, amap, y0, 0.0, dataclasses.replace(shifted, rtol=1e-3))
    tight = newton(prob, amap, y0, 0.0, shifted)
    assert fb.converged and loose.converged and tight.converged
    assert fb.iterations == loose.iterations < tight.iterations
    rn = float(np.linalg.norm(prob.energy_gradient(fb.y)[1]))
    assert 1e-8 * r0 < rn <= 1e-3 * r0
