"""The phase field on the mesh graph (seed eq. 4, docs/theory.md#phase-field).

Nodal values p_i (1 intact, 0 broken) on the vertices of the fracturing parts solve, at
every vertex i,

    [4 l (1 - K) H_i / Gc + 1] p_i + 4 l^2 / a_i * sum_j w_ij (p_i - p_j) = 1,

with w_ij the edge weights of a graph Laplacian, a_i the vertex area and H_i the history
maximum of the nodal driving energy. It is the stationarity condition of the discrete
functional (per vertex parameters Gc_i, l_i, K_i, thickness t_i)

    Psi(p) = sum_i d_i (1 - p_i)^2 + p^T L_c p + sum_i a_i t_i [(1 - K_i) p_i^2 + K_i] H_i,
    d_i = a_i t_i Gc_i / (4 l_i),   (L_c)_ij = -c_ij w_ij,  c_ij = sqrt(c_i c_j),
    c_i = Gc_i l_i t_i,

(the regularised crack energy Gamma(p) = sum_i d_i (1 - p_i)^2 + p^T L_c p plus the degraded
tensile energy with W+ frozen at H); half its Hessian is the system

    S p = d,   S = diag(d + a t (1 - K) H) + L_c,

symmetric positive definite (diagonal > 0, L_c positive semi-definite). Row i divided by
d_i is the seed equation whenever the parameters are uniform around i (then c_ij = Gc l t). With uniform parameters Gamma is exactly
Gc t / (4 l) * [sum_i a_i (1 - p_i)^2 + 4 l^2 p^T L p], the lumped-mass discretisation of
Gc t / (4 l) * integral[(1 - p)^2 + 4 l^2 |grad p|^2] dA, so the reported crack energy is the
energy the solve minimises, not a post-processed estimate.

Choices (see docs/phasefield.md for the measurements behind them):

* Laplacian: ``"intrinsic"`` (default) is the intrinsic-Delaunay Laplacian of Sharp & Crane
  (2020, robust-laplacian): its weights are >= 0 on any mesh, so S is an M-matrix and the
  discrete maximum principle keeps p in [0, 1] and makes p non-increasing when H grows
  (irreversibility does not depend on mesh quality). ``"cotangent"`` is the plain cotangent
  Laplacian of the seed; its weights turn negative across edges whose opposite angles sum
  to more than 180 degrees, and p then can leave [0, 1]. On Delaunay meshes both agree.
* Vertex area: barycentric (a third of each adjacent triangle) by default: positive on any
  mesh, the same area weighting that spreads the element driving energy to the nodes (so
  sum_i a_i H_i is the area integral of the spread field) and the same for both Laplacians.
  ``"mixed"`` (Meyer et al. 2003 mixed Voronoi) is offered for comparison.
* Parts: Gc and l are given per part; a part without them (e.g. Ogden heart tissue) has no
  phase field, its vertices keep p = 1. A vertex on an interface between fracturing parts
  takes (Gc, l, K, t) of the adjacent part with the smallest Gc * t (the energy per unit
  crack length): a crack along an interface runs in the weaker part, the conservative choice
  for a designer. Edge coefficients are geometric means so S stays symmetric.
* Pre-cracks: p = 0 prescribed on vertex or edge sets, eliminated from the solve.
* Tied pairs: the two sides of a half-turn symmetry cut (:class:`gelshell.bcs.HalfTurn`)
  take one p and one history, so the reduced model is exactly the part of the full one
  it stands for (the full model's vertex on the cut sees the triangles of both sides).
* Models (per part, :class:`PhaseFieldParams` ``model``): "AT2" above (the seed's, the
  default) or "AT1" (docs/phasefield.md#6-at1-an-elastic-threshold): the local term
  e_i (1 - p_i), e_i = a_i t_i 3 Gc_i/(16 l_i), instead of d_i (1 - p_i)^2 and gradient
  coefficients c_i = 3/4 Gc_i l_i t_i, i.e. 3 Gc/(16 l) [(1 - p) + 4 l^2 |grad p|^2]: the
  standard AT1 Gc/(c_w ell) (d + ell^2 |grad d|^2), c_w = 8/3, with the same ell = 2 l as
  the seed's AT2. Its step is bound-constrained, 0 <= p <= p_prev on AT1 vertices, by
  the primal-dual active set method (:mod:`gelshell.boxqp`): elastic (p = 1 exactly)
  while H <= 3 Gc/(32 l (1 - K)). AT2 vertices keep the plain solve.

Shapes: n vertices, m triangles of the mesh; all nodal arrays are (n,), element arrays (m,).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from .materials import degradation
from .mesh import MeshError, SurfaceMesh

log = logging.getLogger(__name__)

__all__ = ["PhaseFieldParams", "PhaseField", "LAPLACIANS", "MODELS", "AT1_GRADIENT",
           "IRREVERSIBILITY", "cotangent_weights",
           "cotangent_laplacian", "intrinsic_laplacian", "triangle_vertex_areas",
           "vertex_areas", "homogeneous_phase_field", "homogeneous_uniaxial_tension",
           "at1_threshold", "critical_stress", "length_from_strength",
           "hydrogel_split_modulus"]

LAPLACIANS = ("intrinsic", "cotangent")

#: How AT1 vertices are kept from healing (docs/phasefield.md#6-at1-an-elastic-threshold,
#: 6.9): "history" (default) drives them, like AT2, with the history H = max(H_n, W+) on
#: top of the bound p <= p_prev; "bound" drives them with the current spread W+ and lets
#: the bound alone be the irreversibility (the variational AT1 of Bourdin, Francfort &
#: Marigo 2000, Pham et al. 2011). AT2 vertices always keep the history: they have no bound.
IRREVERSIBILITY = ("history", "bound")


#: The phase-field models (docs/phasefield.md#6-at1-an-elastic-threshold): "AT2" (the
#: seed's, the default) and "AT1" (linear local dissipation, an elastic threshold).
MODELS = ("AT2", "AT1")

#: AT1's share of the AT2 coefficients at the same l: the AT1 density
#: 3 Gc/(16 l) [(1 - p) + 4 l^2 |grad p|^2] (Gc/(c_w ell) (d + ell^2 |grad d|^2) with
#: c_w = 8/3, ell = 2 l, d = 1 - p) has its gradient coefficient 3/4 of AT2's Gc l.
AT1_GRADIENT = 0.75


@dataclass(frozen=True)
class PhaseFieldParams:
    """Fracture properties of a part: critical energy release rate Gc (energy per crack
    area), regularisation length l (> 0 both) and the model, "AT2" (default, seed eq. 4)
    or "AT1" (elastic threshold). The same l means the same ell = 2 l in both models
    (docs/phasefield.md#6-at1-an-elastic-threshold)."""

    Gc: float
    l: float
    model: str = "AT2"

    def __post_init__(self) -> None:
        for name in ("Gc", "l"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PhaseFieldParams: {name} must be finite and > 0, got {v!r}")
        if self.model not in MODELS:
            raise ValueError(f"PhaseFieldParams: model must be one of {MODELS}, "
                             f"got {self.model!r}")


# ----------------------------------------------------------------------------- geometry
def _cotangents(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) cotangent of the angle at each triangle vertex and (m,) triangle areas."""
    p = points[triangles]  # (m, 3, 3)
    cot = np.zeros(triangles.shape)
    area = np.zeros(len(triangles))
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cr = np.linalg.norm(np.cross(u, v), axis=1)  # twice the area
        if np.any(cr <= 0):
            t = int(np.argmin(cr))
            raise MeshError(f"triangle {t} {triangles[t].tolist()} has zero area")
        cot[:, k] = np.einsum("ij,ij->i", u, v) / cr
        area = 0.5 * cr
    return cot, area


def cotangent_weights(points: np.ndarray, triangles: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Edges (k, 2) (sorted vertex pairs) and their weights w (k,) = 1/2 (cot a + cot b)
    summed over the (one or two) triangles of the edge; negative on non-Delaunay edges."""
    cot, _ = _cotangents(points, triangles)
    i = np.concatenate([triangles[:, 1], triangles[:, 2], triangles[:, 0]])
    j = np.concatenate([triangles[:, 2], triangles[:, 0], triangles[:, 1]])
    w = 0.5 * np.concatenate([cot[:, 0], cot[:, 1], cot[:, 2]])
    pairs = np.sort(np.column_stack([i, j]), axis=1)
    edges, inv = np.unique(pairs, axis=0, return_inverse=True)
    return edges, np.bincount(inv.ravel(), weights=w, minlength=len(edges))


def _laplacian_from_weights(n: int, edges: np.ndarray, w: np.ndarray) -> sp.csr_matrix:
    """L (n, n): L_ij = -w_ij, L_ii = sum_j w_ij (so L 1 = 0 and p^T L p = sum w (pi-pj)^2)."""
    i, j = edges[:, 0], edges[:, 1]
    off = sp.coo_matrix((np.concatenate([-w, -w]), (np.concatenate([i, j]),
                                                    np.concatenate([j, i]))), shape=(n, n))
    diag = np.bincount(np.concatenate([i, j]), weights=np.concatenate([w, w]), minlength=n)
    return (off + sp.diags(diag)).tocsr()


def cotangent_laplacian(points: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """Plain cotangent Laplacian (n, n) of the triangles (the seed's weights), positive
    semi-definite, L_ij = -w_ij (the P1 finite-element stiffness matrix)."""
    edges, w = cotangent_weights(points, triangles)
    return _laplacian_from_weights(len(points), edges, w)


def intrinsic_laplacian(points: np.ndarray, triangles: np.ndarray,
                        mollify_factor: float = 1e-5) -> sp.csr_matrix:
    """Intrinsic-Delaunay Laplacian (n, n) (Sharp & Crane 2020) via robust-laplacian.

    ``robust_laplacian.mesh_laplacian`` returns (L, M): L the positive semi-definite weak
    Laplacian with L_ij = -w_ij >= 0 weights of the intrinsic Delaunay triangulation (the
    same sign convention as :func:`cotangent_laplacian`) and M the diagonal barycentric mass
    of that intrinsic triangulation (not used here: areas come from the reference mesh).
    Edge lengths are mollified by ``mollify_factor`` times the mean edge length (relative
    change of the weights ~1e-5) to make near-degenerate triangles safe. Vertices that no
    triangle uses get an empty row.
    """
    try:
        import robust_laplacian
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the intrinsic Laplacian needs robust-laplacian: "
                          "pip install 'robust-laplacian==1.1.0'") from exc
    n = len(points)
    used = np.unique(triangles)
    local = np.full(n, -1, np.int64)
    local[used] = np.arange(len(used))
    L, _ = robust_laplacian.mesh_laplacian(np.ascontiguousarray(points[used], float),
                                           np.ascontiguousarray(local[triangles], np.int64),
                                           mollify_factor)
    L = sp.coo_matrix(L)
    return sp.csr_matrix((L.data, (used[L.row], used[L.col])), shape=(n, n))


def triangle_vertex_areas(points: np.ndarray, triangles: np.ndarray,
                          kind: str = "barycentric") -> np.ndarray:
    """(m, 3) share of each triangle's area given to each of its vertices.

    ``"barycentric"``: A/3 each. ``"mixed"``: the mixed Voronoi cell of Meyer, Desbrun,
    Schroeder & Barr (2003): the circumcentric (Voronoi) share in non-obtuse triangles,
    A/2 to the obtuse vertex and A/4 to the others in obtuse ones. Both sum to A.
    """
    cot, area = _cotangents(points, triangles)
    if kind == "barycentric":
        return np.repeat(area[:, None] / 3.0, 3, axis=1)
    if kind != "mixed":
        raise ValueError(f"vertex area kind must be 'barycentric' or 'mixed', got {kind!r}")
    p = points[triangles]
    sq = np.stack([np.sum((p[:, (k + 2) % 3] - p[:, (k + 1) % 3]) ** 2, axis=1)
                   for k in range(3)], axis=1)  # squared length of the edge opposite k
    out = np.zeros(triangles.shape)
    for k in range(3):
        # Voronoi share of vertex k: 1/8 (|e_k,k+1|^2 cot(k+2) + |e_k,k+2|^2 cot(k+1))
        out[:, k] = 0.125 * (sq[:, (k + 2) % 3] * cot[:, (k + 2) % 3]
                             + sq[:, (k + 1) % 3] * cot[:, (k + 1) % 3])
    obtuse = cot < 0  # angle > 90 degrees at that vertex
    any_obt = obtuse.any(axis=1)
    out[any_obt] = np.where(obtuse[any_obt], 0.5, 0.25) * area[any_obt, None]
    return out


def vertex_areas(points: np.ndarray, triangles: np.ndarray,
                 kind: str = "barycentric") -> np.ndarray:
    """(n,) vertex areas a_i (see :func:`triangle_vertex_areas`)."""
    share = triangle_vertex_areas(points, triangles, kind)
    return np.bincount(triangles.ravel(), weights=share.ravel(), minlength=len(points))


# ----------------------------------------------------------------------------- phase field
class PhaseField:
    """Seed eq. 4 on a mesh: assembly, solve, history spreading and crack energy.

    Parameters
    ----------
    mesh : the reference surface.
    Gc, l, K, thickness : (m,) per-triangle fracture energy, length scale, residual
        stiffness and shell thickness; triangles with a non-finite Gc have no phase field.
    laplacian : "intrinsic" (default) or "cotangent".
    area : "barycentric" (default) or "mixed" vertex areas.
    precrack : (k,) vertex indices with p = 0 prescribed.
    tied : (k, 2) disjoint vertex pairs that take one value of p and of the history H (the
        two sides of a half-turn symmetry cut). The system is reduced by P (free vertices to
        unknowns, a pair one column): P^T S P. With H spread as the pair's area-weighted
        mean, Psi of the reduced model is exactly half that of the model it stands for.
    model : "AT2" (default) or "AT1", one for all triangles or (m,) per triangle; a vertex
        takes the model of the triangle it takes its parameters from. AT1 vertices have
        the local term e_i (1 - p_i) instead of d_i (1 - p_i)^2 (``d`` is 0 there, ``e`` is
        0 on AT2 vertices), gradient coefficient c_i = 3/4 Gc l t, and the bounds
        0 <= p_i <= p_prev,i in :meth:`solve` (a bound-constrained solve, :mod:`gelshell.boxqp`).
    irreversibility : "history" (default) or "bound" (:data:`IRREVERSIBILITY`): with
        "bound" the AT1 vertices' H is the current spread W+ (:meth:`update_history`).

    Use :meth:`for_parts` to build it from sections and per-part :class:`PhaseFieldParams`.
    """

    def __init__(self, mesh: SurfaceMesh, Gc: np.ndarray, l: np.ndarray, K: np.ndarray,
                 thickness: np.ndarray, laplacian: str = "intrinsic",
                 area: str = "barycentric", precrack: np.ndarray | None = None,
                 tied: np.ndarray | None = None, model: str | Sequence[str] = "AT2",
                 irreversibility: str = "history") -> None:
        if laplacian not in LAPLACIANS:
            raise ValueError(f"laplacian must be one of {LAPLACIANS}, got {laplacian!r}")
        if irreversibility not in IRREVERSIBILITY:
            raise ValueError(f"irreversibility must be one of {IRREVERSIBILITY}, "
                             f"got {irreversibility!r}")
        m, n = mesh.n_triangles, mesh.n_vertices
        kinds = np.broadcast_to(np.asarray(model, dtype=object), (m,))
        bad = sorted({str(k) for k in kinds} - set(MODELS))
        if bad:
            raise ValueError(f"PhaseField: model must be one of {MODELS}, got {bad[0]!r}")
        at1_tri = kinds == "AT1"  # (m,)
        arrs = [np.broadcast_to(np.asarray(v, float), (m,)).copy()
                for v in (Gc, l, K, thickness)]
        Gc, l, K, t = arrs
        active = np.isfinite(Gc)
        if not active.any():
            raise ValueError("PhaseField: no triangle has fracture parameters")
        for name, v in (("Gc", Gc), ("l", l), ("thickness", t)):
            if np.any(~(v[active] > 0)):
                raise ValueError(f"PhaseField: {name} must be > 0 on fracturing triangles")
        if np.any((K[active] < 0) | (K[active] >= 1)):
            raise ValueError("PhaseField: K must lie in [0, 1)")
        self.mesh = mesh
        self.laplacian = laplacian
        self.area_kind = area
        self.active_triangles = np.nonzero(active)[0]
        tri = mesh.triangles[active]
        share = triangle_vertex_areas(mesh.points, tri, area)  # (ma, 3)
        self.a = np.bincount(tri.ravel(), weights=share.ravel(), minlength=n)  # (n,)
        self.active = self.a > 0  # vertices of fracturing triangles
        # per-vertex parameters from the adjacent triangle with the smallest Gc t (ties:
        # the lowest triangle index): sort the (vertex, Gc t) pairs, take the first per vertex
        verts = tri.ravel()
        tris = np.repeat(np.arange(len(tri)), 3)
        order = np.lexsort((tris, (Gc * t)[active][tris], verts))
        first_v, first = np.unique(verts[order], return_index=True)
        pick = tris[order][first]  # (n_active_vertices,) chosen triangle (active index)
        self.Gc = np.full(n, np.nan)
        self.l = np.full(n, np.nan)
        self.K = np.zeros(n)
        self.t = np.zeros(n)
        for dst, src in ((self.Gc, Gc), (self.l, l), (self.K, K), (self.t, t)):
            dst[first_v] = src[active][pick]
        self.at1 = np.zeros(n, bool)  # (n,) vertices of the AT1 model
        self.at1[first_v] = at1_tri[active][pick]
        self.irreversibility = irreversibility
        # (n,) vertices whose H is the current driving energy (no max with H_n)
        self.current_driving = self.at1 & (irreversibility == "bound")
        # history spreading: H_i = sum_T a_iT W_T / a_i over fracturing triangles
        rows = tri.ravel()
        cols = np.repeat(self.active_triangles, 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            wts = share.ravel() / self.a[rows]
        self._spread = sp.csr_matrix((wts, (rows, cols)), shape=(n, m))  # (n, m)
        self.tied = self._check_tied(tied)
        if len(self.tied):  # a tied pair's history is the area-weighted mean of both
            i, j = self.tied[:, 0], self.tied[:, 1]
            wi = self.a[i] / (self.a[i] + self.a[j])
            A = sp.identity(n, format="lil")
            A[i, i], A[i, j], A[j, i], A[j, j] = wi, 1.0 - wi, wi, 1.0 - wi
            self._spread = (A.tocsr() @ self._spread).tocsr()
        self._mean = sp.csr_matrix((np.full(3 * m, 1.0 / 3.0),
                                    (np.repeat(np.arange(m), 3), mesh.triangles.ravel())),
                                   shape=(m, n))  # (m, n)
        # Laplacian of the fracturing triangles and its parameter-weighted version
        if laplacian == "intrinsic":
            Lap = intrinsic_laplacian(mesh.points, tri)
        else:
            Lap = cotangent_laplacian(mesh.points, tri)
        self.L = Lap  # (n, n) unweighted, L_ij = -w_ij
        c = np.where(self.active, np.nan_to_num(self.Gc) * np.nan_to_num(self.l) * self.t, 0.0)
        c = np.where(self.at1, AT1_GRADIENT * c, c)
        W = -sp.triu(Lap, k=1).tocoo()  # w_ij for i < j
        cw = W.data * np.sqrt(c[W.row] * c[W.col])
        self.Lc = _laplacian_from_weights(n, np.column_stack([W.row, W.col]), cw)
        d = np.where(self.active,
                     self.a * self.t * np.nan_to_num(self.Gc) / (4.0 * np.where(
                         self.active, self.l, 1.0)), 0.0)
        # AT2: d_i (1 - p_i)^2 with d = a t Gc/(4 l); AT1: e_i (1 - p_i), e = a t 3 Gc/(16 l)
        self.d = np.where(self.at1, 0.0, d)
        self.e = np.where(self.at1, AT1_GRADIENT * d, 0.0)
        self.rhs = self.d + 0.5 * self.e  # (n,) right-hand side of S p = rhs (= d for AT2)
        self.weights = W.data  # (k,) edge weights of the chosen Laplacian (for reports)
        self.last_box: Any = None  # the BoxQPResult of the last bound-constrained solve
        self.set_precrack(precrack)

    # ------------------------------------------------------------------ building
    @classmethod
    def for_parts(cls, mesh: SurfaceMesh, sections: Mapping[int, Any],
                  fracture: PhaseFieldParams | Mapping[int, PhaseFieldParams | None],
                  laplacian: str = "intrinsic", area: str = "barycentric",
                  precrack: Sequence[str] = (), tied: np.ndarray | None = None,
                  irreversibility: str = "history") -> "PhaseField":
        """From shell sections (part id -> Section) and fracture parameters (one
        :class:`PhaseFieldParams` for every hydrogel part, or part id -> params or None).
        ``precrack`` names vertex or edge sets where p = 0; ``tied`` (k, 2) vertex pairs
        share one p and one history (a half-turn cut, :func:`gelshell.bcs.tied_vertices`);
        ``irreversibility`` as for the constructor."""

        m = mesh.n_triangles
        Gc, ll, K, t = (np.full(m, np.nan) for _ in range(4))
        kinds = np.full(m, "AT2", dtype=object)
        for pid, sec in sections.items():
            if isinstance(fracture, PhaseFieldParams):
                fp = fracture if sec.material.fractures else None
            else:
                fp = fracture.get(int(pid))
            sel = mesh.part == pid
            t[sel] = sec.thickness
            if fp is None:
                continue
            if not sec.material.fractures:
                raise ValueError(f"part {pid}: fracture parameters need a material that "
                                 f"fractures (a split W+, e.g. Hydrogel), got "
                                 f"{type(sec.material).__name__}")
            Gc[sel], ll[sel], K[sel] = fp.Gc, fp.l, sec.material.residual_stiffness
            kinds[sel] = fp.model
        pre = [mesh.vertex_set(name) for name in precrack]
        verts = np.unique(np.concatenate(pre)) if pre else None
        return cls(mesh, Gc, ll, np.nan_to_num(K), t, laplacian=laplacian, area=area,
                   precrack=verts, tied=tied, model=kinds, irreversibility=irreversibility)

    def _check_tied(self, tied: np.ndarray | None) -> np.ndarray:
        if tied is None or not len(tied):
            return np.zeros((0, 2), np.int64)
        t = np.sort(np.asarray(tied, np.int64).reshape(-1, 2), axis=1)
        if t.min() < 0 or t.max() >= self.mesh.n_vertices:
            raise MeshError("tied vertex index out of range")
        if np.any(t[:, 0] == t[:, 1]) or len(np.unique(t.ravel())) != t.size:
            raise ValueError("tied vertex pairs must be disjoint pairs of distinct vertices")
        if not self.active[t].all():
            raise ValueError("tied vertices must belong to fracturing parts")
        return t

    def set_precrack(self, vertices: np.ndarray | None) -> None:
        """Prescribe p = 0 on ``vertices`` (k,) (replaces any previous pre-crack)."""
        n = self.mesh.n_vertices
        zero = np.zeros(n, bool)
        if vertices is not None and len(vertices):
            v = np.asarray(vertices, np.int64)
            if v.min() < 0 or v.max() >= n:
                raise MeshError("pre-crack vertex index out of range")
            if not self.active[v].all():
                raise ValueError("pre-crack vertices must belong to fracturing parts")
            zero[v] = True
        zero[self.tied[zero[self.tied].any(axis=1)].ravel()] = True  # a pre-crack ties over
        self.precrack = np.nonzero(zero)[0]
        self.free = np.nonzero(self.active & ~zero)[0]  # the unknowns of the solve
        # P (n_free, n_red): a tied pair is one unknown (the column of its first vertex)
        col = np.full(self.n, -1, np.int64)
        col[self.free] = np.arange(len(self.free))
        keep = np.ones(len(self.free), bool)
        pairs = self.tied[~zero[self.tied].any(axis=1)]
        keep[col[pairs[:, 1]]] = False
        red = np.cumsum(keep) - 1
        target = red.copy()
        target[col[pairs[:, 1]]] = red[col[pairs[:, 0]]]
        self._P = sp.csr_matrix((np.ones(len(self.free)), (np.arange(len(self.free)), target)),
                                shape=(len(self.free), int(keep.sum())))
        self._Lff = (self._P.T @ self.Lc[self.free][:, self.free] @ self._P).tocsc()
        self._Pcoo = self._P.tocoo()
        self._count = np.asarray(self._P.sum(axis=0)).ravel()  # (n_q,) vertices per unknown

    # ------------------------------------------------------------------ fields
    @property
    def n(self) -> int:
        return self.mesh.n_vertices

    def element_field(self, p: np.ndarray) -> np.ndarray:
        """(m,) element phase field, the mean of the three nodal values (seed 2.1)."""
        return self._mean @ np.asarray(p, float)

    def nodal_driving(self, w_elem: np.ndarray) -> np.ndarray:
        """(n,) area-weighted average of the element driving energy Wbar+ (m,) over the
        fracturing triangles around each vertex (0 on vertices without phase field)."""
        return self._spread @ np.asarray(w_elem, float)

    def update_history(self, H: np.ndarray, w_elem: np.ndarray) -> np.ndarray:
        """(n,) new history max(H, spread(Wbar+)): H never decreases (irreversibility).
        With ``irreversibility="bound"`` the AT1 vertices take the current spread(Wbar+)
        instead: their bound p <= p_prev is the irreversibility, and the minimiser of the
        current energy (not of the largest past one) is the variational AT1 step."""
        S = self.nodal_driving(w_elem)
        return np.where(self.history_active(S, H), S, H)

    def history_active(self, S: np.ndarray, H: np.ndarray) -> np.ndarray:
        """(n,) bool: the vertices whose new history is the driving energy S (n,) itself
        rather than the old history H (n,): S > H, and every AT1 vertex with
        ``irreversibility="bound"``. The one rule for both schemes (the staggered update
        above, the monolithic Jacobian's dH/dS)."""
        return (np.asarray(S) > np.asarray(H)) | self.current_driving

    def system(self, H: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """S (n, n) and rhs (n,) of the full system S p = rhs (rhs = d for AT2, e/2 for AT1;
        rows of vertices without phase field are zero): half the Hessian and minus half
        the gradient at p = 0 of Psi. For tests and inspection; :meth:`solve` eliminates
        fixed values (and bounds AT1)."""
        diag = self.d + self.a * self.t * (1.0 - self.K) * np.asarray(H, float)
        return (sp.diags(diag) + self.Lc).tocsr(), self.rhs.copy()

    @property
    def has_bounds(self) -> bool:
        """True when some vertex is AT1 (then :meth:`solve` is bound-constrained)."""
        return bool(self.at1[self.free].any())

    def bounds(self, p_prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lo, up) (n_q,) bounds of the reduced unknowns: 0 <= p <= min(1, p_prev) on AT1
        vertices (p_prev (n,) the last accepted phase field: irreversibility), unbounded on
        AT2 ones (their maximum principle keeps them in [0, 1] with the intrinsic Laplacian;
        bounding them would change the seed's AT2). A tied pair takes its tighter bound."""
        f, P = self.free, self._Pcoo
        up_v = np.where(self.at1[f], 1.0, np.inf)
        if p_prev is not None:
            pp = np.asarray(p_prev, float)
            if pp.shape != (self.n,):
                raise ValueError(f"p_prev must have shape ({self.n},), got {pp.shape}")
            up_v = np.where(self.at1[f], np.minimum(up_v, pp[f]), up_v)
        lo_v = np.where(self.at1[f], 0.0, -np.inf)
        n_q = P.shape[1]
        up, lo = np.full(n_q, np.inf), np.full(n_q, -np.inf)
        np.minimum.at(up, P.col, up_v[P.row])
        np.maximum.at(lo, P.col, lo_v[P.row])
        return lo, np.maximum(up, lo)

    def q_of(self, p: np.ndarray) -> np.ndarray:
        """(n_q,) the reduced unknowns of a nodal field p (n,): the mean over a tied pair."""
        return (self._P.T @ np.asarray(p, float)[self.free]) / self._count

    def reduced_system(self, H: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
        """(S_red (n_q, n_q), rhs_red (n_q,)): the system on the reduced unknowns (free
        vertices, a tied pair one unknown), P^T S_ff P and P^T rhs_f (the pre-crack's
        p = 0 adds nothing to the rhs)."""
        H = np.asarray(H, float)
        if H.shape != (self.n,):
            raise ValueError(f"H must have shape ({self.n},), got {H.shape}")
        f, P = self.free, self._P
        diag = self.d[f] + self.a[f] * self.t[f] * (1.0 - self.K[f]) * H[f]
        S = (self._Lff + sp.diags(P.T @ diag, format="csc")).tocsc()
        return S, P.T @ self.rhs[f]

    def solve(self, H: np.ndarray, p_prev: np.ndarray | None = None) -> np.ndarray:
        """(n,) p minimising Psi(p; H) with p = 0 on the pre-crack and p = 1 where there
        is no phase field.

        AT2 only: S(H) p = d, one sparse LU of the SPD system on the free vertices
        (SuperLU in symmetric mode: its diagonal pivots are the Cholesky ones for an SPD
        matrix); ``p_prev`` is not used (the maximum principle makes p non-increasing).
        With AT1 vertices: the bound-constrained minimisation with 0 <= p <= min(1,
        p_prev) on them (:meth:`bounds`), by the primal-dual active set method
        (:func:`gelshell.boxqp.box_qp`) warm-started at p_prev (why:
        docs/phasefield.md#6-at1-an-elastic-threshold)."""
        from .boxqp import box_qp, solve_spd

        S, b = self.reduced_system(H)
        f, P = self.free, self._P
        p = np.ones(self.n)
        p[self.precrack] = 0.0
        if not self.has_bounds:
            p[f] = P @ solve_spd(S, b)
            return p
        lo, up = self.bounds(p_prev)
        x0 = None if p_prev is None else self.q_of(p_prev)
        res = box_qp(S, b, lo, up, x0=x0)
        self.last_box = res
        p[f] = P @ res.x
        return p

    def crack_energy(self, p: np.ndarray) -> float:
        """Gamma(p) = sum_i [d_i (1 - p_i)^2 + e_i (1 - p_i)] + p^T L_c p: the regularised
        crack energy Gc/(4 l) integral[(1 - p)^2 + 4 l^2 |grad p|^2] dA * t of AT2 (d) and
        3 Gc/(16 l) integral[(1 - p) + 4 l^2 |grad p|^2] dA * t of AT1 (e; L_c carries the
        3/4 on AT1 vertices), with the lumped mass a_i for the local term and the graph
        Laplacian for the gradient term."""
        p = np.asarray(p, float)
        q = 1.0 - p
        return float(self.d @ (q * q) + self.e @ q + p @ (self.Lc @ p))

    def vertex_crack_energy(self, p: np.ndarray) -> np.ndarray:
        """(n,) per-vertex shares of :meth:`crack_energy` (they sum to it)."""
        p = np.asarray(p, float)
        q = 1.0 - p
        return self.d * q * q + self.e * q + p * (self.Lc @ p)

    def energy(self, p: np.ndarray, H: np.ndarray) -> float:
        """The functional Psi(p) whose minimiser :meth:`solve` returns (crack energy plus the
        degraded history energy sum a t g(p) H)."""
        p = np.asarray(p, float)
        g = degradation(p, self.K)
        return self.crack_energy(p) + float(np.sum(self.a * self.t * g * np.asarray(H)))

    def negative_weights(self, rel_tol: float = 1e-12) -> int:
        """Number of edges with a negative weight in the chosen Laplacian (below
        ``-rel_tol`` times the largest weight: zero weights of right angles come out of the
        intrinsic construction as round-off of either sign)."""
        w = self.weights
        return int(np.sum(w < -rel_tol * (np.abs(w).max(initial=0.0))))



# ----------------------------------------------------------------------------- closed forms
def at1_threshold(Gc: float, l: float, K: float) -> float:
    """H_c = 3 Gc / (32 l (1 - K)): the driving energy below which a homogeneous AT1 field
    stays at p = 1 (the slope of Psi at p = 1, -3 Gc/(16 l) + 2 (1 - K) H, is <= 0); in
    ell = 2 l the standard 3 Gc / (16 ell) (Pham et al. 2011) divided by (1 - K)."""
    return 3.0 * Gc / (32.0 * l * (1.0 - K))


def homogeneous_phase_field(H: float | np.ndarray, Gc: float, l: float, K: float,
                            model: str = "AT2") -> float | np.ndarray:
    """The minimiser of Psi for uniform H (the Laplacian term vanishes on a constant field,
    on any mesh and any closed surface). AT2: p = 1 / (1 + 4 l (1 - K) H / Gc) (seed
    eq. 4); AT1: p = min(1, H_c / H), H_c = :func:`at1_threshold` (the stationary point
    3 Gc / (32 l (1 - K) H) of the local term when it lies below the bound p <= 1)."""
    H = np.asarray(H, float)
    if model == "AT2":
        return 1.0 / (1.0 + 4.0 * l * (1.0 - K) * H / Gc)
    if model != "AT1":
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    Hc = at1_threshold(Gc, l, K)
    with np.errstate(divide="ignore"):
        return np.minimum(1.0, Hc / H)


def critical_stress(Gc: float, l: float, E_eff: float, model: str = "AT2") -> float:
    """Peak stress of a homogeneous bar in the small-strain limit, with ell = 2 l and
    E_eff = E / r, r = W+/W the tensile share of the energy in uniaxial tension (0.8254
    for the hydrogel mu 1, chi 2.17; ``E_eff`` of the hydrogel: :func:`hydrogel_split_modulus`),
    K neglected: AT1 sqrt(3 Gc E_eff / (8 ell)) (the elastic limit, also the peak),
    AT2 sqrt(27 Gc E_eff / (256 ell)) (reached at p = 3/4)
    (docs/phasefield.md#6-at1-an-elastic-threshold)."""
    ell = 2.0 * l
    if model == "AT1":
        return math.sqrt(3.0 * Gc * E_eff / (8.0 * ell))
    if model == "AT2":
        return math.sqrt(27.0 * Gc * E_eff / (256.0 * ell))
    raise ValueError(f"model must be one of {MODELS}, got {model!r}")


def length_from_strength(Gc: float, sigma_c: float, E_eff: float, model: str = "AT1"
                         ) -> float:
    """The l (= ell / 2) whose :func:`critical_stress` is the measured strength sigma_c:
    AT1 l = 3 Gc E_eff / (16 sigma_c^2), AT2 l = 27 Gc E_eff / (512 sigma_c^2)."""
    if not (sigma_c > 0 and Gc > 0 and E_eff > 0):
        raise ValueError("length_from_strength: Gc, sigma_c and E_eff must be > 0")
    return critical_stress(Gc, 1.0, E_eff, model) ** 2 / sigma_c ** 2  # sigma_c^2 ~ 1 / l


def hydrogel_split_modulus(mu: float, chi: float) -> float:
    """E_eff = E / r of the hydrogel at small strain: E = mu (3 chi + 2 mu)/(chi + mu)
    (chi the Lame constant), and r = W+/W in uniaxial tension = [mu + chi/2 (1 - 2 nu)^2]
    / (E/2), nu = chi / (2 (chi + mu)): the split puts the stretched direction and the
    volume growth (J > 1 for nu < 1/2) into W+ and the lateral contraction into W-, so
    E_eff = E^2 / (2 mu + chi (1 - 2 nu)^2). For mu 1, chi 2.17: E = 2.6845, r = 0.8254,
    E_eff = 3.2523."""
    E = mu * (3.0 * chi + 2.0 * mu) / (chi + mu)
    nu = chi / (2.0 * (chi + mu))
    return E * E / (2.0 * mu + chi * (1.0 - 2.0 * nu) ** 2)


def homogeneous_uniaxial_tension(stretch: float | np.ndarray, params: np.ndarray,
                                 Gc: float, l: float, H0: float = 0.0,
                                 model: str = "AT2") -> dict[str, Any]:
    """Semi-analytic homogeneous solution of the split model in uniaxial plane-stress
    tension, for a monotone (ascending) sequence of stretches.

    At each stretch lambda1 the state is the fixed point of the staggered scheme: the
    lateral stretch lambda2 (S22 = 0) and the thickness stretch lambda3 (S33 = 0) depend on
    the degradation gp = g(p) (both are computed by
    :func:`gelshell.materials.uniaxial_tension_hydrogel` at that gp), the history is
    H = max(H_prev, W+(lambda1; gp)) with W+ the undegraded tensile energy at that state,
    and p = 1 / (1 + 4 l (1 - K) H / Gc) (the uniform solution of seed eq. 4; ``model``
    "AT1": p = min(1, H_c / H), :func:`homogeneous_phase_field`, so p = 1 exactly while
    W+ <= H_c). The scalar equation for p is solved by Brent's method on [0, 1]. H_prev is
    the history of the previous stretch of the sequence (``H0`` before the first), so the
    sequence must be the loading path (on it H grows, so p <= p_prev holds by itself).

    Parameters: stretch (k,) ascending; params (3,) [mu, chi, K]; Gc, l.
    Returns dict of (k,) arrays (floats for a scalar stretch): P11 (nominal stress),
    p, gp, H, Wplus, lateral, lambda3.
    """
    from scipy.optimize import brentq  # only this closed form needs it

    from .materials import uniaxial_tension_hydrogel

    params = np.asarray(params, float)
    K = float(params[2])
    lam = np.atleast_1d(np.asarray(stretch, float)).ravel()
    if np.any(np.diff(lam) < 0):
        raise ValueError("homogeneous_uniaxial_tension: stretches must be ascending "
                         "(a monotone loading path)")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    at1, Hc = model == "AT1", at1_threshold(Gc, l, K)
    keys = ("P11", "p", "gp", "H", "Wplus", "lateral", "lambda3")
    out: dict[str, list[float]] = {k: [] for k in keys}
    H_prev = float(H0)
    for l1 in lam.tolist():

        def state(p: float, l1: float = l1) -> tuple[dict[str, Any], float, float]:
            gp = degradation(p, K)
            ref = uniaxial_tension_hydrogel(l1, gp, params)
            return ref, gp, max(H_prev, float(ref["Wplus"]))

        def resid(p: float) -> float:
            _, _, H = state(p)
            if at1:
                return p * H / Hc - 1.0
            return p * (1.0 + 4.0 * l * (1.0 - K) * H / Gc) - 1.0

        p = 1.0 if resid(1.0) <= 0.0 else brentq(resid, 0.0, 1.0, xtol=1e-15, maxiter=200)
        ref, gp, H = state(p)
        H_prev = H
        for k, v in zip(keys, (ref["P11"], p, gp, H, ref["Wplus"], ref["lateral"],
                               ref["lambda3"])):
            out[k].append(float(v))
    if np.ndim(stretch) == 0:
        return {k: v[0] for k, v in out.items()}
    return {k: np.asarray(v) for k, v in out.items()}
