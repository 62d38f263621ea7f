"""Prescribed displacement components on a vertex (or edge) set: ``type = "fixed"``
(components held at 0) and ``type = "displacement"`` (components moved by lam * (x, y, z),
displacement control)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from ..schema import ConfigError, _num, _str
from .base import BoundaryCondition, ConstraintContext

__all__ = ["Displacement"]


@dataclass(frozen=True)
class Displacement(BoundaryCondition):
    """Displacement components on a set. ``value`` and ``scaled`` are (3,) with ``None``
    for a free component; the component is ``value + lam * scaled`` (missing part 0)."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "fixed": ({"type", "set", "components"}, {"set"}),
        "displacement": ({"type", "set", "x", "y", "z"}, {"set"}),
    }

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

    @property
    def type(self) -> str:
        return "displacement" if any(s is not None for s in self.scaled) else "fixed"

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Displacement":
        name = _str(f"{path}.set", table["set"])
        if table["type"] == "fixed":
            comp = "xyz"
            if "components" in table:
                comp = _str(f"{path}.components", table["components"])
                if not re.fullmatch(r"[xyz]{1,3}", comp) or len(set(comp)) != len(comp):
                    raise ConfigError(f"{path}.components = {comp!r}: must be letters of "
                                      f"'xyz'")
            return cls.fixed(name, comp)
        xyz = {k: _num(f"{path}.{k}", table[k]) for k in "xyz" if k in table}
        if not xyz:
            raise ConfigError(f"{path}: a displacement needs at least one of x, y, z")
        return cls.prescribed(name, **xyz)

    def to_config(self) -> dict[str, Any]:
        if all(v is None for v in self.scaled) and all(v in (None, 0.0) for v in self.value):
            comp = "".join(c for c, v in zip("xyz", self.value) if v is not None)
            return {"type": "fixed", "set": self.set, "components": comp}
        if all(v is None for v in self.value):
            return {"type": "displacement", "set": self.set,
                    **{c: v for c, v in zip("xyz", self.scaled) if v is not None}}
        # not expressible in TOML (set from Python): the fields, for the record
        return {"type": self.type, "set": self.set, "value": list(self.value),
                "scaled": list(self.scaled)}

    def apply(self, ctx: ConstraintContext) -> None:
        verts = ctx.mesh.vertex_set(self.set)
        for c in range(3):
            v0, v1 = self.value[c], self.scaled[c]
            if v0 is None and v1 is None:
                continue
            ctx.builder.fix(ctx.dofs.vertex(verts, c), value=v0 or 0.0, scaled=v1 or 0.0,
                            what=f"displacement on {self.set!r}")
