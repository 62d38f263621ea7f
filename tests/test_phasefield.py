"""Graph phase field (seed eq. 4, docs/theory.md#phase-field): Laplacians, areas, the
SPD system, closed-form
solutions, the discrete maximum principle, history, parts and pre-cracks. numpy only."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.materials import Hydrogel, Ogden, uniaxial_tension_hydrogel
from gelshell.mesh import SurfaceMesh
from gelshell.phasefield import (LAPLACIANS, PhaseField, PhaseFieldParams,
                                 cotangent_laplacian, cotangent_weights,
                                 homogeneous_phase_field, homogeneous_uniaxial_tension,
                                 intrinsic_laplacian, triangle_vertex_areas, vertex_areas)
from gelshell.shell.model import Section
from meshes import icosphere


# ----------------------------------------------------------------------------- meshes
def strip_mesh(h: float, half_length: float, width: float, jitter: float = 0.0,
               seed: int = 0) -> SurfaceMesh:
    """[-L, L] x [0, w] triangulated with spacing h; vertex set "crack" = the straight
    vertex column x = 0 (kept straight under jitter; other vertices move by up to jitter*h,
    boundary vertices only along their boundary)."""
    nx = int(round(2 * half_length / h))
    ny = max(2, int(round(width / h)))
    x, y = np.meshgrid(np.linspace(-half_length, half_length, nx + 1),
                       np.linspace(0, width, ny + 1), indexing="ij")
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    if jitter:
        rng = np.random.default_rng(seed)
        dx, dy = 2 * half_length / nx, width / ny
        off_line = (np.abs(x) > 1e-12 * half_length).ravel()
        inner_x = (np.abs(x) < half_length).ravel() & off_line
        inner_y = ((y > 0) & (y < width)).ravel()
        p[inner_x, 0] += rng.uniform(-jitter, jitter, int(inner_x.sum())) * dx
        p[inner_y, 1] += rng.uniform(-jitter, jitter, int(inner_y.sum())) * dy
    idx = np.arange(len(p)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return SurfaceMesh(p, tri, vertex_sets={"crack": idx[nx // 2, :]})


def flat_triangle_mesh(nx: int, ny: int, ratio: float) -> tuple[SurfaceMesh, np.ndarray]:
    """Rows of flat isosceles triangles (every other row shifted by half a spacing, row
    height ``ratio`` times the spacing): apex angles 2 atan(1/(2 ratio)) > 90 degrees, so
    every horizontal interior edge has two obtuse opposite angles and a negative cotangent
    weight. Returns the mesh and the (ny+1, nx+1) vertex index grid."""
    pts, idx = [], np.zeros((ny + 1, nx + 1), np.int64)
    for j in range(ny + 1):
        for i in range(nx + 1):
            idx[j, i] = len(pts)
            pts.append([i + 0.5 * (j % 2), j * ratio, 0.0])
    tri = []
    for j in range(ny):
        for i in range(nx):
            if j % 2 == 0:
                tri += [[idx[j, i], idx[j, i + 1], idx[j + 1, i]],
                        [idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]]]
            else:
                tri += [[idx[j, i], idx[j + 1, i + 1], idx[j + 1, i]],
                        [idx[j, i], idx[j, i + 1], idx[j + 1, i + 1]]]
    return SurfaceMesh(np.array(pts), np.array(tri)), idx


def bumpy_sphere(level: int = 3, seed: int = 0) -> SurfaceMesh:
    """Icosphere with random radial bumps: a closed, irregular, curved surface."""
    p, t = icosphere(level)
    rng = np.random.default_rng(seed)
    return SurfaceMesh(p * rng.uniform(0.85, 1.15, (len(p), 1)), t)


# ----------------------------------------------------------------------------- operators
def test_cotangent_weights_of_one_triangle() -> None:
    # right isosceles triangle: angles 90 at v0, 45 at v1 and v2
    p = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    edges, w = cotangent_weights(p, np.array([[0, 1, 2]]))
    got = {tuple(e): x for e, x in zip(edges.tolist(), w)}
    assert got[(1, 2)] == pytest.approx(0.0, abs=1e-15)  # opposite the right angle
    assert got[(0, 1)] == pytest.approx(0.5)             # 1/2 cot 45
    assert got[(0, 2)] == pytest.approx(0.5)


@pytest.mark.parametrize("kind", LAPLACIANS)
def test_laplacian_conventions(kind: str) -> None:
    mesh = bumpy_sphere(2)
    f = intrinsic_laplacian if kind == "intrinsic" else cotangent_laplacian
    L = f(mesh.points, mesh.triangles).toarray()
    assert np.allclose(L, L.T, atol=1e-14)
    assert np.abs(L @ np.ones(len(L))).max() < 1e-12     # constants in the kernel
    assert np.all(np.diag(L) > 0)
    ev = np.linalg.eigvalsh(L)
    assert ev.min() > -1e-10 and np.sum(ev < 1e-10) == 1  # PSD, one component
    # p^T L p = sum_edges w (pi - pj)^2 = integral |grad p|^2 of the P1 interpolant for
    # the cotangent Laplacian; here: a linear field z on the sphere is not exact, but
    # both Laplacians agree on a Delaunay mesh
    Lc = cotangent_laplacian(mesh.points, mesh.triangles).toarray()
    if kind == "intrinsic":
        assert np.abs(L - Lc).max() < 1e-3 * np.abs(Lc).max()


def test_intrinsic_equals_cotangent_on_a_delaunay_mesh() -> None:
    p, t = icosphere(3)  # all angles acute: already intrinsic Delaunay
    Li = intrinsic_laplacian(p, t).toarray()
    Lc = cotangent_laplacian(p, t).toarray()
    # only the mollification (edge lengths + 1e-5 x mean length) separates them
    assert np.abs(Li - Lc).max() < 1e-4 * np.abs(Lc).max()


def test_dirichlet_energy_of_a_linear_field_is_exact() -> None:
    """p^T L p is the integral of |grad p|^2 for a linear field on a flat (jittered) mesh,
    for the cotangent (P1 stiffness) Laplacian; the intrinsic one re-triangulates the same
    flat domain, so it is exact too."""
    mesh = strip_mesh(0.1, 1.0, 0.6, jitter=0.3, seed=2)
    q = 2.0 * mesh.points[:, 0] - 0.5 * mesh.points[:, 1]
    area = mesh.area
    for f in (cotangent_laplacian, intrinsic_laplacian):
        L = f(mesh.points, mesh.triangles)
        assert q @ (L @ q) == pytest.approx(4.25 * area, rel=1e-4 if f is intrinsic_laplacian
                                            else 1e-12)


def test_vertex_areas() -> None:
    mesh = bumpy_sphere(2, seed=3)
    for kind in ("barycentric", "mixed"):
        a = vertex_areas(mesh.points, mesh.triangles, kind)
        assert a.sum() == pytest.approx(mesh.area, rel=1e-13)
        assert a.min() > 0
    # equilateral: Voronoi = barycentric; obtuse: A/2 to the obtuse vertex, A/4 others
    eq = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 3 ** 0.5 / 2, 0]])
    s = triangle_vertex_areas(eq, np.array([[0, 1, 2]]), "mixed")
    assert np.allclose(s, 3 ** 0.5 / 12)
    ob = np.array([[0.0, 0, 0], [2, 0, 0], [1, 0.2, 0]])
    s = triangle_vertex_areas(ob, np.array([[0, 1, 2]]), "mixed")
    assert np.allclose(s, [[0.05, 0.05, 0.1]])
    # right triangle (non-obtuse limit): circumcentre at the hypotenuse midpoint
    rt = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    s = triangle_vertex_areas(rt, np.array([[0, 1, 2]]), "mixed")
    assert np.allclose(s, [[0.25, 0.125, 0.125]])


# ----------------------------------------------------------------------------- system
def test_system_is_spd_and_solve_minimises_the_functional() -> None:
    mesh = bumpy_sphere(2, seed=1)
    rng = np.random.default_rng(0)
    pf = PhaseField(mesh, 0.3, 0.2, 1e-3, 0.05, laplacian="cotangent")
    H = rng.uniform(0, 5, mesh.n_vertices)
    S, d = pf.system(H)
    S = S.toarray()
    assert np.allclose(S, S.T, atol=1e-15)
    assert np.linalg.eigvalsh(S).min() > 0
    p = pf.solve(H)
    assert np.abs(S @ p - d).max() < 1e-13 * np.abs(d).max()
    e0 = pf.energy(p, H)
    for _ in range(5):
        dq = 1e-3 * rng.normal(size=len(p))
        assert pf.energy(p + dq, H) > e0


def test_rows_are_the_seed_equation() -> None:
    """Row i of S p = d divided by d_i is seed eq. 4 with uniform parameters."""
    mesh = bumpy_sphere(2, seed=4)
    Gc, l, K, t = 0.4, 0.15, 0.01, 0.03
    pf = PhaseField(mesh, Gc, l, K, t, laplacian="intrinsic")
    rng = np.random.default_rng(1)
    H = rng.uniform(0, 3, mesh.n_vertices)
    p = pf.solve(H)
    a = vertex_areas(mesh.points, mesh.triangles)
    seed = (4 * l * (1 - K) * H / Gc + 1) * p + 4 * l ** 2 / a * (pf.L @ p)
    assert np.abs(seed - 1).max() < 1e-12


@pytest.mark.parametrize("kind", LAPLACIANS)
def test_uniform_history_on_closed_surface(kind: str) -> None:
    """Uniform H on a closed, curved, irregular surface: p = 1/(1 + 4 l (1-K) H/Gc)."""
    mesh = bumpy_sphere(3, seed=5)
    Gc, l, K = 0.3, 0.1, 1e-3
    pf = PhaseField(mesh, Gc, l, K, 0.02, laplacian=kind)
    for H in (0.0, 0.7, 12.5, 3e3):
        p = pf.solve(np.full(mesh.n_vertices, H))
        ref = homogeneous_phase_field(H, Gc, l, K)
        assert np.abs(p - ref).max() <= 4e-16 * 8, (H, np.abs(p - ref).max())


def test_crack_energy_is_the_regularised_functional() -> None:
    mesh = strip_mesh(0.05, 1.0, 0.3, jitter=0.25, seed=1)
    Gc, l, t = 0.7, 0.1, 0.02
    pf = PhaseField(mesh, Gc, l, 1e-3, t, laplacian="intrinsic")
    p = np.random.default_rng(2).uniform(0, 1, mesh.n_vertices)
    a = vertex_areas(mesh.points, mesh.triangles)
    ref = Gc * t / (4 * l) * (np.sum(a * (1 - p) ** 2) + 4 * l ** 2 * p @ (pf.L @ p))
    assert pf.crack_energy(p) == pytest.approx(ref, rel=1e-13)
    assert pf.crack_energy(np.ones(mesh.n_vertices)) == pytest.approx(0.0, abs=1e-15)


# ----------------------------------------------------------------------------- 1D profile
L_SCALE = 0.1


def _profile_error(h: float, kind: str, jitter: float) -> tuple[float, float]:
    """Max-norm error of p against 1 - exp(-|x|/2l) and crack energy / (Gc w t) for a
    fully broken straight line (p = 0 on the vertex column x = 0) across a strip
    [-20 l, 20 l] x [0, 5 l] (the domain truncation changes p by < 1e-4)."""
    l, Gc, t, w = L_SCALE, 1.3, 0.05, 5 * L_SCALE
    mesh = strip_mesh(h, 20 * l, w, jitter=jitter, seed=7)
    pf = PhaseField(mesh, Gc, l, 1e-3, t, laplacian=kind,
                    precrack=mesh.vertex_sets["crack"])
    p = pf.solve(np.zeros(mesh.n_vertices))
    exact = 1.0 - np.exp(-np.abs(mesh.points[:, 0]) / (2 * l))
    return float(np.abs(p - exact).max()), pf.crack_energy(p) / (Gc * w * t)


@pytest.mark.parametrize("kind", LAPLACIANS)
@pytest.mark.parametrize("jitter", [0.0, 0.25])
def test_profile_across_a_broken_line(kind: str, jitter: float) -> None:
    errs, gam = [], []
    for h in (L_SCALE / 2, L_SCALE / 4, L_SCALE / 8):
        e, g = _profile_error(h, kind, jitter)
        errs.append(e)
        gam.append(g)
    # issue 4: within 1 % (max norm) at h = l/4, and converging under refinement
    assert errs[1] < 0.01
    assert errs[0] > 1.8 * errs[1] > 1.8 ** 2 * errs[2]
    # crack energy = Gc x length x t within 2 % at h = l/4, converging
    assert abs(gam[1] - 1) < 0.02
    assert abs(gam[0] - 1) > abs(gam[1] - 1) > abs(gam[2] - 1)


# ----------------------------------------------------------------------------- maximum principle
def test_maximum_principle_on_obtuse_mesh() -> None:
    """Flat triangles (apex 2 atan 5 = 157 deg): the cotangent Laplacian has negative
    weights and its p leaves [0, 1]; the intrinsic-Delaunay one keeps p in [0, 1] and p
    non-increasing when H grows (discrete maximum principle, M-matrix)."""
    mesh, idx = flat_triangle_mesh(16, 40, ratio=0.1)
    crack = idx[:, 8]
    l = 0.5  # half the long edge
    H1 = np.zeros(mesh.n_vertices)
    H1[idx[:, 3]] = 5.0
    H2 = H1.copy()
    H2[idx[:, 3:5].ravel()] += 40.0
    out = {}
    for kind in LAPLACIANS:
        pf = PhaseField(mesh, 1.0, l, 1e-3, 1.0, laplacian=kind, precrack=crack)
        out[kind] = (pf.negative_weights(), pf.solve(np.zeros(mesh.n_vertices)),
                     pf.solve(H1), pf.solve(H2))
    neg, p0, p1, p2 = out["intrinsic"]
    assert neg == 0
    for p in (p0, p1, p2):
        assert p.min() >= 0.0 and p.max() <= 1.0 + 1e-14
    assert np.all(p2 <= p1 + 1e-14)
    neg, p0, p1, p2 = out["cotangent"]
    assert neg > 0
    assert p0.max() > 1.005  # measured 1.0089: the violation the intrinsic one avoids


# ----------------------------------------------------------------------------- history, parts
def test_history_spreading_and_irreversibility() -> None:
    mesh = strip_mesh(0.1, 1.0, 0.5, jitter=0.3, seed=3)
    pf = PhaseField(mesh, 1.0, 0.1, 0.0, 1.0)
    W = np.full(mesh.n_triangles, 2.5)
    assert np.allclose(pf.nodal_driving(W), 2.5, rtol=1e-14)
    rng = np.random.default_rng(4)
    W = rng.uniform(0, 1, mesh.n_triangles)
    H = pf.nodal_driving(W)
    # barycentric spreading conserves the area integral
    assert np.sum(pf.a * H) == pytest.approx(np.sum(mesh.triangle_areas * W), rel=1e-13)
    H2 = pf.update_history(H, 0.5 * W)
    assert np.array_equal(H2, H)  # unloading keeps the history
    H3 = pf.update_history(H, 2 * W)
    assert np.all(H3 >= H) and np.allclose(H3, 2 * H)
    pe = pf.element_field(np.arange(mesh.n_vertices, dtype=float))
    assert np.allclose(pe, mesh.triangles.mean(axis=1))


def test_parts_interface_and_tissue() -> None:
    """Two hydrogel parts and one tissue part: the interface vertex takes the weaker part
    (smallest Gc t); tissue vertices keep p = 1; Ogden with fracture params is refused."""
    mesh = strip_mesh(0.1, 1.0, 0.4)
    xc = mesh.points[mesh.triangles].mean(axis=1)[:, 0]
    part = np.where(xc < -0.3, 0, np.where(xc < 0.3, 1, 2))
    mesh = mesh.replace(part=part)
    gel = Hydrogel(1.0, 2.17, 1e-3)
    sections = {0: Section(0.02, gel), 1: Section(0.01, Hydrogel(1.0, 2.17, 2e-3)),
                2: Section(0.05, Ogden())}
    fr = {0: PhaseFieldParams(0.5, 0.1), 1: PhaseFieldParams(0.3, 0.2), 2: None}
    pf = PhaseField.for_parts(mesh, sections, fr)
    iface = np.intersect1d(mesh.triangles[part == 0], mesh.triangles[part == 1])
    assert len(iface) > 0
    assert np.allclose(pf.Gc[iface], 0.3) and np.allclose(pf.l[iface], 0.2)
    assert np.allclose(pf.t[iface], 0.01) and np.allclose(pf.K[iface], 2e-3)
    tissue_only = np.setdiff1d(mesh.triangles[part == 2], mesh.triangles[part != 2])
    H = np.full(mesh.n_vertices, 10.0)
    p = pf.solve(H)
    assert np.all(p[tissue_only] == 1.0)
    assert p[np.setdiff1d(np.arange(mesh.n_vertices), mesh.triangles[part == 2])].max() < 1
    # one PhaseFieldParams for all: applied to hydrogel parts only
    pf1 = PhaseField.for_parts(mesh, sections, PhaseFieldParams(0.5, 0.1))
    assert np.all(pf1.solve(H)[tissue_only] == 1.0)
    with pytest.raises(ValueError, match="Hydrogel"):
        PhaseField.for_parts(mesh, sections, {2: PhaseFieldParams(0.5, 0.1)})


def test_precrack_from_edge_set() -> None:
    mesh = strip_mesh(0.1, 1.0, 0.4)
    col = mesh.vertex_sets["crack"]
    mesh = mesh.replace(edge_sets={"slit": np.column_stack([col[:-1], col[1:]])})
    pf = PhaseField.for_parts(mesh, {0: Section(0.02, Hydrogel())},
                              PhaseFieldParams(1.0, 0.1), precrack=["slit"])
    p = pf.solve(np.zeros(mesh.n_vertices))
    assert np.all(p[col] == 0.0)
    assert np.all(p[np.setdiff1d(np.arange(mesh.n_vertices), col)] > 0)


# ----------------------------------------------------------------------------- homogeneous
def test_homogeneous_uniaxial_solution_is_the_fixed_point() -> None:
    mat = Hydrogel(1.0, 2.17, 1e-3)
    Gc, l = 0.15, 0.1
    s = np.linspace(1.0, 1.8, 33)
    ref = homogeneous_uniaxial_tension(s, mat.params(), Gc, l)
    p, H = ref["p"], ref["H"]
    assert np.allclose(p * (1 + 4 * l * (1 - mat.K) * H / Gc), 1.0, atol=1e-13)
    assert np.all(np.diff(H) >= 0) and np.all(np.diff(p) <= 0)
    for k in (5, 20, 32):
        u = uniaxial_tension_hydrogel(s[k], ref["gp"][k], mat.params())
        assert ref["P11"][k] == pytest.approx(u["P11"], rel=1e-14)
        assert ref["Wplus"][k] == pytest.approx(u["Wplus"], rel=1e-14)
        # W+ is evaluated at the *degraded* lateral/thickness stretches
        assert abs(u["lateral"] - uniaxial_tension_hydrogel(s[k], 1.0, mat.params())
                   ["lateral"]) > 1e-6
    # softening: a stress peak inside the range
    k = int(np.argmax(ref["P11"]))
    assert 0 < k < len(s) - 1
    with pytest.raises(ValueError, match="ascending"):
        homogeneous_uniaxial_tension(s[::-1], mat.params(), Gc, l)


@pytest.mark.parametrize("kind", LAPLACIANS)
def test_independent_of_vertex_and_triangle_order(kind: str) -> None:
    mesh = strip_mesh(0.05, 1.0, 0.4, jitter=0.3, seed=9)
    rng = np.random.default_rng(3)
    perm = rng.permutation(mesh.n_vertices)  # new index of each old vertex
    inv = np.argsort(perm)
    tri = perm[mesh.triangles][rng.permutation(mesh.n_triangles)]
    tri = np.roll(tri, 1, axis=1)  # also rotate each triangle's vertex list
    other = SurfaceMesh(mesh.points[inv], tri)
    H = np.exp(-((mesh.points[:, 0] - 0.2) ** 2 + (mesh.points[:, 1] - 0.2) ** 2) / 0.02)
    crack = mesh.vertex_sets["crack"]
    p1 = PhaseField(mesh, 1.0, 0.1, 1e-3, 0.1, laplacian=kind, precrack=crack).solve(50 * H)
    p2 = PhaseField(other, 1.0, 0.1, 1e-3, 0.1, laplacian=kind,
                    precrack=perm[crack]).solve(50 * H[inv])
    assert np.abs(p2[perm] - p1).max() < 1e-12
