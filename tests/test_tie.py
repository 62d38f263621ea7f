"""Multi-part meshes (gelshell.parts) and the tie constraint (gelshell.tie, bcs.Tie).

References used: the point-triangle closest point is checked against an independent
construction (projection onto the plane, else the closest of the three edge segments);
affine master motions must be reproduced exactly by the barycentric tie (the interpolation
is exact for affine fields); the two-layer strip in uniaxial plane-stress tension is checked
against the semi-analytic single-layer solution of ``uniaxial_tension_hydrogel`` with the
thickness t1 + t2 (two layers of one material with one deformation are one thicker layer).
The chordal sag of a triangle inscribed in a surface of principal curvatures <= kappa is at
most kappa r^2 / 2 to leading order (r the circumradius; a spherical cap of base radius r).
"""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Displacement, Tie, build_constraints
from gelshell.constraints import ConstraintBuilder, ConstraintError
from gelshell.materials import Hydrogel, uniaxial_tension_hydrogel
from gelshell.newton import NewtonOptions
from gelshell.parts import join_meshes
from gelshell.problem import solve_static
from gelshell.shell.model import Section, ShellModel
from gelshell.tie import (TieError, closest_points_on_triangles, project_points,
                          project_slave, snap_to_master, tie_constraints)
from gelshell.geometry.simple import rectangle

MAT = Hydrogel(mu=1.0, chi=2.17, K=1e-3)


# ------------------------------------------------------------------------ helpers
def _reference_closest(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                       ) -> np.ndarray:
    """Independent closest point: plane projection if inside, else the best edge point."""
    out = np.zeros_like(p)
    for i in range(len(p)):
        A = np.column_stack([b[i] - a[i], c[i] - a[i]])
        vw = np.linalg.lstsq(A, p[i] - a[i], rcond=None)[0]
        if vw.min() >= 0 and vw.sum() <= 1:
            out[i] = a[i] + A @ vw
            continue
        best, bd = None, np.inf
        for s, e in ((a[i], b[i]), (b[i], c[i]), (c[i], a[i])):
            d = e - s
            t = np.clip(np.dot(p[i] - s, d) / np.dot(d, d), 0.0, 1.0)
            q = s + t * d
            if np.linalg.norm(p[i] - q) < bd:
                best, bd = q, np.linalg.norm(p[i] - q)
        out[i] = best
    return out


def _wavy(nx: int, ny: int, lx: float, ly: float, seed: int):
    """A jittered rectangle lifted onto a doubly curved surface (flat facets)."""
    m = rectangle(nx, ny, lx, ly, jitter=0.25, seed=seed)
    p = np.array(m.points)
    p[:, 2] = 0.3 * np.sin(1.3 * p[:, 0]) * np.cos(0.9 * p[:, 1])
    return m.replace(points=p)


def _triangle_F(mesh, u: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """(k, 3, 2) in-plane deformation gradients of flat (z = 0) reference triangles."""
    X = mesh.points[mesh.triangles[tris]]
    x = X + u.reshape(-1, 3)[mesh.triangles[tris]]
    E = np.stack([X[:, 1, :2] - X[:, 0, :2], X[:, 2, :2] - X[:, 0, :2]], axis=2)  # (k,2,2)
    e = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], axis=2)                 # (k,3,2)
    return e @ np.linalg.inv(E)


def _strip_and_patch():
    """Strip [0, 2] x [0, 0.5] (part 0) and a small jittered patch on it (part 1)."""
    strip = rectangle(8, 2, 2.0, 0.5, jitter=0.2, seed=1)
    patch = rectangle(4, 3, 0.6, 0.3, jitter=0.25, seed=2)
    patch = patch.replace(points=np.array(patch.points) + [0.7, 0.1, 0.0])
    return strip, patch


# ------------------------------------------------------------------- join_meshes
def test_join_meshes_numbering_sets_and_parts():
    a = rectangle(3, 2, 1.0, 1.0)
    a = a.replace(part=np.arange(a.n_triangles) % 2,
                  triangle_sets={"half": np.arange(4)})
    b = rectangle(2, 2, 0.5, 0.5)
    j = join_meshes({"heart": a, "sensor": b})
    m = j.mesh
    assert m.n_vertices == a.n_vertices + b.n_vertices
    assert m.n_triangles == a.n_triangles + b.n_triangles
    off = a.n_vertices
    np.testing.assert_array_equal(m.triangles[a.n_triangles:], b.triangles + off)
    np.testing.assert_array_equal(m.points[off:], b.points)
    # sets prefixed by the piece name, indices shifted; whole-piece sets
    np.testing.assert_array_equal(m.vertex_sets["sensor/corner"], b.vertex_sets["corner"] + off)
    np.testing.assert_array_equal(m.edge_sets["sensor/left"], b.edge_sets["left"] + off)
    np.testing.assert_array_equal(m.vertex_sets["heart/left"], a.vertex_sets["left"])
    np.testing.assert_array_equal(m.triangle_sets["heart/half"], np.arange(4))
    np.testing.assert_array_equal(m.vertex_sets["sensor"], np.arange(off, m.n_vertices))
    np.testing.assert_array_equal(m.triangle_sets["sensor"],
                                  np.arange(a.n_triangles, m.n_triangles))
    assert "left" not in m.edge_sets
    # pieces share no vertex and no edge: edge count adds up, two components (at least)
    assert m.n_edges == a.n_edges + b.n_edges
    # own part ids kept and offset: heart 0, 1 -> 0, 1; sensor 0 -> 2
    assert j.part_ids("heart") == [0, 1] and j.part_ids("sensor") == [2]
    np.testing.assert_array_equal(m.part[:a.n_triangles], a.part)
    assert j.part_id("sensor") == 2 and j.part_id("heart", 1) == 1
    assert j.locate_vertex(off + 3) == ("sensor", 3)
    np.testing.assert_array_equal(j.split(m.points, "sensor"), b.points)
    # one part per mesh
    j2 = join_meshes([("heart", a), ("sensor", b)], keep_parts=False)
    assert sorted(np.unique(j2.mesh.part)) == [0, 1]
    assert j2.part_ids("heart") == [0]


def test_per_part_values_and_errors():
    a = rectangle(2, 1, 1.0, 1.0)
    a = a.replace(part=np.array([0, 1, 0, 1]))
    j = join_meshes({"heart": a, "sensor": rectangle(1, 1, 1.0, 1.0)})
    s1, s2, s3 = Section(0.1, MAT), Section(0.2, MAT), Section(0.3, MAT)
    assert j.per_part({"heart": {0: s1, 1: s2}, "sensor": s3}) == {0: s1, 1: s2, 2: s3}
    assert j.per_part({"heart": None, "sensor": s3}) == {0: None, 1: None, 2: s3}
    assert j.per_part({"sensor": s3}, required=False) == {2: s3}
    with pytest.raises(KeyError, match="no value given for piece 'heart'"):
        j.per_part({"sensor": s3})
    with pytest.raises(KeyError, match="no part 5"):
        j.per_part({"heart": {5: s1}, "sensor": s3})
    with pytest.raises(KeyError, match="no piece named 'lung'"):
        j.per_part({"lung": s1})
    with pytest.raises(ValueError, match="without '/'"):
        join_meshes({"a/b": a})
    with pytest.raises(ValueError, match="given twice"):
        join_meshes([("a", a), ("a", a)])


# ------------------------------------------------------------------ projection
def test_closest_point_matches_independent_construction():
    rng = np.random.default_rng(4)
    k = 400
    a, b, c = (rng.normal(size=(k, 3)) for _ in range(3))
    p = rng.normal(size=(k, 3)) * 1.5  # every Voronoi region gets hit
    foot, bary = closest_points_on_triangles(p, a, b, c)
    ref = _reference_closest(p, a, b, c)
    np.testing.assert_allclose(foot, ref, atol=1e-12)
    np.testing.assert_allclose(bary.sum(1), 1.0, atol=1e-14)
    assert bary.min() >= -1e-14
    np.testing.assert_allclose(bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c, foot,
                               atol=1e-12)


def test_projection_recovers_triangle_and_weights():
    master = _wavy(12, 8, 3.0, 2.0, seed=5)
    rng = np.random.default_rng(6)
    q = 500
    tri = rng.integers(0, master.n_triangles, q)
    w = rng.dirichlet([2.0, 2.0, 2.0], q)
    w = 0.02 + 0.94 * w  # strictly inside: the triangle is unique
    P = np.einsum("qi,qij->qj", w, master.points[master.triangles[tri]])
    t, bary, foot, dist = project_points(P, master.points, master.triangles)
    np.testing.assert_array_equal(t, tri)
    np.testing.assert_allclose(bary, w, atol=1e-12, rtol=0)
    assert dist.max() < 1e-13
    # the exact search agrees with examining every triangle
    t2, _, _, d2 = project_points(P, master.points, master.triangles, k=master.n_triangles)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_allclose(d2, dist, atol=1e-15)


def _projection_pair(offset: np.ndarray | None = None):
    master = _wavy(12, 8, 3.0, 2.0, seed=5)
    slave = rectangle(4, 3, 1.0, 1.0)  # its triangles are irrelevant here
    rng = np.random.default_rng(7)
    tri = rng.integers(0, master.n_triangles, slave.n_vertices)
    w = 0.02 + 0.94 * rng.dirichlet([2.0, 2.0, 2.0], slave.n_vertices)
    P = np.einsum("qi,qij->qj", w, master.points[master.triangles[tri]])
    if offset is not None:
        P = P + offset[:, None] * master.triangle_normals[tri]
    j = join_meshes({"master": master, "slave": slave.replace(points=P)})
    return j, tri, w


def test_tie_tolerance_accepts_within_and_names_the_vertex_beyond():
    j, tri, w = _projection_pair()
    size = float(np.ptp(j.mesh.points[j.mesh.vertex_sets["master"]], axis=0).max())
    tol = 1e-6
    off = np.zeros(len(tri))
    off[::3] = 0.5 * tol * size        # within tolerance, along the facet normal
    j, tri, w = _projection_pair(off)
    proj = project_slave(j.mesh, "slave", "master", tol)
    np.testing.assert_array_equal(proj.triangle, tri)
    np.testing.assert_allclose(proj.weights, w, atol=1e-12)
    np.testing.assert_allclose(proj.distance, off, atol=1e-13)
    # one vertex (7 of the slave) beyond the tolerance: a clear error naming it
    off[7] = 3.0 * tol * size
    j, tri, w = _projection_pair(off)
    v = j.piece("slave").vertex_offset + 7
    with pytest.raises(TieError) as err:
        tie_constraints(j.mesh, "slave", "master", tol)
    msg = str(err.value)
    assert f"slave vertex {v} (vertex 7 of 'slave')" in msg
    assert f"{3.0 * tol * size:.3e} away" in msg
    assert "at (" + ", ".join(f"{x:.6g}" for x in j.mesh.points[v]) + ")" in msg
    assert "tol 1e-06" in msg
    # a larger tolerance accepts it
    assert len(tie_constraints(j.mesh, "slave", "master", 1e-5)) == 3 * j.piece("slave").n_vertices


def test_tie_set_errors():
    strip, patch = _strip_and_patch()
    m = join_meshes({"strip": strip, "patch": patch}).mesh
    with pytest.raises(TieError, match="is a vertex of the master"):
        tie_constraints(m, "strip", "strip")
    with pytest.raises(TieError, match="no triangle set named 'nope'"):
        tie_constraints(m, "patch", "nope")
    with pytest.raises(TieError, match="no vertex, edge or triangle set named 'x'"):
        tie_constraints(m, "x", "strip")
    # part ids work for both sides; an edge set as slave ties only its vertices
    assert len(tie_constraints(m, 1, 0)) == 3 * patch.n_vertices
    assert len(tie_constraints(m, "patch/left", "strip")) == 3 * len(patch.vertex_sets["left"])


# ---------------------------------------------------------- kinematics of the tie
def _affine_tie(mesh, F: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Full u with the strip moved by x = F X + c and the patch tied to it (y = 0)."""
    n_dof = 3 * mesh.n_vertices + mesh.n_edges
    b = ConstraintBuilder(n_dof)
    sv = mesh.vertex_sets["strip"]
    X = mesh.points[sv]
    b.fix((3 * sv[:, None] + np.arange(3)).ravel(), value=(X @ F.T + c - X).ravel())
    for r in tie_constraints(mesh, "patch", "strip"):
        b.relate(r.dof, r.masters, r.coeffs, r.what)
    amap = b.build()
    assert amap.n_free == mesh.n_edges  # only edge angles are left free
    return amap.expand(np.zeros(amap.n_free), 0.0)


def test_tied_patch_follows_rigid_motion_and_homogeneous_stretch():
    from scipy.spatial.transform import Rotation

    strip, patch = _strip_and_patch()
    j = join_meshes({"strip": strip, "patch": patch})
    m = j.mesh
    pv = m.vertex_sets["patch"]
    Xp = m.points[pv]
    model = ShellModel(m, j.per_part({"strip": Section(0.05, MAT), "patch": Section(0.02, MAT)}))
    pt = m.triangle_sets["patch"]
    st = m.triangle_sets["strip"]

    c = np.array([0.1, -0.2, 0.3])
    F = np.array([[1.3, 0.2, 0.0], [0.1, 0.8, 0.0], [0.05, -0.1, 1.0]])
    u = _affine_tie(m, F, c)
    up = u[:3 * m.n_vertices].reshape(-1, 3)[pv]
    np.testing.assert_allclose(up, Xp @ F.T + c - Xp, atol=1e-13)
    Fp = _triangle_F(m, u[:3 * m.n_vertices], pt)
    np.testing.assert_allclose(Fp, np.broadcast_to(F[:, :2], Fp.shape), atol=1e-12)
    # the same homogeneous state: energy per volume of patch elements = strip elements
    e = model.element_energies(u)
    dens_p = e[pt] / (m.triangle_areas[pt] * 0.02)
    dens_s = e[st] / (m.triangle_areas[st] * 0.05)
    assert dens_s.min() > 0.01
    np.testing.assert_allclose(dens_p, dens_s.mean(), rtol=1e-10)
    e_ref = e[pt].sum()

    R = Rotation.from_rotvec([0.3, -0.5, 0.7]).as_matrix()  # ~52 degrees
    u = _affine_tie(m, R, c)
    up = u[:3 * m.n_vertices].reshape(-1, 3)[pv]
    np.testing.assert_allclose(up, Xp @ R.T + c - Xp, atol=1e-13)
    e = model.element_energies(u)
    assert abs(e[pt]).sum() < 1e-12 * e_ref
    assert abs(e[st]).sum() < 1e-12 * e_ref


def test_tie_in_bcs_and_constrained_twice_message():
    strip, patch = _strip_and_patch()
    j = join_meshes({"strip": strip, "patch": patch})
    m = j.mesh
    # a constrained master is fine (chains resolve by substitution)
    _, amap = build_constraints(m, [Displacement.fixed("strip/left"),
                                    Displacement.prescribed("strip/right", x=0.2),
                                    Tie("patch", "strip")])
    assert amap.n_free == 3 * strip.n_vertices - 3 * 3 - 3 + m.n_edges
    rel = tie_constraints(m, "patch", "strip")
    u = amap.expand(np.random.default_rng(0).normal(size=amap.n_free), 0.7)
    for r in rel:
        assert u[r.dof] == pytest.approx(float(r.coeffs @ u[r.masters]), abs=1e-13)
    # a slave vertex fixed as well: "constrained twice", naming the BC and the vertex
    corner = int(m.vertex_sets["patch/corner"][0])
    with pytest.raises(ConstraintError) as err:
        build_constraints(m, [Displacement.fixed("patch/corner"), Tie("patch", "strip")])
    msg = str(err.value)
    assert "constrained twice" in msg and "displacement on 'patch/corner'" in msg
    assert (f"slave vertex {corner} (vertex {corner - strip.n_vertices} of 'patch'), "
            f"component x") in msg
    assert "tie of 'patch' to 'strip'" in msg


# ---------------------------------------------------------- solved two-part models
def test_two_part_solve_patch_follows_homogeneous_stretch():
    """Small patch (part 1) tied on a strip (part 0) whose homogeneous stretch is imposed
    vertex by vertex: the patch's element strains equal the strip's."""
    strip, patch = _strip_and_patch()
    Fs = np.array([[1.25, 0.05], [0.0, 0.9]])  # in-plane F of the strip
    X = strip.points[:, :2]
    d = X @ Fs.T - X
    strip = strip.replace(vertex_sets={**strip.vertex_sets,
                                       **{f"v{i}": [i] for i in range(strip.n_vertices)}})
    j = join_meshes({"strip": strip, "patch": patch})
    bcs = [Displacement(f"strip/v{i}", scaled=(float(d[i, 0]), float(d[i, 1]), 0.0))
           for i in range(strip.n_vertices)] + [Tie("patch", "strip")]
    secs = j.per_part({"strip": Section(0.05, MAT),
                       "patch": Section(0.02, Hydrogel(0.5, 1.0, 1e-3))})
    sol = solve_static(j.mesh, secs, bcs, n_steps=2, options=NewtonOptions(rtol=1e-10))
    assert sol.path.completed
    u = sol.u()[:3 * j.mesh.n_vertices]
    Fp = _triangle_F(j.mesh, u, j.mesh.triangle_sets["patch"])
    Fst = _triangle_F(j.mesh, u, j.mesh.triangle_sets["strip"])
    want = np.vstack([Fs, [0.0, 0.0]])
    np.testing.assert_allclose(Fst, np.broadcast_to(want, Fst.shape), atol=1e-12)
    np.testing.assert_allclose(Fp, np.broadcast_to(want, Fp.shape), atol=1e-12)
    assert sol.strain_energy() > 0


def test_two_layer_strip_uniaxial_tension_matches_semi_analytic():
    """A patch covering the whole strip with its own (non-matching, jittered) mesh, tied to
    it: the pair in uniaxial plane-stress tension is one layer of thickness t1 + t2."""
    L, W, t1, t2, stretch = 2.0, 0.5, 0.05, 0.03, 1.6
    strip = rectangle(8, 2, L, W, jitter=0.2, seed=1)
    cover = rectangle(5, 3, L, W, jitter=0.25, seed=3)
    j = join_meshes({"strip": strip, "cover": cover})
    bcs = [Displacement.fixed("strip/left", "x"), Displacement.fixed("strip/corner", "y"),
           Displacement.fixed("strip/all", "z"),
           Displacement.prescribed("strip/right", x=(stretch - 1) * L), Tie("cover", "strip")]
    secs = j.per_part({"strip": Section(t1, MAT), "cover": Section(t2, MAT)})
    sol = solve_static(j.mesh, secs, bcs, n_steps=3, options=NewtonOptions(rtol=1e-11))
    assert sol.path.completed
    ref = uniaxial_tension_hydrogel(stretch, 1.0, MAT.params())
    u = sol.u()
    r = sol.problem.residual(u, 1.0)
    assert np.linalg.norm(sol.amap.reduce_vector(r)) < 1e-9
    # the force conjugate to the prescribed end displacement: r . du/dlam (T^T r = 0)
    force = float(r @ sol.amap.g1) / ((stretch - 1) * L)
    assert force == pytest.approx(float(ref["P11"]) * W * (t1 + t2), rel=1e-10)
    # the reaction on the loaded edge includes what the tied cover transmits to it
    assert sol.reaction("strip/right")[0] == pytest.approx(force, rel=1e-9)
    x = j.mesh.points + u[:3 * j.mesh.n_vertices].reshape(-1, 3)
    cv = j.mesh.vertex_sets["cover"]
    assert np.ptp(x[cv, 1]) / W == pytest.approx(float(ref["lateral"]), rel=1e-10)
    Fc = _triangle_F(j.mesh, u[:3 * j.mesh.n_vertices], j.mesh.triangle_sets["cover"])
    want = np.array([[stretch, 0.0], [0.0, float(ref["lateral"])], [0.0, 0.0]])
    np.testing.assert_allclose(Fc, np.broadcast_to(want, Fc.shape), atol=1e-12)


# ------------------------------------------------------------- heart and sensor
@pytest.fixture(scope="module")
def heart_pair():
    pytest.importorskip("gmsh")
    from gelshell.geometry.heart import heart_surface, heart_with_sensor

    h, s = heart_with_sensor(2.0, 0.5, sensor_size=0.5)
    return h, s, heart_surface()


def test_heart_and_sensor_tie(heart_pair):
    h, s, geo = heart_pair
    j = join_meshes({"heart": h, "sensor": s})
    m = j.mesh
    size = float(np.ptp(h.points, axis=0).max())
    # both meshes sample the same ellipsoid: the sensor vertices are off the heart's flat
    # facets by the chordal sag, bounded by kappa_max r^2 / 2 (prolate spheroid:
    # kappa_max = c / a^2 at the apex), r the largest circumradius of the heart's facets
    proj = project_slave(m, "sensor", "heart", tol=1e-3)
    tri = h.points[h.triangles[proj.triangle - j.piece("heart").triangle_offset]]
    la, lb, lc = (np.linalg.norm(tri[:, i] - tri[:, (i + 1) % 3], axis=1) for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    r_circ = la * lb * lc / (4 * area)
    kappa = geo.long_radius / geo.short_radius ** 2
    assert np.all(proj.distance <= 0.5 * kappa * r_circ ** 2 * 1.01)
    assert proj.distance.max() > 1e-6 * size  # so 1e-6 cannot work without snapping
    with pytest.raises(TieError, match=r"slave vertex \d+ \(vertex \d+ of 'sensor'\)"):
        project_slave(m, "sensor", "heart", tol=1e-6)
    # snapped onto the heart: every sensor vertex finds a master within 1e-6 of the size
    snapped = snap_to_master(m, "sensor", "heart", tol=1e-3)
    ps = project_slave(snapped, "sensor", "heart", tol=1e-6)
    assert ps.distance.max() < 1e-12 * size
    np.testing.assert_array_equal(ps.triangle, proj.triangle)
    mirror, amap = build_constraints(snapped, [Displacement.fixed("heart/fixed"),
                                               Tie("sensor", "heart", tol=1e-6)])
    n_fixed = len(h.vertex_sets["fixed"])
    assert amap.n_free == 3 * (h.n_vertices - n_fixed) + m.n_edges

    # the snapped sensor moves rigidly with a rigid motion of the heart: zero energy
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec([0.2, 0.4, -0.3]).as_matrix()
    c = np.array([0.5, -1.0, 2.0])
    pc = j.piece("sensor")
    sensor = s.replace(points=snapped.points[pc.vertex_slice])
    model = ShellModel(sensor, Section(0.1, MAT))

    def sensor_u(mesh, pr, motion):
        um = motion(mesh.points) - mesh.points
        us = np.einsum("ki,kic->kc", pr.weights, um[pr.masters])
        return np.concatenate([us.ravel(), np.zeros(sensor.n_edges)])

    e_ref = model.energy(np.concatenate([0.01 * sensor.points.ravel(),
                                         np.zeros(sensor.n_edges)]))
    e_rigid = model.energy(sensor_u(snapped, ps, lambda X: X @ R.T + c))
    assert abs(e_rigid) < 1e-10 * e_ref
