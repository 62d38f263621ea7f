"""Nonlinear verification (issue 3): the end-moment potential (finite differences, branch of
the angle), the controlled Newton and the arc-length follower on small analytic problems with
limit points, and the roll-up and balloon cases against their exact solutions.

Default run: about a minute on 2 cores; the finer meshes run under ``-m slow``.
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from gelshell.constraints import ConstraintBuilder
from gelshell.loads import EndMoment, ExternalWork, PointForce
from gelshell.newton import (NewtonOptions, load_control, newton, newton_controlled,
                             solve_arclength)
from gelshell.verify import case
from gelshell.geometry.simple import rectangle
from gelshell.verify.nonlinear import (balloon, balloon_pressure_incompressible,
                                       balloon_pressure_model, balloon_run, octant_sphere,
                                       rollup, rollup_run)


# ------------------------------------------------------------------ end moment
def _bent(mesh, kappa, rng=None, noise=0.0):
    """Full DOF vector of the strip mapped onto a circle of curvature kappa (towards +z),
    plus optional noise on positions and edge angles."""
    X = mesh.points
    x = np.column_stack([np.sin(kappa * X[:, 0]) / kappa, X[:, 1],
                         (1 - np.cos(kappa * X[:, 0])) / kappa])
    u = np.zeros(3 * mesh.n_vertices + mesh.n_edges)
    u[:3 * mesh.n_vertices] = (x - X).ravel()
    if noise:
        u += noise * rng.normal(size=u.size)
    return u


@pytest.fixture(scope="module")
def strip():
    return rectangle(6, 2, 3.0, 1.0, jitter=0.2, seed=3)


@pytest.mark.parametrize("kL", [0.7, 1.5 * math.pi])
def test_end_moment_gradient_and_hessian_match_finite_differences(strip, kL):
    rng = np.random.default_rng(1)
    n_dof = 3 * strip.n_vertices + strip.n_edges
    pot = EndMoment("right", (0.3, -2.0, 0.1), anchor="left").bind(strip, n_dof)
    u = _bent(strip, kL / 3.0, rng, noise=0.02)
    W, g, H = pot(u)
    assert H.shape == (n_dof, n_dof)
    assert abs(H - H.T).max() < 1e-12 * abs(H).max()
    dofs = np.unique(pot.dofs)
    assert np.count_nonzero(g) <= dofs.size and np.all(g[np.setdiff1d(np.arange(n_dof),
                                                                       dofs)] == 0)
    h = 1e-6
    Hd = H.toarray()
    for i in dofs:
        e = np.zeros(n_dof)
        e[i] = h
        Wp, gp, _ = pot(u + e)
        Wm, gm, _ = pot(u - e)
        assert abs((Wp - Wm) / (2 * h) - g[i]) < 1e-7 * (1 + abs(g).max())
        np.testing.assert_allclose((gp - gm) / (2 * h), Hd[:, i], rtol=0,
                                   atol=1e-6 * (1 + abs(Hd).max()))


def test_end_moment_angle_is_unwrapped_through_the_anchor():
    """A face of the (unjittered) strip mapped onto a circle turns by kappa times the mean x
    of its two columns of vertices (its normal is normal to the chord); past pi only the
    anchored potential keeps the continuous branch."""
    strip = rectangle(6, 2, 3.0, 1.0)
    n_dof = 3 * strip.n_vertices + strip.n_edges
    M = 2.0
    anchored = EndMoment("right", (0, -M, 0), anchor="left").bind(strip, n_dof)
    free = EndMoment("right", (0, -M, 0)).bind(strip, n_dof)
    f = anchored.faces
    for kL in (0.5 * math.pi, 1.5 * math.pi, 1.95 * math.pi, 2.6 * math.pi):
        kappa = kL / 3.0
        u = _bent(strip, kappa)
        # phi = 0: the director is the end face's normal
        xs = strip.points[strip.triangles[f]][:, :, 0]
        expected = kappa * 0.5 * (xs.max(axis=1) + xs.min(axis=1))
        np.testing.assert_allclose(anchored.angles(u), expected, atol=1e-12)
        W, _, _ = anchored(u)
        assert W == pytest.approx(M * np.sum(anchored.w * expected), rel=1e-12)
        principal = (expected + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(free.angles(u), principal, atol=1e-12)


def test_end_moment_phi_turns_the_director(strip):
    """On a flat strip an edge angle phi tilts the free-edge director by sign * phi about
    the edge: the end rotation is linear in phi with slope +-1 (exact, no small angle)."""
    n_dof = 3 * strip.n_vertices + strip.n_edges
    pot = EndMoment("right", (0, 1.0, 0)).bind(strip, n_dof)
    e = strip.edge_set_indices("right")
    for phi in (0.3, 2.0):
        u = np.zeros(n_dof)
        u[3 * strip.n_vertices + e] = phi
        np.testing.assert_allclose(np.abs(pot.angles(u)), phi, atol=1e-12)


def test_end_moment_enters_external_work(strip):
    n_dof = 3 * strip.n_vertices + strip.n_edges
    rng = np.random.default_rng(2)
    u = _bent(strip, 0.4, rng, noise=0.01)
    ld = EndMoment("right", (0, -1.5, 0), anchor="left")
    ext = ExternalWork(strip, [ld, PointForce("corner", (0, 0, 1.0))], n_dof)
    assert not ext.is_linear
    W, g, K = ext.work(u)
    Wm, gm, Km = ld.bind(strip, n_dof)(u)
    f = PointForce("corner", (0, 0, 1.0)).nodal(strip).ravel()
    assert W == pytest.approx(Wm + f @ u[:f.size], rel=1e-13)
    np.testing.assert_allclose(g[:f.size], gm[:f.size] + f, atol=1e-14)
    assert abs(K - Km).max() < 1e-14
    # dead loads alone are unchanged: no Hessian
    assert ExternalWork(strip, [PointForce("corner", (0, 0, 1.0))], n_dof).work(u)[2] is None


def test_end_moment_rejects_bad_input(strip):
    n_dof = 3 * strip.n_vertices + strip.n_edges
    with pytest.raises(ValueError, match="non-zero"):
        EndMoment("right", (0, 0, 0)).bind(strip, n_dof)
    inner = strip.replace(edge_sets={**strip.edge_sets,
                                     "inner": np.array([[strip.edges[e, 0], strip.edges[e, 1]]
                                                        for e in np.nonzero(
                                                            strip.edge_valence == 2)[0][:1]])})
    with pytest.raises(ValueError, match="boundary"):
        EndMoment("inner", (0, 1, 0)).bind(inner, n_dof)
    with pytest.raises(ValueError, match="parallel"):
        EndMoment("right", (0, 0, 1.0)).bind(strip, n_dof)


# ------------------------------------------------------------------ arc length
class MisesTruss:
    """Shallow two-bar (von Mises) truss: apex deflection w (down), bars of stiffness k from
    (+-a, 0) to the apex at height h - w; optionally a spring ks from the apex to a second
    DOF v (displacement control through a soft spring gives snap-back). Energy
    E = k (l(w) - l0)^2 + ks/2 (v - w)^2 with l = sqrt(a^2 + (h - w)^2), load lam P on w."""

    def __init__(self, a=1.0, h=0.5, k=1.0, ks=None, P=1.0):
        self.a, self.h, self.k, self.ks, self.P = a, h, k, ks, P
        self.l0 = math.hypot(a, h)

    def _bar(self, w):
        l = math.hypot(self.a, self.h - w)
        dl = -(self.h - w) / l
        d2l = (1 - dl * dl) / l
        e = self.k * (l - self.l0) ** 2
        de = 2 * self.k * (l - self.l0) * dl
        d2e = 2 * self.k * (dl * dl + (l - self.l0) * d2l)
        return e, de, d2e

    def energy_gradient_hessian(self, u, lam):
        e, de, d2e = self._bar(u[0])
        if self.ks is None:
            return e - lam * self.P * u[0], np.array([de - lam * self.P]), \
                sp.csr_matrix([[d2e]])
        s = u[1] - u[0]
        E = e + 0.5 * self.ks * s * s
        g = np.array([de - self.ks * s, self.ks * s])
        K = sp.csr_matrix([[d2e + self.ks, -self.ks], [-self.ks, self.ks]])
        return E, g, K

    def energy_gradient(self, u, lam):
        E, g, _ = self.energy_gradient_hessian(u, lam)
        return E, g

    def energy(self, u, lam):
        return self.energy_gradient_hessian(u, lam)[0]

    def force(self, w):
        """Equilibrium force on the apex at deflection w: dE_bar/dw."""
        return self._bar(w)[1]


def test_arclength_traces_snap_through_of_a_force_controlled_truss():
    tr = MisesTruss()
    amap = ConstraintBuilder(1).build()
    path = solve_arclength(tr, amap, dlam0=0.01, max_steps=200,
                           stop=lambda s: s.y[0] > 2.5 * tr.h, options=NewtonOptions(rtol=1e-12))
    assert path.completed, path.reason
    w = np.array([s.y[0] for s in path.steps])
    lam = np.array([s.lam for s in path.steps])
    np.testing.assert_allclose(lam * tr.P, [tr.force(x) for x in w], atol=1e-12)
    assert np.all(np.diff(w) > 0)  # the path runs on, not back
    dl = np.sign(np.diff(lam))
    # up to the upper limit point, down through the unstable branch, up after the lower one
    changes = np.nonzero(np.diff(dl))[0]
    assert len(changes) == 2 and lam.min() < 0 < lam.max()
    lam_max = max(tr.force(x) for x in np.linspace(0, tr.h, 20001))
    assert lam[changes[0] + 1] == pytest.approx(lam_max, rel=0.02)  # the upper limit point


def test_arclength_follows_snap_back_under_displacement_control():
    """Prescribed v = lam through a soft spring: the curve (v, reaction) snaps back (v
    decreases while w keeps increasing), which load or displacement control cannot follow."""
    tr = MisesTruss(ks=0.05)
    b = ConstraintBuilder(2)
    b.fix([1], scaled=1.0)
    amap = b.build()
    path = solve_arclength(tr, amap, dlam0=0.02, max_steps=400,
                           stop=lambda s: s.y[0] > 2.5 * tr.h, options=NewtonOptions(rtol=1e-12))
    assert path.completed, path.reason
    w = np.array([s.y[0] for s in path.steps])
    v = np.array([s.lam for s in path.steps])
    np.testing.assert_allclose(tr.ks * (v - w), [tr.force(x) for x in w], atol=1e-11)
    assert np.all(np.diff(w) > 0)
    assert np.any(np.diff(v) < 0), "no snap-back traced"
    assert len(np.nonzero(np.diff(np.sign(np.diff(v))))[0]) == 2


def test_arclength_lands_on_lam_end_and_controlled_newton_matches_newton():
    tr = MisesTruss()
    assert max(tr.force(x) for x in np.linspace(0, tr.h, 1001)) > 0.04  # below the peak
    amap = ConstraintBuilder(1).build()
    path = solve_arclength(tr, amap, dlam0=0.007, lam_end=0.03, max_steps=100,
                           options=NewtonOptions(rtol=1e-12))
    assert path.completed and path.steps[-1].lam == pytest.approx(0.03, abs=1e-14)
    ref = newton(tr, amap, np.zeros(1), 0.03, NewtonOptions(rtol=1e-12))
    assert path.steps[-1].y[0] == pytest.approx(ref.y[0], rel=1e-10)
    nr = newton_controlled(tr, amap, np.zeros(1), 0.0, load_control(0.03),
                           options=NewtonOptions(rtol=1e-12))
    assert nr.converged and nr.lam == pytest.approx(0.03, abs=1e-14)
    assert nr.y[0] == pytest.approx(ref.y[0], rel=1e-10)


def test_arclength_reports_failure():
    tr = MisesTruss()
    amap = ConstraintBuilder(1).build()
    path = solve_arclength(tr, amap, dlam0=0.01, max_steps=3)
    assert not path.completed and "3 steps" in path.reason


# ------------------------------------------------------------------ balloon reference
def test_balloon_reference_limits_and_material():
    """The model reference tends to the incompressible closed form; its equibiaxial
    plane-stress derivative agrees with gelshell.materials (an independent derivation)."""
    for l in (1.1, 7 ** (1 / 6), 2.0):
        ref = balloon_pressure_incompressible(l)
        assert balloon_pressure_model(l, 1.0, 1e7, 1e-6, 1.0) == pytest.approx(ref, rel=1e-5)
        assert balloon_pressure_model(l, 1.0, 1e3, 1e-2, 1.0) == pytest.approx(ref, rel=1e-3)
    import jax
    import jax.numpy as jnp

    from gelshell.materials import Hydrogel, hydrogel_density
    from gelshell.verify.nonlinear import _equibiaxial_dW

    mat = Hydrogel(mu=1.0, chi=7.0, K=0.0)

    def W(l):
        return hydrogel_density(jnp.eye(2), l * l * jnp.eye(2), 1.0, jnp.asarray(mat.params()))[0]

    for l in (0.9, 1.3, 2.0):
        assert float(jax.grad(W)(l)) == pytest.approx(float(_equibiaxial_dW(np.array(l), 1.0,
                                                                             7.0)), rel=1e-10)


def test_octant_sphere_mesh():
    m = octant_sphere(4, 2.0)
    assert m.n_triangles == 16
    np.testing.assert_allclose(np.linalg.norm(m.points, axis=1), 2.0)
    n = m.triangle_normals
    assert np.all(np.einsum("ij,ij->i", n, m.points[m.triangles].mean(axis=1)) > 0)
    for name, c in (("x0", 0), ("y0", 1), ("z0", 2)):
        np.testing.assert_allclose(m.points[m.vertex_sets[name], c], 0.0, atol=1e-15)
        assert len(m.edge_set_indices(name)) == 4
    assert len(m.boundary_edges) == 12


# ------------------------------------------------------------------ the cases
def test_cases_are_registered():
    assert case("rollup") is rollup and case("balloon") is balloon


def test_rollup_closes_into_a_circle():
    out = rollup_run(nx=32)
    assert out["completed"], out["reason"]
    half, full = out["rows"]
    L = 12.0
    assert np.linalg.norm(half["tip"] - half["exact"]) / L < 0.01
    assert np.linalg.norm(full["tip"]) / L < 0.01          # back at the root
    assert full["alpha"] == pytest.approx(2 * math.pi, rel=0.01)  # about -y
    assert half["alpha"] == pytest.approx(math.pi, rel=0.01)


def test_balloon_follows_the_closed_form_through_the_pressure_peak():
    out = balloon_run(n=16)
    assert out["completed"], out["reason"]
    for r in out["rows"]:
        assert r["p"] == pytest.approx(r["ref"], rel=0.01), r
        assert r["l_radius"] == pytest.approx(r["l"], rel=1e-3)
        # the discretisation error is the polyhedron's area/volume ratio (homothetic
        # inflation): measured 2e-6..5e-6 off it at n = 16, O(h^4)
        assert r["p"] == pytest.approx(r["discrete"], rel=2e-5), r
    path = out["path"]
    l = np.array([p[0] for p in path])
    lam = np.array([p[1] for p in path])
    assert np.all(np.diff(l) > 0) and l[-1] >= 2.0
    k = int(np.argmax(lam))
    assert 0 < k < len(lam) - 1 and lam[-1] < lam[k]   # over the peak and down
    # pressure control is stable before the peak, unstable (one negative pivot) after it
    assert all(p[2] == 0 for p in path if p[0] < 1.3)
    assert all(p[2] == 1 for p in path if p[0] > 1.45)


@pytest.mark.slow
def test_rollup_and_balloon_fine():
    for fn in (rollup, balloon):
        checks = fn(fine=True)
        assert checks and all(c.passed for c in checks), checks


def test_load_gradient_fallback_matches_the_pressure_work():
    """d(grad Pi)/d lam by the affine difference equals -dW/du of the pressure, computed
    here without the load code: W = P V(x), x = X + displacements, assembled from the
    per-triangle volume gradient, and checked along a direction by a central difference
    of the volume formula V = sum_t x0 . (x1 x x2) / 6."""
    from gelshell.bcs import Symmetry, build_constraints
    from gelshell.loads import Pressure, volume_derivatives
    from gelshell.materials import Hydrogel
    from gelshell.newton import load_gradient_derivative
    from gelshell.problem import ShellProblem
    from gelshell.shell.model import Section, ShellModel

    mesh = octant_sphere(4)
    mirror, _ = build_constraints(mesh, [Symmetry("x0", (1, 0, 0)), Symmetry("y0", (0, 1, 0)),
                                         Symmetry("z0", (0, 0, 1))])
    model = ShellModel(mesh, Section(0.01, Hydrogel(mu=1.0, chi=10.0, K=0.0)),
                       mirror_edges=mirror)
    P = 0.3
    prob = ShellProblem(model, [Pressure(P)])
    rng = np.random.default_rng(4)
    u = 0.01 * rng.normal(size=model.n_dof)
    d = load_gradient_derivative(prob, u, 0.7)

    def volume(uu: np.ndarray) -> float:
        x = (mesh.points + model.dofs.displacements(uu))[mesh.triangles]
        return float(np.einsum("ij,ij->", x[:, 0], np.cross(x[:, 1], x[:, 2]))) / 6.0

    _, gv, _ = volume_derivatives(mesh.points + model.dofs.displacements(u), mesh.triangles)
    dW = np.zeros((mesh.n_vertices, 3))
    np.add.at(dW, mesh.triangles, P * gv)
    expected = -model.dofs.from_displacements(dW)  # the edge angles do no pressure work
    assert np.abs(expected).max() > 1e-3
    np.testing.assert_allclose(d, expected, atol=1e-12)
    v = rng.normal(size=model.n_dof)
    h = 1e-4
    fd = P * (volume(u + h * v) - volume(u - h * v)) / (2 * h)
    assert float(d @ v) == pytest.approx(-fd, rel=1e-7)
