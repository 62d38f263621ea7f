"""``type = "halfturn"``: an edge set on a cut where the structure is symmetric under the
180-degree rotation Q about an axis, phi(Q X) = Q phi(X) (the capsule's shear quarter, cut
at z = 0, with Q about the y axis).

Each vertex pair (v, w = Q v) of the cut has u_w = R u_v (R = 2 a a^T - I), a vertex on the
axis keeps only its axial component, the edge angles of partner edges are tied, and the
element sees the half-turn image of the partner edge's triangle across the cut (ROTATION
slots of :mod:`gelshell.shell.stencil`). The phase field gets the same pairs
(:meth:`HalfTurn.tied_pairs`, :func:`gelshell.bcs.tied_vertices`): p_v = p_w. The condition
is applied after all others (``late``), so a cut vertex that another condition already
holds (the capsule's (+-1, 0, 0) on both cuts) keeps that condition where the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from ..constraints import ConstraintBuilder
from ..dofs import DofLayout
from ..mesh import MeshError, SurfaceMesh
from ..schema import _num, _str, _vec3
from .base import (BoundaryCondition, ConstraintContext, edge_set, nonzero_vec3,
                   plane_constraint, unit)

__all__ = ["HalfTurn"]


@dataclass(frozen=True)
class HalfTurn(BoundaryCondition):
    """An edge set on a cut of 180-degree rotational symmetry about the axis through
    ``point`` along ``axis`` (see the module docstring). ``tol`` (relative to the mesh
    size) bounds the distance between a vertex's half-turn image and its partner."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "halfturn": ({"type", "set", "axis", "point", "tol"}, {"set", "axis"})}
    late: ClassVar[bool] = True

    set: str
    axis: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tol: float = 1e-8

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "HalfTurn":
        kw: dict[str, Any] = {"set": _str(f"{path}.set", table["set"])}
        if "point" in table:
            kw["point"] = _vec3(f"{path}.point", table["point"])
        if "tol" in table:
            kw["tol"] = _num(f"{path}.tol", table["tol"], gt=0)
        kw["axis"] = nonzero_vec3(f"{path}.axis", table["axis"])
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "axis": list(self.axis),
                "point": list(self.point), "tol": self.tol}

    def apply(self, ctx: ConstraintContext) -> None:
        cut = _half_turn_cut(ctx.mesh, self)
        _apply_half_turn(ctx.builder, ctx.mesh, cut, f"half-turn on {self.set!r}")
        n = len(cut.edges)
        ctx.add_slots(cut.edges, np.broadcast_to(cut.point, (n, 3)),
                      np.broadcast_to(cut.axis, (n, 3)), cut.opposite)

    def tied_pairs(self, mesh: SurfaceMesh) -> np.ndarray:
        return _half_turn_cut(mesh, self).vertex_pairs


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
    from ..shell.stencil import build_stencils, rotation_partners

    e = edge_set(mesh, bc.set, "half-turn")
    a = unit(bc.axis, f"half-turn on {bc.set!r}")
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
                plane_constraint(b, dofs, np.array([v]), t, what)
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
