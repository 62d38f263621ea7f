"""``type = "roller"``: a frictionless planar support. The vertices of a set keep a zero
displacement normal to a plane, n . u_v = 0; they slide freely in the plane and the
director (edge angles) is free, so the support carries only a force along n."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .base import PLANE_KEYS, ConstraintContext, PlaneCondition, check_on_plane, \
    plane_constraint, unit

__all__ = ["Roller"]


@dataclass(frozen=True)
class Roller(PlaneCondition):
    """A vertex (or edge) set resting on the plane through ``point`` with normal ``normal``
    (any direction, normalised here): n . u_v = 0 for each of its vertices, which must lie
    on the plane (within the ``tol`` of :func:`~gelshell.bcs.build_constraints`)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {"roller": PLANE_KEYS}

    def apply(self, ctx: ConstraintContext) -> None:
        what = f"roller on {self.set!r}"
        verts = ctx.mesh.vertex_set(self.set)
        n = unit(self.normal, what)
        check_on_plane(ctx, verts, self.point, n, what)
        plane_constraint(ctx.builder, ctx.dofs, verts, n, what)
