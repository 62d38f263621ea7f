"""SurfaceMesh: derived topology against counting identities and hand-checked cases."""

import numpy as np
import pytest

from gelshell.mesh import MeshError, SurfaceMesh
from meshes import annulus, grid, icosphere


def test_closed_sphere_counts_and_euler():
    p, t = icosphere(2)
    m = SurfaceMesh(p, t)
    assert m.n_edges == 3 * m.n_triangles // 2  # every edge shared by two triangles
    assert m.euler_characteristic == 2
    assert len(m.boundary_edges) == 0 and m.boundary_loops == []
    assert (m.edge_triangles >= 0).all()
    assert m.vertex_areas.sum() == pytest.approx(m.area, rel=1e-14)


def test_triangle_edges_are_opposite_their_vertex():
    p, t = grid(3, 2, jitter=0.2)
    m = SurfaceMesh(p, t)
    for i in range(3):
        e = m.edges[m.triangle_edges[:, i]]
        want = np.sort(t[:, [(i + 1) % 3, (i + 2) % 3]], axis=1)
        np.testing.assert_array_equal(e, want)
        # the sign says whether the triangle runs the edge low -> high
        directed = t[:, [(i + 1) % 3, (i + 2) % 3]]
        np.testing.assert_array_equal(m.triangle_edge_sign[:, i] == 1,
                                      directed[:, 0] < directed[:, 1])


def test_edge_triangles_and_opposite_vertices():
    p, t = icosphere(1)
    m = SurfaceMesh(p, t)
    for e, (a, b) in enumerate(m.edges):
        for k in m.edge_triangles[e]:
            assert {a, b} <= set(t[k])
    for k in range(m.n_triangles):
        for i in range(3):
            o = m.opposite_vertices[k, i]
            a, b = t[k, (i + 1) % 3], t[k, (i + 2) % 3]
            nb = [x for x in m.edge_triangles[m.triangle_edges[k, i]] if x != k]
            assert len(nb) == 1 and o in t[nb[0]] and o not in (a, b)


def test_boundary_loops_follow_orientation():
    p, t = annulus()
    m = SurfaceMesh(p, t)
    loops = m.boundary_loops
    assert len(loops) == 2 and m.euler_characteristic == 0
    for loop in loops:
        xy = p[loop, :2]
        signed = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
        r = np.linalg.norm(xy, axis=1).mean()
        # surface to the left: outer loop counter-clockwise, inner loop clockwise
        assert (signed > 0) == (r > 0.75)
    opp = m.opposite_vertices
    assert ((opp == -1).sum()) == len(m.boundary_edges)


def test_vertex_triangles_csr():
    p, t = grid(4, 3)
    m = SurfaceMesh(p, t)
    indptr, idx = m.vertex_triangles()
    assert indptr[-1] == 3 * m.n_triangles
    for v in range(m.n_vertices):
        tris = m.vertex_triangles(v)
        assert all(v in t[k] for k in tris)
        assert len(tris) == int((t == v).sum())


def test_topology_independent_of_triangle_order():
    p, t = icosphere(1)
    perm = np.random.default_rng(3).permutation(len(t))
    a, b = SurfaceMesh(p, t), SurfaceMesh(p, t[perm])
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.triangle_edges[perm], b.triangle_edges)


def test_immutable_arrays_and_replace():
    p, t = grid(2, 2)
    m = SurfaceMesh(p, t, vertex_sets={"corner": [0]})
    with pytest.raises(ValueError):
        m.points[0, 0] = 5.0
    with pytest.raises(AttributeError):
        m.points = p  # type: ignore[misc]
    m2 = m.replace(points=p * 2)
    assert m2.area == pytest.approx(4 * m.area)
    assert m.area == pytest.approx(1.0)
    np.testing.assert_array_equal(m2.vertex_sets["corner"], [0])


def test_sets_checked_and_mapped():
    p, t = grid(2, 2)
    with pytest.raises(MeshError, match="vertex 99"):
        SurfaceMesh(p, t, vertex_sets={"a": [99]})
    with pytest.raises(MeshError, match="triangle set 'z'"):
        SurfaceMesh(p, t, triangle_sets={"z": [len(t)]})
    m = SurfaceMesh(p, t, edge_sets={"bottom": [[3, 0], [6, 3]], "bad": [[0, 8]]})
    idx = m.edge_set_indices("bottom")
    np.testing.assert_array_equal(m.edges[idx], [[0, 3], [3, 6]])
    with pytest.raises(MeshError, match=r"\(0, 8\) is not an edge"):
        m.edge_set_indices("bad")


def test_bad_shapes_and_indices():
    p, t = grid(1, 1)
    with pytest.raises(MeshError, match="shape"):
        SurfaceMesh(p[:, :1], t)
    with pytest.raises(MeshError, match="triangle 1"):
        SurfaceMesh(p, np.array([[0, 1, 2], [0, 2, 7]]))


def test_non_manifold_edge_named():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    t = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    m = SurfaceMesh(p, t)
    with pytest.raises(MeshError, match=r"non-manifold edge \d+ \(0, 1\)"):
        _ = m.edge_triangles


def test_components():
    p1, t1 = icosphere(0)
    p2, t2 = grid(2, 2)
    p = np.vstack([p1, p2 + 5])
    t = np.vstack([t1, t2 + len(p1)])
    m = SurfaceMesh(p, t)
    assert m.summary()["components"] == 2
    assert m.euler_characteristic == 2 + 1


def test_vertex_set_of_a_vertex_set_or_an_edge_set():
    from gelshell.geometry.simple import rectangle

    m = rectangle(3, 2, 1.5, 1.0)
    np.testing.assert_array_equal(m.vertex_set("corner"), [0])
    only_edges = m.replace(vertex_sets={"corner": m.vertex_sets["corner"]})
    np.testing.assert_array_equal(only_edges.vertex_set("left"), m.vertex_sets["left"])
    with pytest.raises(MeshError, match="no vertex or edge set named 'nowhere'; the mesh "
                                        "has: bottom, corner, left, right, top"):
        only_edges.vertex_set("nowhere")
