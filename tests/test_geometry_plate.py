"""Notched plate generator: slit topology, exact sides and ligament, refinement, sizes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gmsh")

from gelshell.geometry.plate import notched_plate  # noqa: E402

W, H, A = 1.0, 1.0, 0.5


@pytest.fixture(scope="module")
def slit():
    return notched_plate(slit=True)


@pytest.fixture(scope="module")
def precrack():
    return notched_plate(slit=False)


def _length(mesh, name: str) -> float:
    return float(mesh.edge_lengths[mesh.edge_set_indices(name)].sum())


def _on_line(mesh, name: str, axis: int, value: float) -> bool:
    return bool(np.all(mesh.points[mesh.vertex_sets[name], axis] == value))


@pytest.mark.parametrize("which", ["slit", "precrack"])
def test_disc_topology_area_orientation(request, which):
    m = request.getfixturevalue(which)
    assert m.euler_characteristic == 1  # a disc, with or without the slit
    assert m.components.max() == 0
    assert len(m.boundary_loops) == 1
    assert m.area == pytest.approx(W * H, rel=1e-13)
    assert (m.triangle_normals[:, 2] == 1.0).all()
    assert (m.points[:, 2] == 0.0).all()


@pytest.mark.parametrize("which", ["slit", "precrack"])
def test_sides_exact(request, which):
    m = request.getfixturevalue(which)
    for name, axis, value, length in (("bottom", 1, 0.0, W), ("top", 1, H, W),
                                      ("left", 0, 0.0, H), ("right", 0, W, H)):
        assert _on_line(m, name, axis, value), name
        assert _length(m, name) == pytest.approx(length, rel=1e-13), name
        assert (m.edge_valence[m.edge_set_indices(name)] == 1).all(), name
    # the ligament: y = H/2 exactly, from the tip to the right edge, interior edges
    lig = m.vertex_sets["ligament"]
    assert _on_line(m, "ligament", 1, 0.5 * H)
    assert m.points[lig, 0].min() == A and m.points[lig, 0].max() == W
    assert _length(m, "ligament") == pytest.approx(W - A, rel=1e-13)
    assert (m.edge_valence[m.edge_set_indices("ligament")] == 2).all()
    np.testing.assert_array_equal(m.points[m.vertex_sets["tip"]], [[A, 0.5 * H, 0.0]])


def test_slit_is_duplicated(slit, precrack):
    s, p = slit, precrack
    lo, up = s.vertex_sets["notch_lower"], s.vertex_sets["notch_upper"]
    tip = s.vertex_sets["tip"]
    assert np.array_equal(np.intersect1d(lo, up), tip)  # only the tip is shared
    k = len(p.vertex_sets["notch"])
    assert len(lo) == len(up) == k
    assert s.n_vertices == p.n_vertices + k - 1
    # the copies sit where the originals are
    assert {tuple(r) for r in s.points[lo].tolist()} == {tuple(r) for r in s.points[up].tolist()}
    for name in ("notch_lower", "notch_upper"):
        assert _on_line(s, name, 1, 0.5 * H)
        assert _length(s, name) == pytest.approx(A, rel=1e-13)
        assert (s.edge_valence[s.edge_set_indices(name)] == 1).all()
    # the slit appears twice in the single boundary loop: once per face
    loop = s.boundary_loops[0]
    pts = s.points[loop]
    on_slit = (pts[:, 1] == 0.5 * H) & (pts[:, 0] < A)
    assert on_slit.sum() == 2 * (k - 1)
    assert len(loop) == len(s.boundary_edges)
    # the lower face's triangles lie below, the upper face's above the mid line
    for name, side in (("notch_lower", -1), ("notch_upper", 1)):
        tri = s.edge_triangles[s.edge_set_indices(name), 0]
        cy = s.points[s.triangles[tri]].mean(axis=1)[:, 1]
        assert (np.sign(cy - 0.5 * H) == side).all()
    # upper triangles never touch a lower slit vertex (except the tip), and vice versa
    upper = s.points[s.triangles].mean(axis=1)[:, 1] > 0.5 * H
    lower_only = np.setdiff1d(lo, tip)
    assert not np.isin(s.triangles[upper], lower_only).any()
    assert not np.isin(s.triangles[~upper], np.setdiff1d(up, tip)).any()
    # the left edge is split in two at the mouth of the slit: both copies of (0, H/2) in it
    mouth = np.nonzero((s.points[:, 0] == 0) & (s.points[:, 1] == 0.5 * H))[0]
    assert len(mouth) == 2 and np.isin(mouth, s.vertex_sets["left"]).all()


def test_same_triangulation_in_both_modes(slit, precrack):
    np.testing.assert_array_equal(slit.points[slit.triangles],
                                  precrack.points[precrack.triangles])


def test_precrack_line(precrack):
    p = precrack
    assert _on_line(p, "notch", 1, 0.5 * H)
    assert _length(p, "notch") == pytest.approx(A, rel=1e-13)
    assert (p.edge_valence[p.edge_set_indices("notch")] == 2).all()  # embedded, not cut
    assert p.points[p.vertex_sets["notch"], 0].min() == 0.0
    assert "notch_upper" not in p.edge_sets
    # the four sides are the whole boundary
    sides = np.concatenate([p.edge_set_indices(s) for s in ("bottom", "top", "left", "right")])
    assert np.array_equal(np.sort(sides), p.boundary_edges)


def test_refinement_along_ligament(precrack):
    p = precrack
    size, fine = H / 40, H / 160
    lig = p.edge_lengths[p.edge_set_indices("ligament")]
    assert lig.mean() == pytest.approx(fine, rel=0.05)
    far = p.edge_lengths[np.abs(p.points[p.edges].mean(axis=1)[:, 1] - 0.5 * H) > 0.3 * H]
    assert far.mean() == pytest.approx(size, rel=0.15)


def test_other_dimensions_and_parameters():
    w, h, a = 2.0, 0.5, 0.3
    m = notched_plate(width=w, height=h, notch_length=a, size=0.05, refine_size=0.01)
    assert m.area == pytest.approx(w * h, rel=1e-13)
    assert _length(m, "ligament") == pytest.approx(w - a, rel=1e-13)
    assert _length(m, "notch_upper") == pytest.approx(a, rel=1e-13)
    assert _on_line(m, "ligament", 1, 0.5 * h) and _on_line(m, "right", 0, w)
    assert m.edge_lengths[m.edge_set_indices("ligament")].mean() == pytest.approx(0.01, rel=0.05)
    assert m.euler_characteristic == 1 and len(m.boundary_loops) == 1


def test_halving_size_quadruples_triangles():
    n1 = notched_plate(size=0.05).n_triangles
    n2 = notched_plate(size=0.025).n_triangles
    assert 3.4 < n2 / n1 < 4.6, (n1, n2)


def test_deterministic(slit):
    again = notched_plate(slit=True)
    np.testing.assert_array_equal(slit.points, again.points)
    np.testing.assert_array_equal(slit.triangles, again.triangles)
    for k in slit.edge_sets:
        np.testing.assert_array_equal(slit.edge_sets[k], again.edge_sets[k])


def test_bad_arguments():
    with pytest.raises(ValueError):
        notched_plate(notch_length=1.0)
    with pytest.raises(ValueError):
        notched_plate(notch_length=0.0)
    with pytest.raises(ValueError):
        notched_plate(size=-1.0)


def test_triangle_quality(slit):
    p = slit.points[slit.triangles]
    sq = (np.linalg.norm(p[:, [1, 2, 0]] - p[:, [2, 0, 1]], axis=2) ** 2).sum(axis=1)
    assert (4 * np.sqrt(3) * slit.triangle_areas / sq).min() > 0.6  # measured 0.710


def test_u_notch():
    """notch_width w > 0: the slot and its semicircular root are cut out (area W H - (a -
    w/2) w - pi w^2/8 plus the circular segments the root's chords leave), the notch
    surface lies on the flanks and the root circle, the tip is the root's apex, the
    ligament starts there."""
    w = 0.4
    R = w / 2
    m = notched_plate(size=0.05, refine_size=0.0125, refine_width=0.15, notch_width=w)
    assert m.euler_characteristic == 1 and len(m.boundary_loops) == 1
    e = m.edges[m.edge_set_indices("notch")]
    chord = m.edge_lengths[m.edge_set_indices("notch")]
    on_root = m.points[e, 0].min(axis=1) > A - R - 1e-12
    theta = 2 * np.arcsin(chord[on_root] / (2 * R))
    segments = float((R ** 2 / 2 * (theta - np.sin(theta))).sum())
    assert theta.sum() == pytest.approx(np.pi, rel=1e-12)  # the whole semicircle
    exact = W * H - (A - R) * w - np.pi * R ** 2 / 2 + segments
    assert m.area == pytest.approx(exact, rel=1e-12)
    q = m.points[m.vertex_sets["notch"]]
    root = q[:, 0] > A - R
    np.testing.assert_allclose(np.hypot(q[root, 0] - (A - R), q[root, 1] - 0.5 * H), R,
                               rtol=1e-9)
    np.testing.assert_allclose(np.abs(q[~root, 1] - 0.5 * H), R, rtol=1e-9)
    assert (m.edge_valence[m.edge_set_indices("notch")] == 1).all()  # free surface
    np.testing.assert_array_equal(m.points[m.vertex_sets["tip"]], [[A, 0.5 * H, 0.0]])
    assert _on_line(m, "ligament", 1, 0.5 * H)
    assert _length(m, "ligament") == pytest.approx(W - A, rel=1e-13)
    assert _length(m, "left") == pytest.approx(H - w, rel=1e-13)
    with pytest.raises(ValueError, match="notch_width"):
        notched_plate(notch_width=H)
