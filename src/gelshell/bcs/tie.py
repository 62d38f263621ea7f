"""``type = "tie"``: a slave surface glued to a master surface (see :mod:`gelshell.tie`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from ..schema import _num, _str
from .base import BoundaryCondition, ConstraintContext

__all__ = ["Tie"]


@dataclass(frozen=True)
class Tie(BoundaryCondition):
    """Slave vertices (a vertex/edge/triangle set or a part id) tied to master triangles
    (a triangle set or a part id); ``tol`` relative to the master's size: each slave vertex
    moves with the master's interpolated displacement at its reference foot point (the
    slave's edge angles stay free)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "tie": ({"type", "slave", "master", "tol"}, {"slave", "master"})}

    slave: str | int
    master: str | int
    tol: float = 1e-6

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Tie":
        kw: dict[str, Any] = {k: _str(f"{path}.{k}", table[k]) for k in ("slave", "master")}
        if "tol" in table:
            kw["tol"] = _num(f"{path}.tol", table["tol"], gt=0)
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "slave": self.slave, "master": self.master,
                "tol": self.tol}

    def apply(self, ctx: ConstraintContext) -> None:
        from ..tie import tie_constraints

        for r in tie_constraints(ctx.mesh, self.slave, self.master, self.tol):
            ctx.builder.relate(r.dof, r.masters, r.coeffs, what=r.what)
