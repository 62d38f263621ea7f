"""gmsh .msh: read MSH 2.2 and 4.x (physical groups -> named sets), write MSH 2.2 ASCII.

gmsh .msh (read): dim-0 physical groups -> vertex sets; dim-1 groups -> edge sets *and* a
vertex set of the same name (their vertices); dim-2 groups -> triangle sets, and the part id
of a triangle is the rank (in tag order) of the last dim-2 group that holds it, 0 if none; the
same rules as :func:`gelshell.geometry._gmsh.extract_surface_mesh`. gmsh writes an element once
per physical group in MSH 2; such copies (same nodes, same entity, different group) are read
as one triangle in several sets. Unnamed groups are called ``group{dim}_{tag}``.

gmsh .msh (write, MSH 2.2 ASCII): triangle sets -> dim-2 groups (overlapping sets as MSH 2
copies, as gmsh does), edge sets -> dim-1 groups of line elements, vertex sets -> dim-0 groups
of vertex elements, except a vertex set equal to the vertices of the edge set of its name
(implied by that group). What the gmsh convention cannot say gets a group with a reserved
``gelshell:`` name, so that every mesh round-trips exactly (generated meshes need none):
``gelshell:edges:NAME`` (dim 1: an edge set alone, without the vertex set the convention
implies), ``gelshell:vertices:NAME`` (dim 0: a vertex set whose name a group of another
dimension holds, or that differs from the vertices of its edge set), ``gelshell:part=K``
(dim 2: the triangles of part K, written only when the part ids are not the rank rule above).
The reader understands these names. Elementary tags group elements of equal membership, so
that gmsh itself reads the groups correctly.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from ..mesh import SurfaceMesh
from ._common import MeshFormatError, _meshio, _no_fields, _Read, _sort_cells, _surface
from ._registry import Format, register_format

log = logging.getLogger(__name__)

_DIM = {"vertex": 0, "line": 1, "triangle": 2, "quad": 2}
#: gelshell's physical-group names for what the gmsh convention cannot say (module docstring)
_MSH_PREFIX = "gelshell:"
_MSH_SPECIAL = re.compile(r"gelshell:(vertices:|edges:|part=)(.+)\Z")


def _msh_special(name: str) -> tuple[str | None, str]:
    """(kind, set name or part id) of a gelshell group name; (None, name) for others."""
    m = _MSH_SPECIAL.match(name)
    if m is None or (m.group(1) == "part=" and not re.fullmatch(r"-?\d+", m.group(2))):
        return None, name
    return m.group(1), m.group(2)


def _read_msh(path: Path) -> _Read:
    try:
        mm = _meshio().gmsh.read(str(path))
    except ValueError as exc:
        if "gmsh:physical" not in str(exc):
            raise
        raise MeshFormatError(
            f"{path}: meshio 5.3.5 cannot read an MSH 4 file in which some entities have no "
            "physical group (saved with Mesh.SaveAll=1); save it as MSH 2.2 or save only the "
            "physical groups") from exc
    c = _sort_cells(path, mm)
    field = {str(k): (int(v[0]), int(v[1])) for k, v in mm.field_data.items()}
    # groups: (dim, tag) -> name, from $PhysicalNames and from tags used without a name
    groups: dict[tuple[int, int], str] = {(d, t): k for k, (t, d) in field.items()}
    ncell = int(c.offsets[-1])
    block = np.repeat(np.arange(len(c.block_type)), np.diff(c.offsets))
    dim = np.array([_DIM.get(t, -1) for t in c.block_type], np.int64)[block]  # (ncell,)
    phys = None
    if "gmsh:physical" in mm.cell_data:
        phys = np.concatenate([np.asarray(b, np.int64).reshape(-1)
                               for b in mm.cell_data["gmsh:physical"]])
        for d, t in set(zip(dim[phys > 0].tolist(), phys[phys > 0].tolist())):
            groups.setdefault((d, t), f"group{d}_{t}")
    geom = (np.concatenate([np.asarray(b, np.int64).reshape(-1)
                            for b in mm.cell_data["gmsh:geometrical"]])
            if "gmsh:geometrical" in mm.cell_data else np.zeros(ncell, np.int64))
    order = sorted(groups)  # (dim, tag) order, as extract_surface_mesh
    member = np.zeros((ncell, len(order)), bool)  # (ncell, n_groups)
    # MSH 4: meshio lists the elements of every named group per block in cell_sets (an
    # entity may be in several groups); MSH 2: one physical tag per element record.
    use_sets = any(k in mm.cell_sets for k in field)
    for j, (d, t) in enumerate(order):
        name = groups[(d, t)]
        if use_sets and name in mm.cell_sets and field.get(name) == (t, d):
            for b, local in enumerate(mm.cell_sets[name]):
                if local is not None and len(local):
                    member[c.offsets[b] + np.asarray(local, np.int64), j] = True
        elif phys is not None:
            member[:, j] = (phys == t) & (dim == d)
    tri_member = member[c.tri_src]
    triangles, keep, tri_member = _merge_msh2_copies(c.triangles, geom[c.tri_src], tri_member)
    if len(keep) < len(c.triangles):
        log.info("%s: merged %d triangle records that repeat a triangle for another "
                 "physical group", path, len(c.triangles) - len(keep))
    vsets: dict[str, np.ndarray] = {}
    esets: dict[str, np.ndarray] = {}
    tsets: dict[str, np.ndarray] = {}
    explicit_vsets: dict[str, np.ndarray] = {}
    part = np.zeros(len(triangles), np.int64)
    part_groups = False
    rank = 0
    for j, (d, t) in enumerate(order):
        name = groups[(d, t)]
        kind, value = _msh_special(name)
        if d == 0:
            vertices = np.unique(c.vertices[member[c.vertex_src, j]])
            if kind == "vertices:":
                explicit_vsets[value] = vertices
            else:
                vsets[name] = vertices
        elif d == 1:
            pairs = c.lines[member[c.line_src, j]]
            if kind == "edges:":  # an edge set alone, without the implied vertex set
                esets[value] = pairs
            else:
                esets[name] = pairs
                vsets[name] = np.unique(pairs)
        elif d == 2:
            idx = np.nonzero(tri_member[:, j])[0]
            if kind == "part=":
                if not part_groups:
                    part[:] = 0
                    part_groups = True
                part[idx] = int(value)
                continue
            tsets[name] = idx
            if not part_groups:
                part[idx] = rank
            rank += 1
    vsets.update(explicit_vsets)
    mesh = _surface(path, mm.points, triangles, vertex_sets=vsets, edge_sets=esets,
                    triangle_sets=tsets, part=part)
    return _Read(mesh, {}, {})


def _merge_msh2_copies(tri: np.ndarray, geom: np.ndarray,
                       member: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge records of one triangle written once per physical group (MSH 2 convention).

    Records with the same nodes (same order) and the same elementary tag are copies. A run of
    copies stands for as many triangles as the largest number of records of any one group
    (records without a group count as a group of their own): records ``[g1, g2]`` are one
    triangle in both groups, ``[g1, g1]`` two triangles (a genuine duplicate, for validation
    to report). Returns the kept triangles (m', 3), their record indices (m',) (first-record
    order) and their merged membership (m', n_groups).
    """
    if len(tri) == 0:
        return tri, np.zeros(0, np.int64), member
    key = np.column_stack([tri, geom])
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if counts.max() == 1:
        return tri, np.arange(len(tri)), member
    # (record, label) pairs; label n_groups stands for "no group"
    rec, lab = np.nonzero(np.column_stack([member, ~member.any(axis=1)]))
    run = inv[rec]
    o = np.lexsort((rec, lab, run))
    rec, lab, run = rec[o], lab[o], run[o]
    first = np.ones(len(rec), bool)
    first[1:] = (run[1:] != run[:-1]) | (lab[1:] != lab[:-1])
    pos = np.arange(len(rec))
    k = pos - np.maximum.accumulate(np.where(first, pos, 0))  # rank in (run, label)
    # the k-th records of every label of a run make up its k-th triangle
    _, copy = np.unique(np.column_stack([run, k]), axis=0, return_inverse=True)
    copy = copy.reshape(-1)
    n_copies = int(copy.max()) + 1
    rep = np.full(n_copies, len(tri), np.int64)
    np.minimum.at(rep, copy, rec)
    merged = np.zeros((n_copies, member.shape[1] + 1), bool)
    merged[copy, lab] = True
    o = np.argsort(rep)
    return tri[rep[o]], rep[o], merged[o, :-1]


def _signature_tags(member: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    """(k,) elementary tags 1.. grouping rows of equal membership (and equal ``extra``)."""
    key = member.astype(np.int64)
    if extra is not None:
        key = np.column_stack([extra, key])
    if key.shape[1] == 0:
        return np.ones(len(key), np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    return inv.reshape(-1).astype(np.int64) + 1


def _msh_groups(mesh: SurfaceMesh) -> list[tuple[int, str, np.ndarray]]:
    """The physical groups that hold ``mesh`` exactly: (dim, name, members) in tag order.

    Members are triangle indices (dim 2), (k, 2) vertex pairs (dim 1) or vertex indices
    (dim 0). Sets the gmsh convention can hold get their own name; the others get a
    ``gelshell:`` name (module docstring), and so do part ids that the rank rule misses.
    """
    groups: list[tuple[int, str, np.ndarray]] = []
    for name, idx in mesh.triangle_sets.items():
        groups.append((2, name, np.asarray(idx)))
    rank_part = np.zeros(mesh.n_triangles, np.int64)
    for rank, idx in enumerate(mesh.triangle_sets.values()):
        rank_part[idx] = rank
    if not np.array_equal(rank_part, mesh.part):
        for k in np.unique(mesh.part):
            groups.append((2, f"{_MSH_PREFIX}part={int(k)}", np.nonzero(mesh.part == k)[0]))
    plain_edges = set()
    for name, pairs in mesh.edge_sets.items():
        # a plain line group implies the vertex set of its name: only if there is one
        if name in mesh.triangle_sets or name not in mesh.vertex_sets:
            groups.append((1, f"{_MSH_PREFIX}edges:{name}", np.asarray(pairs)))
        else:
            groups.append((1, name, np.asarray(pairs)))
            plain_edges.add(name)
    for name, v in mesh.vertex_sets.items():
        if name in plain_edges:
            if np.array_equal(v, mesh.edge_set_vertices(name)):
                continue  # implied by the line group
            groups.append((0, f"{_MSH_PREFIX}vertices:{name}", np.asarray(v)))
        elif name in mesh.triangle_sets:
            groups.append((0, f"{_MSH_PREFIX}vertices:{name}", np.asarray(v)))
        else:
            groups.append((0, name, np.asarray(v)))
    return groups


def _check_msh(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    """Set names must be gmsh physical names and not look like gelshell's own ones."""
    _no_fields(".msh", pd, cd)
    for name in [*mesh.triangle_sets, *mesh.edge_sets, *mesh.vertex_sets]:
        if '"' in name or "\n" in name or name.startswith(_MSH_PREFIX):
            raise MeshFormatError(f"{path}: set name {name!r} cannot be a gmsh physical name "
                                  f"(no '\"', no line break, no {_MSH_PREFIX!r} prefix)")


def _write_msh(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    meshio = _meshio()
    groups = _msh_groups(mesh)
    field: dict[str, np.ndarray] = {}
    cells: list[tuple[str, np.ndarray]] = []
    phys: list[np.ndarray] = []
    geom: list[np.ndarray] = []
    for dim in (0, 1, 2):
        mine = [(name, mem) for d, name, mem in groups if d == dim]
        for j, (name, _) in enumerate(mine):
            field[name] = np.array([j + 1, dim])
        if dim == 0:
            items, key_of = np.arange(mesh.n_vertices), (lambda mem: mem)
        elif dim == 1:
            allp = [mem for _, mem in mine if len(mem)]
            items = np.unique(np.concatenate(allp), axis=0) if allp else np.zeros((0, 2), int)
            key = items[:, 0] * mesh.n_vertices + items[:, 1]

            def key_of(mem: np.ndarray, key: np.ndarray = key) -> np.ndarray:
                return np.searchsorted(key, mem[:, 0] * mesh.n_vertices + mem[:, 1])
        else:
            items, key_of = np.asarray(mesh.triangles), (lambda mem: mem)
        member = np.zeros((len(items), len(mine)), bool)  # (items, groups of this dim)
        for j, (_, mem) in enumerate(mine):
            if len(mem):
                member[key_of(mem), j] = True
        extra = None
        if dim == 2:  # triangles in no group are written once, with physical tag 0
            member = np.column_stack([member, ~member.any(axis=1)])
            extra = np.unique(mesh.part, return_inverse=True)[1].reshape(-1)
        # one record per (item, group), sorted by item: the first records keep the order
        rec, grp = np.nonzero(member)
        if len(rec) == 0:
            continue
        cells.append((("vertex", "line", "triangle")[dim],
                      items[rec].reshape(len(rec), -1)))
        phys.append(np.where(grp < len(mine), grp + 1, 0))
        geom.append(_signature_tags(member, extra)[rec])
    mm = meshio.Mesh(np.asarray(mesh.points), cells, field_data=field,
                     cell_data={"gmsh:physical": [np.asarray(p, np.int32) for p in phys],
                                "gmsh:geometrical": [np.asarray(g, np.int32) for g in geom]})
    meshio.gmsh.write(str(path), mm, fmt_version="2.2", binary=False)


register_format(".msh", Format("gmsh", _read_msh, _write_msh, _check_msh, True, False))
