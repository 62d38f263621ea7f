"""Tests of gelshell.validate: every check triggered by a hand-made bad mesh, clean meshes
pass untouched, repairs keep named sets and parts consistent, orientation repair restores
exact outward orientation, Moebius strips and bow-ties are errors.

All meshes are built here with numpy (no gmsh), so the expected answers are exact.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gelshell.mesh import MeshError, SurfaceMesh
from gelshell.validate import (Finding, ValidationReport, triangle_quality, validate,
                               validate_mesh)


# ------------------------------------------------------------------------------ builders
def icosphere(level: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Subdivided icosahedron on a sphere: (n, 3) points, (m, 3) outward triangles."""
    g = (1 + 5 ** 0.5) / 2
    p = np.array([(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g),
                  (0, -1, -g), (0, 1, -g), (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)],
                 float)
    p /= np.linalg.norm(p, axis=1)[:, None]
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9),
                  (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2),
                  (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
                  (8, 6, 7), (9, 8, 1)])
    for _ in range(level):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        u, inv = np.unique(e, axis=0, return_inverse=True)
        inv = inv.reshape(-1) + len(p)
        mid = p[u].mean(1)
        mid /= np.linalg.norm(mid, axis=1)[:, None]
        k = len(f)
        a, b, c = inv[:k], inv[k:2 * k], inv[2 * k:]
        p = np.vstack([p, mid])
        f = np.concatenate([np.stack([f[:, 0], a, c], 1), np.stack([f[:, 1], b, a], 1),
                            np.stack([f[:, 2], c, b], 1), np.stack([a, b, c], 1)])
    return p * radius, f


def grid(nx: int = 4, ny: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Unit square split into 2 nx ny triangles, counter-clockwise seen from +z."""
    x, y = np.meshgrid(np.linspace(0, 1, nx + 1), np.linspace(0, 1, ny + 1), indexing="ij")
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    v = lambda i, j: i * (ny + 1) + j  # noqa: E731
    t = []
    for i in range(nx):
        for j in range(ny):
            t += [(v(i, j), v(i + 1, j), v(i + 1, j + 1)), (v(i, j), v(i + 1, j + 1), v(i, j + 1))]
    return p, np.array(t)


def strip(nt: int, nz: int, seam: bool, moebius: bool = False
          ) -> tuple[np.ndarray, np.ndarray, int]:
    """Band around the z axis (radius 1, height 1) of nt x nz quads.

    seam=True: the column at theta = 2 pi is a separate (duplicate) copy of column 0, so the
    band is topologically a disc until the duplicates are merged. moebius=True: the last
    column is joined to column 0 with the height reversed (a Moebius band, half-twisted
    geometry). Returns points, triangles and the number of columns of points.
    """
    ncol = nt + 1 if seam else nt
    th = 2 * np.pi * np.arange(ncol) / nt
    s = np.linspace(-0.5, 0.5, nz + 1)
    if moebius:
        r = 1 + s[None, :] * np.cos(th[:, None] / 2)
        z = s[None, :] * np.sin(th[:, None] / 2)
    else:
        r = np.ones((ncol, nz + 1))
        z = np.broadcast_to(s + 0.5, (ncol, nz + 1))
    p = np.stack([r * np.cos(th)[:, None], r * np.sin(th)[:, None], z], -1).reshape(-1, 3)
    v = lambda i, j: (i % ncol) * (nz + 1) + j  # noqa: E731
    t = []
    for i in range(nt):
        for j in range(nz):
            a, b = v(i, j), v(i, j + 1)
            if moebius and i == nt - 1:  # join to column 0 with the height reversed
                c, d = v(0, nz - j - 1), v(0, nz - j)
            else:
                c, d = v(i + 1, j + 1), v(i + 1, j)
            t += [(a, d, c), (a, c, b)]
    return p, np.array(t), ncol


def signed_volume(p: np.ndarray, t: np.ndarray) -> float:
    q = p[t]
    return float(np.einsum("ij,ij->i", q[:, 0], np.cross(q[:, 1], q[:, 2])).sum() / 6)


def errors_of(points, triangles, **kw) -> tuple[ValidationReport, str]:
    """Validate expecting errors: the report and the one-line MeshError message."""
    mesh, rep = validate_mesh(points, triangles, raise_on_error=False, **kw)
    assert mesh is None and not rep.ok
    with pytest.raises(MeshError) as exc:
        validate_mesh(points, triangles, **kw)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(rep.errors[0].message)
    return rep, msg


# -------------------------------------------------------------------------- clean meshes
@pytest.mark.parametrize("make", [lambda: icosphere(2), lambda: grid(5, 4),
                                  lambda: strip(12, 3, seam=False)[:2]],
                         ids=["sphere", "square", "cylinder"])
def test_clean_mesh_passes_untouched(make):
    p, t = make()
    mesh, rep = validate_mesh(p, t)
    assert rep.ok and rep.findings == ()
    assert np.array_equal(mesh.points, p) and np.array_equal(mesh.triangles, t)
    assert rep.n_vertices_in == rep.n_vertices_out == len(p)
    assert rep.n_triangles_in == rep.n_triangles_out == len(t)
    assert "0 errors, 0 repairs, 0 warnings" in rep.format()


def test_clean_mesh_with_sets_and_parts_and_convenience():
    p, t = grid(4, 3)
    left = np.nonzero(p[:, 0] == 0)[0]
    edges_left = np.column_stack([left[:-1], left[1:]])
    part = np.arange(len(t)) % 3
    mesh0 = SurfaceMesh(p, t, vertex_sets={"left": left}, edge_sets={"left": edges_left},
                        triangle_sets={"first": [0, 1]}, part=part)
    mesh, rep = validate(mesh0)
    assert rep.findings == ()
    assert np.array_equal(mesh.vertex_sets["left"], left)
    assert np.array_equal(mesh.edge_sets["left"], edges_left)
    assert np.array_equal(mesh.triangle_sets["first"], [0, 1])
    assert np.array_equal(mesh.part, part)
    assert mesh.euler_characteristic == 1


def test_two_dimensional_points_are_accepted():
    p, t = grid(2, 2)
    mesh, rep = validate_mesh(p[:, :2], t)
    assert rep.findings == () and np.array_equal(mesh.points, p)


# ------------------------------------------------------------------------------- quality
def test_quality_closed_forms():
    s3 = np.sqrt(3)
    p = np.array([[0, 0, 0], [2, 0, 0], [1, s3, 0], [0, 2, 0], [0.5, 1e-4, 0]], float)
    q = triangle_quality(p, [[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    # equilateral 1; right isosceles 4 sqrt3 (2) / (4 + 4 + 8) = sqrt3/2;
    # needle base 2 height 1e-4: 4 sqrt3 (1e-4) / (4 + 0.25 + 2.25 + 2e-8)
    assert q == pytest.approx([1.0, s3 / 2, 4 * s3 * 1e-4 / (6.5 + 2e-8)], rel=1e-12)
    assert triangle_quality(p * 1e3, [[0, 1, 3]]) == pytest.approx(s3 / 2, rel=1e-12)
    _, rep = validate_mesh(*grid(1, 1))
    assert rep.stats["quality_min"] == pytest.approx(s3 / 2, rel=1e-12)


# -------------------------------------------------------------- every error, hand-made
def _append_triangle(corners) -> tuple[np.ndarray, np.ndarray, int]:
    """A grid plus one separate triangle with the given corner coordinates."""
    p, t = grid(3, 3)
    n = len(p)
    p = np.vstack([p, np.asarray(corners, float)])
    return p, np.vstack([t, [n, n + 1, n + 2]]), len(t)


def _case_non_finite(value):
    p, t = grid(3, 3)
    p[7, 1] = value
    return p, t, {}, "non_finite", "vertex 7 has non-finite"


def _case_out_of_range(value):
    p, t = grid(3, 3)
    t[5, 1] = len(p) if value == "high" else -1
    return p, t, {}, "index_out_of_range", "triangle 5 ["


def _case_non_integer():
    p, t = grid(3, 3)
    t = t.astype(float)
    t[4, 2] = 1.5
    return p, t, {}, "non_integer_index", "triangle 4 ["


def _case_repeated():
    p, t = grid(3, 3)
    t[6] = [t[6, 0], t[6, 0], t[6, 2]]
    return p, t, {}, "repeated_vertex", f"triangle 6 {t[6].tolist()} at"


def _case_zero_area():
    p, t, k = _append_triangle([[5, 0, 0], [6, 0, 0], [7, 0, 0]])
    return p, t, {}, "zero_area", f"triangle {k} {t[k].tolist()} at (6, 0, 0) has zero area"


def _case_needle():
    p, t, k = _append_triangle([[5, 0, 0], [7, 0, 0], [6, 1e-4, 0]])
    return p, t, {}, "needle", f"triangle {k} {t[k].tolist()} at (6, 3.33333e-05, 0)"


def _seam():
    """A 3 x 3 grid (18 triangles, vertex (i, j) = 4 i + j) with a duplicate of vertex 5
    (index 16, 1e-13 away) and two triangles that use both, so that they collapse when the
    duplicates merge (a raw scan's seam), numbered 3 and 10 in the input; part 1 and a
    triangle set hold one of them."""
    p, t = grid(3, 3)
    p = np.vstack([p, p[5] + [1e-13, 0, 0]])
    t = np.insert(t, 3, [5, 16, 6], axis=0)
    t = np.insert(t, 10, [9, 16, 5], axis=0)
    part = np.zeros(len(t), np.int64)
    part[[3, 12]] = 1
    return p, t, part


def test_collapsed_triangles_are_removed_and_reported():
    p, t, part = _seam()
    mesh, rep = validate_mesh(p, t, part=part, triangle_sets={"s": [2, 3, 12]})
    assert rep.ok and mesh.n_triangles == 18 and mesh.n_vertices == 16
    f = next(f for f in rep.findings if f.kind == "collapsed_triangle")
    assert f.severity == "repaired" and f.entities == (3, 10) and f.count == 2
    assert f.message.startswith("removed 2 triangles that collapse when duplicate vertices "
                                "are merged, e.g. triangle 3 [5, 16, 6] at")
    keep = np.setdiff1d(np.arange(len(t)), [3, 10])
    assert np.array_equal(mesh.part, part[keep])  # the part ids follow their triangles
    # the set keeps its two surviving members (input 2 and 12 are now 2 and 10)
    assert mesh.triangle_sets["s"].tolist() == [2, 10]
    assert "set_members_lost" in rep.kinds("repaired")


def test_after_a_removal_errors_still_name_input_triangles():
    p, t, part = _seam()
    n = len(p)
    p = np.vstack([p, [[5, 0, 0], [6, 0, 0], [7, 0, 0]]])
    t = np.vstack([t, [n, n + 1, n + 2]])  # zero area, input triangle 20
    rep, msg = errors_of(p, t)
    assert msg.startswith(f"triangle 20 {t[20].tolist()} at (6, 0, 0) has zero area")
    assert rep.errors[0].entities == (20,)


def _case_duplicate_triangle():
    p, t = grid(3, 3)
    t = np.vstack([t, t[3, ::-1]])
    return p, t, {}, "duplicate_triangle", \
        f"triangle {len(t) - 1} {t[-1].tolist()} at"


def _case_non_manifold_edge():
    p, t = grid(2, 2)  # interior edge (0, 4) from (0,0) to (0.5,0.5) has 2 triangles
    p = np.vstack([p, [0.25, 0.25, 1.0]])
    t = np.vstack([t, [0, 4, len(p) - 1]])
    return p, t, {}, "non_manifold_edge", "edge (0, 4) at (0.25, 0.25, 0) is shared by 3"


def _case_bow_tie():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    return p, np.array([[0, 1, 2], [0, 3, 4]]), {}, "non_manifold_vertex", \
        "vertex 0 at (0, 0, 0) is non-manifold: its triangles form 2 separate fans"


def _case_touching_spheres():
    """Two closed spheres sharing one vertex: an interior bow-tie (no boundary at all)."""
    p, t = icosphere(1)
    va = int(np.argmax(p[:, 0]))
    vb = int(np.argmin(np.linalg.norm(p + p[va], axis=1)))  # the antipode of va
    q = p + 2 * p[va]
    keep = np.delete(np.arange(len(p)), vb)
    idx = np.full(len(p), -1)
    idx[keep] = len(p) + np.arange(len(keep))
    idx[vb] = va
    pts = np.vstack([p, q[keep]])
    tri = np.vstack([t, idx[t]])
    return pts, tri, {}, "non_manifold_vertex", f"vertex {va} at {_fmt(p[va])} is non-manifold"


def _fmt(x) -> str:
    return "(" + ", ".join(f"{float(c):.6g}" for c in x) + ")"


def _case_moebius():
    p, t, _ = strip(24, 2, seam=False, moebius=True)
    return p, t, {}, "non_orientable", "cannot be oriented consistently"


def _case_vertex_set_range():
    p, t = grid(2, 2)
    return p, t, {"vertex_sets": {"pins": [0, 99]}}, "set_out_of_range", \
        "vertex set 'pins' refers to vertex 99"


def _case_triangle_set_range():
    p, t = grid(2, 2)
    return p, t, {"triangle_sets": {"glue": [8]}}, "set_out_of_range", \
        "triangle set 'glue' refers to triangle 8"


def _case_edge_set_not_edge():
    p, t = grid(2, 2)
    return p, t, {"edge_sets": {"clamp": [[0, 1], [0, 8]]}}, "edge_set_not_edge", \
        "edge set 'clamp': (0, 8) at (0.5, 0.5, 0) is not an edge"


def _case_bad_part():
    p, t = grid(2, 2)
    return p, t, {"part": np.zeros(3, int)}, "bad_part", "part must be"


def _case_shape():
    return np.zeros((4, 4)), np.array([[0, 1, 2]]), {}, "shape", "points must have shape"


def _case_empty():
    return np.zeros((3, 3)), np.zeros((0, 3), int), {}, "empty", "no triangles"


CASES = {
    "nan": lambda: _case_non_finite(np.nan), "inf": lambda: _case_non_finite(np.inf),
    "index_high": lambda: _case_out_of_range("high"),
    "index_negative": lambda: _case_out_of_range("neg"),
    "non_integer": _case_non_integer, "repeated_vertex": _case_repeated,
    "zero_area": _case_zero_area, "needle": _case_needle,
    "duplicate_triangle": _case_duplicate_triangle, "non_manifold_edge": _case_non_manifold_edge,
    "bow_tie": _case_bow_tie, "touching_spheres": _case_touching_spheres,
    "moebius": _case_moebius, "vertex_set_range": _case_vertex_set_range,
    "triangle_set_range": _case_triangle_set_range, "edge_set_not_edge": _case_edge_set_not_edge,
    "bad_part": _case_bad_part, "shape": _case_shape, "empty": _case_empty,
}


@pytest.mark.parametrize("name", list(CASES))
def test_every_error_is_triggered_and_names_the_entity(name):
    p, t, kw, kind, text = CASES[name]()
    rep, msg = errors_of(p, t, **kw)
    assert rep.errors[0].kind == kind, rep.format()
    assert text in msg, msg
    assert "NOT usable" in rep.format()


def test_error_entities_and_coordinates_are_input_numbered():
    p, t, kw, _, _ = _case_touching_spheres()
    rep, _ = errors_of(p, t)
    f = next(f for f in rep.errors if f.kind == "non_manifold_vertex")
    assert f.entity == "vertex" and f.count == 1
    assert np.allclose(f.coordinates[0], p[f.entities[0]])
    p, t, _, _, _ = _case_non_manifold_edge()
    f = errors_of(p, t)[0].errors[0]
    assert f.entity == "edge" and f.entities == (0, 4) and f.count == 1
    # the two spheres are otherwise fine: they are still checked for orientation
    assert "skipped" not in errors_of(*_case_touching_spheres()[:2])[0].kinds()


def test_needle_threshold_is_the_parameter():
    p, t, k = _append_triangle([[5, 0, 0], [7, 0, 0], [6, 1e-4, 0]])
    q = 4 * np.sqrt(3) * 1e-4 / (4 + 2 * (1 + 1e-8))  # base 2, height 1e-4
    rep, msg = errors_of(p, t)
    assert f"quality {q:.3g} < min_quality 0.001" in msg
    mesh, rep = validate_mesh(p, t, min_quality=1e-4)
    assert rep.findings == () and mesh.n_triangles == len(t)
    errors_of(p, t, min_quality=1.01 * q)
    validate_mesh(p, t, min_quality=0.99 * q)


def test_several_errors_one_line_and_all_listed():
    p, t = grid(3, 3)
    p[2, 0] = np.nan
    t[4, 0] = 1000
    rep, msg = errors_of(p, t)
    assert rep.kinds("error") == ["non_finite", "index_out_of_range"]
    assert "(and 1 more error;" in msg
    assert rep.kinds("warning") == ["skipped"]


def test_report_is_frozen_and_typed():
    _, rep = validate_mesh(*grid(1, 1))
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.findings = ()  # type: ignore[misc]
    f = Finding("x", "error", "m")
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.kind = "y"  # type: ignore[misc]


# ------------------------------------------------------------------------------- repairs
def test_seam_merge_closes_cylinder_and_remaps_sets():
    nt, nz = 16, 4
    p, t, ncol = strip(nt, nz, seam=True)
    col = np.arange(len(p)) // (nz + 1)
    first, last = np.nonzero(col == 0)[0], np.nonzero(col == nt)[0]
    seam = np.concatenate([first, last])
    seam_edges = np.column_stack([last[:-1], last[1:]])
    bottom = np.nonzero(p[:, 2] == 0)[0]
    part = np.arange(len(t)) % 2
    open_mesh = SurfaceMesh(p, t)
    assert open_mesh.euler_characteristic == 1 and len(open_mesh.boundary_loops) == 1

    mesh, rep = validate_mesh(p, t, vertex_sets={"seam": seam, "bottom": bottom},
                              edge_sets={"seam": seam_edges}, triangle_sets={"odd": [1, 3]},
                              part=part)
    assert rep.ok
    dup = next(f for f in rep.repairs if f.kind == "duplicate_vertices")
    assert dup.entities == tuple(last.tolist())  # the later copy goes, the first stays
    assert f"vertex {last[0]} at" in dup.message and f"onto vertex {first[0]}" in dup.message
    # both vertex sets coalesce; the edge set only moves (its nz edges stay nz edges)
    assert rep.kinds("repaired") == ["duplicate_vertices", "set_members_merged",
                                     "set_members_merged"]
    assert "'seam' has 5 members instead of 10" in rep.repairs[1].message
    assert mesh.n_vertices == len(p) - (nz + 1) and mesh.n_triangles == len(t)
    assert mesh.euler_characteristic == 0
    assert len(mesh.boundary_loops) == 2 and mesh.edge_valence.max() == 2
    # the seam set is exactly the first column in the new numbering (which is unchanged
    # there because the dropped copies were the highest-numbered vertices)
    assert np.array_equal(mesh.vertex_sets["seam"], first)
    assert np.allclose(mesh.points[mesh.vertex_sets["seam"], 1], 0, atol=1e-12)
    assert len(mesh.vertex_sets["bottom"]) == nt
    assert np.all(mesh.points[mesh.vertex_sets["bottom"], 2] == 0)
    # the seam edge set became the first column's edges, which are mesh edges
    assert np.array_equal(mesh.edge_sets["seam"], np.column_stack([first[:-1], first[1:]]))
    ei = mesh.edge_set_indices("seam")
    assert np.all(mesh.edge_valence[ei] == 2)
    assert np.array_equal(mesh.triangle_sets["odd"], [1, 3])
    assert np.array_equal(mesh.part, part)
    # geometry of every triangle is unchanged by the merge (within the tolerance)
    assert np.allclose(mesh.points[mesh.triangles], p[t], atol=1e-12)


def test_merge_renumbers_consistently_when_the_kept_copy_is_later():
    """Duplicate of vertex 9 placed at index 0: every later index shifts by one."""
    p0, t0 = grid(2, 2)
    p = np.vstack([p0[8:9], p0])  # new vertex 0 duplicates old vertex 8 (now 9)
    t = t0 + 1
    t[t == 9] = 0  # half of the triangles use the copy
    t[0] = t0[0] + 1
    mesh, rep = validate_mesh(p, t, vertex_sets={"corner": [9], "both": [0, 9]},
                              edge_sets={"e": [[0, 6]]})
    assert rep.kinds("repaired") == ["duplicate_vertices", "set_members_merged"]
    assert rep.repairs[0].entities == (9,)
    assert np.array_equal(mesh.points, np.vstack([p0[8:9], p0[:8]]))
    assert np.allclose(mesh.points[mesh.triangles], p[t])
    assert np.array_equal(mesh.vertex_sets["corner"], [0])
    assert np.array_equal(mesh.vertex_sets["both"], [0])
    assert np.array_equal(mesh.edge_sets["e"], [[0, 6]])


def test_unreferenced_vertices_dropped_and_sets_say_so():
    p0, t0 = grid(3, 2)
    n = len(p0)
    extra = np.array([[9, 9, 9], [8, 8, 8]], float)
    p = np.vstack([p0[:5], extra[:1], p0[5:], extra[1:]])  # unreferenced at 5 and n + 1
    t = np.where(t0 >= 5, t0 + 1, t0)
    mesh, rep = validate_mesh(p, t, vertex_sets={"pins": [0, 5, 6], "lost": [n + 1]})
    assert rep.ok
    assert rep.kinds("repaired") == ["unreferenced_vertices", "set_members_dropped",
                                     "set_members_dropped"]
    un = rep.repairs[0]
    assert un.entities == (5, n + 1) and "vertex 5 at (9, 9, 9)" in un.message
    assert "'pins' lost 1 of its 3 members" in rep.repairs[1].message
    assert "now empty" in rep.repairs[2].message
    assert np.array_equal(mesh.points, p0) and np.array_equal(mesh.triangles, t0)
    assert np.array_equal(mesh.vertex_sets["pins"], [0, 5])
    assert mesh.vertex_sets["lost"].size == 0


def test_repair_off_turns_repairs_into_errors():
    p, t, _ = strip(8, 2, seam=True)
    rep, msg = errors_of(p, t, repair=False)
    assert rep.kinds("error") == ["duplicate_vertices"] and "repair is off" in msg
    p, t = grid(2, 2)
    rep, msg = errors_of(np.vstack([p, [[5, 5, 5]]]), t, repair=False)
    assert rep.kinds("error") == ["unreferenced_vertices"] and f"vertex {len(p)}" in msg
    t2 = t.copy()
    t2[3] = t2[3, [0, 2, 1]]
    rep, msg = errors_of(p, t2, repair=False)
    assert rep.kinds("error") == ["inconsistent_orientation"] and "triangle 3 " in msg
    ps, ts = icosphere(1)
    rep, msg = errors_of(ps, ts[:, ::-1], repair=False)
    assert rep.kinds("error") == ["inward_orientation"]


def test_merge_tol_is_a_parameter():
    p, t, _ = strip(8, 2, seam=True)
    p = p.copy()
    p[-3:, 1] += 1e-6  # the copied seam column is 1e-6 off: not merged by default
    mesh, rep = validate_mesh(p, t)
    assert rep.findings == () and mesh.euler_characteristic == 1
    mesh, rep = validate_mesh(p, t, merge_tol=1e-5)
    assert rep.kinds() == ["duplicate_vertices"] and mesh.euler_characteristic == 0
    with pytest.raises(ValueError):
        validate_mesh(p, t, merge_tol=-1.0)


# --------------------------------------------------------------------------- orientation
def test_half_flipped_sphere_is_restored_outward():
    p, t = icosphere(3)
    rng = np.random.default_rng(2)
    flip = rng.random(len(t)) < 0.5
    bad = np.where(flip[:, None], t[:, [0, 2, 1]], t)
    mesh, rep = validate_mesh(p, bad)
    assert rep.kinds() == ["inconsistent_orientation"]
    f = rep.repairs[0]
    # majority orientation is whichever half is larger; the closed sphere must end outward,
    # so exactly the flipped ones are turned back
    assert set(f.entities) == set(np.nonzero(flip)[0].tolist())
    assert np.array_equal(mesh.triangles, t)
    n = mesh.triangle_normals
    c = mesh.points[mesh.triangles].mean(1)
    assert np.all(np.einsum("ij,ij->i", n, c) > 0)
    vol = signed_volume(mesh.points, mesh.triangles)
    # inscribed polyhedron: slightly below 4/3 pi, by its chord error (~1 % at level 3)
    assert vol == pytest.approx(signed_volume(p, t), rel=1e-13)
    assert 0.98 * 4 / 3 * np.pi < vol < 4 / 3 * np.pi


def test_inward_sphere_turned_over_and_component_reported():
    p, t = icosphere(2, radius=2.0)
    mesh, rep = validate_mesh(p, t[:, [0, 2, 1]])
    assert rep.kinds() == ["inward_orientation"]
    assert rep.repairs[0].entity == "component" and rep.repairs[0].entities == (0,)
    assert np.array_equal(mesh.triangles, t)
    vol = signed_volume(mesh.points, mesh.triangles)
    assert vol == pytest.approx(signed_volume(p, t), rel=1e-13)
    assert 0.95 * 4 / 3 * np.pi * 8 < vol < 4 / 3 * np.pi * 8  # level 2: 3.4 % chord loss


def test_open_surface_follows_majority_and_tie_keeps_first_triangle():
    p, t = grid(4, 4)
    bad = t.copy()
    wrong = [3, 10, 17]
    bad[wrong] = bad[wrong][:, [0, 2, 1]]
    mesh, rep = validate_mesh(p, bad)
    assert rep.repairs[0].entities == tuple(wrong)
    assert np.array_equal(mesh.triangles, t)
    # two triangles, one flipped: a tie, decided by triangle 0
    p2, t2 = grid(1, 1)
    bad2 = t2.copy()
    bad2[0] = bad2[0, [0, 2, 1]]
    mesh, rep = validate_mesh(p2, bad2)
    assert rep.repairs[0].entities == (1,)
    assert np.array_equal(mesh.triangles[0], bad2[0])
    assert mesh.triangle_normals[:, 2] == pytest.approx([-1, -1])


def test_each_component_oriented_on_its_own():
    ps, ts = icosphere(1)
    pg, tg = grid(3, 3)
    pg = pg + [5, 0, 0]
    p = np.vstack([pg, ps])
    t_sphere = ts[:, [0, 2, 1]] + len(pg)  # inward sphere
    t_grid = tg.copy()
    t_grid[:7] = t_grid[:7, [0, 2, 1]]  # minority of the grid flipped
    mesh, rep = validate_mesh(p, np.vstack([t_grid, t_sphere]))
    assert rep.kinds() == ["inconsistent_orientation", "inward_orientation"]
    assert rep.repairs[0].entities == tuple(range(7))
    assert rep.repairs[1].entities == (len(tg),)
    assert np.array_equal(mesh.triangles, np.vstack([tg, ts + len(pg)]))
    assert len(np.unique(mesh.components)) == 2


def test_moebius_error_but_orientable_band_passes():
    p, t, _ = strip(24, 2, seam=False, moebius=True)
    rep, msg = errors_of(p, t)
    f = rep.errors[0]
    assert f.kind == "non_orientable" and f.entity == "component" and f.entities == (0,)
    assert "Moebius" in msg
    # the same band without the twist is fine, even with half its triangles flipped
    p, t, _ = strip(24, 2, seam=False)
    bad = t.copy()
    bad[::2] = bad[::2][:, [0, 2, 1]]
    mesh, rep = validate_mesh(p, bad)
    assert rep.ok and rep.kinds() == ["inconsistent_orientation"]
    assert mesh.euler_characteristic == 0


def test_format_lists_counts_and_first_entities():
    p, t, _ = strip(8, 2, seam=True)
    _, rep = validate_mesh(np.vstack([p, [[7, 7, 7]]]), t)
    text = rep.format()
    assert f"{len(p) + 1} vertices, {len(t)} triangles in -> {len(p) - 3} vertices" in text
    assert "REPAIRED duplicate_vertices [3]" in text
    assert "REPAIRED unreferenced_vertices [1]" in text
    assert "mesh is usable" in text and "merge_tol=" in text


def test_merge_false_keeps_a_slit_open():
    """Coincident vertices on the two faces of a slit stay apart with merge=False."""
    from gelshell.geometry.plate import notched_plate

    plate = notched_plate(size=0.1, slit=True)
    merged, rep = validate(plate)
    assert merged.n_vertices < plate.n_vertices and rep.repairs  # the default closes it
    kept, rep2 = validate(plate, merge=False)
    assert kept.n_vertices == plate.n_vertices and not rep2.findings
    assert len(kept.boundary_loops) == 1
