"""Patches placed on any surface (:mod:`gelshell.patch`): the geodesic walk keeps
distances along the surface, the angle turns the patch about the normal from the
reference, the patch is oriented with the host and snapped (a tight tie holds), the host
is refined under it conformingly, and [[patch]] tables are checked."""

from __future__ import annotations

import math

import numpy as np
import pytest
from meshes import icosphere

from gelshell.config import parse_config
from gelshell.geometry.simple import rectangle
from gelshell.io import write_mesh
from gelshell.mesh import MeshError, SurfaceMesh
from gelshell.patch import PatchConfig, flat_patch, place_patches, refine_near
from gelshell.schema import ConfigError
from gelshell.tie import project_slave


def _patch(**kw):
    return PatchConfig.from_config(0, {"name": "sensor", **kw})


def test_patch_on_a_sphere_keeps_geodesic_distances_and_is_tied_tight():
    """On a sphere of radius 10 (icosphere, edge ~0.8) every patch vertex lies at the
    great-circle distance from the centre that it has from the flat patch's centre
    (0.1 %: the facets' sag; a projection from the tangent plane would give R atan(r / R),
    3 % short at the corners), its triangles face outwards like the host's, and after the
    snap the tie holds at 1e-12 of the size."""
    R = 10.0
    p, t = icosphere(4, R)
    host = SurfaceMesh(p, t)
    cfg = _patch(length=6.0, width=3.0, size=0.5, centre=[R, 0, 0], reference=[0, 0, 1],
                 angle=0.3)
    mesh = place_patches(host, [cfg])
    x = mesh.points[mesh.vertex_sets["sensor"]]
    geo = R * np.arccos(np.clip(x @ [1, 0, 0] / np.linalg.norm(x, axis=1), -1, 1))
    r = np.linalg.norm(flat_patch("rectangle", 6.0, 3.0, 0.5).points[:, :2], axis=1)
    far = r > 0.5
    assert (np.abs(geo - r) / r)[far].max() < 1e-3  # a plain projection: 3 % at the corners
    tri = mesh.triangle_sets["sensor"]
    cen = mesh.points[mesh.triangles[tri]].mean(axis=1)
    assert (np.einsum("kc,kc->k", mesh.triangle_normals[tri], cen) > 0).all()
    proj = project_slave(mesh, "sensor", "sensor/site", tol=1e-12)
    assert proj.distance.max() < 1e-12 * 2 * R
    assert set(np.unique(mesh.part).tolist()) == {0, 1}
    assert len(mesh.vertex_sets["sensor/corners"]) == 4
    # centred on a named set: its vertices' centroid, projected (the north pole here)
    top = SurfaceMesh(p, t, vertex_sets={"cap": np.nonzero(p[:, 2] > 9.0)[0]})
    on_set = place_patches(top, [_patch(shape="ellipse", length=2.0, width=2.0, size=0.4,
                                        centre_set="cap")])
    tri = on_set.triangle_sets["sensor"]
    a = on_set.triangle_areas[tri]
    c = (a[:, None] * on_set.points[on_set.triangles[tri]].mean(axis=1)).sum(0) / a.sum()
    assert np.linalg.norm(c[:2]) < 1e-2 * np.linalg.norm(c)  # the patch's centre on the pole


@pytest.mark.parametrize("angle", [0.0, 0.7, -2.0])
def test_patch_on_a_plane_is_the_flat_patch_turned_by_the_angle(angle):
    """On a plane the map is exact: each vertex is c + R(angle) (s, t) with the angle
    counted from the reference (here y) about the normal +z, right-handed."""
    host = rectangle(12, 12, 12.0, 12.0)  # z = 0, triangles counter-clockwise about +z
    c = np.array([6.0, 6.0, 0.0])
    cfg = _patch(length=4.0, width=2.0, size=0.5, centre=[6.0, 6.0, 3.0],
                 reference=[0, 1, 0], angle=angle)
    mesh = place_patches(host, [cfg])
    flat = flat_patch("rectangle", 4.0, 2.0, 0.5)
    a1 = np.array([-math.sin(angle), math.cos(angle), 0.0])  # y turned about +z
    a2 = np.cross([0, 0, 1.0], a1)
    want = c + flat.points[:, :1] * a1 + flat.points[:, 1:2] * a2
    np.testing.assert_allclose(mesh.points[mesh.vertex_sets["sensor"]], want, atol=1e-12)
    assert mesh.triangle_areas[mesh.triangle_sets["sensor"]].sum() == pytest.approx(8.0)


def test_ellipse_and_patch_file_shapes(tmp_path):
    """An ellipse has the area pi a b / 4 (to its polygon) and a tall one is turned; a
    patch read from a file, anywhere in space, is placed in its own principal axes."""
    host = rectangle(10, 10, 10.0, 10.0)
    mesh = place_patches(host, [_patch(shape="ellipse", length=2.0, width=4.0, size=0.2,
                                       centre=[5, 5, 0])])
    s = mesh.vertex_sets["sensor"]
    assert mesh.triangle_areas[mesh.triangle_sets["sensor"]].sum() == pytest.approx(
        math.pi * 2, rel=5e-3)
    ext = np.ptp(mesh.points[s], axis=0)[:2]  # its polygon's: within a sag of the axes
    assert np.all(ext <= [2.0 + 1e-12, 4.0 + 1e-12]) and np.all(ext > [1.99, 3.98])
    flat = flat_patch("rectangle", 4.0, 1.0, 0.25)
    q = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    write_mesh(tmp_path / "p.obj", flat.replace(points=flat.points @ q.T + [7, -3, 2]))
    mesh = place_patches(host, [_patch(shape="file", file=str(tmp_path / "p.obj"),
                                       centre=[5, 5, 0])])
    s = mesh.vertex_sets["sensor"]
    np.testing.assert_allclose(np.sort(np.ptp(mesh.points[s], axis=0)[:2]), [1.0, 4.0],
                               atol=1e-9)
    assert np.ptp(mesh.points[s, 2]) < 1e-12


def test_host_refined_under_the_patch_is_conforming_and_keeps_its_sets():
    """Red-green refinement: a conforming mesh (every interior edge has two triangles, the
    Euler characteristic and the area kept), edges under the patch at most the size asked,
    every new vertex on its old facet, vertex, edge and triangle sets carried over."""
    p, t = icosphere(2, 10.0)
    host = SurfaceMesh(p, t, vertex_sets={"cap": np.nonzero(p[:, 2] > 5)[0]},
                       triangle_sets={"north": np.nonzero(p[t][:, :, 2].mean(1) > 0)[0]})
    cfg = _patch(length=6.0, width=3.0, size=0.5, centre=[0, 0, 10], refine=0.8,
                 refine_margin=1.0)
    mesh = place_patches(host, [cfg])
    n_host = int((mesh.part == 0).sum())
    fine = SurfaceMesh(mesh.points[:mesh.vertex_sets["sensor"][0]],
                       mesh.triangles[:n_host], vertex_sets={
                           k: v for k, v in mesh.vertex_sets.items() if k == "cap"},
                       triangle_sets={"north": mesh.triangle_sets["north"]})
    assert fine.n_triangles > host.n_triangles
    assert fine.euler_characteristic == host.euler_characteristic == 2
    assert (fine.edge_valence == 2).all()
    assert fine.area == pytest.approx(host.area, rel=1e-12)
    site = mesh.triangle_sets["sensor/site"]
    assert mesh.edge_lengths[mesh.triangle_edges[site]].max() <= 0.8
    # the first vertices are the host's; a new one is in "cap" iff both its ends are
    np.testing.assert_array_equal(fine.points[:host.n_vertices], host.points)
    z = fine.points[:, 2]
    assert set(fine.vertex_sets["cap"].tolist()) >= set(host.vertex_sets["cap"].tolist())
    assert (z[fine.vertex_sets["cap"]] > 5 - 1.0).all()
    assert fine.triangle_areas[fine.triangle_sets["north"]].sum() == pytest.approx(
        host.triangle_areas[host.triangle_sets["north"]].sum(), rel=1e-12)
    with pytest.raises(ValueError, match="must be > 0"):
        refine_near(host, p[:1], 0.0)


def test_patch_tables_and_errors():
    """[[patch]] tables parse and write back; the one-line errors name the key."""
    base = {"geometry": {"device": "plate"}, "parts": [{"thickness": 0.1}]}
    table = {"name": "s", "length": 2.0, "width": 1.0, "size": 0.2, "centre": [0, 0, 0],
             "angle": 0.5, "refine": 0.3}
    cfg = parse_config({**base, "patch": [table]})
    assert cfg.patches[0].to_config() == {**table, "shape": "rectangle",
                                          "corner_radius": 0.0, "refine_margin": 0.0,
                                          "snap_tol": 1e-3}
    assert parse_config(cfg.to_dict()) == cfg
    for bad, msg in (({"centre_set": "a"}, "exactly one of 'centre'"),
                     ({"name": "a/b"}, "must not contain '/'"),
                     ({"shape": "file"}, "needs 'file'"),
                     ({"corner_radius": 0.5}, "must be < half"),
                     ({"shape": "ellipse", "corner_radius": 0.1}, "only for a rectangle"),
                     ({"size": -1}, "must be > 0"),
                     ({"angle": 30}, r"in radians, at most 2 pi \(if degrees were meant: "
                                     r"0.523599\)")):
        with pytest.raises(ConfigError, match=msg):
            parse_config({**base, "patch": [{**table, **bad}]})
    with pytest.raises(ConfigError, match=r"patch\[1\]\.name = 's': given twice"):
        parse_config({**base, "patch": [table, table]})
    host = rectangle(4, 4, 4.0, 4.0)
    with pytest.raises(MeshError, match="already has a set 'left'"):
        place_patches(host, [_patch(name="left", length=1.0, width=1.0, size=0.5,
                                    centre=[2, 2, 0])])
    with pytest.raises(MeshError, match="part 0 is already a part"):
        place_patches(host, [_patch(length=1.0, width=1.0, size=0.5, centre=[2, 2, 0],
                                    part=0)])
    # a centre 3 above the plane, beyond the patch's diameter (1.41) and a tenth of the
    # plane's size (0.57): a typo, not a placement
    with pytest.raises(MeshError, match=r"centre \(2, 2, 3\) is 3 from the surface"):
        place_patches(host, [_patch(length=1.0, width=1.0, size=0.5, centre=[2, 2, 3])])
    assert place_patches(host, [_patch(length=1.0, width=1.0, size=0.5,
                                       centre=[2, 2, 0.5])]).n_triangles > host.n_triangles
    with pytest.raises(MeshError, match="no set 'nowhere'"):
        place_patches(host, [_patch(length=1.0, width=1.0, size=0.5,
                                    centre_set="nowhere")])
