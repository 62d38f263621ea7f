"""``type = "roller"``: a frictionless planar support. The vertices of a set keep a zero
displacement normal to a plane, n . u_v = 0; they slide freely in the plane and the
director (edge angles) is free, so the support carries only a force along n."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from ..schema import _str, _vec3
from .base import (BoundaryCondition, ConstraintContext, check_on_plane, nonzero_vec3,
                   plane_constraint, unit)

__all__ = ["Roller"]


@dataclass(frozen=True)
class Roller(BoundaryCondition):
    """A vertex (or edge) set resting on the plane through ``point`` with normal ``normal``
    (any direction, normalised here): n . u_v = 0 for each of its vertices, which must lie
    on the plane (within the ``tol`` of :func:`~gelshell.bcs.build_constraints`)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "roller": ({"type", "set", "normal", "point"}, {"set", "normal"})}

    set: str
    normal: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Roller":
        kw: dict[str, Any] = {"set": _str(f"{path}.set", table["set"]),
                              "normal": nonzero_vec3(f"{path}.normal", table["normal"])}
        if "point" in table:
            kw["point"] = _vec3(f"{path}.point", table["point"])
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "normal": list(self.normal),
                "point": list(self.point)}

    def apply(self, ctx: ConstraintContext) -> None:
        what = f"roller on {self.set!r}"
        verts = ctx.mesh.vertex_set(self.set)
        n = unit(self.normal, what)
        check_on_plane(ctx, verts, self.point, n, what)
        plane_constraint(ctx.builder, ctx.dofs, verts, n, what)
