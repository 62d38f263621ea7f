"""Boundary conditions on named sets, turned into one affine constraint map.

A boundary condition names a set of the mesh and says what it holds:

* :class:`Displacement` — vertex displacement components on a vertex (or edge) set: fixed
  (0), prescribed at a value, and/or scaled by the load factor (displacement control).
* :class:`Symmetry` — an edge set on a symmetry plane (point, normal): the normal
  displacement of its vertices is zero and the mid-edge director stays in the plane
  (mirror slots of the element, edge angle held at 0).
* :class:`Clamp` — an edge set whose vertices are fixed and whose director is held at the
  reference surface normal (a mirror slot about the plane spanned by the edge and the
  reference normal, edge angle held at 0).
* :class:`Antisymmetry` — an edge set on a plane where the displacement is antisymmetric:
  in-plane displacement components zero; the director is left free (free slot).
* :class:`Tie` — a slave surface glued to a master surface: each slave vertex moves with
  the master's interpolated displacement at its reference foot point (:mod:`gelshell.tie`).
* :class:`HalfTurn` — an edge set on a cut where the structure is symmetric under the
  180-degree rotation Q about an axis, phi(Q X) = Q phi(X) (the capsule's shear quarter,
  cut at z = 0, with Q about the y axis): each vertex pair (v, w = Q v) of the cut has
  u_w = R u_v (R = 2 a a^T - I), a vertex on the axis keeps only its axial component, the
  edge angles of partner edges are tied, and the element sees the half-turn image of the
  partner edge's triangle across the cut (ROTATION slots of :mod:`gelshell.shell.stencil`).
  The phase field gets the same pairs (:func:`tied_vertices`): p_v = p_w.
* :class:`RadialDisplacement` — every vertex of a set moved by ``lam * amplitude`` along its
  own radial unit vector from an axis (a vessel wall dilated uniformly), all three
  components prescribed.

:func:`build_constraints` returns the mirror- and rotation-edge data the :class:`ShellModel`
needs and the :class:`~gelshell.constraints.AffineMap`; both come from the same BC list so
they can never disagree. Half-turn conditions are applied after all others, so a cut vertex
that another condition already holds (the capsule's (+-1, 0, 0) on both cuts) keeps that
condition where the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .constraints import AffineMap, ConstraintBuilder
from .dofs import DofLayout
from .mesh import MeshError, SurfaceMesh

__all__ = ["Displacement", "Symmetry", "Clamp", "Antisymmetry", "Tie", "RadialDisplacement",
           "HalfTurn", "BC", "build_constraints", "vertex_set", "radial_directions",
           "tied_vertices"]


@dataclass(frozen=True)
class Displacement:
    """Displacement components on a set. ``value`` and ``scaled`` are (3,) with ``None``
    for a free component; the component is ``value + lam * scaled`` (missing part 0)."""

    set: str
    value: tuple[float | None, float | None, float | None] = (None, None, None)
    scaled: tuple[float | None, float | None, float | None] = (None, None, None)

    @classmethod
    def fixed(cls, set: str, components: str = "xyz") -> "Displacement":
        v = tuple(0.0 if c in components else None for c in "xyz")
        return cls(set, value=v)  # type: ignore[arg-type]

    @classmethod
    def prescribed(cls, set: str, x: float | None = None, y: float | None = None,
                   z: float | None = None) -> "Displacement":
        """Components moved by ``lam * (x, y, z)`` (None: free)."""
        return cls(set, scaled=(x, y, z))


@dataclass(frozen=True)
class Symmetry:
    set: str
    normal: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Clamp:
    set: str


@dataclass(frozen=True)
class Antisymmetry:
    set: str
    normal: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Tie:
    """Slave vertices (a vertex/edge/triangle set or a part id) tied to master triangles
    (a triangle set or a part id); ``tol`` relative to the master's size. See
    :mod:`gelshell.tie` (the slave's edge angles stay free)."""

    slave: str | int
    master: str | int
    tol: float = 1e-6


@dataclass(frozen=True)
class RadialDisplacement:
    """u_v = lam * amplitude * e_r(v) on a vertex (or edge) set, e_r(v) the unit vector from
    the axis (through ``point`` along ``axis``) to the reference position of v, normal to
    the axis. All three components are prescribed (no axial motion): a uniform dilation of
    a tube, e.g. the great-vessel wall of the heart (DESIGN 2). A vertex on the axis has no
    radial direction and is an error."""

    set: str
    amplitude: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class HalfTurn:
    """An edge set on a cut of 180-degree rotational symmetry about the axis through
    ``point`` along ``axis`` (see the module docstring). ``tol`` (relative to the mesh
    size) bounds the distance between a vertex's half-turn image and its partner."""

    set: str
    axis: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tol: float = 1e-8


BC = Displacement | Symmetry | Clamp | Antisymmetry | Tie | RadialDisplacement | HalfTurn


def vertex_set(mesh: SurfaceMesh, name: str) -> np.ndarray:
    """Vertices of a named vertex set, or of an edge set of that name."""
    if name in mesh.vertex_sets:
        return mesh.vertex_sets[name]
    if name in mesh.edge_sets:
        return mesh.edge_set_vertices(name)
    known = sorted(set(mesh.vertex_sets) | set(mesh.edge_sets))
    raise MeshError(f"no vertex or edge set named {name!r}; the mesh has: {', '.join(known)}")


def _edge_set(mesh: SurfaceMesh, name: str, what: str) -> np.ndarray:
    if name not in mesh.edge_sets:
        raise MeshError(f"{what} needs an edge set; the mesh has no edge set {name!r} "
                        f"(edge sets: {', '.join(sorted(mesh.edge_sets)) or 'none'})")
    e = mesh.edge_set_indices(name)
    inner = e[mesh.edge_valence[e] != 1]
    if len(inner):
        a, b = mesh.edges[inner[0]]
        raise MeshError(f"{what} on {name!r}: edge ({a}, {b}) is not a boundary edge")
    return e


def _unit(v: Sequence[float], what: str) -> np.ndarray:
    n = np.asarray(v, float)
    length = np.linalg.norm(n)
    if not length > 0:
        raise ValueError(f"{what}: the plane normal must be non-zero")
    return n / length


def _plane_constraint(b: ConstraintBuilder, dofs: DofLayout, verts: np.ndarray,
                      n: np.ndarray, what: str) -> None:
    """n . u_v = 0 for every vertex v: eliminate the component with the largest |n_c|."""
    c = int(np.argmax(np.abs(n)))
    others = [k for k in range(3) if k != c and abs(n[k]) > 1e-14]
    if not others:
        b.fix(dofs.vertex(verts, c), 0.0, what=what)
        return
    for v in verts.tolist():
        b.relate(dofs.vertex(v, c), [dofs.vertex(v, k) for k in others],
                 [-n[k] / n[c] for k in others], what)


def radial_directions(points: np.ndarray, axis: Sequence[float],
                      point: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(k, 3) unit vectors from the axis (through ``point`` along ``axis``) to ``points``
    (k, 3), normal to the axis; MeshError for a point (relatively) on the axis."""
    a = _unit(axis, "radial displacement axis")
    d = np.asarray(points, float) - np.asarray(point, float)
    d = d - np.outer(d @ a, a)
    r = np.linalg.norm(d, axis=1)
    scale = float(np.abs(np.asarray(points, float)).max(initial=0.0)) or 1.0
    if len(r) and r.min() <= 1e-12 * scale:
        k = int(np.argmin(r))
        raise MeshError(f"radial displacement: point {np.asarray(points)[k].tolist()} lies "
                        f"on the axis (no radial direction)")
    return d / r[:, None]


@dataclass(frozen=True)
class _Cut:
    """A half-turn cut resolved on the mesh (all arrays over the cut's k edges)."""

    edges: np.ndarray         # (k,) edge indices
    vertex_pairs: np.ndarray  # (kp, 2) vertex pairs (v, w = Q v), v <= w, each once
    partner_edge: np.ndarray  # (k,) the edge (Q a, Q b)
    opposite: np.ndarray      # (k,) far vertex of the partner edge's triangle
    coeff: np.ndarray         # (k,) phi_partner = coeff * phi_e
    R: np.ndarray             # (3, 3) the rotation's linear part 2 a a^T - I
    axis: np.ndarray          # (3,) unit
    point: np.ndarray         # (3,)


def _half_turn_cut(mesh: SurfaceMesh, bc: HalfTurn) -> _Cut:
    from .shell.stencil import build_stencils, rotation_partners

    e = _edge_set(mesh, bc.set, "half-turn")
    a = _unit(bc.axis, f"half-turn on {bc.set!r}")
    c = np.asarray(bc.point, float)
    scale = float(np.ptp(mesh.points, axis=0).max()) or 1.0
    st = build_stencils(mesh.triangles, mesh.n_vertices)
    try:
        ends_to, partner, opp, coeff = rotation_partners(st, mesh.points, e, a, c,
                                                         bc.tol * scale)
    except ValueError as exc:
        raise MeshError(f"half-turn on {bc.set!r}: {exc}") from None
    pairs = np.unique(np.sort(np.column_stack([mesh.edges[e].ravel(), ends_to.ravel()]),
                              axis=1), axis=0)
    return _Cut(e, pairs, partner, opp, coeff, 2.0 * np.outer(a, a) - np.eye(3), a, c)


def tied_vertices(mesh: SurfaceMesh, bcs: Sequence[BC]) -> np.ndarray:
    """(k, 2) vertex pairs (v, w), v < w, whose scalar fields are equal by a half-turn
    symmetry (the phase field and its history take one value on both)."""
    cuts = [_half_turn_cut(mesh, bc) for bc in bcs if isinstance(bc, HalfTurn)]
    pairs = [c.vertex_pairs for c in cuts]
    out = np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
    return np.unique(out[out[:, 0] != out[:, 1]], axis=0).astype(np.int64)


def _apply_half_turn(b: ConstraintBuilder, mesh: SurfaceMesh, cut: _Cut, what: str) -> None:
    """u_w = R u_v on the cut's vertex pairs, (I - R) u_v = 0 on its axis vertices, and the
    edge-angle ties phi_partner = coeff phi_e (an edge that is its own partner with
    coeff = -1 has phi = 0). A relation that conditions applied before already satisfy is
    dropped by the builder; one they contradict is a ConstraintError naming both."""
    dofs = DofLayout.of(mesh)
    normal_to_axis = np.linalg.svd(cut.axis[None, :])[2][1:]  # (2, 3)
    normal_to_axis = np.where(np.abs(normal_to_axis) < 1e-14, 0.0, normal_to_axis)
    for v, w in cut.vertex_pairs.tolist():
        if v == w:  # on the axis: the components normal to it vanish
            for t in normal_to_axis:
                _plane_constraint(b, dofs, np.array([v]), t, what)
            continue
        for comp in range(3):
            ks = [k for k in range(3) if abs(cut.R[comp, k]) > 1e-14]
            b.relate(dofs.vertex(w, comp), [dofs.vertex(v, k) for k in ks], cut.R[comp, ks],
                     what)
    for e, pe, cf in zip(cut.edges.tolist(), cut.partner_edge.tolist(), cut.coeff.tolist()):
        if e == pe:
            if cf < 0:
                b.fix(dofs.edge(e), 0.0, what=what)
        elif e < pe:
            b.relate(dofs.edge(pe), [dofs.edge(e)], [cf], what)


def build_constraints(mesh: SurfaceMesh, bcs: Sequence[BC], tol: float = 1e-8
                      ) -> tuple[tuple[np.ndarray, ...], AffineMap]:
    """Edge-slot data ``(edges, points, normals, partners)`` for the ShellModel and the
    affine map. partners is -1 for mirror slots (symmetry, clamp) and the ghost's vertex
    for half-turn slots (whose "normals" are the axis).

    ``tol`` (relative to the mesh size) checks that symmetry-set vertices lie on their plane.
    """
    dofs = DofLayout.of(mesh)
    b = ConstraintBuilder(dofs.n_dof)
    m_edges, m_pts, m_nrm = [], [], []
    scale = float(np.ptp(mesh.points, axis=0).max()) or 1.0
    for bc in bcs:
        if isinstance(bc, HalfTurn):
            continue  # after all others (module docstring)
        if isinstance(bc, Displacement):
            verts = vertex_set(mesh, bc.set)
            for c in range(3):
                v0, v1 = bc.value[c], bc.scaled[c]
                if v0 is None and v1 is None:
                    continue
                b.fix(dofs.vertex(verts, c), value=v0 or 0.0, scaled=v1 or 0.0,
                      what=f"displacement on {bc.set!r}")
        elif isinstance(bc, (Symmetry, Antisymmetry)):
            kind = "symmetry" if isinstance(bc, Symmetry) else "antisymmetry"
            e = _edge_set(mesh, bc.set, kind)
            n = _unit(bc.normal, f"{kind} on {bc.set!r}")
            verts = np.unique(mesh.edges[e])
            dist = np.abs((mesh.points[verts] - np.asarray(bc.point)) @ n)
            if dist.size and dist.max() > tol * scale:
                v = int(verts[np.argmax(dist)])
                raise MeshError(f"{kind} on {bc.set!r}: vertex {v} at "
                                f"{mesh.points[v].tolist()} is {dist.max():.3g} off the plane")
            what = f"{kind} on {bc.set!r}"
            if kind == "symmetry":
                _plane_constraint(b, dofs, verts, n, what)
                m_edges.append(e)
                m_pts.append(np.broadcast_to(np.asarray(bc.point, float), (len(e), 3)))
                m_nrm.append(np.broadcast_to(n, (len(e), 3)))
                b.fix(dofs.edge(e), 0.0, what=what)
            else:
                # in-plane components zero: keep only the normal component free
                basis = np.linalg.svd(n[None, :])[2][1:]  # two unit vectors in the plane
                for t in basis:
                    _plane_constraint(b, dofs, verts, t, what)
        elif isinstance(bc, Clamp):
            from .shell.stencil import build_stencils, clamp_planes

            e = _edge_set(mesh, bc.set, "clamp")
            verts = np.unique(mesh.edges[e])
            what = f"clamp on {bc.set!r}"
            b.fix(dofs.vertex(verts).ravel(), 0.0, what=what)
            st = build_stencils(mesh.triangles, mesh.n_vertices)
            pts, nrm = clamp_planes(st, mesh.points, e)
            m_edges.append(e)
            m_pts.append(pts)
            m_nrm.append(nrm)
            b.fix(dofs.edge(e), 0.0, what=what)
        elif isinstance(bc, RadialDisplacement):
            verts = vertex_set(mesh, bc.set)
            er = radial_directions(mesh.points[verts], bc.axis, bc.point)  # (k, 3)
            for c in range(3):
                b.fix(dofs.vertex(verts, c), value=0.0, scaled=float(bc.amplitude) * er[:, c],
                      what=f"radial displacement on {bc.set!r}")
        elif isinstance(bc, Tie):
            from .tie import tie_constraints

            for r in tie_constraints(mesh, bc.slave, bc.master, bc.tol):
                b.relate(r.dof, r.masters, r.coeffs, what=r.what)
        else:
            raise TypeError(f"unknown boundary condition {bc!r}")
    m_partner = [np.full(len(e), -1, np.int64) for e in m_edges]
    for bc in bcs:
        if isinstance(bc, HalfTurn):
            cut = _half_turn_cut(mesh, bc)
            _apply_half_turn(b, mesh, cut, f"half-turn on {bc.set!r}")
            m_edges.append(cut.edges)
            m_pts.append(np.broadcast_to(cut.point, (len(cut.edges), 3)))
            m_nrm.append(np.broadcast_to(cut.axis, (len(cut.edges), 3)))
            m_partner.append(cut.opposite)
    if m_edges:
        edges = np.concatenate(m_edges)
        if len(np.unique(edges)) != len(edges):
            dup = edges[np.argmax(np.bincount(edges) > 1)] if len(edges) else -1
            raise MeshError(f"edge {dup} is in two symmetry/clamp/half-turn sets")
        slots = (edges, np.concatenate(m_pts), np.concatenate(m_nrm), np.concatenate(m_partner))
    else:
        slots = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
                 np.zeros(0, np.int64))
    return slots, b.build()
