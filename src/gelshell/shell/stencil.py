"""Topology of the 21-DOF shell stencil (numpy only).

Every triangle sees its 3 vertices, the 3 vertices across its edges and the 3 angles of its
edges (docs/theory.md#shell-kinematics).
This module builds that topology from raw arrays, vectorised (no Python
loop over triangles), so it can be used with or without :class:`gelshell.mesh.SurfaceMesh`.
Conventions (the same as ``gelshell.mesh``):

* edge ``i`` of a triangle is the edge opposite its vertex ``i``: edge 0 = (v1, v2),
  edge 1 = (v2, v0), edge 2 = (v0, v1); the triangle runs it from v[i+1] to v[i+2];
* ``edges`` (ne, 2) are sorted vertex pairs in lexicographic order, so edge indices do not
  depend on the triangle order;
* ``edge_sign`` is +1 where the triangle runs edge i from its lower to its higher vertex,
  -1 otherwise. On a consistently oriented mesh the two triangles of an interior edge have
  opposite signs; the element uses psi = theta/2 + sign * phi_e, so both triangles see the
  same mid-edge director (see :mod:`gelshell.shell.kinematics`).

Slot kinds (per triangle and edge slot, ``slot_kind``):

* ``INTERIOR`` (0): a real neighbour; ``opposite`` is its far vertex.
* ``FREE`` (1): free boundary edge (libshell convention): theta_e = 0, phi_e is a free DOF,
  so the mid-edge director may tilt freely about the edge. ``opposite`` holds the triangle's
  own vertex i (a valid index; the kernel ignores it, it gets zero gradient).
* ``MIRROR`` (2): the neighbour is a ghost, the reflection of the triangle's own vertex i
  across a fixed plane (``plane_point``, unit ``plane_normal``); the solver holds phi_e = 0.
  With phi_e = 0 the director is the bisector of the face normal n and its mirror image,
  i.e. the projection of n onto the plane. A *symmetry plane* uses the symmetry plane itself
  (the director then stays in the plane, as symmetry demands). A *clamped* edge uses the
  plane spanned by the edge and the reference surface normal (:func:`clamp_planes`): while the
  edge vertices are held fixed, the director (perpendicular to the edge, in that plane) is
  the reference normal whatever the rest of the triangle does.
* ``ROTATION`` (3): the edge lies on a cut where the structure is symmetric under a
  half-turn Q (180-degree rotation about an axis through ``plane_point`` along the unit
  ``plane_normal``): phi(Q X) = Q phi(X). The neighbour across the edge is then the Q-image
  of the triangle on the *partner* edge (the Q-image of this edge, also on the cut), so
  ``opposite`` holds that triangle's far vertex m (a real vertex of the model) and the
  kernel uses Q x_m. The vertex pairs u_j = Q u_i and the edge-angle pairs are affine
  relations (:func:`gelshell.bcs.build_constraints`); :func:`rotation_partners` finds them.
  This is what lets the capsule's shear quarter model cut at z = 0, where the shear is not
  mirror symmetric.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..dofs import DofLayout
from ..symmetry import half_turn, half_turn_partners  # noqa: F401 (re-exported)

INTERIOR = 0
FREE = 1
MIRROR = 2
ROTATION = 3

__all__ = ["INTERIOR", "FREE", "MIRROR", "ROTATION", "Stencils", "build_stencils",
           "clamp_planes", "half_turn", "half_turn_partners", "rotation_partners"]


@dataclass(frozen=True)
class Stencils:
    """Per-triangle stencil topology (plain arrays; m triangles, ne edges).

    triangles    (m, 3)    vertex indices (consistently oriented)
    n_vertices   int
    edges        (ne, 2)   sorted vertex pairs, lexicographic order
    tri_edges    (m, 3)    edge index of edge i (opposite vertex i)
    edge_sign    (m, 3)    +1 / -1: the triangle runs edge i from lower to higher vertex / not
    opposite     (m, 3)    vertex across edge i; the triangle's own vertex i if none
    slot_kind    (m, 3)    INTERIOR / FREE / MIRROR / ROTATION
    plane_point  (m, 3, 3) mirror plane point / rotation axis point per slot (else zeros)
    plane_normal (m, 3, 3) unit mirror plane normal / rotation axis per slot (else zeros)
    edge_faces   (ne, 2)   triangles on each side of an edge (-1 where none)
    edge_slots   (ne, 2)   slot index of the edge in those triangles (-1 where none)
    """

    triangles: np.ndarray
    n_vertices: int
    edges: np.ndarray
    tri_edges: np.ndarray
    edge_sign: np.ndarray
    opposite: np.ndarray
    slot_kind: np.ndarray
    plane_point: np.ndarray
    plane_normal: np.ndarray
    edge_faces: np.ndarray
    edge_slots: np.ndarray

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    @property
    def layout(self) -> DofLayout:
        """The DOF layout of the full vector these stencils index."""
        return DofLayout(self.n_vertices, self.n_edges)

    @property
    def boundary_edges(self) -> np.ndarray:
        """(nb,) indices of edges with a single triangle."""
        return np.nonzero(self.edge_faces[:, 1] < 0)[0]

    @property
    def mirror_edges(self) -> np.ndarray:
        """(k,) indices of edges whose slot is MIRROR (the solver holds their phi at 0)."""
        f, i = np.nonzero(self.slot_kind == MIRROR)
        return np.unique(self.tri_edges[f, i])

    def with_mirror(self, edge_ids: np.ndarray, points: np.ndarray,
                    normals: np.ndarray) -> "Stencils":
        """Return a copy whose boundary edges ``edge_ids`` (k,) are MIRROR slots.

        points (k, 3) or (3,): a point of each plane; normals (k, 3) or (3,): plane normals
        (normalised here). Raises ValueError for interior edges or zero normals.
        """
        return self._with_slots(MIRROR, edge_ids, points, normals, None)

    def with_rotation(self, edge_ids: np.ndarray, partners: np.ndarray, points: np.ndarray,
                      axes: np.ndarray) -> "Stencils":
        """Return a copy whose boundary edges ``edge_ids`` (k,) are ROTATION slots.

        partners (k,): the vertex whose half-turn image is the ghost neighbour of each edge
        (see :func:`rotation_partners`); points (k, 3) or (3,): a point of each axis; axes
        (k, 3) or (3,): axis directions (normalised here).
        """
        return self._with_slots(ROTATION, edge_ids, points, axes, partners)

    def _with_slots(self, kind_id: int, edge_ids: np.ndarray, points: np.ndarray,
                    vectors: np.ndarray, partners: np.ndarray | None) -> "Stencils":
        what = "mirror" if kind_id == MIRROR else "rotation"
        edge_ids = np.asarray(edge_ids, dtype=np.int64).reshape(-1)
        k = edge_ids.size
        if k == 0:
            return self
        pts = np.broadcast_to(np.asarray(points, dtype=float), (k, 3))
        vec = np.broadcast_to(np.asarray(vectors, dtype=float), (k, 3))
        if np.any(self.edge_faces[edge_ids, 1] >= 0):
            raise ValueError(f"{what} slots need boundary edges (one triangle); got interior "
                             f"edges")
        length = np.linalg.norm(vec, axis=1)
        if np.any(length <= 0):
            raise ValueError(f"{what} plane normals / axes must be non-zero")
        f = self.edge_faces[edge_ids, 0]
        i = self.edge_slots[edge_ids, 0]
        kind, opp = self.slot_kind.copy(), self.opposite.copy()
        pp, pn = self.plane_point.copy(), self.plane_normal.copy()
        kind[f, i] = kind_id
        pp[f, i] = pts
        pn[f, i] = vec / length[:, None]
        if partners is not None:
            partners = np.asarray(partners, dtype=np.int64).reshape(-1)
            if (partners.shape != (k,) or partners.min() < 0
                    or partners.max() >= self.n_vertices):
                raise ValueError("rotation slots need one partner vertex index per edge")
            opp[f, i] = partners
        return replace(self, slot_kind=kind, opposite=opp, plane_point=pp, plane_normal=pn)

    def gather(self, positions: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element arrays from global ones: positions (n, 3), phi (ne,) ->
        q (m, 6, 3) = [q0, q1, q2, qo0, qo1, qo2], phi (m, 3)."""
        positions = np.asarray(positions)
        phi = np.asarray(phi)
        q = np.concatenate([positions[self.triangles], positions[self.opposite]], axis=1)
        return q, phi[self.tri_edges]

    def dof_map(self) -> np.ndarray:
        """(m, 21) global DOF index of each element DOF, in the element order
        [q0 xyz, q1, q2, qo0, qo1, qo2, phi0, phi1, phi2]; vertex v -> 3v + c,
        edge e -> 3 n_vertices + e."""
        verts = np.concatenate([self.triangles, self.opposite], axis=1)  # (m, 6)
        dofs = self.layout
        pos = dofs.vertex(verts).reshape(-1, 18)
        return np.concatenate([pos, dofs.edge(self.tri_edges)], axis=1)


def build_stencils(triangles: np.ndarray, n_vertices: int) -> Stencils:
    """Build the stencil topology of a triangle mesh.

    triangles (m, 3) int, consistently oriented. Raises ValueError on repeated vertices in a
    triangle, vertex indices outside [0, n_vertices), non-manifold edges (more than two
    triangles) and inconsistent orientation (an interior edge run the same way twice).
    All boundary slots start as FREE.
    """
    tri = np.asarray(triangles, dtype=np.int64)
    if tri.ndim != 2 or tri.shape[1] != 3:
        raise ValueError(f"triangles must be (m, 3), got {tri.shape}")
    n = int(n_vertices)
    m = tri.shape[0]
    if m and (tri.min() < 0 or tri.max() >= n):
        raise ValueError("triangle vertex index outside 0..n_vertices-1")
    start = tri[:, [1, 2, 0]]  # edge i runs start[:, i] -> end[:, i]
    end = tri[:, [2, 0, 1]]
    if np.any(start == end):
        raise ValueError("degenerate triangle (repeated vertex)")
    lo = np.minimum(start, end)
    hi = np.maximum(start, end)
    keys = (lo * n + hi).reshape(-1)
    uniq, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    if np.any(counts > 2):
        e = int(np.nonzero(counts > 2)[0][0])
        raise ValueError(f"non-manifold edge ({uniq[e] // n}, {uniq[e] % n}) "
                         f"shared by {counts[e]} triangles")
    edges = np.stack([uniq // n, uniq % n], axis=1)
    tri_edges = inverse.reshape(m, 3)
    edge_sign = np.where(start < end, 1, -1).astype(np.int64)
    ne = edges.shape[0]

    # half-edges grouped by edge: order[first[e]] and, if counts == 2, order[first[e] + 1]
    order = np.argsort(inverse, kind="stable")
    first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    h1 = order[first]
    two = counts == 2
    h2 = np.full(ne, -1, dtype=np.int64)
    h2[two] = order[first[two] + 1]

    flat_sign = edge_sign.reshape(-1)
    if np.any(flat_sign[h1[two]] == flat_sign[h2[two]]):
        raise ValueError("inconsistently oriented triangles: an interior edge is run in the "
                         "same direction by both of its triangles")

    flat_tri = tri.reshape(-1)  # half-edge f*3+i <-> vertex i of triangle f
    opposite = flat_tri.copy()  # own vertex i where there is no neighbour
    opposite[h1[two]] = flat_tri[h2[two]]
    opposite[h2[two]] = flat_tri[h1[two]]
    slot_kind = np.where(two[inverse], INTERIOR, FREE).reshape(m, 3).astype(np.int64)

    edge_faces = np.full((ne, 2), -1, dtype=np.int64)
    edge_slots = np.full((ne, 2), -1, dtype=np.int64)
    edge_faces[:, 0], edge_slots[:, 0] = h1 // 3, h1 % 3
    edge_faces[two, 1], edge_slots[two, 1] = h2[two] // 3, h2[two] % 3

    return Stencils(triangles=tri, n_vertices=n, edges=edges, tri_edges=tri_edges,
                    edge_sign=edge_sign, opposite=opposite.reshape(m, 3), slot_kind=slot_kind,
                    plane_point=np.zeros((m, 3, 3)), plane_normal=np.zeros((m, 3, 3)),
                    edge_faces=edge_faces, edge_slots=edge_slots)


def clamp_planes(stencils: Stencils, positions: np.ndarray, edge_ids: np.ndarray,
                 normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mirror planes that clamp boundary edges ``edge_ids`` (k,) at their reference director.

    positions (n, 3) reference positions; normals (k, 3) reference surface normals at the
    edges (default: the normal of the edge's triangle). Returns points (k, 3) (edge
    midpoints) and unit normals (k, 3) of the planes spanned by each edge and its normal,
    for :meth:`Stencils.with_mirror`.
    """
    edge_ids = np.asarray(edge_ids, dtype=np.int64).reshape(-1)
    x = np.asarray(positions, dtype=float)
    p0 = x[stencils.edges[edge_ids, 0]]
    p1 = x[stencils.edges[edge_ids, 1]]
    if normals is None:
        t = stencils.triangles[stencils.edge_faces[edge_ids, 0]]
        normals = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])
    nref = np.asarray(normals, dtype=float)
    plane_n = np.cross(p1 - p0, nref)
    length = np.linalg.norm(plane_n, axis=1)
    if np.any(length <= 0):
        raise ValueError("clamp normal parallel to the edge")
    return 0.5 * (p0 + p1), plane_n / length[:, None]


def rotation_partners(stencils: Stencils, positions: np.ndarray, edge_ids: np.ndarray,
                      axis: np.ndarray, point: np.ndarray, tol: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Half-turn partners of the boundary edges ``edge_ids`` (k,) of a cut.

    positions (n, 3) reference positions; ``axis`` a unit vector, ``point`` on the axis;
    ``tol`` an absolute distance. Each vertex v of the edges must have a vertex w of the
    edges at Q X_v (else ValueError naming v). Returns

    * vertex_of (k, 2): w for the two (sorted) vertices of each edge;
    * partner_edge (k,): the edge (Q a, Q b), a boundary edge of the set;
    * opposite (k,): the far vertex of the partner edge's triangle (the ghost is its image);
    * coeff (k,): phi_{partner} = coeff * phi_e, coeff = -s_e s_partner (the triangles'
      edge signs): the two triangles that share the edge in the full model run it in
      opposite directions and must see one mid-edge director, which Q carries over.
    """
    edge_ids = np.asarray(edge_ids, dtype=np.int64).reshape(-1)
    verts = np.unique(stencils.edges[edge_ids])
    to = np.full(stencils.n_vertices, -1, np.int64)
    to[verts] = half_turn_partners(positions, verts, axis, point, tol)
    ends = stencils.edges[edge_ids]
    vertex_of = to[ends]  # (k, 2)
    key = {tuple(e): i for i, e in enumerate(ends.tolist())}
    pe = []
    for a, b in np.sort(vertex_of, axis=1).tolist():
        if (a, b) not in key:
            raise ValueError(f"the half-turn image ({a}, {b}) of a cut edge is not an edge "
                             f"of the cut")
        pe.append(edge_ids[key[(a, b)]])
    partner_edge = np.asarray(pe, np.int64)
    f0, i0 = stencils.edge_faces[edge_ids, 0], stencils.edge_slots[edge_ids, 0]
    f1, i1 = stencils.edge_faces[partner_edge, 0], stencils.edge_slots[partner_edge, 0]
    opposite = stencils.triangles[f1, i1]
    coeff = -(stencils.edge_sign[f0, i0] * stencils.edge_sign[f1, i1]).astype(float)
    return vertex_of, partner_edge, opposite, coeff
