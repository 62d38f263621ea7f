"""Linear obstacle course (Scordelis-Lo roof, pinched hemisphere, pinched cylinder).

Cheap tests: coarse meshes give the reference within 25 % (a wrong load factor of 2, a
missing symmetry condition or a wrong modulus fails this) and the error drops under
refinement, on regular and irregular meshes; the linear solve is the first-order response
of the nonlinear model; the parametric meshes are outward oriented with their sets on the
right planes. All coarse meshes stay at <= 256 triangles, so they share one compiled
element kernel. The default verify cases (finer meshes) run under ``-m slow``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelshell.bcs import Displacement, Symmetry, build_constraints
from gelshell.loads import ExternalWork, PointForce
from gelshell.shell.model import Section, ShellModel
from gelshell.verify import case
from gelshell.verify import obstacle as ob
from gelshell.geometry.simple import rectangle

COARSE, FINER = 6, 11  # 72 and 242 triangles: one padded kernel size (256)


def _solve(name: str, n: int, **kw: object) -> ob.ObstacleResult:
    if name == "scordelis-lo":
        return ob.solve_scordelis_lo(n, **kw)
    if name == "pinched-hemisphere":
        return ob.solve_pinched_hemisphere(n, **kw)
    return ob.solve_pinched_cylinder(n, n, grade=2.0, **kw)


@pytest.mark.parametrize("irregular", [False, True], ids=["regular", "irregular"])
@pytest.mark.parametrize("name", list(ob.REFERENCES))
def test_coarse_magnitude_and_error_decreases(name: str, irregular: bool) -> None:
    kw = ob._IRREGULAR if irregular else {}
    coarse, finer = _solve(name, COARSE, **kw), _solve(name, FINER, **kw)
    ref = ob.REFERENCES[name][0]
    assert coarse.n_triangles <= 256 and finer.n_triangles <= 256
    assert abs(coarse.value / ref - 1.0) < 0.25, coarse
    assert finer.error < 0.8 * coarse.error, (coarse, finer)


def test_hemisphere_loads_give_symmetric_response() -> None:
    """The outward load at A and the inward load at B produce the same radial displacement
    magnitude (the problem is invariant under a 90 deg turn with the load signs flipped);
    the alternating pattern is not exactly symmetric, so only to 1 %."""
    r = ob.solve_pinched_hemisphere(FINER)
    assert r.value > 0 and r.extra["-u_y at B"] > 0
    assert abs(r.value / r.extra["-u_y at B"] - 1.0) < 0.01


def test_linear_solve_is_first_order_response() -> None:
    """u = K^-1 f solves the nonlinear equilibrium up to O(|f|^2): the reduced residual of
    the nonlinear model at eps * u, relative to eps * f, falls linearly with eps (a wrong
    tangent or right-hand side leaves an O(1) remainder). The constant is large (~125 at
    eps = 1): at the full load w/t ~ 2, far outside the linear range of this thin shell."""
    mesh = ob.hemisphere_mesh(FINER)
    mirror, amap = build_constraints(mesh, [Symmetry("sym_x", (1, 0, 0)),
                                            Symmetry("sym_y", (0, 1, 0)),
                                            Displacement.fixed("pin", "z")])
    model = ShellModel(mesh, Section(0.04, ob.linear_material(6.825e7, 0.3)),
                       mirror_edges=mirror)
    f = ExternalWork(mesh, [PointForce("A", (1, 0, 0)), PointForce("B", (0, -1, 0))],
                     model.n_dof).f
    u = ob.linear_solve(model, amap, f)
    assert np.allclose(u, amap.expand(amap.reduce(u), 1.0))  # satisfies the constraints
    rel = []
    for eps in (1e-3, 1e-4):
        _, g = model.energy_gradient(eps * u)
        rel.append(np.linalg.norm(amap.reduce_vector(g - eps * f))
                   / np.linalg.norm(amap.reduce_vector(eps * f)))
    assert rel[1] < 0.2, rel
    assert 8.0 < rel[0] / rel[1] < 12.0, rel  # O(eps): ratio 10


def test_linear_solve_prescribed_displacement() -> None:
    """The lam * g1 part of the affine map: a strip stretched by delta in plane stress has
    the exact linear field, end force E W t delta / L and lateral strain -nu delta / L."""
    L, W, t, E, nu, delta = 2.0, 0.5, 0.05, 100.0, 0.3, 1e-3
    mesh = rectangle(8, 2, L, W, jitter=0.2, seed=2)
    mirror, amap = build_constraints(mesh, [
        Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
        Displacement.fixed("all", "z"), Displacement.prescribed("right", x=delta)])
    model = ShellModel(mesh, Section(t, ob.linear_material(E, nu)), mirror_edges=mirror)
    u = ob.linear_solve(model, amap, np.zeros(model.n_dof), lam=1.0)
    d = u[:3 * mesh.n_vertices].reshape(-1, 3)
    x = mesh.points
    np.testing.assert_allclose(d[:, 0], delta * x[:, 0] / L, atol=1e-12)
    y0 = x[mesh.vertex_sets["corner"][0], 1]
    np.testing.assert_allclose(d[:, 1], -nu * delta * (x[:, 1] - y0) / L, atol=1e-12)
    K = model.energy_gradient_hessian(np.zeros(model.n_dof))[2]
    force = (K @ u)[3 * mesh.vertex_sets["right"]].sum()
    assert force == pytest.approx(E * W * t * delta / L, rel=1e-9)


def test_meshes_oriented_with_sets_on_their_planes() -> None:
    R = 300.0
    m = ob.pinched_cylinder_mesh(12, 10, "alternating", 0.25, seed=4, grade=2.0)
    p = m.points[m.triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    c = p.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, c * [1, 0, 1]) > 0)  # outward
    np.testing.assert_allclose(np.hypot(m.points[:, 0], m.points[:, 2]), R)
    for name, axis, value in (("sym_x", 0, 0.0), ("sym_z", 2, 0.0), ("sym_y", 1, 0.0),
                              ("diaphragm", 1, 300.0)):
        v = m.edge_set_vertices(name)
        np.testing.assert_allclose(m.points[v, axis], value, atol=1e-9)
        e = m.edge_set_indices(name)
        assert np.all(m.edge_valence[e] == 1)
    np.testing.assert_allclose(m.points[m.vertex_sets["load"][0]], [0, 0, R], atol=1e-12)
    # graded: the shortest edges touch the load point, cells stay below aspect ~2 grade
    h = m.edge_lengths
    assert m.vertex_sets["load"][0] in m.edges[np.argmin(h)]
    # the faceted area of the hemisphere quarter tends to pi/2 R^2 cos(18 deg) from below
    exact = 0.5 * math.pi * 100.0 * math.cos(math.radians(18.0))
    a8, a16 = (ob.hemisphere_mesh(k).area for k in (8, 16))
    assert a8 < a16 < exact and (exact - a16) < 0.3 * (exact - a8)


def test_param_grid_rejects_folded_mapping() -> None:
    with pytest.raises(ValueError):
        ob.param_grid_mesh(4, 4, lambda s1, s2: np.column_stack([s1, np.sin(6 * s2), s2 * 0]),
                           lambda x: np.tile([0.0, 0.0, 1.0], (len(x), 1)),
                           ("a", "b", "c", "d"))
    with pytest.raises(ValueError):
        ob.hemisphere_mesh(4, pattern="random")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ob.REFERENCES))
def test_default_cases_pass(name: str) -> None:
    checks = case(name)(fine=False)
    assert len(checks) == 2
    for c in checks:
        assert c.passed, c
