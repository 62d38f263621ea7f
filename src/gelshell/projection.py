"""Projection of a slave surface's vertices onto a master triangle surface (reference
configuration): the geometry under the tie constraint (:mod:`gelshell.tie`) and under the
assembled devices (:func:`snap_to_master`, :mod:`gelshell.geometry.assembled`). Depends on
the mesh layer only.

Each slave vertex s is projected onto the closest point of the master surface (a triangle
set or a part): the foot point lies in master triangle (i, j, k) with barycentric weights
(w_i, w_j, w_k). The foot point is found exactly: a KD-tree on the master triangles'
centroids proposes candidates, the exact point-triangle closest point (Ericson, *Real-Time
Collision Detection*, 2005, sec. 5.1.5) is evaluated on them, vectorised, and the candidate
set is certified: a triangle T not examined has |p - c_T| >= d_k (the distance to the k-th
nearest centroid), so its distance is at least d_k - R_max (R_max the largest
centroid-to-vertex distance); where that bound does not exceed the best distance found, a
ball query of radius best + R_max supplies every possible candidate.

A slave vertex whose closest master point is farther than the tolerance (``tol`` times the
master's size, the largest extent of its bounding box) is an error that names the vertex:
its index in the joined mesh and in its own mesh (:mod:`gelshell.parts` convention), its
coordinates and the distance found.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .mesh import MeshError, SurfaceMesh

log = logging.getLogger(__name__)

__all__ = ["TieError", "TieProjection", "closest_points_on_triangles", "project_points",
           "slave_vertices", "master_triangles", "describe_vertex", "project_slave",
           "snap_to_master", "DEFAULT_TIE_TOL"]

#: Default tie tolerance, relative to the master's size (largest bounding-box extent).
DEFAULT_TIE_TOL = 1e-6


class TieError(MeshError):
    """A tie that cannot be built (a slave vertex without a master, a bad set)."""


@dataclass(frozen=True, eq=False)
class TieProjection:
    """Where each slave vertex lands on the master (reference configuration).

    slave (k,), triangle (k,) master triangle index, weights (k, 3) barycentric weights of
    the foot point on that triangle's vertices ``masters`` (k, 3), foot (k, 3), distance
    (k,) from the slave vertex to its foot point, tolerance the absolute tolerance used.
    """

    slave: np.ndarray
    triangle: np.ndarray
    masters: np.ndarray
    weights: np.ndarray
    foot: np.ndarray
    distance: np.ndarray
    tolerance: float


# ------------------------------------------------------------------ geometry kernels
def closest_points_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                                c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of triangle (a, b, c) to p, row by row (all (k, 3)).

    Returns (foot (k, 3), barycentric weights (k, 3) on (a, b, c)). Voronoi-region
    classification after Ericson (2005), sec. 5.1.5; exact on the triangle's interior,
    edges and vertices. A degenerate (zero-area) triangle gives a finite point of it, not
    necessarily the closest (the shell model rejects such triangles anyway).
    """
    p, a, b, c = (np.asarray(x, float) for x in (p, a, b, c))
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", x, y)

    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    one, zero = np.ones_like(d1), np.zeros_like(d1)

    def ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
        return np.divide(num, den, out=np.zeros_like(num), where=den != 0)

    t_ab = ratio(d1, d1 - d3)
    t_ac = ratio(d2, d2 - d6)
    t_bc = ratio(d4 - d3, (d4 - d3) + (d5 - d6))
    den = va + vb + vc
    v_in = ratio(vb, den)
    w_in = ratio(vc, den)
    conds = [
        (d1 <= 0) & (d2 <= 0),                              # vertex a
        (d3 >= 0) & (d4 <= d3),                             # vertex b
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),                  # edge ab
        (d6 >= 0) & (d5 <= d6),                             # vertex c
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),                  # edge ac
        (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0),    # edge bc
    ]
    choices_v = [zero, one, t_ab, zero, zero, 1.0 - t_bc]
    choices_w = [zero, zero, zero, one, t_ac, t_bc]
    v = np.select(conds, choices_v, default=v_in)
    w = np.select(conds, choices_w, default=w_in)
    bary = np.column_stack([1.0 - v - w, v, w])
    foot = a + v[:, None] * ab + w[:, None] * ac
    return foot, bary


def project_points(points: np.ndarray, surface_points: np.ndarray, triangles: np.ndarray,
                   k: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest point on a triangle surface for each query point (exact, see module doc).

    Parameters
    ----------
    points : (q, 3) query points.
    surface_points : (n, 3) and triangles (m, 3): the surface.
    k : centroids examined first per point (the rest only where the bound asks for it).

    Returns (triangle (q,), barycentric weights (q, 3), foot (q, 3), distance (q,)).
    """
    from scipy.spatial import cKDTree

    P = np.asarray(points, float).reshape(-1, 3)
    X = np.asarray(surface_points, float)
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    q, m = len(P), len(tri)
    if m == 0:
        raise TieError("the master surface has no triangles")
    if q == 0:
        return (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    corners = X[tri]  # (m, 3, 3)
    cen = corners.mean(axis=1)
    r_max = float(np.linalg.norm(corners - cen[:, None], axis=2).max())
    tree = cKDTree(cen)
    kk = min(int(k), m)
    d_c, cand = tree.query(P, kk)
    d_c, cand = d_c.reshape(q, kk), cand.reshape(q, kk)

    def exact(rows: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c3 = corners[tris]
        foot, bary = closest_points_on_triangles(P[rows], c3[:, 0], c3[:, 1], c3[:, 2])
        return foot, bary, np.linalg.norm(P[rows] - foot, axis=1)

    rows = np.repeat(np.arange(q), kk)
    foot, bary, dist = exact(rows, cand.ravel())
    best = np.argmin(dist.reshape(q, kk), axis=1)
    pick = np.arange(q) * kk + best
    out_t = cand.ravel()[pick].copy()
    out_w, out_f, out_d = bary[pick].copy(), foot[pick].copy(), dist[pick].copy()

    # certify: an unexamined triangle is at least d_c[:, -1] - r_max away
    unsure = np.nonzero(d_c[:, -1] - r_max < out_d)[0] if kk < m else np.zeros(0, np.int64)
    if len(unsure):
        lists = tree.query_ball_point(P[unsure], out_d[unsure] + r_max * (1 + 1e-12) + 1e-300)
        counts = np.fromiter((len(x) for x in lists), np.int64, len(lists))
        tris = np.fromiter((t for x in lists for t in x), np.int64, int(counts.sum()))
        rows = np.repeat(unsure, counts)
        foot, bary, dist = exact(rows, tris)
        # per-point argmin over its segment (every segment holds the triangle found
        # so far: |p - c_T| <= d(p, T) + R_T)
        order = np.lexsort((dist, rows))
        first = order[np.searchsorted(rows[order], unsure)]
        better = dist[first] < out_d[unsure]
        sel, src = unsure[better], first[better]
        out_t[sel], out_w[sel], out_f[sel], out_d[sel] = tris[src], bary[src], foot[src], \
            dist[src]
        log.debug("tie projection: %d of %d points needed a ball query (%d candidates)",
                  len(unsure), q, len(tris))
    return out_t, out_w, out_f, out_d


# ------------------------------------------------------------------------- sets
def slave_vertices(mesh: SurfaceMesh, slave: str | int) -> np.ndarray:
    """Slave vertices: a vertex set, an edge set's vertices, a triangle set's vertices
    (looked up in that order), or the vertices of part ``slave`` (an int)."""
    if isinstance(slave, (int, np.integer)):
        sel = mesh.part == int(slave)
        if not sel.any():
            raise TieError(f"tie: the mesh has no part {slave} (parts: "
                           f"{sorted(int(p) for p in np.unique(mesh.part))})")
        return np.unique(mesh.triangles[sel])
    if slave in mesh.vertex_sets:
        return mesh.vertex_sets[slave]
    if slave in mesh.edge_sets:
        return mesh.edge_set_vertices(slave)
    if slave in mesh.triangle_sets:
        return np.unique(mesh.triangles[mesh.triangle_sets[slave]])
    known = sorted(mesh.all_set_names)
    raise TieError(f"tie: no vertex, edge or triangle set named {slave!r} for the slave; "
                   f"the mesh has: {', '.join(known) or 'none'}")


def master_triangles(mesh: SurfaceMesh, master: str | int) -> np.ndarray:
    """Master triangles: a triangle set, or the triangles of part ``master`` (an int)."""
    if isinstance(master, (int, np.integer)):
        sel = np.nonzero(mesh.part == int(master))[0]
        if not len(sel):
            raise TieError(f"tie: the mesh has no part {master} (parts: "
                           f"{sorted(int(p) for p in np.unique(mesh.part))})")
        return sel
    if master in mesh.triangle_sets:
        return mesh.triangle_sets[master]
    raise TieError(f"tie: the master must be a triangle set or a part id; no triangle set "
                   f"named {master!r} (triangle sets: "
                   f"{', '.join(sorted(mesh.triangle_sets)) or 'none'})")


def describe_vertex(mesh: SurfaceMesh, v: int, slave: str | int) -> str:
    """'vertex 812 (vertex 17 of 'sensor')' using the joined-mesh convention of
    :mod:`gelshell.parts` (a piece is a contiguous vertex set and a triangle set of its
    name), or 'vertex 812' when no piece can be identified."""
    from .parts import SEPARATOR

    if isinstance(slave, str):
        names = [slave.split(SEPARATOR, 1)[0]]
    else:
        names = [k for k in mesh.vertex_sets if SEPARATOR not in k]
    for name in names:
        vs = mesh.vertex_sets.get(name)
        if (vs is None or name not in mesh.triangle_sets or not len(vs)
                or vs[-1] - vs[0] + 1 != len(vs) or not vs[0] <= v <= vs[-1]
                or len(vs) == mesh.n_vertices):
            continue
        return f"vertex {v} (vertex {v - int(vs[0])} of {name!r})"
    return f"vertex {v}"


# ------------------------------------------------------------------ projection
def project_slave(mesh: SurfaceMesh, slave: str | int, master: str | int,
                  tol: float = DEFAULT_TIE_TOL) -> TieProjection:
    """Project the slave vertices onto the master triangles (reference configuration).

    ``tol`` is relative to the master's size (largest extent of its bounding box); a slave
    vertex farther than that from the master raises :class:`TieError` naming it.
    """
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tie: tol must be a finite number >= 0, got {tol!r}")
    sv = np.asarray(slave_vertices(mesh, slave), np.int64)
    mt = np.asarray(master_triangles(mesh, master), np.int64)
    if not len(sv):
        raise TieError(f"tie: the slave {slave!r} has no vertices")
    mtri = mesh.triangles[mt]
    shared = np.intersect1d(sv, mtri)
    if len(shared):
        v = int(shared[0])
        raise TieError(f"tie of {slave!r} to {master!r}: slave "
                       f"{describe_vertex(mesh, v, slave)} is a vertex of the master "
                       f"surface ({len(shared)} such vertices); slave and master must not "
                       f"share vertices (join separate meshes with gelshell.parts)")
    mpts = mesh.points[np.unique(mtri)]
    size = float(np.ptp(mpts, axis=0).max()) or 1.0
    abs_tol = tol * size
    t, w, foot, dist = project_points(mesh.points[sv], mesh.points, mtri)
    bad = np.nonzero(dist > abs_tol)[0]
    if len(bad):
        i = int(bad[np.argmax(dist[bad])])
        v = int(sv[i])
        more = (f"; {len(bad) - 1} more slave vertices are beyond the tolerance"
                if len(bad) > 1 else "")
        raise TieError(
            f"tie of {slave!r} to {master!r}: slave {describe_vertex(mesh, v, slave)} at "
            f"({', '.join(f'{x:.6g}' for x in mesh.points[v])}) has no master "
            f"within the tolerance: the closest master point (triangle {int(mt[t[i]])}) is "
            f"{dist[i]:.3e} away, the tolerance is {abs_tol:.3e} (tol {tol:g} x master size "
            f"{size:.4g}){more}")
    log.info("tie %r -> %r: %d slave vertices on %d master triangles, max distance %.3e "
             "(tolerance %.3e)", slave, master, len(sv), len(mt), float(dist.max()), abs_tol)
    return TieProjection(slave=sv, triangle=mt[t], masters=mtri[t], weights=w, foot=foot,
                         distance=dist, tolerance=abs_tol)


def snap_to_master(mesh: SurfaceMesh, slave: str | int, master: str | int,
                   tol: float = DEFAULT_TIE_TOL) -> SurfaceMesh:
    """A copy of ``mesh`` whose slave vertices are moved onto their foot points.

    Use it where the slave only lies on the master up to a meshing gap (curved surfaces
    meshed independently: the chordal sag). After snapping the gap is zero, so a rigid
    motion of the master moves the slave rigidly (with a gap g the tied slave's position is
    R X_s + c + (R - I)(foot - X_s), not rigid), and the tie tolerance can stay tight. The
    slave's reference shape changes by at most the gap; ``tol`` here accepts that gap.
    """
    proj = project_slave(mesh, slave, master, tol)
    pts = np.array(mesh.points, copy=True)
    pts[proj.slave] = proj.foot
    log.info("snapped %d slave vertices of %r onto %r (max move %.3e)", len(proj.slave),
             slave, master, float(proj.distance.max()))
    return mesh.replace(points=pts)
