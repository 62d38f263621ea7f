"""The surface-mesh type: a triangle mesh of a shell mid-surface with named sets.

A :class:`SurfaceMesh` is a plain, immutable data container (in the spirit of meshio's
``Mesh`` and scikit-fem's ``MeshTri``): arrays with stated shapes, named sets, and topology
that is derived once, on first use, and cached. Nothing in it is ever modified in place; the
arrays are made read-only so that an accidental write raises instead of corrupting topology.

Conventions
-----------
* ``points`` (n, 3) float64, ``triangles`` (m, 3) int64 (counter-clockwise seen from the
  side the normal points to).
* Edge ``i`` of a triangle is the edge *opposite* its vertex ``i``:
  edge 0 = (v1, v2), edge 1 = (v2, v0), edge 2 = (v0, v1). The shell element
  (docs/theory.md#shell-kinematics)
  indexes its second fundamental form the same way.
* ``edges`` (ne, 2) holds each undirected edge once, as a sorted vertex pair, in
  lexicographic order; edge indices are therefore independent of the triangle order.
* Named sets: vertex and triangle sets are sorted unique index arrays; edge sets are sorted
  vertex pairs (k, 2), so they survive renumbering of edges and map directly to line cells
  of mesh formats. ``edge_set_indices`` converts them to edge indices.
* ``part`` (m,) int64: a part id per triangle (material/thickness groups of a model).

Construct a mesh from untrusted data with :func:`gelshell.validate.validate_mesh`, which
reports and repairs what can be repaired; the constructor only checks shapes and index range.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np

__all__ = ["SurfaceMesh", "MeshError"]


class MeshError(ValueError):
    """A mesh that cannot be used, with a message naming the offending entity."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _as_index_set(name: str, values: object, upper: int, what: str) -> np.ndarray:
    idx = np.asarray(values, dtype=np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= upper):
        bad = int(idx[(idx < 0) | (idx >= upper)][0])
        raise MeshError(f"{what} set {name!r} refers to {what} {bad}, but there are {upper}")
    return _readonly(np.unique(idx))


def _as_edge_set(name: str, values: object, upper: int) -> np.ndarray:
    pairs = np.asarray(values, dtype=np.int64).reshape(-1, 2)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= upper):
        raise MeshError(f"edge set {name!r} refers to a vertex outside 0..{upper - 1}")
    pairs = np.sort(pairs, axis=1)
    return _readonly(np.unique(pairs, axis=0) if len(pairs) else pairs)


def outward_normal(points: np.ndarray, triangles: np.ndarray, v: int,
                   centre: np.ndarray | None = None) -> np.ndarray | None:
    """Unit normal (3,) at vertex ``v``: the sum of the area vectors of the ``triangles``
    (m, 3) around it, turned to point away from ``centre`` (default: the centroid of the
    vertices of ``triangles``). None where it cannot be decided (no adjacent triangle, or
    area vectors that cancel). Why away from a centre: a picture or a view looks at a
    point from outside the body, whatever the triangles' orientation."""
    pts = points[triangles[(triangles == v).any(axis=1)]]
    n = np.cross(pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0]).sum(axis=0)
    norm = float(np.linalg.norm(n))
    if not norm > 0:
        return None
    n = n / norm
    if centre is None:
        centre = points[np.unique(triangles)].mean(axis=0)
    return -n if np.dot(n, points[v] - centre) < 0 else n


@dataclass(frozen=True, eq=False)
class SurfaceMesh:
    """Triangle surface mesh with named vertex/edge/triangle sets and a part id per triangle.

    Parameters
    ----------
    points : (n, 3) float
    triangles : (m, 3) int
    vertex_sets : name -> vertex indices
    edge_sets : name -> (k, 2) vertex pairs of mesh edges
    triangle_sets : name -> triangle indices
    part : (m,) int part id per triangle (default all 0)
    """

    points: np.ndarray
    triangles: np.ndarray
    vertex_sets: Mapping[str, np.ndarray] = field(default_factory=dict)
    edge_sets: Mapping[str, np.ndarray] = field(default_factory=dict)
    triangle_sets: Mapping[str, np.ndarray] = field(default_factory=dict)
    part: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise MeshError(f"points must have shape (n, 3), got {pts.shape}")
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        tri = np.asarray(self.triangles)
        if tri.ndim != 2 or tri.shape[1] != 3:
            raise MeshError(f"triangles must have shape (m, 3), got {tri.shape}")
        if tri.size and not np.issubdtype(tri.dtype, np.integer):
            if not np.all(np.mod(tri, 1) == 0):
                raise MeshError("triangle indices must be integers")
        tri = tri.astype(np.int64)
        n = len(pts)
        if tri.size and (tri.min() < 0 or tri.max() >= n):
            t = int(np.nonzero((tri < 0).any(1) | (tri >= n).any(1))[0][0])
            raise MeshError(
                f"triangle {t} {tri[t].tolist()} has a vertex index outside 0..{n - 1}"
            )
        part = np.zeros(len(tri), np.int64) if self.part is None else np.asarray(self.part)
        if part.shape != (len(tri),):
            raise MeshError(f"part must have shape ({len(tri)},), got {part.shape}")
        set_ = object.__setattr__
        set_(self, "points", _readonly(pts))
        set_(self, "triangles", _readonly(tri))
        set_(self, "part", _readonly(part.astype(np.int64)))
        set_(self, "vertex_sets", {k: _as_index_set(k, v, n, "vertex")
                                   for k, v in dict(self.vertex_sets).items()})
        set_(self, "edge_sets", {k: _as_edge_set(k, v, n)
                                 for k, v in dict(self.edge_sets).items()})
        set_(self, "triangle_sets", {k: _as_index_set(k, v, len(tri), "triangle")
                                     for k, v in dict(self.triangle_sets).items()})

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    def __repr__(self) -> str:
        sets = ", ".join(
            [f"v:{k}" for k in self.vertex_sets]
            + [f"e:{k}" for k in self.edge_sets]
            + [f"t:{k}" for k in self.triangle_sets]
        )
        return (f"SurfaceMesh({self.n_vertices} vertices, {self.n_triangles} triangles"
                + (f", sets [{sets}]" if sets else "") + ")")

    def replace(self, **changes: object) -> "SurfaceMesh":
        """A new mesh with some fields replaced (topology is recomputed for it)."""
        kw = dict(points=self.points, triangles=self.triangles, vertex_sets=self.vertex_sets,
                  edge_sets=self.edge_sets, triangle_sets=self.triangle_sets, part=self.part)
        kw.update(changes)
        return SurfaceMesh(**kw)  # type: ignore[arg-type]

    # --------------------------------------------------------------- topology
    @cached_property
    def _directed(self) -> np.ndarray:
        """(m, 3, 2) directed edge i of each triangle: (v[i+1], v[i+2])."""
        t = self.triangles
        return np.stack([t[:, [1, 2]], t[:, [2, 0]], t[:, [0, 1]]], axis=1)

    @cached_property
    def _edge_topology(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self._directed.reshape(-1, 2)
        keys = np.sort(d, axis=1)
        edges, inverse, counts = np.unique(keys, axis=0, return_inverse=True,
                                           return_counts=True)
        return _readonly(edges.astype(np.int64)), \
            _readonly(inverse.reshape(-1, 3).astype(np.int64)), _readonly(counts)

    @property
    def edges(self) -> np.ndarray:
        """(ne, 2) unique undirected edges as sorted vertex pairs."""
        return self._edge_topology[0]

    @property
    def triangle_edges(self) -> np.ndarray:
        """(m, 3) index of edge i (opposite vertex i) of each triangle."""
        return self._edge_topology[1]

    @property
    def edge_valence(self) -> np.ndarray:
        """(ne,) number of triangles sharing each edge (1 boundary, 2 interior, >2 bad)."""
        return self._edge_topology[2]

    @cached_property
    def triangle_edge_sign(self) -> np.ndarray:
        """(m, 3) +1 where the triangle runs edge i from its lower to its higher vertex."""
        d = self._directed
        return _readonly(np.where(d[..., 0] < d[..., 1], 1, -1).astype(np.int64))

    @cached_property
    def edge_triangles(self) -> np.ndarray:
        """(ne, 2) the triangles on each side of an edge; -1 where there is none.

        Raises MeshError on a non-manifold edge (more than two triangles).
        """
        val = self.edge_valence
        if val.size and val.max() > 2:
            e = int(np.argmax(val > 2))
            a, b = self.edges[e]
            raise MeshError(f"non-manifold edge {e} ({a}, {b}) at {self.points[a].tolist()} "
                            f"is shared by {int(val[e])} triangles")
        te = self.triangle_edges.reshape(-1)
        tri_of = np.repeat(np.arange(self.n_triangles), 3)
        order = np.argsort(te, kind="stable")
        out = np.full((self.n_edges, 2), -1, np.int64)
        first = np.ones(len(order), bool)
        first[1:] = te[order][1:] != te[order][:-1]
        out[te[order][first], 0] = tri_of[order][first]
        out[te[order][~first], 1] = tri_of[order][~first]
        return _readonly(out)

    @cached_property
    def opposite_vertices(self) -> np.ndarray:
        """(m, 3) vertex across edge i in the neighbouring triangle; -1 on the boundary."""
        et = self.edge_triangles
        te = self.triangle_edges
        own = np.arange(self.n_triangles)[:, None]
        nb = np.where(et[te, 0] == own, et[te, 1], et[te, 0])  # (m, 3) neighbour triangle
        out = np.full((self.n_triangles, 3), -1, np.int64)
        has = nb >= 0
        # the neighbour's vertex that is not on the shared edge
        nbt = self.triangles[np.where(has, nb, 0)]  # (m, 3, 3)
        ends = self.edges[te]  # (m, 3, 2)
        not_on = (nbt != ends[..., :1]) & (nbt != ends[..., 1:])
        pick = np.argmax(not_on, axis=-1)
        vals = np.take_along_axis(nbt, pick[..., None], axis=-1)[..., 0]
        out[has] = vals[has]
        return _readonly(out)

    @cached_property
    def boundary_edges(self) -> np.ndarray:
        """(nb,) indices of edges with a single triangle."""
        return _readonly(np.nonzero(self.edge_valence == 1)[0])

    @cached_property
    def boundary_loops(self) -> list[np.ndarray]:
        """Closed boundary loops, each an ordered vertex array following the triangles'
        orientation (the surface lies to the left). Raises MeshError where the boundary
        is not a union of simple loops (a non-manifold vertex)."""
        d = self._directed.reshape(-1, 2)
        bset = np.zeros(self.n_edges, bool)
        bset[self.boundary_edges] = True
        bd = d[bset[self.triangle_edges.reshape(-1)]]
        if len(bd) == 0:
            return []
        nxt: dict[int, int] = {}
        for a, b in bd.tolist():
            if a in nxt:
                raise MeshError(f"non-manifold boundary vertex {a} at "
                                f"{self.points[a].tolist()}: two boundary edges leave it")
            nxt[a] = b
        loops: list[np.ndarray] = []
        seen: set[int] = set()
        for start in sorted(nxt):
            if start in seen:
                continue
            loop = [start]
            seen.add(start)
            v = nxt[start]
            while v != start:
                if v in seen or v not in nxt:
                    raise MeshError(f"boundary is not a set of simple loops at vertex {v} "
                                    f"({self.points[v].tolist()})")
                loop.append(v)
                seen.add(v)
                v = nxt[v]
            loops.append(_readonly(np.array(loop, np.int64)))
        return loops

    @cached_property
    def _vertex_triangles_csr(self) -> tuple[np.ndarray, np.ndarray]:
        flat = self.triangles.reshape(-1)
        order = np.argsort(flat, kind="stable")
        counts = np.bincount(flat, minlength=self.n_vertices)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return _readonly(indptr), _readonly((order // 3).astype(np.int64))

    def vertex_triangles(self, v: int | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Triangles around vertex ``v``; without ``v`` the CSR pair (indptr, indices)."""
        indptr, idx = self._vertex_triangles_csr
        if v is None:
            return indptr, idx
        return idx[indptr[v]:indptr[v + 1]]

    @cached_property
    def euler_characteristic(self) -> int:
        """V - E + F (2 for a sphere, 2 - k for a sphere with k holes, 0 for a torus)."""
        return self.n_vertices - self.n_edges + self.n_triangles

    @cached_property
    def components(self) -> np.ndarray:
        """(m,) connected-component label of each triangle (across shared edges)."""
        from .graph import component_labels

        et = self.edge_triangles if self.edge_valence.max(initial=0) <= 2 else None
        m = self.n_triangles
        if et is None:  # non-manifold: connect through shared vertices instead
            rows = np.repeat(np.arange(m), 3)
            cols = self.n_triangles + self.triangles.reshape(-1)
            lab = component_labels(m + self.n_vertices, np.column_stack([rows, cols]))
            return _readonly(lab[:m])
        inner = et[(et >= 0).all(1)]
        return _readonly(component_labels(m, inner).astype(np.int64))

    # --------------------------------------------------------------- geometry
    @cached_property
    def triangle_normals(self) -> np.ndarray:
        """(m, 3) area vectors / |.|: unit normals (zero for degenerate triangles)."""
        n = self._area_vectors
        a = np.linalg.norm(n, axis=1, keepdims=True)
        return _readonly(np.divide(n, a, out=np.zeros_like(n), where=a > 0))

    @cached_property
    def _area_vectors(self) -> np.ndarray:
        p = self.points[self.triangles]
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])

    @cached_property
    def triangle_areas(self) -> np.ndarray:
        """(m,) triangle areas."""
        return _readonly(0.5 * np.linalg.norm(self._area_vectors, axis=1))

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """(ne,) edge lengths."""
        e = self.edges
        return _readonly(np.linalg.norm(self.points[e[:, 1]] - self.points[e[:, 0]], axis=1))

    @cached_property
    def vertex_areas(self) -> np.ndarray:
        """(n,) barycentric vertex areas (one third of each adjacent triangle)."""
        return _readonly(np.bincount(self.triangles.reshape(-1),
                                     weights=np.repeat(self.triangle_areas / 3.0, 3),
                                     minlength=self.n_vertices))

    @property
    def area(self) -> float:
        return float(self.triangle_areas.sum())

    # ----------------------------------------------------------------- sets
    def edge_indices(self, pairs: np.ndarray, what: str = "edge") -> np.ndarray:
        """(k,) indices into :attr:`edges` of the vertex pairs (k, 2), either order
        (MeshError naming ``what`` if a pair is not a mesh edge). :attr:`edges` is sorted
        lexicographically, so this is one binary search."""
        pairs = np.sort(np.asarray(pairs, np.int64).reshape(-1, 2), axis=1)
        if len(pairs) == 0:
            return np.zeros(0, np.int64)
        e = self.edges
        key = e[:, 0] * self.n_vertices + e[:, 1]
        q = pairs[:, 0] * self.n_vertices + pairs[:, 1]
        pos = np.clip(np.searchsorted(key, q), 0, len(key) - 1)
        bad = key[pos] != q
        if bad.any():
            a, b = pairs[np.argmax(bad)]
            raise MeshError(f"{what}: ({a}, {b}) is not an edge of the mesh")
        return pos.astype(np.int64)

    def edge_set_indices(self, name: str) -> np.ndarray:
        """Edge indices of the named edge set (MeshError if a pair is not a mesh edge)."""
        return self.edge_indices(self.edge_sets[name], f"edge set {name!r}")

    def edge_set_vertices(self, name: str) -> np.ndarray:
        """Sorted unique vertices of the named edge set."""
        return np.unique(self.edge_sets[name])

    def vertex_set(self, name: str) -> np.ndarray:
        """(k,) vertices of the named vertex set, or of the edge set of that name (where a
        boundary condition, a load or a monitor acts); MeshError naming the known sets."""
        if name in self.vertex_sets:
            return self.vertex_sets[name]
        if name in self.edge_sets:
            return self.edge_set_vertices(name)
        known = sorted(set(self.vertex_sets) | set(self.edge_sets))
        raise MeshError(f"no vertex or edge set named {name!r}; the mesh has: {', '.join(known)}")

    @property
    def all_set_names(self) -> frozenset[str]:
        """The names of its sets of every kind (vertex, edge and triangle sets): what a
        name given for "a set" may be."""
        return frozenset(self.vertex_sets) | frozenset(self.edge_sets) | \
            frozenset(self.triangle_sets)

    def set_names(self) -> dict[str, list[str]]:
        return {"vertex": sorted(self.vertex_sets), "edge": sorted(self.edge_sets),
                "triangle": sorted(self.triangle_sets)}

    def summary(self) -> dict[str, object]:
        """Counts and topology figures, for reports and the CLI."""
        lengths = self.edge_lengths
        return {
            "vertices": self.n_vertices,
            "triangles": self.n_triangles,
            "edges": self.n_edges,
            "boundary_edges": int(len(self.boundary_edges)),
            "boundary_loops": len(self.boundary_loops),
            "components": int(self.components.max(initial=-1) + 1),
            "euler_characteristic": self.euler_characteristic,
            "area": self.area,
            "edge_length_min": float(lengths.min(initial=np.inf)) if lengths.size else 0.0,
            "edge_length_mean": float(lengths.mean()) if lengths.size else 0.0,
            "edge_length_max": float(lengths.max(initial=0.0)),
            "parts": sorted(int(p) for p in np.unique(self.part)),
            "vertex_sets": {k: int(len(v)) for k, v in self.vertex_sets.items()},
            "edge_sets": {k: int(len(v)) for k, v in self.edge_sets.items()},
            "triangle_sets": {k: int(len(v)) for k, v in self.triangle_sets.items()},
        }
