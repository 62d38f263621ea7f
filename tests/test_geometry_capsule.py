"""Capsule generator: exact geometry, topology, symmetry, sets, counts, determinism."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("gmsh")

from gelshell.geometry.capsule import (  # noqa: E402
    DEFAULT_SIZE, MODEL_SIGNS, capsule, hole_centres, shear_pairs,
)

R_HOLE = 0.05
SIGNS = list(itertools.product((1, -1), repeat=3))
COARSE = 0.05  # element size of the cheap meshes


@pytest.fixture(scope="module")
def default_meshes():
    return {m: capsule(m) for m in ("eighth", "quarter", "full")}


def _inside(model: str, d: np.ndarray) -> np.ndarray:
    """(k,) which hole directions lie strictly inside the model's region."""
    if model == "eighth":
        return (d > 0).all(axis=1)
    if model == "quarter":
        return (d[:, 1] > 0) & (d[:, 2] > 0)
    return np.ones(len(d), bool)


def _rim_centres(mesh, radius: float = 1.0) -> dict[int, np.ndarray]:
    """Hole direction of each hole_k: the normal of the plane of its rim circle (exact for
    any spacing of the rim vertices), pointing outwards."""
    out = {}
    for name, v in mesh.vertex_sets.items():
        if name.startswith("hole_"):
            p = mesh.points[v]
            c = p.mean(axis=0)
            normal = np.linalg.svd(p - c)[2][-1]
            out[int(name[5:])] = normal * np.sign(normal @ c)
    return out


def _as_rows(a: np.ndarray, decimals: int = 9) -> set[tuple[float, ...]]:
    return {tuple(r) for r in np.round(a, decimals).tolist()}


# ------------------------------------------------------------------ layout
@pytest.mark.parametrize("n", [8, 24, 48])
def test_hole_layout_symmetric_uniform_off_planes(n):
    d = hole_centres(n)
    assert d.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    # invariant under each coordinate reflection and each axis permutation
    for s in SIGNS:
        assert _as_rows(d * s) == _as_rows(d)
    for perm in itertools.permutations(range(3)):
        assert _as_rows(d[:, perm]) == _as_rows(d)
    # no hole within reach of a coordinate plane (rim angular radius 2.9 deg)
    assert np.degrees(np.arcsin(np.abs(d).min())) > 12.0
    # vertex-transitive: every hole has the same nearest-neighbour angle
    cos = np.clip(d @ d.T, -1, 1)
    np.fill_diagonal(cos, -2)
    nn = np.degrees(np.arccos(cos.max(axis=1)))
    assert np.ptp(nn) < 1e-9
    # closed forms: cube acos(1/3); rhombicuboctahedra with edge 2, circumradius rho
    rho = {24: np.sqrt(5 + 2 * np.sqrt(2)), 48: np.sqrt(13 + 6 * np.sqrt(2))}
    expected = np.arccos(1 / 3) if n == 8 else 2 * np.arcsin(1 / rho[n])
    assert nn[0] == pytest.approx(np.degrees(expected), abs=1e-10)


def test_bad_arguments():
    with pytest.raises(ValueError):
        capsule("half")
    with pytest.raises(ValueError):
        hole_centres(12)
    with pytest.raises(ValueError):
        capsule(hole_radius=0.5)


# ---------------------------------------------------------------- counts
def test_default_counts_match_seed(default_meshes):
    seed = {"eighth": (11108, 5700), "quarter": (12456, 6428)}
    for model, (n_tri, n_vert) in seed.items():
        m = default_meshes[model]
        assert abs(m.n_triangles / n_tri - 1) < 0.15, (model, m.n_triangles)
        assert abs(m.n_vertices / n_vert - 1) < 0.15, (model, m.n_vertices)
    # the full sphere at the quarter's size is four quarters, node for node
    assert default_meshes["full"].n_triangles == 4 * default_meshes["quarter"].n_triangles


# -------------------------------------------------------------- topology
@pytest.mark.parametrize("model", ["eighth", "quarter", "full"])
def test_euler_characteristic_and_loops(default_meshes, model):
    m = default_meshes[model]
    k = int(_inside(model, hole_centres(24)).sum())
    assert k == {"eighth": 3, "quarter": 6, "full": 24}[model]
    chi = (2 if model == "full" else 1) - k  # sphere / disc with k holes
    assert m.euler_characteristic == chi
    assert len(m.boundary_loops) == k + (0 if model == "full" else 1)
    assert m.components.max() == 0
    assert m.edge_valence.max() == 2


@pytest.mark.parametrize("n", [8, 48])
def test_other_layouts_topology(n):
    m = capsule("eighth", n_holes=n, size=COARSE)
    k = n // 8
    assert m.euler_characteristic == 1 - k
    assert sorted(_rim_centres(m)) == list(range(k))


@pytest.mark.parametrize("model", ["eighth", "quarter", "full"])
def test_orientation_outward_and_consistent(default_meshes, model):
    m = default_meshes[model]
    centroid = m.points[m.triangles].mean(axis=1)
    radial = centroid / np.linalg.norm(centroid, axis=1, keepdims=True)
    assert (np.einsum("ij,ij->i", m.triangle_normals, radial) > 0.99).all()
    # consistent: each interior edge is run in opposite directions by its two triangles
    sign = np.zeros(m.n_edges, np.int64)
    np.add.at(sign, m.triangle_edges.reshape(-1), m.triangle_edge_sign.reshape(-1))
    assert (sign[m.edge_valence == 2] == 0).all()


# -------------------------------------------------------------- geometry
@pytest.mark.parametrize("model", ["eighth", "quarter", "full"])
def test_on_sphere_planes_and_rims(default_meshes, model):
    m = default_meshes[model]
    R = 1.0
    assert np.abs(np.linalg.norm(m.points, axis=1) - R).max() < 1e-6 * R
    planes = {"eighth": "xyz", "quarter": "yz", "full": ""}[model]
    for axis, name in enumerate("xyz"):
        if name in planes:
            v = m.vertex_sets["sym_" + name]
            assert len(v) > 0
            assert np.abs(m.points[v, axis]).max() < 1e-12 * R
            assert np.array_equal(v, np.unique(m.edge_sets["sym_" + name]))
        else:
            assert "sym_" + name not in m.edge_sets
    # the cut planes and the rims make up the whole boundary, nothing else
    sets = [f"sym_{a}" for a in planes] + ["holes"]
    on_sets = np.concatenate([m.edge_set_indices(s) for s in sets])
    assert np.array_equal(np.sort(on_sets), m.boundary_edges)
    # rim vertices at angular radius asin(r/R) around their hole's centre
    d = hole_centres(24)
    inside = np.nonzero(_inside(model, d))[0]
    hole_sets = sorted(int(k[5:]) for k in m.vertex_sets if k.startswith("hole_"))
    assert hole_sets == inside.tolist()
    alpha = np.arcsin(R_HOLE)
    for k in inside:
        p = m.points[m.vertex_sets[f"hole_{k}"]]
        ang = np.arccos(np.clip(p @ d[k] / R, -1, 1))
        assert np.abs(ang - alpha).max() < 1e-9  # OCC cuts exact circles (2e-15)
    holes = np.concatenate([m.vertex_sets[f"hole_{k}"] for k in inside])
    assert np.array_equal(np.sort(holes), m.vertex_sets["holes"])


def test_radius_and_hole_radius_scale():
    R, rr = 2.5, 0.08
    m = capsule("eighth", radius=R, hole_radius=rr, size=COARSE * R)
    assert np.abs(np.linalg.norm(m.points, axis=1) - R).max() < 1e-6 * R
    d = hole_centres(24)[0]
    p = m.points[m.vertex_sets["hole_0"]]
    ang = np.arccos(np.clip(p @ d / R, -1, 1))
    assert np.abs(ang - np.arcsin(rr)).max() < 1e-9
    np.testing.assert_array_equal(m.points[m.vertex_sets["pole_top"]], [[0.0, 0.0, R]])
    # the area of an eighth sphere minus 3 spherical caps of height R (1 - cos alpha)
    cap = 2 * np.pi * R**2 * (1 - np.cos(np.arcsin(rr)))
    exact = 4 * np.pi * R**2 / 8 - 3 * cap
    # (facets inscribed in the sphere lose area, polygonal rims inscribed in the hole
    # circles gain some; both are O(h^2))
    assert m.area == pytest.approx(exact, rel=1e-3)


def test_refined_at_rims(default_meshes):
    m = default_meshes["eighth"]
    h = DEFAULT_SIZE["eighth"]
    rim = m.edge_lengths[m.edge_set_indices("holes")]
    assert rim.mean() == pytest.approx(h / 2, rel=0.1)
    mid = m.points[m.edges].mean(axis=1)
    dist = np.arccos(np.clip(mid @ hole_centres(24)[:3].T, -1, 1)).min(axis=1)
    away = m.edge_lengths[dist > 0.4]  # more than 0.4 rad from every hole centre
    assert away.mean() == pytest.approx(h, rel=0.2)
    assert rim.mean() < 0.6 * away.mean()


# -------------------------------------------------------------- symmetry
def test_eighth_reflected_gives_full_hole_layout(default_meshes):
    e = _rim_centres(default_meshes["eighth"])
    f = _rim_centres(default_meshes["full"])
    reflected = np.concatenate([np.array(list(e.values())) * s for s in SIGNS])
    full = np.array(list(f.values()))
    assert len(reflected) == len(full) == 24
    # each reflected centre matches exactly one centre of the full model
    dist = np.linalg.norm(reflected[:, None] - full[None], axis=2)
    assert (dist.min(axis=1) < 1e-9).all()
    assert len(np.unique(dist.argmin(axis=1))) == 24
    # and the numbering is that of hole_centres
    d = hole_centres(24)
    for k, c in f.items():
        np.testing.assert_allclose(c, d[k], atol=1e-9)


def test_eighth_is_exact_part_of_full():
    e = capsule("eighth", size=COARSE)
    f = capsule("full", size=COARSE)
    assert f.n_triangles == 8 * e.n_triangles
    full_rows = _as_rows(f.points, 12)
    for s in SIGNS:
        assert _as_rows(e.points * s, 12) <= full_rows
    # the full sphere has no duplicated vertices at the seams of the copies
    assert len(full_rows) == f.n_vertices
    assert f.euler_characteristic == 2 - 24
    np.testing.assert_array_equal(f.points[f.vertex_sets["pole_bottom"]], [[0, 0, -1.0]])
    assert np.abs(f.points[f.vertex_sets["equator"], 2]).max() == 0.0
    assert (f.edge_valence[f.edge_set_indices("equator")] == 2).all()


def test_quarter_mirror_and_shear_pairs(default_meshes):
    q = default_meshes["quarter"]
    assert MODEL_SIGNS["quarter"] == ((1, 1, 1), (-1, 1, 1))
    assert _as_rows(q.points * [-1, 1, 1], 12) == _as_rows(q.points, 12)
    pairs = shear_pairs(q)
    zv = q.vertex_sets["sym_z"]
    assert np.array_equal(np.unique(pairs), zv)  # every z = 0 vertex is paired
    a, b = q.points[pairs[:, 0]], q.points[pairs[:, 1]]
    np.testing.assert_allclose(b, a * [-1, 1, -1], atol=1e-12)
    selfs = pairs[pairs[:, 0] == pairs[:, 1], 0]
    np.testing.assert_allclose(q.points[selfs], [[0.0, 1.0, 0.0]], atol=1e-12)
    assert len(pairs) == (len(zv) + 1) // 2


def test_shear_pairs_detects_asymmetric_mesh(default_meshes):
    from gelshell.mesh import MeshError

    q = default_meshes["quarter"]
    pts = np.array(q.points)
    v = q.vertex_sets["sym_z"][5]
    pts[v] = pts[v] + [1e-4, 0.0, 0.0]
    with pytest.raises(MeshError, match="no partner at its half-turn image"):
        shear_pairs(q.replace(points=pts))


def test_load_sets(default_meshes):
    for model, m in default_meshes.items():
        np.testing.assert_array_equal(m.points[m.vertex_sets["pole_top"]], [[0, 0, 1.0]])
        top = m.points[m.vertex_sets["top"]]
        assert (top[:, 2] >= np.cos(0.1)).all()
        rest = np.delete(m.points, m.vertex_sets["top"], axis=0)
        assert (rest[:, 2] < np.cos(0.1)).all()
        assert m.vertex_sets["pole_top"][0] in m.vertex_sets["top"]
    assert "bottom" in default_meshes["full"].vertex_sets
    assert "bottom" not in default_meshes["eighth"].vertex_sets


# ------------------------------------------------------- size, determinism
def test_deterministic():
    a = capsule("quarter", size=COARSE)
    b = capsule("quarter", size=COARSE)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    assert a.edge_sets.keys() == b.edge_sets.keys()
    for k in a.edge_sets:
        np.testing.assert_array_equal(a.edge_sets[k], b.edge_sets[k])


def test_halving_size_quadruples_triangles():
    n1 = capsule("eighth", size=2 * COARSE, hole_size=COARSE).n_triangles
    n2 = capsule("eighth", size=COARSE, hole_size=COARSE / 2).n_triangles
    assert 3.4 < n2 / n1 < 4.6, (n1, n2)


def _quality(m) -> np.ndarray:
    """(m,) 4 sqrt(3) A / sum of squared edge lengths: 1 equilateral, 0 degenerate."""
    p = m.points[m.triangles]
    sq = (np.linalg.norm(p[:, [1, 2, 0]] - p[:, [2, 0, 1]], axis=2) ** 2).sum(axis=1)
    return 4 * np.sqrt(3) * m.triangle_areas / sq


@pytest.mark.parametrize("model", ["eighth", "quarter"])
def test_triangle_quality(default_meshes, model):
    # measured 0.716 / 0.730: no needles, also not at the pole (the OCC sphere is turned)
    assert _quality(default_meshes[model]).min() > 0.6
