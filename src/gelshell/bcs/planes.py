"""Conditions on an edge set of boundary edges that hold the director by a plane:
``symmetry`` (mirror plane), ``antisymmetry`` (in-plane displacement zero, director free)
and ``clamp`` (vertices fixed, director held at the reference normal)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from ..schema import _str
from .base import (PLANE_KEYS, BoundaryCondition, ConstraintContext, PlaneCondition,
                   check_on_plane, edge_set, plane_constraint, unit)

__all__ = ["Symmetry", "Antisymmetry", "Clamp"]


def _plane_set(ctx: ConstraintContext, bc: Any, kind: str
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edges, unit normal, vertices) of a plane condition, its vertices checked on it."""
    e = edge_set(ctx.mesh, bc.set, kind)
    n = unit(bc.normal, f"{kind} on {bc.set!r}")
    verts = np.unique(ctx.mesh.edges[e])
    check_on_plane(ctx, verts, bc.point, n, f"{kind} on {bc.set!r}")
    return e, n, verts


@dataclass(frozen=True)
class Symmetry(PlaneCondition):
    """An edge set on a symmetry plane (point, normal): the normal displacement of its
    vertices is zero and the mid-edge director stays in the plane (mirror slots of the
    element, edge angle held at 0)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {"symmetry": PLANE_KEYS}

    def apply(self, ctx: ConstraintContext) -> None:
        e, n, verts = _plane_set(ctx, self, "symmetry")
        what = f"symmetry on {self.set!r}"
        plane_constraint(ctx.builder, ctx.dofs, verts, n, what)
        ctx.add_slots(e, np.broadcast_to(np.asarray(self.point, float), (len(e), 3)),
                      np.broadcast_to(n, (len(e), 3)))
        ctx.builder.fix(ctx.dofs.edge(e), 0.0, what=what)


@dataclass(frozen=True)
class Antisymmetry(PlaneCondition):
    """An edge set on a plane where the displacement is antisymmetric: in-plane
    displacement components zero; the director is left free (free slot)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "antisymmetry": PLANE_KEYS}

    def apply(self, ctx: ConstraintContext) -> None:
        _, n, verts = _plane_set(ctx, self, "antisymmetry")
        what = f"antisymmetry on {self.set!r}"
        # in-plane components zero: keep only the normal component free
        basis = np.linalg.svd(n[None, :])[2][1:]  # two unit vectors in the plane
        for t in basis:
            plane_constraint(ctx.builder, ctx.dofs, verts, t, what)


@dataclass(frozen=True)
class Clamp(BoundaryCondition):
    """An edge set whose vertices are fixed and whose director is held at the reference
    surface normal (a mirror slot about the plane spanned by the edge and the reference
    normal, edge angle held at 0)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "clamp": ({"type", "set"}, {"set"})}

    set: str

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Clamp":
        return cls(_str(f"{path}.set", table["set"]))

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set}

    def apply(self, ctx: ConstraintContext) -> None:
        from ..shell.stencil import build_stencils, clamp_planes

        mesh, b, dofs = ctx.mesh, ctx.builder, ctx.dofs
        e = edge_set(mesh, self.set, "clamp")
        verts = np.unique(mesh.edges[e])
        what = f"clamp on {self.set!r}"
        b.fix(dofs.vertex(verts).ravel(), 0.0, what=what)
        st = build_stencils(mesh.triangles, mesh.n_vertices)
        pts, nrm = clamp_planes(st, mesh.points, e)
        ctx.add_slots(e, pts, nrm)
        b.fix(dofs.edge(e), 0.0, what=what)
