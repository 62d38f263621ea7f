"""External loads as potentials of the full DOF vector, scaled by the load factor.

Each load contributes ``-lam * W_ext(u)`` to the total energy, with its gradient and Hessian,
so the Newton solver keeps minimising one functional:

* :class:`PointForce` — a force vector at every vertex of a set (or a total force shared
  equally): ``W = f . u``.
* :class:`LineForce` — a force per unit reference length along an edge set, lumped to the
  vertices (exact for the linear interpolation of u along edges).
* :class:`Pressure` — a follower pressure on the triangles of a set, as ``W = p V(x)`` with
  ``V = 1/6 sum x0 . (x1 x x2)`` the enclosed volume. Its gradient is the follower force
  ``p n dA`` and its Hessian the load stiffness. The potential is exact for closed surfaces
  and for surfaces closed by symmetry planes through the origin (the planes add no volume
  flux there); for other open surfaces the boundary must be held.
* :class:`EndMoment` — a conservative moment about a fixed axis on a free boundary edge set,
  ``W = M * sum_e w_e alpha_e``: alpha_e the (unwrapped) rotation angle about the axis of the
  mid-edge director of edge e, w_e its share of the reference length. Nonlinear loads like
  this one implement ``bind(mesh, n_dof)`` and are evaluated as general potentials.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np
import scipy.sparse as sp

from .dofs import DofLayout
from .mesh import SurfaceMesh
from .schema import ConfigError, _fmt, _keys, _num, _str, _table, _vec3

__all__ = ["PointForce", "LineForce", "Pressure", "EndMoment", "Load", "ConfigLoad", "LOAD_TYPES",
           "load_from_config", "enclosed_volume"]


class ConfigLoad:
    """Protocol of a load that a configuration can name: the class owns its TOML ``type``
    (``config_type``), its keys (``config_keys``: allowed, required), their validation
    (:meth:`from_config`), its table (:meth:`to_config`) and its contribution to the
    external work (:meth:`add_to`). Subclassing registers it in :data:`LOAD_TYPES`."""

    config_type: ClassVar[str] = ""
    config_keys: ClassVar[tuple[set[str], set[str]]] = (set(), set())

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if cls.__dict__.get("config_type"):  # its own type name, not an inherited one
            LOAD_TYPES[cls.config_type] = cls

    @property
    def type(self) -> str:
        return self.config_type

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "ConfigLoad":
        """The load of a [[load]] table whose keys are checked against ``config_keys``."""
        raise NotImplementedError

    def to_config(self) -> dict[str, Any]:
        """Its [[load]] table (inverse of :meth:`from_config`)."""
        raise NotImplementedError

    def add_to(self, work: "ExternalWork") -> None:
        """Add this load to the external work of ``work.mesh``."""
        raise NotImplementedError


#: TOML ``type`` -> load class, in registration order
LOAD_TYPES: dict[str, type[ConfigLoad]] = {}


def load_from_config(i: int, raw: Any) -> ConfigLoad:
    """The i-th [[load]] table: its type picks the class, the class reads it (ConfigError,
    one line, path ``load[i]``)."""
    path = f"load[{i}]"
    t = _table(path, raw)
    kind = _str(f"{path}.type", t.get("type"), tuple(LOAD_TYPES))
    cls = LOAD_TYPES[kind]
    _keys(path, t, *cls.config_keys)
    return cls.from_config(t, path)


@dataclass(frozen=True)
class PointForce(ConfigLoad):
    """A force vector at every vertex of a set, or (``total``) shared equally by them."""

    config_type: ClassVar[str] = "point"
    config_keys: ClassVar[tuple[set[str], set[str]]] = (
        {"type", "set", "force", "total"}, {"set", "force"})

    set: str
    force: tuple[float, float, float]
    total: bool = False  # True: ``force`` is shared equally by the set's vertices

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "PointForce":
        kw: dict[str, Any] = {"set": _str(f"{path}.set", table["set"]),
                              "force": _vec3(f"{path}.force", table["force"])}
        if "total" in table:
            if not isinstance(table["total"], bool):
                raise ConfigError(f"{path}.total = {_fmt(table['total'])}: must be true or "
                                  f"false")
            kw["total"] = table["total"]
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "force": list(self.force),
                "total": self.total}

    def add_to(self, work: "ExternalWork") -> None:
        work.nodal += self.nodal(work.mesh)

    def nodal(self, mesh: SurfaceMesh) -> np.ndarray:
        verts = mesh.vertex_set(self.set)
        f = np.zeros((mesh.n_vertices, 3))
        share = np.asarray(self.force, float) / (len(verts) if self.total else 1)
        f[verts] += share
        return f


@dataclass(frozen=True)
class LineForce(ConfigLoad):
    """A force per unit reference length along an edge set, lumped to the vertices."""

    config_type: ClassVar[str] = "line"
    config_keys: ClassVar[tuple[set[str], set[str]]] = (
        {"type", "set", "force"}, {"set", "force"})

    set: str
    force_per_length: tuple[float, float, float]

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "LineForce":
        return cls(_str(f"{path}.set", table["set"]), _vec3(f"{path}.force", table["force"]))

    def to_config(self) -> dict[str, Any]:
        return {"type": self.type, "set": self.set, "force": list(self.force_per_length)}

    def add_to(self, work: "ExternalWork") -> None:
        work.nodal += self.nodal(work.mesh)

    def nodal(self, mesh: SurfaceMesh) -> np.ndarray:
        e = mesh.edge_set_indices(self.set)
        L = mesh.edge_lengths[e]
        f = np.zeros((mesh.n_vertices, 3))
        q = np.asarray(self.force_per_length, float)
        for k in (0, 1):
            np.add.at(f, mesh.edges[e, k], 0.5 * L[:, None] * q)
        return f


@dataclass(frozen=True)
class Pressure(ConfigLoad):
    """A follower pressure on a triangle set (None: all triangles), W = p V(x)."""

    config_type: ClassVar[str] = "pressure"
    config_keys: ClassVar[tuple[set[str], set[str]]] = ({"type", "set", "value"}, {"value"})

    value: float
    set: str | None = None  # triangle set; None = all triangles

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Pressure":
        kw: dict[str, Any] = {}
        if "set" in table:
            kw["set"] = _str(f"{path}.set", table["set"])
        return cls(_num(f"{path}.value", table["value"]), **kw)

    def to_config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type, "value": self.value}
        if self.set is not None:
            out["set"] = self.set
        return out

    def add_to(self, work: "ExternalWork") -> None:
        mesh = work.mesh
        tri = mesh.triangles if self.set is None else \
            mesh.triangles[mesh.triangle_sets[self.set]]
        work.pressures.append((float(self.value), tri))


@dataclass(frozen=True)
class EndMoment:
    """Conservative moment about a fixed axis on a free boundary edge set (an end section).

    ``moment`` (3,) is the total moment vector M a (|a| = 1), shared by the edges of ``set``
    in proportion to their reference length (a uniform line moment M / length). Its
    potential is ``W = M sum_e w_e alpha_e`` with alpha_e the rotation angle, about a, of the
    mid-edge director d_e of boundary edge e (the element's end cross-section direction:
    psi = sign phi_e on a free slot, d = cos(psi) n + sin(psi) t_in, see
    :mod:`gelshell.shell.kinematics`), measured in the plane normal to a from its reference
    direction. W is a function of u alone (no history), so the load is conservative and its
    gradient and Hessian are exact derivatives; for motions in the plane normal to a (the
    roll-up of a strip) it is the classical moment about a fixed axis.

    Branch of the angle. ``atan2`` gives alpha_e only modulo 2 pi; gradient and Hessian do
    not depend on the branch, the energy (used by the line search) does. The branch is the
    one nearest to an estimate obtained by accumulating the (small) rotations between
    neighbouring faces along a path of triangles from ``anchor`` — a vertex or edge set whose
    faces rotate by less than pi (e.g. the clamped root) — to the end edge. Without an anchor
    the estimate is 0, i.e. |alpha| < pi is assumed. The estimate only picks an integer, so it
    adds nothing to the derivatives. The angle is undefined where the director is parallel
    to the axis.

    The end edges must be free boundary edges (not clamped or on a symmetry plane, whose
    edge angle the constraints hold).
    """

    set: str
    moment: tuple[float, float, float]
    anchor: str | None = None

    def bind(self, mesh: SurfaceMesh, n_dof: int) -> "_BoundEndMoment":
        return _BoundEndMoment(self, mesh, n_dof)


_MOMENT_KERNELS: dict[str, object] = {}


def _moment_kernels() -> dict[str, object]:
    """JAX kernels of one end edge's director angle: value, gradient (10,), Hessian (10, 10)
    over x = [q0 xyz, q1 xyz, q2 xyz, phi] of the edge's triangle (built once, on use)."""
    if not _MOMENT_KERNELS:
        from ._jax import jax_x64
        from .shell import kinematics as kin

        jax = jax_x64()
        import jax.numpy as jnp

        def angle(x, X, slot_onehot, sign, d0, axis):  # noqa: ANN001, ANN202
            q3 = X + jnp.reshape(x[:9], (3, 3))
            q = jnp.concatenate([q3, q3], axis=0)  # opposite slots unused on free slots
            phi = x[9] * slot_onehot
            kind = jnp.ones(3, dtype=jnp.int64)  # FREE: theta = 0, psi = sign phi
            zeros = jnp.zeros((3, 3))
            dirs = kin.midedge_directors(q, phi, sign * jnp.ones(3), kind, zeros, zeros)
            d = jnp.sum(slot_onehot[:, None] * dirs, axis=0)
            s = jnp.dot(axis, jnp.cross(d0, d))
            c = jnp.dot(d0, d) - jnp.dot(axis, d0) * jnp.dot(axis, d)
            return jnp.arctan2(s, c)

        vg = jax.vmap(jax.value_and_grad(angle), in_axes=(0, 0, 0, 0, 0, None))
        hh = jax.vmap(jax.hessian(angle), in_axes=(0, 0, 0, 0, 0, None))
        _MOMENT_KERNELS["value"] = jax.jit(jax.vmap(angle, in_axes=(0, 0, 0, 0, 0, None)))
        _MOMENT_KERNELS["all"] = jax.jit(lambda *a: (*vg(*a), hh(*a)))
    return _MOMENT_KERNELS


def _plane_angle(ref: np.ndarray, cur: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle (k,) about ``axis`` from the projections of ref (k, 3) to cur (k, 3)."""
    s = np.cross(ref, cur) @ axis
    c = np.einsum("ij,ij->i", ref, cur) - (ref @ axis) * (cur @ axis)
    return np.arctan2(s, c)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class _BoundEndMoment:
    """:class:`EndMoment` on a mesh: ``__call__(u) -> (W, dW/du (n_dof,), d2W/du2 CSR)``."""

    def __init__(self, load: EndMoment, mesh: SurfaceMesh, n_dof: int) -> None:
        mvec = np.asarray(load.moment, float)
        self.M = float(np.linalg.norm(mvec))
        if not self.M > 0:
            raise ValueError(f"EndMoment on {load.set!r}: the moment must be non-zero")
        self.axis = mvec / self.M
        self.n_dof = n_dof
        self.mesh = mesh
        e = mesh.edge_set_indices(load.set)
        if len(e) == 0:
            raise ValueError(f"EndMoment: edge set {load.set!r} is empty")
        if np.any(mesh.edge_valence[e] != 1):
            raise ValueError(f"EndMoment on {load.set!r}: all edges must be boundary edges")
        f = mesh.edge_triangles[e, 0]
        slot = np.argmax(mesh.triangle_edges[f] == e[:, None], axis=1)
        self.faces = f
        self.onehot = np.eye(3)[slot]
        self.sign = mesh.triangle_edge_sign[f, slot].astype(float)
        L = mesh.edge_lengths[e]
        self.w = L / L.sum()
        tri = mesh.triangles[f]
        self.X = mesh.points[tri]  # (k, 3, 3)
        self.layout = layout = DofLayout.of(mesh)
        self.dofs = np.concatenate([layout.vertex(tri).reshape(-1, 9),
                                    layout.edge(e)[:, None]], axis=1)  # (k, 10)
        # reference directors: the face normals (phi = 0, theta = 0 on a free slot)
        n = np.cross(self.X[:, 1] - self.X[:, 0], self.X[:, 2] - self.X[:, 0])
        self.d0 = n / np.linalg.norm(n, axis=1, keepdims=True)
        if np.any(np.linalg.norm(np.cross(self.d0, self.axis), axis=1) < 1e-8):
            raise ValueError(f"EndMoment on {load.set!r}: a reference director is parallel "
                             "to the moment axis (the rotation angle is undefined)")
        self.paths = self._paths(load.anchor) if load.anchor is not None else None

    def _paths(self, anchor: str) -> list[np.ndarray]:
        """Triangle paths (anchor face ... end face) through interior edges, one per edge."""
        from scipy.sparse.csgraph import breadth_first_order


        m = self.mesh.n_triangles
        et = self.mesh.edge_triangles
        inner = et[:, 1] >= 0
        verts = self.mesh.vertex_set(anchor)
        start = np.nonzero(np.isin(self.mesh.triangles, verts).any(axis=1))[0]
        if len(start) == 0:
            raise ValueError(f"EndMoment: anchor set {anchor!r} touches no triangle")
        a = np.concatenate([et[inner, 0], np.full(len(start), m)])
        b = np.concatenate([et[inner, 1], start])
        G = sp.csr_matrix((np.ones(len(a)), (a, b)), shape=(m + 1, m + 1))
        _, pred = breadth_first_order(G, m, directed=False, return_predecessors=True)
        paths = []
        for f in self.faces.tolist():
            p = [f]
            while pred[p[-1]] != m:
                if pred[p[-1]] < 0:
                    raise ValueError(f"EndMoment: no path of triangles from {anchor!r} to "
                                     "the end edges")
                p.append(int(pred[p[-1]]))
            paths.append(np.array(p[::-1], np.int64))
        return paths

    def _estimate(self, x: np.ndarray) -> np.ndarray:
        """(k,) continuous estimate of the end faces' rotation (see EndMoment)."""
        if self.paths is None:
            return np.zeros(len(self.faces))
        out = np.empty(len(self.faces))
        P0, T = self.mesh.points, self.mesh.triangles
        for i, p in enumerate(self.paths):
            t = T[p]
            N = np.cross(P0[t[:, 1]] - P0[t[:, 0]], P0[t[:, 2]] - P0[t[:, 0]])
            n = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])
            rho = _plane_angle(N, n, self.axis)  # each face's rotation, mod 2 pi
            out[i] = _wrap(rho[0]) + np.sum(_wrap(np.diff(rho)))
        return out

    def angles(self, u: np.ndarray) -> np.ndarray:
        """(k,) unwrapped rotation angles alpha_e of the end directors about the axis."""
        k = _moment_kernels()
        raw = np.asarray(k["value"](*self._args(u)))
        return self._unwrap(u, raw)

    def _args(self, u: np.ndarray) -> tuple:
        return (np.asarray(u, float)[self.dofs], self.X, self.onehot, self.sign, self.d0,
                self.axis)

    def _unwrap(self, u: np.ndarray, raw: np.ndarray) -> np.ndarray:
        x = self.mesh.points + self.layout.displacements(u)
        est = self._estimate(x)
        return raw + 2.0 * np.pi * np.round((est - raw) / (2.0 * np.pi))

    def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray, sp.csr_matrix]:
        k = _moment_kernels()
        raw, ga, ha = (np.asarray(v) for v in k["all"](*self._args(u)))
        alpha = self._unwrap(u, raw)
        c = self.M * self.w  # (k,)
        g = np.zeros(self.n_dof)
        np.add.at(g, self.dofs.ravel(), (c[:, None] * ga).ravel())
        rows = np.repeat(self.dofs, 10, axis=1).ravel()
        cols = np.tile(self.dofs, (1, 10)).ravel()
        H = sp.csr_matrix(((c[:, None, None] * ha).ravel(), (rows, cols)),
                          shape=(self.n_dof, self.n_dof))
        return float(c @ alpha), g, H


Load = PointForce | LineForce | Pressure | EndMoment


def _skew(v: np.ndarray) -> np.ndarray:
    """(k, 3) -> (k, 3, 3) cross-product matrices [v]_x."""
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1),
                     np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], axis=1)


def enclosed_volume(x: np.ndarray, triangles: np.ndarray) -> float:
    """1/6 sum over triangles of x0 . (x1 x x2): volume enclosed with the origin."""
    p = x[triangles]
    return float(np.einsum("ij,ij->", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0)


def volume_derivatives(x: np.ndarray, triangles: np.ndarray
                       ) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume, its gradient per triangle vertex (k, 3, 3) and Hessian blocks (k, 3, 3, 3, 3).

    For cyclic (i, j, k): dV/dx_i = x_j x x_k / 6 and d2V/dx_i dx_j = -[x_k]_x / 6.
    """
    p = x[triangles]
    V = float(np.einsum("ij,ij->", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0)
    g = np.stack([np.cross(p[:, 1], p[:, 2]), np.cross(p[:, 2], p[:, 0]),
                  np.cross(p[:, 0], p[:, 1])], axis=1) / 6.0
    H = np.zeros((len(p), 3, 3, 3, 3))
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        S = _skew(p[:, k]) / 6.0
        H[:, i, :, j, :] = -S
        H[:, j, :, i, :] = S  # transpose of a skew matrix
    return V, g, H


class ExternalWork:
    """Sum of the loads' work on a mesh: W(u), dW/du and d2W/du2 over the full DOF vector."""

    def __init__(self, mesh: SurfaceMesh, loads: list[Load], n_dof: int) -> None:
        self.mesh = mesh
        self.n_dof = n_dof
        self.layout = DofLayout.of(mesh)
        #: (n_vertices, 3) dead nodal forces at lam = 1 (point and line loads add to it)
        self.nodal = np.zeros((mesh.n_vertices, 3))
        self.pressures: list[tuple[float, np.ndarray]] = []
        # bound nonlinear potentials: callables u -> (W, dW/du, d2W/du2 sparse)
        self.potentials: list = []
        for ld in loads:
            if isinstance(ld, ConfigLoad):
                ld.add_to(self)
            elif hasattr(ld, "bind"):
                self.potentials.append(ld.bind(mesh, n_dof))
            else:
                raise TypeError(f"unknown load {ld!r}")
        self.f = np.zeros(n_dof)
        self.f[:self.layout.n_displacement] = self.nodal.ravel()

    @property
    def is_linear(self) -> bool:
        return not self.pressures and not self.potentials

    def force_scale(self) -> float:
        """Norm of the dead-load vector at lam = 1 (a reference for Newton tolerances)."""
        return float(np.linalg.norm(self.f))

    def work(self, u: np.ndarray) -> tuple[float, np.ndarray, sp.csr_matrix | None]:
        """(W, dW/du (n_dof,), d2W/du2 or None when all loads are dead loads)."""
        W = float(self.f @ u)
        g = self.f.copy()
        if not self.pressures and not self.potentials:
            return W, g, None
        x = self.mesh.points + self.layout.displacements(u)
        rows, cols, vals = [], [], []
        for p, tri in self.pressures:
            V, gv, H = volume_derivatives(x, tri)
            W += p * V
            d = DofLayout.vertex(tri).reshape(len(tri), 9)
            np.add.at(g, d.reshape(-1), p * gv.reshape(-1))
            rows.append(np.repeat(d, 9, axis=1).ravel())
            cols.append(np.tile(d, (1, 9)).ravel())
            vals.append(p * H.reshape(len(tri), 81).ravel())
        K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.n_dof, self.n_dof)) if vals else \
            sp.csr_matrix((self.n_dof, self.n_dof))
        for pot in self.potentials:
            Wp, gp, Kp = pot(u)
            W += Wp
            g += gp
            K = K + Kp
        return W, g, K.tocsr()
