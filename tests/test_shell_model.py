"""Assembled shell model: reference state, rigid motions, derivatives, homogeneous states,
and a Newton solve of uniaxial tension against the semi-analytic solution."""

import numpy as np
import pytest

from gelshell.bcs import Displacement, build_constraints
from gelshell.materials import Hydrogel, Ogden, hydrogel_density, uniaxial_tension_hydrogel
from gelshell.mesh import SurfaceMesh
from gelshell.newton import NewtonOptions
from gelshell.problem import solve_static
from gelshell.shell.model import Section, ShellModel
from meshes import grid

HYD = Hydrogel(mu=1.0, chi=2.17, K=1e-3)


def _cylinder_patch(nx=6, ny=4, R=1.5, jitter=0.25):
    p, t = grid(nx, ny, 1.2, 1.0, jitter=jitter, seed=2)
    th = p[:, 0] / R
    q = np.column_stack([R * np.sin(th), p[:, 1], R * np.cos(th)])
    return SurfaceMesh(q, t)


def _rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.fixture(scope="module")
def curved():
    mesh = _cylinder_patch()
    return ShellModel(mesh, Section(0.05, HYD))


def test_reference_state_is_stress_free(curved):
    E, g, K = curved.energy_gradient_hessian(np.zeros(curved.n_dof))
    assert abs(E) < 1e-14
    assert np.abs(g).max() < 1e-12
    assert abs(K - K.T).max() < 1e-10 * abs(K).max()


def test_rigid_motion_has_zero_energy_and_force(curved):
    X = curved.mesh.points
    Rm = _rotation([1, 2, 0.5], 0.9)
    u = np.zeros(curved.n_dof)
    u[:3 * curved.n_vertices] = (X @ Rm.T + [0.3, -1.0, 2.0] - X).ravel()
    E, g = curved.energy_gradient(u)
    assert abs(E) < 1e-12
    assert np.abs(g).max() < 1e-9


def test_gradient_and_hessian_match_finite_differences(curved):
    rng = np.random.default_rng(5)
    u = 0.03 * rng.normal(size=curved.n_dof)
    E, g, K = curved.energy_gradient_hessian(u)
    d = rng.normal(size=curved.n_dof)
    h = 1e-6
    Ep, gp = curved.energy_gradient(u + h * d)
    Em, gm = curved.energy_gradient(u - h * d)
    assert (Ep - Em) / (2 * h) == pytest.approx(g @ d, rel=1e-6)
    np.testing.assert_allclose((gp - gm) / (2 * h), K @ d, rtol=1e-5,
                               atol=1e-6 * np.abs(K @ d).max())


def test_flat_homogeneous_stretch_energy_equals_density_times_volume():
    p, t = grid(5, 3, 2.0, 1.0, jitter=0.3)
    mesh = SurfaceMesh(p, t)
    t_ = 0.1
    model = ShellModel(mesh, Section(t_, HYD, n_gauss=3))
    F = np.array([[1.3, 0.1, 0], [0.0, 0.8, 0], [0, 0, 1]])
    u = np.zeros(model.n_dof)
    u[:3 * model.n_vertices] = (p @ F.T - p).ravel()
    C = F[:2, :2].T @ F[:2, :2]
    W, _ = hydrogel_density(np.eye(2), C, 1.0, HYD.params())
    assert model.energy(u) == pytest.approx(float(W) * 2.0 * t_, rel=1e-12)
    # the phase field degrades only the tensile part: p = 0 lowers the energy
    assert model.energy(u, np.zeros(mesh.n_triangles)) < model.energy(u)


def test_parts_with_different_materials():
    p, t = grid(4, 2, 2.0, 1.0)
    part = (p[t].mean(axis=1)[:, 0] > 1.0).astype(int)
    mesh = SurfaceMesh(p, t, part=part)
    model = ShellModel(mesh, {0: Section(0.1, HYD), 1: Section(0.2, Ogden())})
    F = np.diag([1.1, 1.0, 1.0])
    u = np.zeros(model.n_dof)
    u[:3 * model.n_vertices] = (p @ F.T - p).ravel()
    ee = model.element_energies(u)
    A = mesh.triangle_areas
    W0 = hydrogel_density(np.eye(2), np.diag([1.21, 1.0]), 1.0, HYD.params())[0]
    np.testing.assert_allclose(ee[part == 0], float(W0) * 0.1 * A[part == 0], rtol=1e-12)
    assert np.all(ee[part == 1] > 0)
    with pytest.raises(Exception, match="no section for part 1"):
        ShellModel(mesh, {0: Section(0.1, HYD)})


def test_uniaxial_tension_of_a_strip_matches_semi_analytic_solution():
    L, W, t_ = 2.0, 0.5, 0.05
    p, tri = grid(8, 2, L, W, jitter=0.2, seed=1)
    left = np.nonzero(np.isclose(p[:, 0], 0))[0]
    right = np.nonzero(np.isclose(p[:, 0], L))[0]
    corner = np.nonzero(np.isclose(p[:, 0], 0) & np.isclose(p[:, 1], 0))[0]
    mesh = SurfaceMesh(p, tri, vertex_sets={"left": left, "right": right, "corner": corner,
                                            "all": np.arange(len(p))})
    stretch = 1.6
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"),
           Displacement.prescribed("right", x=(stretch - 1) * L)]
    sol = solve_static(mesh, Section(t_, HYD), bcs, lam_end=1.0, n_steps=3,
                       options=NewtonOptions(rtol=1e-11))
    assert sol.path.completed, sol.path.reason
    ref = uniaxial_tension_hydrogel(stretch, 1.0, HYD.params())
    force = sol.reaction("right")[0]
    assert force == pytest.approx(ref["P11"] * W * t_, rel=1e-6)
    x = mesh.points + sol.displacements()
    width_now = np.ptp(x[:, 1])
    assert width_now / W == pytest.approx(ref["lateral"], rel=1e-6)


def test_point_fields_homogeneous_stretch():
    p, t = grid(3, 2, 1.0, 1.0)
    mesh = SurfaceMesh(p, t)
    model = ShellModel(mesh, Section(0.1, HYD, n_gauss=3))
    F = np.diag([1.4, 0.9, 1.0])
    u = np.zeros(model.n_dof)
    u[:3 * model.n_vertices] = (p @ F.T - p).ravel()
    f = model.point_fields(u)
    _, Wp = hydrogel_density(np.eye(2), np.diag([1.96, 0.81]), 1.0, HYD.params())
    np.testing.assert_allclose(f["Wplus"], float(Wp), rtol=1e-12)
    np.testing.assert_allclose(model.driving_energy(u), float(Wp), rtol=1e-12)
    np.testing.assert_allclose(f["stretch_max"], 1.4, rtol=1e-12)
    np.testing.assert_allclose(f["weight"].sum(), 0.1 * 1.0, rtol=1e-12)
    assert np.all(f["von_mises"] > 0)
    # uniaxial stress state: von Mises equals the axial Cauchy stress
    from gelshell.materials import uniaxial_tension_hydrogel
    ref = uniaxial_tension_hydrogel(1.4, 1.0, HYD.params())
    lat = ref["lateral"]
    u[:3 * model.n_vertices] = (p @ np.diag([1.4, lat, 1.0]).T - p).ravel()
    f = model.point_fields(u)
    sigma = ref["P11"] * 1.4 / (1.4 * lat * ref["lambda3"])  # Cauchy = P F^T / J
    np.testing.assert_allclose(f["von_mises"], sigma, rtol=1e-8)


def test_chained_hessian_equals_direct_ad(curved):
    """The chained Hessian (J^T Phi'' J + frozen-multiplier kinematics term) equals the
    direct forward-over-reverse Hessian of the same element energy."""
    from gelshell.shell.model import _kernels

    rng = np.random.default_rng(11)
    u = 0.05 * rng.normal(size=curved.n_dof)
    grp = curved._groups[0]
    args = curved._args(grp, curved.element_dofs(u), 0.6 * np.ones(curved.mesh.n_triangles))
    k = _kernels(grp.material, grp.n_gauss, curved.variant)
    e1, g1, h1 = (np.asarray(a) for a in k["value_grad_hess"](*args))
    e2, g2, h2 = (np.asarray(a) for a in k["value_grad_hess_ad"](*args))
    np.testing.assert_allclose(e1, e2, rtol=1e-10, atol=1e-14 * np.abs(e2).max())
    np.testing.assert_allclose(g1, g2, atol=1e-9 * np.abs(g2).max())
    np.testing.assert_allclose(h1, h2, atol=1e-8 * np.abs(h2).max())
