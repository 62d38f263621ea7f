"""Mesh file formats (gelshell.io): round trips, gmsh/Abaqus conventions, atomic writes, errors.

Every check compares against exact data: the written arrays (bit for bit where the format
stores float64), sets computed by hand for the hand-written Abaqus file, gmsh's own view of
the same model through :func:`extract_surface_mesh`, and closed-form areas.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

from gelshell import io
from gelshell.mesh import MeshError, SurfaceMesh

DATA = Path(__file__).parent / "data"


# ---------------------------------------------------------------------------- fixtures
def grid_mesh(nx: int = 6, ny: int = 5, seed: int = 0) -> SurfaceMesh:
    """A jittered, curved (nx x ny) grid patch with overlapping sets of every kind.

    Coordinates use all 53 bits, so a format that rounds them fails the exact comparisons.
    """
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0.0, 1.0, nx), np.linspace(0.0, 1.0, ny), indexing="ij")
    x, y = x.ravel(), y.ravel()
    pts = np.column_stack([x, y, 0.2 * np.sin(2.0 * x + y)]) + rng.normal(0, 1e-3, (nx * ny, 3))

    def v(i: int, j: int) -> int:
        return i * ny + j

    tri = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            tri += [[v(i, j), v(i + 1, j), v(i + 1, j + 1)],
                    [v(i, j), v(i + 1, j + 1), v(i, j + 1)]]
    tri = np.array(tri)
    left = np.array([[v(0, j), v(0, j + 1)] for j in range(ny - 1)])
    bottom = np.array([[v(i, 0), v(i + 1, 0)] for i in range(nx - 1)])
    left_top = left[-2:]  # overlaps "left" in two edges
    m = len(tri)
    return SurfaceMesh(
        pts, tri,
        vertex_sets={"left": np.unique(left), "bottom": np.unique(bottom),
                     "left_top": np.unique(left_top), "corner": [0, v(nx - 1, ny - 1)],
                     "no_vertices": []},
        edge_sets={"left": left, "bottom": bottom, "left_top": left_top},
        triangle_sets={"strip": np.arange(0, 8), "overlap": np.arange(6, 12),
                       "no_triangles": []},
        part=np.where(np.arange(m) % 3 == 0, 2, -1),
    )


def with_msh_part(mesh: SurfaceMesh) -> SurfaceMesh:
    """The part ids .msh can carry: the rank of each triangle's last dim-2 group."""
    part = np.zeros(mesh.n_triangles, np.int64)
    for rank, idx in enumerate(mesh.triangle_sets.values()):
        part[idx] = rank
    return mesh.replace(part=part)


def assert_same_sets(a: SurfaceMesh, b: SurfaceMesh) -> None:
    for kind in ("vertex_sets", "edge_sets", "triangle_sets"):
        sa, sb = getattr(a, kind), getattr(b, kind)
        assert set(sa) == set(sb), kind
        for k in sa:
            np.testing.assert_array_equal(sa[k], sb[k], err_msg=f"{kind}[{k!r}]")


def assert_same_mesh(a: SurfaceMesh, b: SurfaceMesh, part: bool = True) -> None:
    np.testing.assert_array_equal(a.points, b.points)  # exact: no rounding allowed
    np.testing.assert_array_equal(a.triangles, b.triangles)
    assert_same_sets(a, b)
    if part:
        np.testing.assert_array_equal(a.part, b.part)


def match_points(a: np.ndarray, b: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Index map p with b[p] == a (within tol); fails if a point has no partner."""
    from scipy.spatial import cKDTree

    d, p = cKDTree(b).query(a)
    assert d.max() <= tol, f"points moved by {d.max():.3g} > {tol}"
    assert len(np.unique(p)) == len(a)
    return p


# -------------------------------------------------------------------- vtu / vtk: exact
@pytest.mark.parametrize("ext", [".vtu", ".vtk"])
def test_vtk_family_round_trip_is_exact_with_fields(tmp_path: Path, ext: str) -> None:
    mesh = grid_mesh()
    rng = np.random.default_rng(1)
    pd = {"u": rng.normal(size=(mesh.n_vertices, 3)), "p": rng.random(mesh.n_vertices),
          "fixed": rng.random(mesh.n_vertices) > 0.5}
    cd = {"W+": rng.random(mesh.n_triangles), "F": rng.normal(size=(mesh.n_triangles, 3, 3)),
          "id": np.arange(mesh.n_triangles, dtype=np.int32)}
    path = tmp_path / f"m{ext}"
    io.write_mesh(path, mesh, point_data=pd, cell_data=cd)
    back, pd2, cd2 = io.read_mesh_with_data(path)
    assert_same_mesh(mesh, back)
    assert set(pd2) == set(pd) and set(cd2) == set(cd)
    for k in pd:
        np.testing.assert_array_equal(pd2[k], np.asarray(pd[k], dtype=pd2[k].dtype))
    np.testing.assert_array_equal(pd2["fixed"].astype(bool), pd["fixed"])
    np.testing.assert_array_equal(cd2["W+"], cd["W+"])
    np.testing.assert_array_equal(cd2["F"].reshape(-1, 3, 3), cd["F"])
    np.testing.assert_array_equal(cd2["id"], cd["id"])
    # the encoding is the documented one: ParaView sees masks and the part array
    raw = (meshio.vtu if ext == ".vtu" else meshio.vtk).read(path)
    assert [c.type for c in raw.cells] == ["triangle", "line"]
    np.testing.assert_array_equal(raw.point_data["vset:left"].astype(bool),
                                  np.isin(np.arange(mesh.n_vertices), mesh.vertex_sets["left"]))
    assert set(raw.cell_data) >= {"part", "tset:strip", "eset:left_top"}


@pytest.mark.parametrize("ext", [".vtu", ".vtk"])
def test_vtk_family_keeps_awkward_set_names_and_meshes_without_edge_sets(
        tmp_path: Path, ext: str) -> None:
    mesh = grid_mesh()
    names = ["wall (vessel)", "a/b:c%d", "ümlaut", "x y"]
    odd = SurfaceMesh(mesh.points, mesh.triangles,
                      vertex_sets={n: [i, i + 3] for i, n in enumerate(names)},
                      triangle_sets={n: [i] for i, n in enumerate(names)})
    path = tmp_path / f"odd{ext}"
    io.write_mesh(path, odd)
    back = io.read_mesh(path)
    assert_same_mesh(odd, back)
    assert back.edge_sets == {}


# ------------------------------------------------------------------------- gmsh .msh
def test_msh_round_trip_of_a_gmsh_convention_mesh_is_exact_and_plain(tmp_path: Path) -> None:
    mesh = with_msh_part(grid_mesh())
    path = tmp_path / "m.msh"
    io.write_mesh(path, mesh)
    assert_same_mesh(mesh, io.read_mesh(path))
    # every set fits the gmsh convention: the groups carry exactly the users' names
    names = set(meshio.gmsh.read(str(path)).field_data)
    assert names == {*mesh.vertex_sets, *mesh.edge_sets, *mesh.triangle_sets}


def test_msh_round_trip_of_any_mesh_is_exact(tmp_path: Path) -> None:
    base = grid_mesh()  # part ids that are not the rank of the dim-2 groups
    mesh = base.replace(
        vertex_sets={**base.vertex_sets, "left": [0], "strip": [1, 2]},  # differs / name clash
        edge_sets={**base.edge_sets, "alone": base.edge_sets["left"][:1],  # no vertex set
                   "strip": base.edge_sets["bottom"][:2]})  # name of a triangle set
    path = tmp_path / "m.msh"
    io.write_mesh(path, mesh)
    assert_same_mesh(mesh, io.read_mesh(path))
    names = set(meshio.gmsh.read(str(path)).field_data)
    assert {"gelshell:vertices:left", "gelshell:vertices:strip", "gelshell:edges:alone",
            "gelshell:edges:strip", "gelshell:part=2", "gelshell:part=-1"} <= names


def test_msh_write_refuses_names_it_cannot_represent(tmp_path: Path) -> None:
    mesh = grid_mesh()
    for bad in ('say "hi"', "gelshell:part=3"):
        with pytest.raises(io.MeshFormatError, match="gmsh physical name"):
            io.write_mesh(tmp_path / "a.msh", mesh.replace(triangle_sets={bad: [0]}))
    with pytest.raises(io.MeshFormatError, match=r"\.vtu"):
        io.write_mesh(tmp_path / "c.msh", mesh, point_data={"p": np.zeros(mesh.n_vertices)})
    assert not list(tmp_path.iterdir())  # nothing written, not even a temporary file


@pytest.fixture(scope="module")
def gmsh_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[SurfaceMesh, dict[str, Path]]:
    """A two-square gmsh model with overlapping and unnamed physical groups, written by gmsh
    in MSH 2.2 and 4.1, ASCII and binary, and gmsh's own extraction of it."""
    from gelshell.geometry._gmsh import extract_surface_mesh, gmsh_session

    folder = tmp_path_factory.mktemp("gmsh")
    files = {}
    with gmsh_session() as gmsh:
        occ = gmsh.model.occ
        r1, r2 = occ.addRectangle(0, 0, 0, 1, 1), occ.addRectangle(1, 0, 0, 1, 1)
        occ.fragment([(2, r1)], [(2, r2)])
        occ.synchronize()
        m = gmsh.model
        m.addPhysicalGroup(2, [1], name="left")
        m.addPhysicalGroup(2, [1, 2], name="all")  # overlaps "left"
        m.addPhysicalGroup(1, [4], name="edge")
        m.addPhysicalGroup(1, [4, 1], name="edges")  # overlaps "edge"
        m.addPhysicalGroup(1, [7], tag=77)  # unnamed
        m.addPhysicalGroup(0, [1], name="corner")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        m.mesh.generate(2)
        ref = extract_surface_mesh(gmsh)
        for version in ("2.2", "4.1"):
            for binary in (0, 1):
                gmsh.option.setNumber("Mesh.MshFileVersion", float(version))
                gmsh.option.setNumber("Mesh.Binary", binary)
                f = folder / f"g{version}_{binary}.msh"
                files[f"{version}-{'bin' if binary else 'ascii'}"] = f
                gmsh.write(str(f))
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.option.setNumber("Mesh.SaveAll", 1)
        files["4.1-saveall"] = folder / "saveall.msh"
        gmsh.write(str(files["4.1-saveall"]))
        gmsh.option.setNumber("Mesh.SaveAll", 0)
        m.mesh.setOrder(2)
        files["order2"] = folder / "order2.msh"
        gmsh.write(str(files["order2"]))
    return ref, files


@pytest.mark.parametrize("version", ["2.2-ascii", "2.2-bin", "4.1-ascii", "4.1-bin"])
def test_msh_from_gmsh_reads_as_extract_surface_mesh(gmsh_files, version: str) -> None:
    ref, files = gmsh_files
    back = io.read_mesh(files[version])
    # gmsh saved only the nodes of the groups' elements, in tag order: same numbering
    assert back.n_vertices == ref.n_vertices
    if version.endswith("ascii"):  # gmsh prints 16 significant digits (%.16g), not 17
        np.testing.assert_array_max_ulp(back.points, ref.points, maxulp=2)
        back = back.replace(points=ref.points)
    assert_same_mesh(ref, back)
    assert set(back.triangle_sets) == {"left", "all"} and "group1_77" in back.edge_sets
    # the overlap is real: "all" is every triangle, "left" half of them
    assert len(back.triangle_sets["all"]) == back.n_triangles
    assert 0 < len(back.triangle_sets["left"]) < back.n_triangles
    assert np.allclose(back.points[back.vertex_sets["edge"], 0], 0.0)  # the curve x = 0


def test_msh_limits_give_clear_errors(gmsh_files) -> None:
    _, files = gmsh_files
    with pytest.raises(io.MeshFormatError, match="MSH 2.2") as e:
        io.read_mesh(files["4.1-saveall"])
    assert str(files["4.1-saveall"]) in str(e.value)
    with pytest.raises(io.MeshFormatError, match="no triangles.*triangle6"):
        io.read_mesh(files["order2"])


def test_msh_written_by_gelshell_opens_in_gmsh_with_its_groups(tmp_path: Path) -> None:
    from gelshell.geometry._gmsh import gmsh_session

    mesh = with_msh_part(grid_mesh())
    path = tmp_path / "ours.msh"
    io.write_mesh(path, mesh)
    with gmsh_session() as gmsh:
        gmsh.open(str(path))
        m = gmsh.model
        tags, coords, _ = m.mesh.getNodes()
        xyz = np.asarray(coords).reshape(-1, 3)[np.argsort(tags)]
        np.testing.assert_array_equal(xyz, mesh.points)
        got = {}
        for dim, ptag in m.getPhysicalGroups():
            nodes = set()
            for ent in m.getEntitiesForPhysicalGroup(dim, ptag):
                _, _, enodes = m.mesh.getElements(dim, int(ent))
                k = dim + 1
                nodes |= {tuple(sorted(r)) for r in np.asarray(enodes[0]).reshape(-1, k) - 1}
            got[(dim, m.getPhysicalName(dim, ptag))] = nodes
    want = {(2, k): {tuple(sorted(t)) for t in mesh.triangles[v]}
            for k, v in mesh.triangle_sets.items()}
    want |= {(1, k): {tuple(p) for p in v} for k, v in mesh.edge_sets.items()}
    want |= {(0, "corner"): {(i,) for i in mesh.vertex_sets["corner"]}}
    # empty groups exist only as names, gmsh lists no elements for them
    assert {k: v for k, v in got.items() if v} == {k: v for k, v in want.items() if v}


def test_msh2_copies_of_a_triangle_merge_only_across_groups(tmp_path: Path) -> None:
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    tri = np.array([[0, 1, 2], [0, 1, 2], [1, 3, 2], [1, 3, 2]])
    # records of the triangles A, A, B, B with their groups (1 = a, 2 = b)
    cases = {"ab-aa": ([1, 2, 1, 1], [[0, 1, 2], [1, 3, 2], [1, 3, 2]], [0, 1, 2], [0]),
             "ab-ba": ([1, 2, 2, 1], [[0, 1, 2], [1, 3, 2]], [0, 1], [0, 1])}
    for case, (phys, tri_expected, a_expected, b_expected) in cases.items():
        mm = meshio.Mesh(pts, [("triangle", tri)], field_data={"a": [1, 2], "b": [2, 2]},
                         cell_data={"gmsh:physical": [np.array(phys)],
                                    "gmsh:geometrical": [np.array([1, 1, 1, 1])]})
        path = tmp_path / f"{case}.msh"
        meshio.gmsh.write(str(path), mm, fmt_version="2.2", binary=False)
        back = io.read_mesh(path)
        # [a, b] is one triangle in both groups; [a, a] a genuine duplicate, kept for
        # validation to report
        np.testing.assert_array_equal(back.triangles, tri_expected)
        np.testing.assert_array_equal(back.triangle_sets["a"], a_expected)
        np.testing.assert_array_equal(back.triangle_sets["b"], b_expected)


# ------------------------------------------------------------------------ Abaqus .inp
def test_inp_round_trip_is_exact(tmp_path: Path) -> None:
    mesh = grid_mesh()
    path = tmp_path / "m.inp"
    io.write_mesh(path, mesh)
    assert_same_mesh(mesh, io.read_mesh(path))
    # what Abaqus sees: shells S3, line elements T3D2 carrying the edge sets, part ELSETs
    text = path.read_text()
    assert "*ELEMENT, TYPE=S3\n" in text and "*ELEMENT, TYPE=T3D2\n" in text
    assert "*ELSET, ELSET=GELSHELL_PART_M1\n" in text and "ELSET=GELSHELL_PART_2\n" in text
    # without gelshell's comments it is a plain Abaqus file: all ELSETs are sets, part 0
    plain = tmp_path / "plain.inp"
    plain.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("**")))
    back = io.read_mesh(plain)
    assert not back.part.any()
    np.testing.assert_array_equal(back.triangle_sets["GELSHELL_PART_2"],
                                  np.nonzero(mesh.part == 2)[0])
    assert "no_triangles" in back.triangle_sets and "left" in back.edge_sets


def test_inp_read_of_hand_written_file_with_meshio_pitfalls() -> None:
    back = io.read_mesh(DATA / "plate_sets.inp")
    np.testing.assert_array_equal(back.points[5], [2.0, 1.0, 0.5])
    # two triangles, then the quad (2, 5, 6, 3) split into (2, 5, 6), (2, 6, 3) (1-based)
    np.testing.assert_array_equal(back.triangles, [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    assert back.area == pytest.approx(1.0 + np.hypot(1.0, 0.5))  # unit square + tilted square
    t = {k: v.tolist() for k, v in back.triangle_sets.items()}
    assert t == {"TRIS": [0, 1], "QUADS": [2, 3], "ALL_SHELLS": [0, 1, 2, 3], "MIXED": [1],
                 "BOTH": [0, 1, 2, 3], "NOTHING": []}
    e = {k: v.tolist() for k, v in back.edge_sets.items()}
    assert e == {"BOTTOM": [[0, 1], [1, 4]], "MIXED": [[4, 5]]}
    v = {k: v.tolist() for k, v in back.vertex_sets.items()}
    assert v == {"ALLN": [0, 1, 2, 3, 4, 5], "CORNERS": [0, 5], "EVEN": [1, 3, 5],
                 "QUAD_NODES": [1, 2, 4, 5], "SOME": [0, 2, 5]}


@pytest.mark.parametrize("snippet, message", [
    ("*Node\n 7, 3., 0., 0.\n", "second \\*NODE"),
    ("*Include, input=other.inp\n", "INCLUDE"),
    ("*Nset, nset=CORNERS\n 2\n", "CORNERS.*defined twice"),
    ("*Elset, elset=TRIS\n 1\n", "TRIS.*defined twice"),
])
def test_inp_constructs_meshio_misreads_are_errors(tmp_path: Path, snippet: str,
                                                   message: str) -> None:
    path = tmp_path / "bad.inp"
    path.write_text((DATA / "plate_sets.inp").read_text() + snippet)
    with pytest.raises(io.MeshFormatError, match=message) as e:
        io.read_mesh(path)
    assert str(path) in str(e.value)


def test_inp_write_refuses_names_abaqus_rejects(tmp_path: Path) -> None:
    mesh = grid_mesh()
    with pytest.raises(io.MeshFormatError, match="valid Abaqus name"):
        io.write_mesh(tmp_path / "a.inp", mesh.replace(vertex_sets={"two words": [0]}))
    with pytest.raises(io.MeshFormatError, match="case-insensitive"):
        io.write_mesh(tmp_path / "b.inp", mesh.replace(triangle_sets={"Top": [0], "TOP": [1]}))


# ------------------------------------------------------------- geometry-only formats
@pytest.mark.parametrize("ext", [".stl", ".obj", ".ply"])
def test_geometry_formats_round_trip(tmp_path: Path, ext: str,
                                     caplog: pytest.LogCaptureFixture) -> None:
    mesh = grid_mesh()
    path = tmp_path / f"m{ext}"
    with caplog.at_level(logging.WARNING, logger="gelshell.io"):
        io.write_mesh(path, mesh)
    assert any("geometry only" in r.message for r in caplog.records)
    back = io.read_mesh(path)
    assert back.vertex_sets == {} and back.edge_sets == {} and back.triangle_sets == {}
    # STL stores triangles as corner coordinates: vertices come back renumbered
    p = match_points(mesh.points, back.points)  # exact coordinates (tol 0)
    np.testing.assert_array_equal(back.triangles, p[mesh.triangles])


def test_binary_stl_and_obj_quads_from_other_tools(tmp_path: Path,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    mesh = grid_mesh()
    stl = tmp_path / "b.stl"
    meshio.stl.write(str(stl), meshio.Mesh(mesh.points, [("triangle", mesh.triangles)]),
                     binary=True)
    back = io.read_mesh(stl)
    p = match_points(mesh.points, back.points, tol=1e-7)  # float32 in binary STL
    np.testing.assert_array_equal(back.triangles, p[mesh.triangles])
    # a 3 x 2 grid of unit quads in the plane z = 1: 12 triangles, area exactly 6
    x, y = np.meshgrid(np.arange(4.0), np.arange(3.0), indexing="ij")
    pts = np.column_stack([x.ravel(), y.ravel(), np.ones(12)])
    quads = np.array([[i * 3 + j, (i + 1) * 3 + j, (i + 1) * 3 + j + 1, i * 3 + j + 1]
                      for i in range(3) for j in range(2)])
    obj = tmp_path / "q.obj"
    meshio.obj.write(str(obj), meshio.Mesh(pts, [("quad", quads)]))
    with caplog.at_level(logging.WARNING, logger="gelshell.io"):
        q = io.read_mesh(obj)
    assert any("split 6 quads" in r.message for r in caplog.records)
    assert q.n_triangles == 12 and q.area == 6.0
    assert np.allclose(q.triangle_normals, [0, 0, 1])  # orientation of the quads kept


def test_vtu_quads_carry_their_sets_to_both_halves(tmp_path: Path) -> None:
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    mm = meshio.Mesh(pts, [("quad", np.array([[0, 1, 2, 3]])), ("triangle", np.array([[1, 4, 2]]))],
                     cell_data={"tset:q": [np.array([1], np.uint8), np.array([0], np.uint8)],
                                "part": [np.array([7]), np.array([3])]})
    path = tmp_path / "q.vtu"
    meshio.vtu.write(str(path), mm)
    back = io.read_mesh(path)
    np.testing.assert_array_equal(back.triangles, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    np.testing.assert_array_equal(back.triangle_sets["q"], [0, 1])
    np.testing.assert_array_equal(back.part, [7, 7, 3])
    assert back.area == pytest.approx(1.5, abs=1e-15)


# ------------------------------------------------------------------------ time series
def test_pvd_series_is_readable_and_complete(tmp_path: Path) -> None:
    mesh = grid_mesh()
    times = [0.0, 0.25, 1.0]
    pvd = tmp_path / "out" / "run.pvd"
    with io.TimeSeriesWriter(pvd) as ts:
        for k, t in enumerate(times):
            ts.write(t, mesh, point_data={"p": np.full(mesh.n_vertices, 1.0 - t)},
                     cell_data={"step": np.full(mesh.n_triangles, k)})
            # the .pvd is complete after every step, not only at close
            assert len(ET.parse(pvd).getroot().findall("./Collection/DataSet")) == k + 1
        with pytest.raises(ValueError, match="does not increase"):
            ts.write(0.5, mesh)
    with pytest.raises(ValueError, match="closed"):
        ts.write(2.0, mesh)
    root = ET.parse(pvd).getroot()
    assert root.get("type") == "Collection"
    ds = root.findall("./Collection/DataSet")
    assert [float(d.get("timestep")) for d in ds] == times
    assert [d.get("file") for d in ds] == ["run_00000.vtu", "run_00001.vtu", "run_00002.vtu"]
    for k, d in enumerate(ds):
        back, pd, cd = io.read_mesh_with_data(pvd.parent / d.get("file"))
        assert_same_mesh(mesh, back)
        np.testing.assert_array_equal(pd["p"], 1.0 - times[k])
        np.testing.assert_array_equal(cd["step"], k)
    # a restart continues the series; sets=False writes geometry and fields only
    with io.TimeSeriesWriter(pvd, append=True, sets=False) as ts:
        assert [t for t, _ in ts.steps] == times
        assert ts.write(2.0, mesh, point_data={"p": np.zeros(mesh.n_vertices)}).name == \
            "run_00003.vtu"
    last = io.read_mesh(pvd.parent / "run_00003.vtu")
    np.testing.assert_array_equal(last.points, mesh.points)
    assert last.vertex_sets == {} and last.triangle_sets == {} and not last.part.any()
    ds = ET.parse(pvd).getroot().findall("./Collection/DataSet")
    assert [float(d.get("timestep")) for d in ds] == times + [2.0]
    assert sorted(p.name for p in pvd.parent.iterdir()) == \
        ["run.pvd"] + [f"run_{k:05d}.vtu" for k in range(4)]


def test_read_series_lists_existing_steps_and_tolerates_a_bad_pvd(tmp_path: Path) -> None:
    mesh = grid_mesh()
    pvd = tmp_path / "f.pvd"
    assert io.read_series(pvd) == []  # no series yet
    with io.TimeSeriesWriter(pvd) as ts:
        for t in (0.0, 1.0, 2.5):
            ts.write(t, mesh)
    assert io.read_series(pvd) == ts.steps == [(0.0, tmp_path / "f_00000.vtu"),
                                               (1.0, tmp_path / "f_00001.vtu"),
                                               (2.5, tmp_path / "f_00002.vtu")]
    (tmp_path / "f_00001.vtu").unlink()  # a step file that is gone is left out
    assert [t for t, _ in io.read_series(pvd)] == [0.0, 2.5]
    pvd.write_text("<VTKFile><Collection><DataSet timestep=")  # interrupted by hand
    assert io.read_series(pvd) == []
    assert io.read_series(tmp_path) == []  # a folder is not a series


def test_register_format_refuses_a_second_owner_of_an_extension() -> None:
    fmt = io.FORMATS[".vtu"]
    with pytest.raises(ValueError, match="already registered"):
        io.register_format(".vtu", fmt)
    with pytest.raises(ValueError, match="lower case"):
        io.register_format(".VTU", fmt)
    io.register_format(".vtu", fmt, replace=True)  # the same record again: no change
    assert io.FORMATS[".vtu"] is fmt and list(io.FORMATS)[0] == ".vtu"


def test_failed_writes_leave_previous_files_intact(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    mesh = grid_mesh()
    path = tmp_path / "m.vtu"
    io.write_mesh(path, mesh)
    before = path.read_bytes()
    pvd = tmp_path / "s.pvd"
    ts = io.TimeSeriesWriter(pvd)
    ts.write(0.0, mesh)
    pvd_before = pvd.read_bytes()
    real_write = meshio.vtu.write

    def crash(filename, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        real_write(filename, *args, **kwargs)
        with open(filename, "r+b") as fh:  # half-written file, then the crash
            fh.truncate(100)
        raise OSError("disk full")

    monkeypatch.setattr(meshio.vtu, "write", crash)
    with pytest.raises(OSError, match="disk full"):
        io.write_mesh(path, mesh.replace(points=mesh.points * 2.0))
    with pytest.raises(OSError, match="disk full"):
        ts.write(1.0, mesh)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert_same_mesh(mesh, io.read_mesh(path))
    assert pvd.read_bytes() == pvd_before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu", "s.pvd", "s_00000.vtu"]
    # the series goes on after the failure
    ts.write(1.0, mesh)
    assert len(ET.parse(pvd).getroot().findall("./Collection/DataSet")) == 2


# ----------------------------------------------------------------------------- errors
def test_no_triangles_unknown_extension_and_missing_file(tmp_path: Path) -> None:
    lines = tmp_path / "lines.vtu"
    meshio.vtu.write(str(lines), meshio.Mesh(np.eye(3), [("line", np.array([[0, 1], [1, 2]]))]))
    with pytest.raises(io.MeshFormatError, match="no triangles") as e:
        io.read_mesh(lines)
    assert str(lines) in str(e.value)
    for action in (lambda p: io.read_mesh(p), lambda p: io.write_mesh(p, grid_mesh())):
        with pytest.raises(MeshError, match=r"unknown mesh format '\.xyz'.*\.vtu, \.vtk, \.msh"):
            action(tmp_path / "m.xyz")
    missing = tmp_path / "missing.msh"
    with pytest.raises(FileNotFoundError) as e2:
        io.read_mesh(missing)
    assert isinstance(e2.value, MeshError) and str(e2.value) == f"{missing}: no such mesh file"
    assert io.supported_extensions() == [".vtu", ".vtk", ".msh", ".inp", ".stl", ".obj", ".ply"]


@pytest.mark.parametrize("ext", list(io.FORMATS))
def test_corrupt_file_is_a_one_line_mesh_error(tmp_path: Path, ext: str) -> None:
    rng = np.random.default_rng(7)
    for k, data in enumerate([rng.bytes(4096), b"", b"not a mesh, 1, 2\n" * 20]):
        path = tmp_path / f"junk{k}{ext}"
        path.write_bytes(data)
        with pytest.raises(MeshError) as e:
            io.read_mesh(path)
        assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_bad_fields_are_rejected_before_writing(tmp_path: Path) -> None:
    mesh = grid_mesh()
    with pytest.raises(ValueError, match="needs \\(40, ...\\)"):
        io.write_mesh(tmp_path / "a.vtu", mesh, cell_data={"w": np.zeros(mesh.n_vertices)})
    with pytest.raises(ValueError, match="reserved"):
        io.write_mesh(tmp_path / "a.vtu", mesh, point_data={"vset:x": np.zeros(mesh.n_vertices)})
    with pytest.raises(ValueError, match="reserved"):
        io.write_mesh(tmp_path / "a.vtu", mesh, cell_data={"part": np.zeros(mesh.n_triangles)})
    assert not list(tmp_path.iterdir())
