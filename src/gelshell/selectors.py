"""Named sets defined by geometry: selectors (arrays in, index arrays out) and the [[set]]
tables of a configuration that use them.

A mesh file without named sets (an STL scan, an OBJ from a CAD tool) cannot otherwise get
a fixed region, a loaded ring or a tie master, and the sets a built-in device ships are not
always the ones a study needs. A [[set]] table names one set and says how to find it; the
sets are added to the mesh (as :class:`~gelshell.mesh.SurfaceMesh` vertex, edge or triangle
sets, the representation every condition already reads) before anything else uses them, so
boundary conditions, loads, ties and monitors need no new code. docs/config.md#named-sets
gives the syntax.

Selectors (pure functions, no mesh type; shapes stated):

* :func:`in_box`, :func:`half_space`, :func:`slab`, :func:`near_point`,
  :func:`near_polyline`: ``(k, 3)`` query points -> sorted indices into them of the points
  that satisfy the predicate. Boundaries are inclusive within ``tol`` (a point exactly on
  a plane is in), so a box written on the rim's coordinates catches the rim.
* :func:`facing`: ``(k, 3)`` unit normals -> indices of those within a cone around a
  direction.
* :func:`nearest_loop`: the boundary loop (of :attr:`SurfaceMesh.boundary_loops`) with the
  boundary vertex nearest a point: a hole or a rim picked by clicking near it.
* :func:`vertex_normals`: angle-weighted vertex normals (also the offset's normals,
  :mod:`gelshell.geometry.offset`).
* conversions between kinds: :func:`vertices_of_triangles`, :func:`triangles_within`,
  :func:`edges_within`.

What a geometric selector tests, by the kind of set made (``on``): a vertex set tests the
vertices, a triangle set the triangle centroids (for ``normal``: the triangle normals), an
edge set keeps the mesh edges whose two ends are selected vertices (with
``boundary = true``: only boundary edges, what a line load or a symmetry plane wants).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .schema import ConfigError, _fmt, _keys, _num, _str, _table, _vec3

log = logging.getLogger(__name__)

__all__ = ["in_box", "half_space", "slab", "near_point", "near_polyline", "facing",
           "nearest_loop", "vertex_normals", "vertices_of_triangles", "triangles_within",
           "edges_within", "SetDefinition", "SET_TYPES", "set_from_config", "define_sets",
           "tolerance"]


# --------------------------------------------------------------------------- selectors
def tolerance(points: np.ndarray) -> float:
    """The inclusion tolerance of the selectors on a mesh: 1e-9 x its bounding-box
    diagonal (the validator's duplicate tolerance), so round-off in a file's coordinates
    does not decide membership."""
    p = np.asarray(points, float)
    return 1e-9 * float(np.linalg.norm(p.max(0) - p.min(0))) if len(p) else 0.0


def _unit(v: Sequence[float], what: str) -> np.ndarray:
    n = np.asarray(v, float)
    length = float(np.linalg.norm(n))
    if not length > 0:
        raise ValueError(f"{what} must not be the zero vector")
    return n / length


def in_box(x: np.ndarray, lo: Sequence[float], hi: Sequence[float], tol: float = 0.0
           ) -> np.ndarray:
    """(j,) indices of the points of ``x`` (k, 3) with lo <= x <= hi (each coordinate)."""
    lo_, hi_ = np.asarray(lo, float), np.asarray(hi, float)
    return np.nonzero(((x >= lo_ - tol) & (x <= hi_ + tol)).all(1))[0]


def half_space(x: np.ndarray, point: Sequence[float], normal: Sequence[float],
               tol: float = 0.0) -> np.ndarray:
    """(j,) indices of the points of ``x`` (k, 3) on the side of the plane through
    ``point`` that ``normal`` points to (the plane included)."""
    d = (x - np.asarray(point, float)) @ _unit(normal, "normal")
    return np.nonzero(d >= -tol)[0]


def slab(x: np.ndarray, point: Sequence[float], normal: Sequence[float], width: float,
         tol: float = 0.0) -> np.ndarray:
    """(j,) indices of the points of ``x`` (k, 3) within ``width / 2`` of the plane through
    ``point`` with ``normal`` (``width = 0``: on the plane, within ``tol``)."""
    d = (x - np.asarray(point, float)) @ _unit(normal, "normal")
    return np.nonzero(np.abs(d) <= 0.5 * width + tol)[0]


def near_point(x: np.ndarray, centre: Sequence[float], radius: float, tol: float = 0.0
               ) -> np.ndarray:
    """(j,) indices of the points of ``x`` (k, 3) within ``radius`` of ``centre``."""
    return np.nonzero(np.linalg.norm(x - np.asarray(centre, float), axis=1) <= radius + tol)[0]


def polyline_distance(x: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(k,) distance of each point of ``x`` (k, 3) to the polyline (p, 3), p >= 2 (the
    minimum over its segments of the distance to the segment; one segment at a time, so
    memory stays O(k) for a long polyline on a large mesh)."""
    x = np.asarray(x, float)
    pl = np.asarray(polyline, float)
    best = np.full(len(x), np.inf)
    for a, b in zip(pl[:-1], pl[1:]):
        ab = b - a
        ll = float(ab @ ab)
        t = np.clip((x - a) @ ab / ll, 0.0, 1.0) if ll > 0 else np.zeros(len(x))
        np.minimum(best, np.linalg.norm(x - (a + t[:, None] * ab), axis=1), out=best)
    return best


def near_polyline(x: np.ndarray, polyline: Sequence[Sequence[float]], radius: float,
                  closed: bool = False, tol: float = 0.0) -> np.ndarray:
    """(j,) indices of the points of ``x`` (k, 3) within ``radius`` of the polyline through
    the points ``polyline`` (p, 3), p >= 2; ``closed`` joins its last point to the first."""
    pl = np.asarray(polyline, float)
    if closed:
        pl = np.vstack([pl, pl[:1]])
    return np.nonzero(polyline_distance(x, pl) <= radius + tol)[0]


def facing(normals: np.ndarray, direction: Sequence[float], angle_deg: float) -> np.ndarray:
    """(j,) indices of the unit ``normals`` (k, 3) within ``angle_deg`` of ``direction``
    (a cone; zero normals, of degenerate triangles, are never in)."""
    d = _unit(direction, "direction")
    cos = normals @ d
    ok = np.linalg.norm(normals, axis=1) > 0
    return np.nonzero(ok & (cos >= np.cos(np.radians(angle_deg)) - 1e-12))[0]


def nearest_loop(points: np.ndarray, loops: Sequence[np.ndarray], near: Sequence[float]
                 ) -> int:
    """Index into ``loops`` (vertex arrays) of the loop with the vertex of ``points``
    (n, 3) nearest ``near``; ValueError when there is no loop (a closed surface)."""
    if not loops:
        raise ValueError("the mesh has no boundary (a closed surface)")
    q = np.asarray(near, float)
    best = [float(np.linalg.norm(points[lp] - q, axis=1).min()) for lp in loops]
    return int(np.argmin(best))


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(n, 3) unit angle-weighted vertex normals: the triangle normals around each vertex
    weighted by the triangle's angle at it, normalised (zero for a vertex of no triangle).
    Why angle weights (Thuermer and Wuethrich 1998) and not area weights: the normal does
    not depend on how a flat facet is cut into triangles, so a cylinder's ring of facets,
    whatever its diagonals, gives radial normals (an offset of it is a cylinder again),
    and a fold gives the bisector of its two sides."""
    p = points[triangles]  # (m, 3, 3)
    av = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(av, axis=1, keepdims=True)
    tn = np.divide(av, length, out=np.zeros_like(av), where=length > 0)
    n = np.zeros((len(points), 3))
    for j in range(3):
        e1 = p[:, (j + 1) % 3] - p[:, j]
        e2 = p[:, (j + 2) % 3] - p[:, j]
        cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(
            np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        np.add.at(n, triangles[:, j], angle[:, None] * tn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def vertices_of_triangles(triangles: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Sorted unique vertices of the triangles ``sel`` of ``triangles`` (m, 3)."""
    return np.unique(triangles[np.asarray(sel, np.int64)])


def triangles_within(triangles: np.ndarray, vertices: np.ndarray, n: int) -> np.ndarray:
    """Sorted indices of the triangles of ``triangles`` (m, 3) whose three vertices are all
    in ``vertices`` (n vertices in the mesh)."""
    inside = np.zeros(n, bool)
    inside[np.asarray(vertices, np.int64)] = True
    return np.nonzero(inside[triangles].all(1))[0]


def edges_within(edges: np.ndarray, vertices: np.ndarray, n: int) -> np.ndarray:
    """Sorted indices of the edges of ``edges`` (ne, 2) with both ends in ``vertices``."""
    inside = np.zeros(n, bool)
    inside[np.asarray(vertices, np.int64)] = True
    return np.nonzero(inside[edges].all(1))[0]


# --------------------------------------------------------------------------- [[set]]
#: type -> (allowed keys besides name/type/on/boundary, required keys)
SET_TYPES: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "box": (frozenset({"min", "max"}), frozenset({"min", "max"})),
    "half_space": (frozenset({"point", "normal"}), frozenset({"point", "normal"})),
    "slab": (frozenset({"point", "normal", "width"}), frozenset({"point", "normal", "width"})),
    "near_point": (frozenset({"point", "radius"}), frozenset({"point", "radius"})),
    "near_polyline": (frozenset({"points", "radius", "closed"}),
                      frozenset({"points", "radius"})),
    "boundary_loop": (frozenset({"near"}), frozenset({"near"})),
    "normal": (frozenset({"direction", "angle"}), frozenset({"direction", "angle"})),
    "part": (frozenset({"ids"}), frozenset({"ids"})),
    "union": (frozenset({"of"}), frozenset({"of"})),
    "intersection": (frozenset({"of"}), frozenset({"of"})),
    "difference": (frozenset({"of"}), frozenset({"of"})),
}
_COMMON = frozenset({"name", "type", "on", "boundary"})
KINDS = ("vertices", "edges", "triangles")


@dataclass(frozen=True)
class SetDefinition:
    """One [[set]] table: a set ``name`` of kind ``on`` made by selector ``type`` with its
    ``args`` (checked values). ``index`` is its position in the file (for messages)."""

    name: str
    type: str
    on: str = "vertices"
    boundary: bool = False
    args: Mapping[str, Any] = field(default_factory=dict)
    index: int = 0

    @property
    def where(self) -> str:
        return f"set[{self.index}] ({self.name!r})"

    def to_config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "type": self.type, "on": self.on}
        if self.boundary:
            out["boundary"] = True
        out.update({k: list(v) if isinstance(v, tuple) else v for k, v in self.args.items()})
        return out


def set_from_config(i: int, raw: Any) -> SetDefinition:
    """The [[set]] table number ``i`` checked (ConfigError naming ``set[i].key``)."""
    path = f"set[{i}]"
    t = _table(path, raw)
    kind = _str(f"{path}.type", t.get("type"), tuple(SET_TYPES)) if "type" in t else None
    if kind is None:
        raise ConfigError(f"[{path}] needs 'type' (one of {', '.join(SET_TYPES)})")
    allowed, required = SET_TYPES[kind]
    _keys(path, t, set(allowed | _COMMON), set(required | {"name"}))
    name = _str(f"{path}.name", t["name"])
    on = _str(f"{path}.on", t.get("on", "vertices"), KINDS)
    boundary = t.get("boundary", False)
    if not isinstance(boundary, bool):
        raise ConfigError(f"{path}.boundary = {_fmt(boundary)}: must be true or false")
    if boundary and kind in ("boundary_loop", "union", "intersection", "difference"):
        raise ConfigError(f"{path}.boundary: only for a geometric or part selector (a "
                          f"{kind} set is what its loop or operands are)")
    if boundary and on == "triangles":
        raise ConfigError(f"{path}.boundary: only for a vertex or edge set (on = "
                          f"\"vertices\" or \"edges\")")
    args: dict[str, Any] = {}
    for key in ("min", "max", "point", "normal", "near", "direction"):
        if key in t:
            args[key] = _vec3(f"{path}.{key}", t[key])
    for key in ("width", "radius"):
        if key in t:
            args[key] = _num(f"{path}.{key}", t[key], ge=0)
    if "angle" in t:
        args["angle"] = _num(f"{path}.angle", t["angle"], ge=0, le=180)
    if "closed" in t:
        if not isinstance(t["closed"], bool):
            raise ConfigError(f"{path}.closed = {_fmt(t['closed'])}: must be true or false")
        args["closed"] = t["closed"]
    if "points" in t:
        pts = t["points"]
        if not isinstance(pts, list) or len(pts) < 2:
            raise ConfigError(f"{path}.points = {_fmt(pts)}: must be a list of at least two "
                              f"points [x, y, z]")
        args["points"] = tuple(_vec3(f"{path}.points[{j}]", p) for j, p in enumerate(pts))
    if "ids" in t:
        ids = t["ids"] if isinstance(t["ids"], list) else [t["ids"]]
        if not ids:
            raise ConfigError(f"{path}.ids = []: must name at least one part id")
        args["ids"] = tuple(_num(f"{path}.ids[{j}]", v, ge=0, integer=True)
                            for j, v in enumerate(ids))
    if "of" in t:
        of = t["of"]
        if (not isinstance(of, list) or len(of) < (1 if kind == "union" else 2)
                or not all(isinstance(s, str) and s for s in of)):
            raise ConfigError(f"{path}.of = {_fmt(of)}: must be a list of set names "
                              f"(at least {1 if kind == 'union' else 2})")
        args["of"] = tuple(of)
    if kind == "box" and any(a > b for a, b in zip(args["min"], args["max"])):
        raise ConfigError(f"{path}.min = {list(args['min'])}: must not exceed max = "
                          f"{list(args['max'])} in any coordinate")
    for key in ("normal", "direction"):
        if key in args and not any(args[key]):
            raise ConfigError(f"{path}.{key} = [0, 0, 0]: must not be the zero vector")
    return SetDefinition(name, kind, on, boundary, args, i)


def _kind_of(mesh: Any, name: str) -> list[str]:
    return [k for k, sets in (("vertices", mesh.vertex_sets), ("edges", mesh.edge_sets),
                              ("triangles", mesh.triangle_sets)) if name in sets]


def _operand(mesh: Any, name: str, on: str, d: SetDefinition) -> np.ndarray:
    """Named set ``name`` of ``mesh`` as indices of kind ``on`` (vertices, edge indices or
    triangles): a set of the kind itself if there is one, else converted (a triangle or
    edge set to its vertices; a vertex set to the edges / triangles it spans; an edge set
    to the triangles its vertices span)."""
    kinds = _kind_of(mesh, name)
    if not kinds:
        known = sorted(mesh.all_set_names)
        raise ConfigError(f"{d.where}.of: no set named {name!r} (the mesh and the sets "
                          f"above have: {', '.join(known) or 'none'})")
    n = mesh.n_vertices
    if on in kinds:
        if on == "vertices":
            return np.asarray(mesh.vertex_sets[name])
        if on == "edges":
            return mesh.edge_set_indices(name)
        return np.asarray(mesh.triangle_sets[name])
    if "vertices" in kinds:
        verts = np.asarray(mesh.vertex_sets[name])
    elif "edges" in kinds:
        verts = mesh.edge_set_vertices(name)
    else:
        verts = vertices_of_triangles(mesh.triangles, mesh.triangle_sets[name])
    if on == "vertices":
        return verts
    if on == "edges":
        return edges_within(mesh.edges, verts, n)
    return triangles_within(mesh.triangles, verts, n)


def _select(mesh: Any, d: SetDefinition) -> np.ndarray:
    """Indices (of kind ``d.on``) that ``d`` selects on ``mesh``."""
    a = d.args
    on = d.on
    if d.type in ("union", "intersection", "difference"):
        ops = [_operand(mesh, s, on, d) for s in a["of"]]
        out = ops[0]
        for o in ops[1:]:
            out = (np.union1d(out, o) if d.type == "union" else
                   np.intersect1d(out, o) if d.type == "intersection" else
                   np.setdiff1d(out, o))
        return np.unique(out)
    if d.type == "part":
        present = set(int(p) for p in np.unique(mesh.part))
        bad = [p for p in a["ids"] if p not in present]
        if bad:
            raise ConfigError(f"{d.where}.ids: the mesh has no part {bad[0]} (parts: "
                              f"{sorted(present)})")
        tri = np.nonzero(np.isin(mesh.part, a["ids"]))[0]
        return _from_triangles(mesh, tri, d)
    if d.type == "boundary_loop":
        try:
            k = nearest_loop(mesh.points, mesh.boundary_loops, a["near"])
        except ValueError as exc:
            raise ConfigError(f"{d.where}.near: {exc}") from None
        loop = mesh.boundary_loops[k]
        if on == "vertices":
            return np.unique(loop)
        e = mesh.edge_indices(np.column_stack([loop, np.roll(loop, -1)]))
        if on == "edges":
            return np.unique(e)
        return np.unique(mesh.edge_triangles[e, 0])  # the triangles along the loop
    tol = tolerance(mesh.points)
    if d.type == "normal":
        if on == "triangles":
            return facing(mesh.triangle_normals, a["direction"], a["angle"])
        verts = facing(vertex_normals(mesh.points, mesh.triangles), a["direction"],
                       a["angle"])
        return _from_vertices(mesh, verts, d)
    x = mesh.points
    if on == "triangles":
        x = mesh.points[mesh.triangles].mean(1)
    if d.type == "box":
        sel = in_box(x, a["min"], a["max"], tol)
    elif d.type == "half_space":
        sel = half_space(x, a["point"], a["normal"], tol)
    elif d.type == "slab":
        sel = slab(x, a["point"], a["normal"], a["width"], tol)
    elif d.type == "near_point":
        sel = near_point(x, a["point"], a["radius"], tol)
    else:
        sel = near_polyline(x, a["points"], a["radius"], a.get("closed", False), tol)
    return sel if on == "triangles" else _from_vertices(mesh, sel, d)


def _from_vertices(mesh: Any, verts: np.ndarray, d: SetDefinition) -> np.ndarray:
    """Selected vertices as the set's kind (vertex or edge set; ``boundary`` applied)."""
    if d.boundary:
        on_b = np.zeros(mesh.n_vertices, bool)
        on_b[mesh.edges[mesh.boundary_edges].reshape(-1)] = True
        verts = verts[on_b[verts]]
    if d.on == "vertices":
        return np.asarray(verts)
    e = edges_within(mesh.edges, verts, mesh.n_vertices)
    if d.boundary:
        e = np.intersect1d(e, mesh.boundary_edges)
    return e


def _from_triangles(mesh: Any, tri: np.ndarray, d: SetDefinition) -> np.ndarray:
    """Selected triangles as the set's kind (their vertices / edges for the others)."""
    if d.on == "triangles":
        return tri
    verts = vertices_of_triangles(mesh.triangles, tri)
    if d.on == "vertices" and not d.boundary:
        return verts
    # edges of the selected triangles (not edges merely spanned by their vertices)
    e = np.unique(mesh.triangle_edges[tri])
    if d.boundary:
        e = np.intersect1d(e, mesh.boundary_edges)
    if d.on == "edges":
        return e
    return np.unique(mesh.edges[e])


def define_sets(mesh: Any, defs: Sequence[SetDefinition], source: str | None = None) -> Any:
    """``mesh`` (a SurfaceMesh) with the sets ``defs`` added, in order (a set may use the
    mesh's own sets and those defined above it). ConfigError, one line naming the file, the
    set and the key: a name the mesh already has, an unknown operand, or an empty result
    (a selector that catches nothing is a mistake, not an empty boundary condition)."""
    where = f"{source}: " if source else ""
    for d in defs:
        if _kind_of(mesh, d.name):
            raise ConfigError(f"{where}{d.where}.name: the mesh already has a set named "
                              f"{d.name!r}; choose another name")
        try:
            idx = _select(mesh, d)
        except ConfigError as exc:
            raise ConfigError(f"{where}{exc}") from None
        if len(idx) == 0:
            raise ConfigError(f"{where}{d.where}: the {d.type} selector selects no "
                              f"{d.on} on this mesh ({_describe(d)})")
        if d.on == "vertices":
            mesh = mesh.replace(vertex_sets={**mesh.vertex_sets, d.name: idx})
        elif d.on == "edges":
            mesh = mesh.replace(edge_sets={**mesh.edge_sets, d.name: mesh.edges[idx]})
        else:
            mesh = mesh.replace(triangle_sets={**mesh.triangle_sets, d.name: idx})
        log.info("set %r (%s, %s): %d %s", d.name, d.type, d.on, len(idx), d.on)
    return mesh


def _describe(d: SetDefinition) -> str:
    return ", ".join(f"{k} = {list(v) if isinstance(v, tuple) else v}"
                     for k, v in d.args.items())
