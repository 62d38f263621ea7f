"""The boundary-condition protocol, its registry and the one function that turns a list of
conditions into constraints.

A boundary condition is a frozen dataclass subclassing :class:`BoundaryCondition`. The class
owns everything about it: its TOML ``type`` name(s) and keys (``config_keys``), their
validation (:meth:`~BoundaryCondition.from_config`, one-line ConfigError messages), its
table for the manifest (:meth:`~BoundaryCondition.to_config`) and its contribution to the
constraints (:meth:`~BoundaryCondition.apply`). Subclassing registers the class under its
type names in :data:`BC_TYPES`, so a new condition is one module (imported by
``gelshell.bcs``) plus its test.

:func:`build_constraints` returns the mirror- and rotation-edge data the ShellModel needs
and the :class:`~gelshell.constraints.AffineMap`; both come from the same BC list so they can
never disagree. Conditions with ``late = True`` (the half-turn) are applied after all others,
so a cut vertex that another condition already holds keeps that condition where the two
agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..constraints import AffineMap, ConstraintBuilder
from ..dofs import DofLayout
from ..mesh import MeshError, SurfaceMesh
from ..schema import ConfigError, _keys, _str, _table, _vec3

__all__ = ["BoundaryCondition", "PlaneCondition", "BC", "BC_TYPES", "ConstraintContext", "bc_from_config",
           "build_constraints", "tied_vertices", "radial_directions"]

#: TOML ``type`` -> the class that reads it, in registration order
BC_TYPES: dict[str, type["BoundaryCondition"]] = {}


@dataclass
class ConstraintContext:
    """What a condition's :meth:`~BoundaryCondition.apply` writes into: the constraint
    builder, and the edge slots (mirror or rotation) it hands to the ShellModel."""

    mesh: SurfaceMesh
    builder: ConstraintBuilder
    dofs: DofLayout
    tol: float     # relative to ``scale``: how far a set may lie off its plane
    scale: float   # the mesh size (largest extent of its bounding box)
    slots: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=list)

    def add_slots(self, edges: np.ndarray, points: np.ndarray, normals: np.ndarray,
                  partners: np.ndarray | None = None) -> None:
        """Edge slots: edges (k,), plane points and normals (k, 3), partners (k,) (-1: a
        mirror slot; >= 0: the ghost vertex of a rotation slot)."""
        if partners is None:
            partners = np.full(len(edges), -1, np.int64)
        self.slots.append((edges, points, normals, partners))


class BoundaryCondition:
    """Protocol of a boundary condition (see the module docstring)."""

    #: TOML type name -> (allowed keys, required keys) of its [[bc]] table
    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {}
    #: applied after all other conditions (it may rely on what they hold)
    late: ClassVar[bool] = False

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        for name in cls.__dict__.get("config_keys", {}):  # its own names, not inherited
            BC_TYPES[name] = cls

    @property
    def type(self) -> str:
        """The TOML type name of this condition."""
        return next(iter(self.config_keys))

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "BoundaryCondition":
        """The condition of a [[bc]] table whose keys are already checked against
        ``config_keys`` (``path`` e.g. ``bc[2]``); ConfigError for a bad value."""
        raise NotImplementedError

    def to_config(self) -> dict[str, Any]:
        """Its [[bc]] table (inverse of :meth:`from_config`)."""
        raise NotImplementedError

    def apply(self, ctx: ConstraintContext) -> None:
        """Add its constraints (and edge slots) to ``ctx``."""
        raise NotImplementedError

    def relative_to(self, folder: str | Path) -> "BoundaryCondition":
        """The condition with the relative names of the files it reads made absolute,
        relative to ``folder`` (the configuration file's:
        :func:`gelshell.schema.config_relative`); itself if it reads none."""
        return self

    def tied_pairs(self, mesh: SurfaceMesh) -> np.ndarray | None:
        """(k, 2) vertex pairs whose scalar fields (phase field, history) are equal, or
        None (only symmetry cuts that map the mesh onto itself have them)."""
        return None


BC = BoundaryCondition


def bc_from_config(i: int, raw: Any) -> BoundaryCondition:
    """The i-th [[bc]] table: its type picks the class (:data:`BC_TYPES`), the class reads
    it. ConfigError (one line, path ``bc[i]``) for an unknown type, key or bad value."""
    path = f"bc[{i}]"
    t = _table(path, raw)
    kind = _str(f"{path}.type", t.get("type"), tuple(BC_TYPES))
    cls = BC_TYPES[kind]
    _keys(path, t, *cls.config_keys[kind])
    return cls.from_config(t, path)


def nonzero_vec3(path: str, v: Any) -> tuple[float, float, float]:
    """A list of 3 numbers, not all zero (a normal or an axis)."""
    n = _vec3(path, v)
    if not any(n):
        raise ConfigError(f"{path} = {list(n)}: must be non-zero")
    return n


#: allowed and required keys of a condition given by a set and a plane (point, normal)
PLANE_KEYS = ({"type", "set", "normal", "point"}, {"set", "normal"})


@dataclass(frozen=True)
class PlaneCondition(BoundaryCondition):
    """Base of the conditions given by a set and a plane through ``point`` with normal
    ``normal``: their fields and TOML table (its ``config_keys`` and ``apply`` are each
    subclass's own)."""

    set: str
    normal: tuple[float, float, float]
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "PlaneCondition":
        kw = {"set": _str(f"{path}.set", table["set"]),
              "normal": nonzero_vec3(f"{path}.normal", table["normal"])}
        if "point" in table:
            kw["point"] = _vec3(f"{path}.point", table["point"])
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "normal": list(self.normal),
                "point": list(self.point)}


def edge_set(mesh: SurfaceMesh, name: str, what: str) -> np.ndarray:
    """Edge indices of a named set of boundary edges (MeshError naming ``what``)."""
    if name not in mesh.edge_sets:
        raise MeshError(f"{what} needs an edge set; the mesh has no edge set {name!r} "
                        f"(edge sets: {', '.join(sorted(mesh.edge_sets)) or 'none'})")
    e = mesh.edge_set_indices(name)
    inner = e[mesh.edge_valence[e] != 1]
    if len(inner):
        a, b = mesh.edges[inner[0]]
        raise MeshError(f"{what} on {name!r}: edge ({a}, {b}) is not a boundary edge")
    return e


def unit(v: Sequence[float], what: str) -> np.ndarray:
    """(3,) v / |v|; ValueError naming ``what`` for v = 0."""
    n = np.asarray(v, float)
    length = np.linalg.norm(n)
    if not length > 0:
        raise ValueError(f"{what}: the plane normal must be non-zero")
    return n / length


def check_on_plane(ctx: ConstraintContext, verts: np.ndarray, point: Sequence[float],
                   n: np.ndarray, what: str) -> None:
    """MeshError when a vertex lies farther than ``ctx.tol * ctx.scale`` off the plane."""
    mesh = ctx.mesh
    dist = np.abs((mesh.points[verts] - np.asarray(point)) @ n)
    if dist.size and dist.max() > ctx.tol * ctx.scale:
        v = int(verts[np.argmax(dist)])
        raise MeshError(f"{what}: vertex {v} at "
                        f"{mesh.points[v].tolist()} is {dist.max():.3g} off the plane")


def plane_constraint(b: ConstraintBuilder, dofs: DofLayout, verts: np.ndarray,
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
    a = unit(axis, "radial displacement axis")
    d = np.asarray(points, float) - np.asarray(point, float)
    d = d - np.outer(d @ a, a)
    r = np.linalg.norm(d, axis=1)
    scale = float(np.abs(np.asarray(points, float)).max(initial=0.0)) or 1.0
    if len(r) and r.min() <= 1e-12 * scale:
        k = int(np.argmin(r))
        raise MeshError(f"radial displacement: point {np.asarray(points)[k].tolist()} lies "
                        f"on the axis (no radial direction)")
    return d / r[:, None]


def tied_vertices(mesh: SurfaceMesh, bcs: Sequence[BoundaryCondition]) -> np.ndarray:
    """(k, 2) vertex pairs (v, w), v < w, whose scalar fields are equal by a symmetry of
    the conditions (a half-turn cut: the phase field and its history take one value on
    both)."""
    pairs = [p for p in (bc.tied_pairs(mesh) for bc in bcs) if p is not None]
    out = np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
    return np.unique(out[out[:, 0] != out[:, 1]], axis=0).astype(np.int64)


def build_constraints(mesh: SurfaceMesh, bcs: Sequence[BoundaryCondition], tol: float = 1e-8
                      ) -> tuple[tuple[np.ndarray, ...], AffineMap]:
    """Edge-slot data ``(edges, points, normals, partners)`` for the ShellModel and the
    affine map. partners is -1 for mirror slots (symmetry, clamp) and the ghost's vertex
    for half-turn slots (whose "normals" are the axis).

    ``tol`` (relative to the mesh size) checks that symmetry-set vertices lie on their plane.
    """
    dofs = DofLayout.of(mesh)
    scale = float(np.ptp(mesh.points, axis=0).max()) or 1.0
    ctx = ConstraintContext(mesh, ConstraintBuilder(dofs.n_dof), dofs, tol, scale)
    for bc in bcs:
        if not isinstance(bc, BoundaryCondition):
            raise TypeError(f"unknown boundary condition {bc!r}")
        if not bc.late:
            bc.apply(ctx)
    for bc in bcs:
        if bc.late:  # after all others (module docstring)
            bc.apply(ctx)
    if ctx.slots:
        edges = np.concatenate([s[0] for s in ctx.slots])
        if len(np.unique(edges)) != len(edges):
            dup = edges[np.argmax(np.bincount(edges) > 1)] if len(edges) else -1
            raise MeshError(f"edge {dup} is in two symmetry/clamp/half-turn sets")
        slots = (edges, *(np.concatenate([s[k] for s in ctx.slots]) for k in (1, 2, 3)))
    else:
        slots = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
                 np.zeros(0, np.int64))
    return slots, ctx.builder.build()
