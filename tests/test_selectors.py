"""Named sets from the config (gelshell.selectors, [[set]]): every selector and every set
operation on a small mesh whose answer is known by construction (a unit-spaced grid, where
vertex (i, j) is at (i, j, 0); an annulus with two boundary loops; a plate folded by 90
degrees, whose two halves have known normals)."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.config import ConfigError, parse_config
from gelshell.geometry.simple import rectangle
from gelshell.mesh import SurfaceMesh
from gelshell.selectors import define_sets, near_polyline, polyline_distance, \
    set_from_config, vertex_normals

from meshes import annulus

N = 4  # grid of N x N unit squares: vertex (i, j) has index i * (N + 1) + j


def grid_mesh() -> SurfaceMesh:
    return rectangle(N, N, float(N), float(N))


def vid(i: int, j: int) -> int:
    return i * (N + 1) + j


def ij(mesh: SurfaceMesh, name: str) -> set[tuple[int, int]]:
    """The (i, j) grid positions of a vertex set."""
    p = mesh.points[mesh.vertex_sets[name]]
    return {(int(round(x)), int(round(y))) for x, y in p[:, :2]}


def make(mesh: SurfaceMesh, *tables: dict) -> SurfaceMesh:
    return define_sets(mesh, [set_from_config(i, t) for i, t in enumerate(tables)], "c.toml")


def folded() -> SurfaceMesh:
    """The grid folded up along x = 2: (x, y, 0) -> (2, y, x - 2) for x > 2, so triangles
    with x < 2 face +z and the others face -x (the fold keeps the triangles' order)."""
    m = grid_mesh()
    p = m.points.copy()
    up = p[:, 0] > 2
    p[up] = np.column_stack([np.full(up.sum(), 2.0), p[up, 1], p[up, 0] - 2])
    return m.replace(points=p)


def test_box_vertices_triangles_edges():
    m = make(grid_mesh(),
             {"name": "b", "type": "box", "min": [0, 0, -1], "max": [1, 2, 1]},
             {"name": "bt", "type": "box", "min": [0, 0, -1], "max": [1, 2, 1],
              "on": "triangles"},
             {"name": "be", "type": "box", "min": [0, 0, -1], "max": [1, 2, 1],
              "on": "edges", "boundary": True})
    assert ij(m, "b") == {(i, j) for i in range(2) for j in range(3)}  # bounds inclusive
    # the triangles of the 1 x 2 block of squares: centroids inside, 2 per square
    assert len(m.triangle_sets["bt"]) == 4
    c = m.points[m.triangles[m.triangle_sets["bt"]]].mean(1)
    assert (c[:, 0] < 1).all() and (c[:, 1] < 2).all()
    # boundary edges with both ends in the box: 2 along x = 0 and 1 along y = 0
    e = {tuple(sorted(map(tuple, m.points[pair][:, :2].astype(int).tolist())))
         for pair in m.edge_sets["be"]}
    assert e == {((0, 0), (0, 1)), ((0, 1), (0, 2)), ((0, 0), (1, 0))}


def test_half_space_and_slab():
    m = make(grid_mesh(),
             {"name": "h", "type": "half_space", "point": [3, 0, 0], "normal": [1, 0, 0]},
             {"name": "s", "type": "slab", "point": [0, 2, 0], "normal": [0, 2, 0],
              "width": 2.0},
             {"name": "d", "type": "slab", "point": [0, 0, 0], "normal": [1, -1, 0],
              "width": 0})
    assert ij(m, "h") == {(i, j) for i in (3, 4) for j in range(N + 1)}
    assert ij(m, "s") == {(i, j) for i in range(N + 1) for j in (1, 2, 3)}
    assert ij(m, "d") == {(i, i) for i in range(N + 1)}  # the diagonal plane, width 0


def test_near_point_and_polyline():
    m = make(grid_mesh(),
             {"name": "p", "type": "near_point", "point": [2, 2, 0], "radius": 1.0},
             {"name": "l", "type": "near_polyline", "points": [[0, 0, 0], [4, 0, 0],
                                                               [4, 4, 0]], "radius": 0.5})
    assert ij(m, "p") == {(2, 2), (1, 2), (3, 2), (2, 1), (2, 3)}
    assert ij(m, "l") == {(i, 0) for i in range(N + 1)} | {(4, j) for j in range(N + 1)}
    # the distance to a segment: perpendicular inside it, to the end point beyond it
    x = np.array([[1.0, 1.0, 0.0], [-3.0, 4.0, 0.0]])
    d = polyline_distance(x, np.array([[0.0, 0, 0], [2.0, 0, 0]]))
    assert np.allclose(d, [1.0, 5.0])
    sq = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    mid_left = np.array([[0.0, 0.5, 0.0]])
    assert len(near_polyline(mid_left, sq, 0.1)) == 0  # open: the left side is missing
    assert len(near_polyline(mid_left, sq, 0.1, closed=True)) == 1


def test_boundary_loop_picked_by_nearest_point():
    pts, tri = annulus(24, 3, 0.5, 1.0)
    m = make(SurfaceMesh(pts, tri),
             {"name": "hole", "type": "boundary_loop", "near": [0.1, 0.0, 0.0]},
             {"name": "rim", "type": "boundary_loop", "near": [2.0, 2.0, 0.0],
              "on": "edges"},
             {"name": "rimt", "type": "boundary_loop", "near": [2.0, 2.0, 0.0],
              "on": "triangles"})
    r = np.linalg.norm(m.points[:, :2], axis=1)
    assert np.allclose(r[m.vertex_sets["hole"]], 0.5) and len(m.vertex_sets["hole"]) == 24
    rim = m.edge_sets["rim"]
    assert len(rim) == 24 and np.allclose(r[rim], 1.0)
    assert len(m.triangle_sets["rimt"]) == 24  # one triangle on each rim edge
    with pytest.raises(ConfigError, match=r"set\[0\] \('c'\)\.near: the mesh has no "
                                          r"boundary"):
        from meshes import icosphere
        make(SurfaceMesh(*icosphere(1)), {"name": "c", "type": "boundary_loop",
                                          "near": [0, 0, 1]})


def test_normal_cone_on_a_folded_plate():
    m = make(folded(),
             {"name": "flat", "type": "normal", "direction": [0, 0, 1], "angle": 30},
             {"name": "flat50", "type": "normal", "direction": [0, 0, 1], "angle": 50},
             {"name": "wall", "type": "normal", "direction": [-1, 0, 0], "angle": 10,
              "on": "triangles"})
    x, y, z = m.points.T
    flat = set(np.nonzero(x < 2 - 1e-9)[0])
    fold = (np.abs(x - 2) < 1e-12) & (z == 0)
    # angle-weighted: every fold vertex sees 90 or 180 degrees of each side, so its
    # normal is the bisector (45 degrees): out of the 30-degree cone, in the 50-degree one
    assert set(m.vertex_sets["flat"]) == flat
    assert set(m.vertex_sets["flat50"]) == flat | set(np.nonzero(fold)[0])
    t = m.triangle_sets["wall"]
    assert len(t) == m.n_triangles // 2
    assert np.allclose(m.triangle_normals[t], [-1, 0, 0])
    n = vertex_normals(m.points, m.triangles)
    assert np.allclose(n[fold], [-2 ** -0.5, 0, 2 ** -0.5])


def test_part_selector():
    m = grid_mesh()
    part = (m.points[m.triangles].mean(1)[:, 0] > 2).astype(np.int64)
    m = make(m.replace(part=part),
             {"name": "p1", "type": "part", "ids": [1], "on": "triangles"},
             {"name": "p1v", "type": "part", "ids": 1})
    assert set(m.triangle_sets["p1"]) == set(np.nonzero(part == 1)[0])
    assert ij(m, "p1v") == {(i, j) for i in (2, 3, 4) for j in range(N + 1)}
    with pytest.raises(ConfigError, match=r"set\[0\] \('q'\)\.ids: the mesh has no part 5"):
        make(m, {"name": "q", "type": "part", "ids": [5]})


def test_union_intersection_difference_with_the_mesh_sets():
    m = make(grid_mesh(),
             {"name": "low", "type": "box", "min": [0, 0, 0], "max": [4, 1, 0]},
             {"name": "u", "type": "union", "of": ["low", "left"]},
             {"name": "i", "type": "intersection", "of": ["low", "left"]},
             {"name": "d", "type": "difference", "of": ["low", "left", "corner"]},
             {"name": "de", "type": "difference", "of": ["bottom", "left"], "on": "edges"})
    low = {(i, j) for i in range(N + 1) for j in (0, 1)}
    left = {(0, j) for j in range(N + 1)}
    assert ij(m, "u") == low | left
    assert ij(m, "i") == low & left
    assert ij(m, "d") == low - left - {(0, 0)}
    # an edge operation on edge sets: bottom minus left (disjoint edges) is bottom
    assert np.array_equal(m.edge_sets["de"], m.edge_sets["bottom"])


def test_operand_of_another_kind_is_converted():
    m = make(grid_mesh(),
             {"name": "t", "type": "box", "min": [0, 0, 0], "max": [1, 1, 0],
              "on": "triangles"},
             {"name": "v", "type": "union", "of": ["t"]},  # a triangle set's vertices
             {"name": "tt", "type": "intersection", "of": ["all", "t"], "on": "triangles"})
    assert ij(m, "v") == {(0, 0), (1, 0), (0, 1), (1, 1)}
    # "all" (a vertex set) spans every triangle, so the intersection is t
    assert np.array_equal(m.triangle_sets["tt"], m.triangle_sets["t"])


@pytest.mark.parametrize("table, match", [
    ({"name": "e", "type": "box", "min": [10, 10, 10], "max": [11, 11, 11]},
     r"c\.toml: set\[0\] \('e'\): the box selector selects no vertices"),
    ({"name": "left", "type": "box", "min": [0, 0, 0], "max": [1, 1, 1]},
     r"set\[0\] \('left'\)\.name: the mesh already has a set named 'left'"),
    ({"name": "u", "type": "union", "of": ["nope"]},
     r"set\[0\] \('u'\)\.of: no set named 'nope'"),
])
def test_define_errors_name_the_set_and_the_key(table, match):
    with pytest.raises(ConfigError, match=match):
        make(grid_mesh(), table)


@pytest.mark.parametrize("table, match", [
    ({"name": "a", "type": "cube"}, r"set\[0\]\.type = 'cube': must be one of box"),
    ({"name": "a", "type": "box", "min": [0, 0, 0]}, r"\[set\[0\]\] needs 'max'"),
    ({"name": "a", "type": "box", "min": [1, 0, 0], "max": [0, 1, 1]},
     r"set\[0\]\.min = \[1\.0, 0\.0, 0\.0\]: must not exceed max"),
    ({"name": "a", "type": "normal", "direction": [0, 0, 0], "angle": 3},
     r"set\[0\]\.direction = \[0, 0, 0\]: must not be the zero vector"),
    ({"name": "a", "type": "slab", "point": [0, 0, 0], "normal": [0, 0, 1], "width": -1},
     r"set\[0\]\.width = -1: must be >= 0"),
    ({"name": "a", "type": "union", "of": ["x"], "radius": 2},
     r"unknown key 'radius' in \[set\[0\]\]"),
    ({"name": "a", "type": "part", "ids": [0], "on": "triangles", "boundary": True},
     r"set\[0\]\.boundary: only for a vertex or edge set"),
])
def test_table_errors(table, match):
    with pytest.raises(ConfigError, match=match):
        set_from_config(0, table)


def test_config_round_trip_and_repeated_name():
    raw = {"geometry": {"file": "m.stl"}, "parts": [{"thickness": 0.1}],
           "set": [{"name": "a", "type": "box", "min": [0, 0, 0], "max": [1, 1, 1]},
                   {"name": "b", "type": "near_polyline", "points": [[0, 0, 0], [1, 0, 0]],
                    "radius": 0.2, "on": "edges", "boundary": True}]}
    cfg = parse_config(raw)
    assert [d.name for d in cfg.sets] == ["a", "b"]
    again = parse_config({**raw, "set": cfg.to_dict()["set"]})
    assert again.sets == cfg.sets
    with pytest.raises(ConfigError, match=r"set\[1\]\.name = 'a': given twice"):
        parse_config({**raw, "set": [raw["set"][0], raw["set"][0]]})


def test_sets_of_a_config_on_a_mesh_file_reach_the_conditions(tmp_path):
    """An STL (no sets of its own) gets its fixed and loaded sets from [[set]] tables; the
    conditions then find them (check_sets runs in build_model)."""
    from gelshell.config import load_config
    from gelshell.io import write_mesh
    from gelshell.config import check_sets
    from gelshell.run import build_mesh

    m = grid_mesh()
    write_mesh(tmp_path / "plate.stl", SurfaceMesh(m.points, m.triangles))
    (tmp_path / "c.toml").write_text('''
[geometry]
file = "plate.stl"
[[parts]]
thickness = 0.1
Gc = 0.01
l = 1.0
[[set]]
name = "held"
type = "slab"
point = [0, 0, 0]
normal = [1, 0, 0]
width = 0
on = "edges"
boundary = true
[[set]]
name = "pulled"
type = "half_space"
point = [4, 0, 0]
normal = [1, 0, 0]
[[bc]]
type = "clamp"
set = "held"
[[bc]]
type = "displacement"
set = "pulled"
x = 0.01
''')
    cfg = load_config(tmp_path / "c.toml")
    mesh = build_mesh(cfg)
    assert len(mesh.edge_sets["held"]) == N and len(mesh.vertex_sets["pulled"]) == N + 1
    check_sets(cfg, mesh)  # what build_model checks first: every set named exists
    from gelshell.bcs import build_constraints
    build_constraints(mesh, list(cfg.bcs))  # the clamp takes the edge set, the pull its vertices
    (tmp_path / "bad.toml").write_text((tmp_path / "c.toml").read_text()
                                       .replace('point = [4, 0, 0]', 'point = [5, 0, 0]'))
    with pytest.raises(ConfigError, match=r"bad\.toml: set\[1\] \('pulled'\): the "
                                          r"half_space selector selects no vertices"):
        build_mesh(load_config(tmp_path / "bad.toml"))


def test_info_with_a_config_prints_and_draws_each_set(tmp_path, capsys):
    from gelshell.cli import main
    from gelshell.io import write_mesh

    pts, tri = annulus(24, 2, 0.5, 1.0)
    write_mesh(tmp_path / "ring.stl", SurfaceMesh(pts, tri))
    (tmp_path / "c.toml").write_text('''
[geometry]
file = "ring.stl"
[[parts]]
thickness = 0.1
[[set]]
name = "hole"
type = "boundary_loop"
near = [0, 0, 0]
on = "edges"
[[set]]
name = "east"
type = "half_space"
point = [0, 0, 0]
normal = [1, 0, 0]
on = "triangles"
''')
    assert main(["info", str(tmp_path / "ring.stl"), "--config", str(tmp_path / "c.toml"),
                 "--pictures", str(tmp_path / "pics")]) == 0
    out = capsys.readouterr().out
    assert "c.toml: 72 vertices, 96 triangles, parts [0]" in out  # as the file: no patch
    assert "hole: 24 edges  [[set]]" in out
    assert "east: 48 triangles  [[set]]" in out  # half of 2 rings x 24 x 2 triangles
    assert sorted(p.name for p in (tmp_path / "pics").iterdir()) == \
        ["set_east.png", "set_hole.png"]


def test_info_with_a_config_on_a_broken_mesh_says_the_sets_are_not_made(tmp_path, capsys):
    """A mesh with errors gets no sets, and info says so instead of printing nothing."""
    from gelshell.cli import main
    from gelshell.io import write_mesh

    # three triangles on one edge: non-manifold, an error the validator cannot repair
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    write_mesh(tmp_path / "nm.obj", SurfaceMesh(pts, np.array([[0, 1, 2], [1, 0, 3],
                                                               [0, 1, 4]])))
    (tmp_path / "c.toml").write_text('[geometry]\nfile = "nm.obj"\n[[parts]]\n'
                                     'thickness = 0.1\n')
    assert main(["info", str(tmp_path / "nm.obj"), "--config", str(tmp_path / "c.toml"),
                 "--no-pictures"]) == 1
    assert "c.toml: not made (the mesh has errors)" in capsys.readouterr().out
