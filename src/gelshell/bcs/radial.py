"""``type = "radial"``: every vertex of a set moved by lam * amplitude along its own radial
unit vector from an axis (a vessel wall dilated uniformly)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from ..schema import _num, _str, _vec3
from .base import BoundaryCondition, ConstraintContext, nonzero_vec3, radial_directions

__all__ = ["RadialDisplacement"]


@dataclass(frozen=True)
class RadialDisplacement(BoundaryCondition):
    """u_v = lam * amplitude * e_r(v) on a vertex (or edge) set, e_r(v) the unit vector from
    the axis (through ``point`` along ``axis``) to the reference position of v, normal to
    the axis. All three components are prescribed (no axial motion): a uniform dilation of
    a tube, e.g. the great-vessel wall of the heart (docs/theory.md#seed-devices). A vertex on the
    axis has no
    radial direction and is an error."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "radial": ({"type", "set", "amplitude", "axis", "point"}, {"set", "amplitude"})}

    set: str
    amplitude: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "RadialDisplacement":
        kw: dict[str, Any] = {"set": _str(f"{path}.set", table["set"])}
        if "point" in table:
            kw["point"] = _vec3(f"{path}.point", table["point"])
        kw["amplitude"] = _num(f"{path}.amplitude", table["amplitude"])
        if "axis" in table:
            kw["axis"] = nonzero_vec3(f"{path}.axis", table["axis"])
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "amplitude": self.amplitude,
                "axis": list(self.axis), "point": list(self.point)}

    def apply(self, ctx: ConstraintContext) -> None:
        verts = ctx.mesh.vertex_set(self.set)
        er = radial_directions(ctx.mesh.points[verts], self.axis, self.point)  # (k, 3)
        for c in range(3):
            ctx.builder.fix(ctx.dofs.vertex(verts, c), value=0.0,
                            scaled=float(self.amplitude) * er[:, c],
                            what=f"radial displacement on {self.set!r}")
