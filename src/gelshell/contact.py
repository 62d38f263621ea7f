"""Rigid obstacles (planes, spheres, cylinders) and the contact of shell vertices with them.

What is modelled (docs/contact.md)
    An :class:`Obstacle` is a rigid plane, sphere or cylinder translated by the load factor
    along a piecewise linear path (e.g. a normal approach followed by a tangential slide:
    two stages). The vertices of a named set (default: all) may touch it. The contact face
    is the mid-surface offset by half the thickness towards the obstacle, so the gap of a
    vertex is ``g = d(x) - t/2`` with ``d`` the signed distance of its current position
    from the obstacle surface (positive on the side where the shell is). Contact is
    *frictionless* (only a normal pressure), *rough* (no slip while in contact: the
    vertex is stuck to the point of the obstacle where it touched, it is released when
    the normal force vanishes) or *bonded* (adhesive: a vertex that touches is tied to
    the point of the contact face where it touched in all three directions and is never
    released, so it may pull on the obstacle; a hydrogel that adheres to a plate).

How it is enforced: augmented Lagrangian (Uzawa), why
    Each (obstacle, vertex) pair carries a normal multiplier ``lam_n >= 0`` (the contact
    force) and, for rough contact, a tangential multiplier vector. With the multipliers
    frozen, the contact adds to the total energy

        Phi_n = (max(0, lam_n - rho g)^2 - lam_n^2) / (2 rho)
        Phi_t = -mu_t . s + rho / 2 |s|^2          (stuck pairs, s the tangential slip)

    (a bonded pair, once stuck, has Phi_t with s the whole offset from its anchor and no
    Phi_n: its anchor holds the normal direction too; it bonds at an accepted
    equilibrium, not at a solver iterate: :meth:`Contact.bond`),

    a convex, once continuously differentiable function of u with a consistent
    (generalised) Hessian, so Newton with the energy line search minimises it as any
    other energy. After each converged mechanics solve the multipliers are updated
    (Uzawa: ``lam_n <- max(0, lam_n - rho g)``, ``mu_t <- mu_t - rho s``) until the gap of
    every pair in contact is zero and no pair penetrates, to the tolerance ``tol`` (a
    fraction of the thickness), and the multipliers no longer change (``rtol``, relative
    to the largest one). At that fixed point the constraint holds to the tolerance and the
    answer does not depend on ``rho``: rho only sets how fast the updates converge (the
    error contracts per update by about k / (k + rho), k the shell's stiffness at the
    contact vertex), tests/test_contact.py varies it 100-fold.

    Why not an active set that eliminates the normal displacement component of the
    touching vertices through the affine map u = T y + g (gelshell.constraints): the
    number and meaning of the reduced unknowns y would change whenever a vertex enters or
    leaves contact, while the fracture stepping, its predictors and its checkpoints hold y
    and u of one fixed map; and curved obstacles give nonlinear constraints the affine map
    cannot carry. The augmented Lagrangian keeps the map, works unchanged in the staggered
    iteration (the Uzawa update is one more fixed point inside the staggered one) and for
    every obstacle shape. Why not a bare penalty: its answer depends on the penalty (the
    penetration is force / rho).

    ``rho`` per pair is ``penalty`` (default :data:`PENALTY` = 100; the ``[[obstacle]]``
    key ``penalty`` sets it per obstacle) times the largest diagonal entry of the
    vertex's 3x3 block of the reference tangent: a stiffness in the model's own units, so
    no default has units; the diagonal bounds the shell's stiffness k under a vertex from
    above, so an update contracts the multiplier error by k / (k + rho) <= 1/101.

    Why 100 still (measured in session 11, docs/contact.md "The penalty"): the answer
    does not depend on it, only Newton's cost: 100x stiffer than the shell, the energy's
    kink where a vertex enters or leaves contact is sharp and the first mechanics solve
    of a step takes 10-23 Newton iterations; at the same load steps a penalty of 10 gives
    the same force (1.5e-6) with 0.7x the tangents and CPU (bonded contact excepted while
    its anchors were set at iterates, before session 13: its answer moved at the percent
    level). But the
    cheaper Newton lets the adaptive stepping take larger steps, and the whole coarse
    capsule-compression run then jumps from the flattened cap to the inverted one (crack
    at u/R 0.156 instead of 0.122): a smaller default needs a stepping that does not step
    over that branch first.

    Where a vertex enters contact the tangent has no stiffness for it yet, so a Newton step
    (and the secant predictor of a step) moves it through the obstacle; the penalty
    energy of that penetration is what cut the line search. The mechanics Newton
    therefore starts from :meth:`Contact.feasible_start` (new penetrations of the pairs
    that act frictionless projected onto the contact face; measured in session 12,
    docs/contact.md "Entering contact inside a Newton step": 0.4-0.5x the tangents of
    the coarse capsule-compression's loading).

The state of the multipliers is a plain :class:`ContactState` (part of the fracture
restart state and of the checkpoint).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from .dofs import DofLayout
from .mesh import SurfaceMesh
from .schema import ConfigError, _keys, _str, _table, _vec3

__all__ = ["Obstacle", "Contact", "ContactState", "UzawaReport", "ContactStep", "SHAPES",
           "FRICTIONS", "PENALTY",
           "obstacle_from_config", "solve_contact_step", "solve_contact_path"]

#: obstacle shapes
SHAPES = ("plane", "sphere", "cylinder")
#: contact conditions (the ``friction`` key)
FRICTIONS = ("frictionless", "rough", "bonded")
#: the default penalty factor of :class:`Contact` (module docstring: why this value)
PENALTY = 100.0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Obstacle:
    """A rigid obstacle moved by the load factor.

    ``shape`` plane: through ``point`` with unit ``normal`` pointing to the side where the
    shell is; sphere: centre ``point``, ``radius``; cylinder: axis through ``point`` along
    ``axis``, ``radius``. ``inside`` (sphere, cylinder): the shell is inside (a vessel
    wall), else outside (an indenter). ``set``: the vertex set that may touch it (None: all
    vertices). ``rough``: no slip while in contact; ``bonded``: stuck in all directions
    from the first touch on, no lift-off (at most one of the two). ``path``: the
    translation at the end of each stage, reached at the load factors ``at`` (increasing, default 1/k, 2/k, ..., 1
    for k stages); linear in between, from 0 at lam = 0; beyond the last stage it stays,
    below 0 the first stage is extended. ``along``: the direction its force and travel are
    reported along (the run's force monitor; default the first stage's direction, e.g. a
    press-then-slide plate reports the slide with ``along = [1, 0, 0]``). ``penalty``: its
    pairs' augmented-Lagrangian factor (rho = penalty x the vertex's reference diagonal
    stiffness; None: the :class:`Contact`'s default, :data:`PENALTY`).
    """

    name: str
    shape: str = "plane"
    point: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 0.0, 1.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    radius: float = 0.0
    inside: bool = False
    set: str | None = None
    rough: bool = False
    bonded: bool = False
    path: tuple[Vec3, ...] = ()
    at: tuple[float, ...] = ()
    along: Vec3 | None = None
    penalty: float | None = None

    def __post_init__(self) -> None:
        if self.penalty is not None and not self.penalty > 0:
            raise ValueError(f"obstacle {self.name!r}: penalty must be > 0, got "
                             f"{self.penalty!r}")
        if self.rough and self.bonded:
            raise ValueError(f"obstacle {self.name!r}: rough and bonded exclude each other")
        if self.shape not in SHAPES:
            raise ValueError(f"obstacle {self.name!r}: shape must be one of "
                             f"{' | '.join(SHAPES)}, got {self.shape!r}")
        if self.shape != "plane" and not self.radius > 0:
            raise ValueError(f"obstacle {self.name!r}: a {self.shape} needs radius > 0")
        for what, v in (("normal", self.normal), ("axis", self.axis)):
            if not np.linalg.norm(v) > 0:
                raise ValueError(f"obstacle {self.name!r}: {what} must be non-zero")
        if self.at and len(self.at) != len(self.path):
            raise ValueError(f"obstacle {self.name!r}: 'at' needs one load factor per "
                             f"path stage ({len(self.path)}), got {len(self.at)}")
        if len(self.at) > 1 and np.any(np.diff(self.at) <= 0):
            raise ValueError(f"obstacle {self.name!r}: 'at' must be increasing")
        if self.at and not self.at[0] > 0:
            raise ValueError(f"obstacle {self.name!r}: 'at' must start above 0")

    @property
    def friction(self) -> str:
        """Its ``friction`` key: one of :data:`FRICTIONS`."""
        return "rough" if self.rough else "bonded" if self.bonded else "frictionless"

    # ------------------------------------------------------------------ path
    def _knots(self) -> tuple[np.ndarray, np.ndarray]:
        k = len(self.path)
        at = np.asarray(self.at, float) if self.at else np.arange(1, k + 1) / max(k, 1)
        lam = np.concatenate([[0.0], at])
        pts = np.concatenate([np.zeros((1, 3)), np.asarray(self.path, float).reshape(-1, 3)])
        return lam, pts

    def translation(self, lam: float) -> np.ndarray:
        """(3,) the obstacle's translation at load factor lam."""
        if not self.path:
            return np.zeros(3)
        knots, pts = self._knots()
        if lam <= 0.0:
            return pts[1] * (lam / knots[1])
        return np.array([np.interp(lam, knots, pts[:, c]) for c in range(3)])

    def approach(self) -> np.ndarray:
        """(3,) unit direction of the first stage (zero without a path)."""
        if not self.path:
            return np.zeros(3)
        d = np.asarray(self.path[0], float)
        n = np.linalg.norm(d)
        return d / n if n > 0 else d

    def direction(self) -> np.ndarray:
        """(3,) the unit direction its force and travel are reported along: ``along``, else
        the approach (zero without either)."""
        if self.along is not None:
            d = np.asarray(self.along, float)
            return d / np.linalg.norm(d)
        return self.approach()

    def pressing(self) -> np.ndarray:
        """(3,) the unit direction of a pressing force on the shell, which splits the
        contact force into normal and tangential parts: a plane's normal; for a sphere or
        cylinder the approach (zero without a path)."""
        if self.shape == "plane":
            n = np.asarray(self.normal, float)
            return n / np.linalg.norm(n)
        return self.approach()

    # ------------------------------------------------------------------ geometry
    def distance(self, X: np.ndarray, d: np.ndarray, lam: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Signed distance (k,) of the points X + d (reference positions X and
        displacements d, (k, 3) each) from the surface (positive on the shell's side), its
        gradient n (k, 3) (unit, pointing away from the obstacle) and its Hessian
        (k, 3, 3) (None for a plane: zero). The plane's distance is summed as
        n . (X - point) + n . (d - translation), so that a small approach is not lost in
        the round-off of the positions (penalty times one ulp of |X| would otherwise be a
        force floor above the contact forces of a small approach)."""
        T = self.translation(lam)
        c = np.asarray(self.point, float)
        if self.shape == "plane":
            n = np.asarray(self.normal, float)
            n = n / np.linalg.norm(n)
            return (X - c) @ n + (d - T) @ n, np.broadcast_to(n, X.shape).copy(), None
        r = (X - c) + (d - T)
        proj = np.eye(3)
        if self.shape == "cylinder":
            a = np.asarray(self.axis, float)
            a = a / np.linalg.norm(a)
            proj = np.eye(3) - np.outer(a, a)
            r = r @ proj
        rho = np.linalg.norm(r, axis=1)
        rho = np.where(rho > 0, rho, 1e-300)
        e = r / rho[:, None]
        sign = -1.0 if self.inside else 1.0
        H = sign * (proj[None] - e[:, :, None] * e[:, None, :]) / rho[:, None, None]
        return sign * (rho - self.radius), sign * e, H

    def to_config(self) -> dict[str, Any]:
        """Its [[obstacle]] table (inverse of :func:`obstacle_from_config`)."""
        out: dict[str, Any] = {"name": self.name, "shape": self.shape,
                               "point": list(self.point)}
        if self.shape == "plane":
            out["normal"] = list(self.normal)
        else:
            out["radius"] = self.radius
            out["inside"] = self.inside
            if self.shape == "cylinder":
                out["axis"] = list(self.axis)
        if self.set is not None:
            out["set"] = self.set
        out["friction"] = self.friction
        if self.path:
            out["path"] = [list(p) for p in self.path]
        if self.at:
            out["at"] = list(self.at)
        if self.along is not None:
            out["along"] = list(self.along)
        if self.penalty is not None:
            out["penalty"] = self.penalty
        return out


#: the keys of an [[obstacle]] table, in the reference's order (docs/config.md)
OBSTACLE_KEYS = ("name", "shape", "point", "normal", "axis", "radius", "inside", "set",
                 "friction", "path", "at", "along", "penalty")


def obstacle_from_config(i: int, raw: Any) -> Obstacle:
    """The i-th [[obstacle]] table; ConfigError (one line, path ``obstacle[i]``) for a
    bad key or value."""
    path = f"obstacle[{i}]"
    t = _table(path, raw)
    _keys(path, t, set(OBSTACLE_KEYS), {"name", "shape", "point"})
    shape = _str(f"{path}.shape", t["shape"], SHAPES)
    kw: dict[str, Any] = {"name": _str(f"{path}.name", t["name"]), "shape": shape,
                          "point": _vec3(f"{path}.point", t["point"])}
    if shape == "plane":
        if "normal" not in t:
            raise ConfigError(f"{path}: a plane needs 'normal' (towards the shell)")
        kw["normal"] = _vec3(f"{path}.normal", t["normal"])
        if not any(kw["normal"]):
            raise ConfigError(f"{path}.normal = [0, 0, 0]: must be non-zero")
    else:
        r = t.get("radius")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
            raise ConfigError(f"{path}.radius = {r!r}: a {shape} needs a radius > 0")
        kw["radius"] = float(r)
        inside = t.get("inside", False)
        if not isinstance(inside, bool):
            raise ConfigError(f"{path}.inside = {inside!r}: must be true or false")
        kw["inside"] = inside
        if shape == "cylinder":
            kw["axis"] = _vec3(f"{path}.axis", t.get("axis", [0, 0, 1]))
            if not any(kw["axis"]):
                raise ConfigError(f"{path}.axis = [0, 0, 0]: must be non-zero")
    if "set" in t:
        kw["set"] = _str(f"{path}.set", t["set"])
    fr = _str(f"{path}.friction", t.get("friction", "frictionless"), FRICTIONS)
    kw["rough"], kw["bonded"] = fr == "rough", fr == "bonded"
    stages = t.get("path", [])
    if not isinstance(stages, list):
        raise ConfigError(f"{path}.path: must be a list of [x, y, z] translations")
    kw["path"] = tuple(_vec3(f"{path}.path[{k}]", s) for k, s in enumerate(stages))
    if "at" in t:
        at = t["at"]
        if not (isinstance(at, list) and all(isinstance(a, (int, float))
                                             and not isinstance(a, bool) for a in at)):
            raise ConfigError(f"{path}.at = {at!r}: must be a list of load factors")
        kw["at"] = tuple(float(a) for a in at)
    if "along" in t:
        kw["along"] = _vec3(f"{path}.along", t["along"])
        if not any(kw["along"]):
            raise ConfigError(f"{path}.along = [0, 0, 0]: must be non-zero")
    if "penalty" in t:
        pen = t["penalty"]
        if isinstance(pen, bool) or not isinstance(pen, (int, float)) or not pen > 0 \
                or not math.isfinite(pen):
            raise ConfigError(f"{path}.penalty = {pen!r}: must be a number > 0")
        kw["penalty"] = float(pen)
    try:
        return Obstacle(**kw)
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None


# ----------------------------------------------------------------------------- state
@dataclass
class ContactState:
    """Multipliers of the contact pairs: normal force lam_n (k,) (>= 0; on a bonded pair
    that is stuck the normal part of its force, negative where it pulls), tangential
    force mu_t (k, 3) (a stuck bonded pair: its whole force) and anchor (k, 3) (the stuck
    point, relative to the obstacle's translation) of rough and bonded pairs, stuck (k,)
    bool."""

    lam_n: np.ndarray
    mu_t: np.ndarray
    anchor: np.ndarray
    stuck: np.ndarray

    @classmethod
    def zeros(cls, k: int) -> "ContactState":
        return cls(np.zeros(k), np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k, bool))

    def copy(self) -> "ContactState":
        return ContactState(self.lam_n.copy(), self.mu_t.copy(), self.anchor.copy(),
                            self.stuck.copy())

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """As named arrays of a checkpoint (keys ``prefix + "contact_" + field``; a prefix
        keeps other multipliers of the same state apart, e.g. those a cached tangent was
        assembled at)."""
        return {f"{prefix}contact_lam_n": self.lam_n, f"{prefix}contact_mu_t": self.mu_t,
                f"{prefix}contact_anchor": self.anchor, f"{prefix}contact_stuck": self.stuck}

    @classmethod
    def from_arrays(cls, d: Mapping[str, np.ndarray],
                    prefix: str = "") -> "ContactState | None":
        """The state of :meth:`to_arrays`' keys with ``prefix``, None if the arrays hold
        none."""
        if f"{prefix}contact_lam_n" not in d:
            return None
        return cls(np.array(d[f"{prefix}contact_lam_n"], float),
                   np.array(d[f"{prefix}contact_mu_t"], float),
                   np.array(d[f"{prefix}contact_anchor"], float),
                   np.array(d[f"{prefix}contact_stuck"], bool))


@dataclass(frozen=True)
class UzawaReport:
    """How far a state is from the contact fixed point: the largest penetration, gap of a
    pair in contact or slip of a stuck pair (relative to the thickness), the largest
    multiplier change relative to the largest multiplier; ``feasible``: the violation is
    within ``tol`` and no pair entered or left contact (what the staggered iteration
    asks: its residual test at the updated multipliers checks their change);
    ``converged``: feasible and the change within ``rtol`` too."""

    violation: float
    change: float
    converged: bool
    feasible: bool = False


class Contact:
    """The contact of a mesh's vertices with rigid obstacles (module docstring).

    ``half_thickness`` (n,) t/2 per vertex (the largest of its triangles' sections);
    ``stiffness`` (n,) the reference diagonal stiffness per vertex (rho = penalty times
    it); ``penalty`` the factor of the obstacles without their own
    (:attr:`Obstacle.penalty`); ``tol`` the gap tolerance relative to each vertex's thickness; ``rtol`` the
    multiplier change that counts as converged, relative to the largest multiplier."""

    def __init__(self, mesh: SurfaceMesh, obstacles: Sequence[Obstacle],
                 half_thickness: np.ndarray, stiffness: np.ndarray, penalty: float = PENALTY,
                 tol: float = 1e-6, rtol: float = 1e-6) -> None:
        if not penalty > 0:
            raise ValueError(f"contact: penalty must be > 0, got {penalty!r}")
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"contact: obstacle names must be unique, got {names}")
        self.mesh, self.obstacles = mesh, tuple(obstacles)
        self.dofs = DofLayout.of(mesh)
        self.penalty, self.tol, self.rtol = float(penalty), float(tol), float(rtol)
        obs, verts = [], []
        for i, o in enumerate(self.obstacles):
            v = np.arange(mesh.n_vertices) if o.set is None else mesh.vertex_set(o.set)
            obs.append(np.full(len(v), i))
            verts.append(np.asarray(v, np.int64))
        self.ob = np.concatenate(obs) if obs else np.zeros(0, np.int64)
        self.v = np.concatenate(verts) if verts else np.zeros(0, np.int64)
        self.h = np.asarray(half_thickness, float)[self.v]
        stiff = np.asarray(stiffness, float)[self.v]
        if np.any(~(stiff > 0)):
            raise ValueError("contact: the reference stiffness of a contact vertex is not "
                             "positive (an unsupported vertex?)")
        factor = np.array([self.penalty if o.penalty is None else o.penalty
                           for o in self.obstacles], float)
        self.rho = factor[self.ob] * stiff if len(self.ob) else np.zeros(0)
        self.rough = np.array([self.obstacles[i].rough for i in self.ob], bool)
        self.bonded = np.array([self.obstacles[i].bonded for i in self.ob], bool)
        self.sticky = self.rough | self.bonded  # pairs that stick when they touch
        d = self.dofs.vertex(self.v)  # (k, 3)
        self._vdofs = d.ravel()  # (3 k,) the pairs' displacement unknowns
        self._rows = np.repeat(d, 3, axis=1).ravel()
        self._cols = np.tile(d, (1, 3)).ravel()

    @classmethod
    def build(cls, mesh: SurfaceMesh, sections: Mapping[int, Any],
              obstacles: Sequence[Obstacle], K_ref: sp.spmatrix, **kw: Any) -> "Contact":
        """From the sections (part id -> Section) and the reference tangent K_ref (n_dof,
        n_dof) of the shell (its vertex diagonal blocks set rho)."""
        t_tri = np.array([sections[int(p)].thickness for p in mesh.part], float)
        h = np.zeros(mesh.n_vertices)
        for c in range(3):
            np.maximum.at(h, mesh.triangles[:, c], 0.5 * t_tri)
        diag = np.abs(sp.csr_matrix(K_ref).diagonal())[:3 * mesh.n_vertices]
        return cls(mesh, obstacles, h, diag.reshape(-1, 3).max(axis=1), **kw)

    @property
    def n_pairs(self) -> int:
        return len(self.v)

    def initial_state(self) -> ContactState:
        """Zero multipliers; rough and bonded pairs that touch in the reference state (gap
        within the tolerance at lam = 0) start stuck where they are. Why: a model held
        only by friction (the sheared quarter capsule, whose rotation about the half-turn
        axis only the plates stop) has no stiffness against that motion until a pair
        sticks, so the first solve would be singular."""
        cs = ContactState.zeros(self.n_pairs)
        if self.sticky.any():
            x, g, n, _, T = self._geometry(np.zeros(self.dofs.n_dof), 0.0)
            start = self.sticky & (g <= self.tol * 2.0 * self.h)
            cs.stuck[start] = True
            cs.anchor[start] = self._anchor(x, g, n, T)[start]
        return cs

    def _anchor(self, x: np.ndarray, g: np.ndarray, n: np.ndarray, T: np.ndarray
                ) -> np.ndarray:
        """(k, 3) where each pair would stick now, relative to its obstacle's translation:
        a rough pair where it is (its normal gap is held by the normal term), a bonded
        pair at the nearest point of the contact face, x - g n (its anchor holds the
        normal direction too, so anchoring a pair that penetrates by g < 0 where it is
        would keep that penetration)."""
        return x - T - (g * self.bonded)[:, None] * n

    def in_contact(self, cs: ContactState) -> np.ndarray:
        """(k,) bool: the pair presses on its obstacle (positive normal force) or is
        bonded to it (a bonded pair stays in contact, pulling or pressing)."""
        return (cs.lam_n > 0) | self._bound(cs)

    # ------------------------------------------------------------------ geometry
    def _geometry(self, u: np.ndarray, lam: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions x (k, 3), gaps g (k,), normals n (k, 3), distance Hessians H (k, 3, 3)
        and obstacle translations T (k, 3) of all pairs."""
        X = self.mesh.points[self.v]
        dv = self.dofs.displacements(u)[self.v]
        x = X + dv
        k = self.n_pairs
        g, n = np.zeros(k), np.zeros((k, 3))
        H, T = np.zeros((k, 3, 3)), np.zeros((k, 3))
        for i, o in enumerate(self.obstacles):
            m = self.ob == i
            if not m.any():
                continue
            d, nn, hh = o.distance(X[m], dv[m], lam)
            g[m], n[m] = d - self.h[m], nn
            if hh is not None:
                H[m] = hh
            T[m] = o.translation(lam)
        return x, g, n, H, T

    def _slip(self, x: np.ndarray, T: np.ndarray, n: np.ndarray, cs: ContactState
              ) -> tuple[np.ndarray, np.ndarray]:
        """Slip s (k, 3) of the stuck pairs from their anchors (zero elsewhere) and the
        projectors P (k, 3, 3) onto the directions the anchor holds: the tangent plane
        of the current normal (rough), all three (bonded: P = I)."""
        nn = n[:, :, None] * n[:, None, :]
        P = np.eye(3)[None] - (~self.bonded)[:, None, None] * nn
        w = x - T - cs.anchor
        s = np.einsum("kij,kj->ki", P, w) * cs.stuck[:, None]
        return s, P

    # ------------------------------------------------------------------ energy
    def energy(self, u: np.ndarray, lam: float, cs: ContactState) -> float:
        return self._evaluate(u, lam, cs, 0)[0]

    def energy_gradient(self, u: np.ndarray, lam: float, cs: ContactState
                        ) -> tuple[float, np.ndarray]:
        E, g, _ = self._evaluate(u, lam, cs, 1)
        return E, g

    def energy_gradient_hessian(self, u: np.ndarray, lam: float, cs: ContactState
                                ) -> tuple[float, np.ndarray, sp.csr_matrix]:
        return self._evaluate(u, lam, cs, 2)  # type: ignore[return-value]

    def _evaluate(self, u: np.ndarray, lam: float, cs: ContactState, order: int
                  ) -> tuple[float, np.ndarray | None, sp.csr_matrix | None]:
        """The contact energy at frozen multipliers, its gradient (n_dof,) and Hessian
        (order 0, 1, 2). The tangential term of a stuck pair uses the projector of the
        current normal, held fixed in the derivatives (exact for planes; for curved
        obstacles a Newton-consistent approximation whose error is second order in the
        slip, which the Uzawa fixed point drives to zero). A bonded pair that is stuck has
        no normal term: its anchor term Phi_t with P = I holds all three directions."""
        x, g, n, H, T = self._geometry(u, lam)
        rho = self.rho
        free = ~self._bound(cs)
        q = self._normal(g, cs)
        E = float(np.sum(((q * q - cs.lam_n ** 2) / (2.0 * rho))[free]))
        s, P = self._slip(x, T, n, cs)
        if self.sticky.any():
            E += float(np.sum(-np.einsum("ki,ki->k", cs.mu_t, s)
                              + 0.5 * rho * np.einsum("ki,ki->k", s, s)))
        if order == 0:
            return E, None, None
        # force on the shell f = q n + (mu_t - rho s); gradient of the energy = -f
        f = q[:, None] * n + self._tangential(P, s, cs)
        grad = np.zeros(self.dofs.n_dof)
        np.add.at(grad, self._vdofs, -f.ravel())
        if order == 1:
            return E, grad, None
        act = (q > 0).astype(float)  # the generalised Hessian of max(0, .)
        blocks = (act * rho)[:, None, None] * n[:, :, None] * n[:, None, :] \
            - q[:, None, None] * H
        blocks += (rho * cs.stuck)[:, None, None] * P
        K = sp.csr_matrix((blocks.ravel(), (self._rows, self._cols)),
                          shape=(self.dofs.n_dof, self.dofs.n_dof))
        return E, grad, K

    # ------------------------------------------------------------------ Newton start
    def feasible_start(self, u: np.ndarray, lam: float, cs: ContactState) -> np.ndarray:
        """u (n_dof,) with the vertices of the pairs that penetrate their obstacle but
        carry no force yet (lam_n = 0: new contacts) and act frictionless (frictionless
        pairs, and bonded pairs not bonded yet) moved onto the contact face along the
        obstacle's normal (a copy; u itself if there is none).

        Why: the secant predictor of a step extrapolates the growth of the contact region
        and moves the vertices just outside it through the obstacle (coarse
        capsule-compression: 5-50 pairs by 0.1-0.7 t); from there the first line search of
        every step was cut to 1/64-1/256 and followed by a fresh tangent, and the steps
        after it too while those vertices were pushed back (docs/contact.md, "Entering
        contact inside a Newton step"). Only pairs without a force: a pair that has one
        penetrates by the penalty's force / rho at the frozen multipliers, which is its
        equilibrium, not an error of the start. Not the rough pairs: a rough pair is
        anchored at the iterate of the update in which it first presses, so a start that
        changes the iterates moves its stuck patch (measured with bonded pairs when they
        were anchored so: on the coarse capsule-shear the crack at the same vertex but at
        a slide 13 % later, docs/contact.md). A bonded pair bonds at an accepted state
        (:meth:`bond`), so the start changes only the iterates of its level."""
        x, g, n, H, T = self._geometry(u, lam)
        new = (g < 0) & ~(cs.lam_n > 0) & ~self.rough & ~cs.stuck
        if not new.any():
            return u
        out = np.array(u, float)
        np.add.at(out, self._vdofs.reshape(-1, 3)[new].ravel(),
                  (-g[new, None] * n[new]).ravel())
        return out

    # ------------------------------------------------------------------ Uzawa
    def update(self, u: np.ndarray, lam: float, cs: ContactState
               ) -> tuple[ContactState, UzawaReport]:
        """The Uzawa update of the multipliers at the equilibrium u (n_dof,) of the frozen
        state ``cs``, and how far ``cs`` was from the fixed point. The new multipliers are
        the forces the frozen state applied at u (so u is in equilibrium with them).
        Rough pairs stick when their normal force becomes positive (anchored where they
        are) and are released when it returns to zero. A bonded pair that is not bonded yet
        is frictionless here (it bonds between load levels, :meth:`bond`); once bonded it
        is never released: its multiplier mu_t is its whole force, lam_n records the
        force's normal part (negative: it pulls)."""
        x, g, n, H, T = self._geometry(u, lam)
        bound = self._bound(cs)
        q = self._normal(g, cs)
        s, P = self._slip(x, T, n, cs)
        new = cs.copy()
        mu = self._tangential(P, s, cs)
        new.lam_n = np.where(bound, np.einsum("ki,ki->k", mu, n), q)
        new.mu_t = mu
        touch = (q > 0) | bound
        # (a bonded pair does not bond here, at an iterate, but at an accepted state:
        # :meth:`bond`)
        start = self.rough & touch & ~cs.stuck
        new.anchor[start] = self._anchor(x, g, n, T)[start]
        released = cs.stuck & ~touch
        new.stuck = (self.rough & touch) | bound
        new.mu_t[released] = 0.0
        tol = self.tol * 2.0 * self.h
        viol = np.maximum(-g, 0.0)
        viol = np.where(touch, np.abs(g), viol)
        viol = np.where(bound, 0.0, viol)  # the slip below holds its normal gap too
        viol = np.maximum(viol, np.linalg.norm(s, axis=1))
        scale = max(float(np.max(q, initial=0.0)),
                    float(np.max(np.linalg.norm(mu, axis=1), initial=0.0)), 1e-300)
        change = max(float(np.max(np.abs(new.lam_n - cs.lam_n), initial=0.0)),
                     float(np.max(np.linalg.norm(mu - cs.mu_t, axis=1), initial=0.0)))
        rel = change / scale if scale > 1e-300 else 0.0
        touched = self.in_contact(cs)
        feasible = bool(np.all(viol <= tol) and not start.any() and not released.any()
                        and np.array_equal(touch, touched))
        worst = float(np.max(viol / tol, initial=0.0)) * self.tol
        return new, UzawaReport(worst, rel, feasible and rel <= self.rtol, feasible)

    def bond(self, u: np.ndarray, lam: float, cs: ContactState) -> ContactState:
        """The state the next load level starts from once the equilibrium u (n_dof,) at
        lam with the multipliers ``cs`` is accepted: the bonded pairs that press there
        (lam_n > 0) and are not bonded yet are bonded, anchored at the nearest point of
        the contact face, x - g n, with the normal force lam_n n as the bond's multiplier
        (``cs`` itself, not a copy, if there is none; applied twice it changes nothing).

        Why at an accepted state and not in :meth:`update`: an anchor set in the update in
        which a pair first presses is set at an iterate of the solver (which scheme, which
        tolerance, which start), so the bonded patch, and with it the answer of a slide,
        depended on the solver's path (the coarse capsule-shear: the monolithic scheme's
        peak force 62 % above the staggered one's, docs/contact.md "Bonding at accepted
        states"). A gel adheres where it is pressed against the plate in equilibrium:
        within a load level the pairs not bonded yet are frictionless, the level's answer
        is the fixed point of that problem (independent of the iterates to the
        tolerances), and the pairs that press in it bond for the next level. Why this
        anchor and multiplier: at u the bond then applies the force the frictionless pair
        applied, mu - rho s = (lam_n - rho g) n (the slip s = g n), so the accepted state
        stays an equilibrium (to the round-off of the positions), and a pair that
        penetrates within the tolerance is not held at that penetration."""
        new = self.bonded & ~cs.stuck & (cs.lam_n > 0)
        if not new.any():
            return cs
        x, g, n, _, T = self._geometry(u, lam)
        out = cs.copy()
        out.stuck[new] = True
        out.anchor[new] = self._anchor(x, g, n, T)[new]
        out.mu_t[new] = cs.lam_n[new, None] * n[new]
        return out

    # ------------------------------------------------------------------ what it reports
    def pair_forces(self, u: np.ndarray, lam: float, cs: ContactState) -> np.ndarray:
        """(k, 3) the force of each pair on the shell, as the frozen state applies it at u
        (at the Uzawa fixed point: the multipliers)."""
        x, g, n, H, T = self._geometry(u, lam)
        q = self._normal(g, cs)
        s, P = self._slip(x, T, n, cs)
        return q[:, None] * n + self._tangential(P, s, cs)

    def _bound(self, cs: ContactState) -> np.ndarray:
        """(k,) bool: the bonded pairs that are stuck (their anchor term holds all three
        directions, so they have no normal term)."""
        return self.bonded & cs.stuck

    def _normal(self, g: np.ndarray, cs: ContactState) -> np.ndarray:
        """(k,) the normal force magnitude q = max(lam_n - rho g, 0) on the shell at the
        normal gaps g (k,), 0 on the stuck bonded pairs (:meth:`_bound`)."""
        return np.maximum(cs.lam_n - self.rho * g, 0.0) * ~self._bound(cs)

    def _tangential(self, P: np.ndarray, s: np.ndarray, cs: ContactState) -> np.ndarray:
        """(k, 3) the tangential force on the shell, P (mu_t - rho s) on the stuck pairs
        (0 elsewhere): P (k, 3, 3) the tangent-plane projectors, s (k, 3) the slips."""
        return np.einsum("kij,kj->ki", P,
                         (cs.mu_t - self.rho[:, None] * s) * cs.stuck[:, None])

    def obstacle_forces(self, u: np.ndarray, lam: float, cs: ContactState,
                        weights: np.ndarray | None = None) -> list[dict[str, Any]]:
        """Per obstacle: ``name``, ``force`` (3,) the total force of the obstacle on the
        shell; ``normal`` its part along :meth:`Obstacle.pressing` (a plane's normal: >= 0
        for frictionless contact) and ``tangential`` the magnitude of the rest; ``along``
        its component along :meth:`Obstacle.direction` (the reported force), ``travel``
        the translation along that direction, ``in_contact`` the number of vertices with
        a positive normal force. ``weights`` (n,) multiply vertex forces (default 1)."""
        f = self.pair_forces(u, lam, cs)
        if weights is not None:
            f = f * np.asarray(weights, float)[self.v][:, None]
        out = []
        for i, o in enumerate(self.obstacles):
            m = self.ob == i
            F = f[m].sum(axis=0)
            nref, d = o.pressing(), o.direction()
            fn = float(F @ nref)
            out.append({"name": o.name, "force": F, "normal": fn,
                        "tangential": float(np.linalg.norm(F - fn * nref)),
                        "along": float(F @ d), "travel": float(o.translation(lam) @ d),
                        "in_contact": int(np.count_nonzero(self.in_contact(cs)[m]))})
        return out

    def force_level(self, cs: ContactState) -> float:
        """The norm of the multipliers' force vector: the contact's force scale (a
        reference for residual tolerances)."""
        return float(math.sqrt(np.sum(cs.lam_n ** 2) + np.sum(cs.mu_t ** 2)))

    def region(self, cs: ContactState) -> np.ndarray:
        """(n,) 1.0 at vertices in contact with any obstacle (positive normal force), 2.0
        where a rough or bonded pair is stuck, 0 elsewhere: the contact region for the
        ParaView series."""
        out = np.zeros(self.mesh.n_vertices)
        np.maximum.at(out, self.v, np.where(self.in_contact(cs), 1.0, 0.0))
        np.maximum.at(out, self.v, np.where(cs.stuck, 2.0, 0.0))
        return out

    def pressure(self, cs: ContactState) -> np.ndarray:
        """(n,) the normal contact force per vertex (summed over obstacles) divided by the
        vertex's area: a nodal contact pressure (negative where a bonded pair pulls)."""
        out = np.zeros(self.mesh.n_vertices)
        np.add.at(out, self.v, cs.lam_n)
        a = self.mesh.vertex_areas
        return np.divide(out, a, out=np.zeros_like(out), where=a > 0)

    def gaps(self, u: np.ndarray, lam: float) -> np.ndarray:
        """(k,) gap of every pair (negative: penetration)."""
        return self._geometry(u, lam)[1]


# ----------------------------------------------------------------------------- static path
@dataclass
class ContactStep:
    """One converged load level of :func:`solve_contact_path`."""

    lam: float
    y: np.ndarray                 # (n_free,)
    state: ContactState
    uzawa: int                    # multiplier updates (mechanics solves)
    newton: int                   # Newton iterations, summed over the updates
    report: UzawaReport


def solve_contact_step(problem: Any, amap: Any, y0: np.ndarray, lam: float,
                       state: ContactState, options: Any = None, max_uzawa: int = 50,
                       force_scale: float = 0.0, solver: Any = None) -> ContactStep:
    """Equilibrium at load factor lam with the contact conditions: Newton at frozen
    multipliers, Uzawa update, repeated until :meth:`Contact.update` reports the fixed
    point (RuntimeError naming the reason if Newton fails or it is not reached in
    ``max_uzawa`` updates)."""
    from .newton import NewtonOptions, newton

    contact: Contact = problem.contact
    opts = options if options is not None else NewtonOptions()
    y, cs, its = np.array(y0, float), state, 0
    for k in range(1, max_uzawa + 1):
        # the residual scale: the external forces and the contact forces of the frozen
        # multipliers (a later update starts near equilibrium: a tolerance relative to
        # that start alone would ask for the impossible)
        fs = max(force_scale, contact.force_level(cs))
        pk = problem.with_contact(cs)
        nr = newton(pk, amap, y, lam, opts, solver, force_scale=fs)
        its += nr.iterations
        if not nr.converged:
            # an update that corrects the multipliers by so little that the energy
            # change of the correction is below the energy's round-off (measured: 1e-22
            # of an energy of 3e-13 on the sphere pressed by 0.01 t) stalls the energy
            # line search; the problem is then quadratic to round-off: full Newton steps
            nr = newton(pk, amap, y, lam, dataclasses.replace(opts, line_search=False),
                        solver, force_scale=fs)
            its += nr.iterations
        if not nr.converged:
            raise RuntimeError(f"contact at lam = {lam:.6g}: Newton failed ({nr.reason}) "
                               f"in multiplier update {k}")
        y = nr.y
        cs, rep = contact.update(amap.expand(y, lam), lam, cs)
        if rep.converged:
            return ContactStep(lam, y, cs, k, its, rep)
    raise RuntimeError(f"contact at lam = {lam:.6g}: multipliers not converged in "
                       f"{max_uzawa} updates (violation {rep.violation:.3g} of the "
                       f"thickness, change {rep.change:.3g})")


def solve_contact_path(problem: Any, amap: Any, lams: Sequence[float],
                       options: Any = None, y0: np.ndarray | None = None,
                       state: ContactState | None = None,
                       max_uzawa: int = 50, max_cutbacks: int = 6) -> list[ContactStep]:
    """The contact equilibria at the load factors ``lams`` in order (each from the last;
    a static path without fracture, e.g. for verification). A level that fails is
    approached through intermediate levels (halving the step, at most ``max_cutbacks``
    times in a row); only the requested levels are returned. Each converged level is an
    accepted equilibrium: its pressing bonded pairs bond for the next one
    (:meth:`Contact.bond`; a given ``state`` is taken as the start of the first level, so
    it is not bonded first)."""
    from .linsolve import make_solver

    solver = make_solver("auto")
    y = np.zeros(amap.n_free) if y0 is None else np.array(y0, float)
    cs = problem.contact.initial_state() if state is None else state
    fs = problem.external.force_scale()
    out: list[ContactStep] = []
    lam0 = 0.0
    for target in lams:
        lam, cuts = float(target), 0
        while True:
            try:
                step = solve_contact_step(problem, amap, y, lam, cs, options, max_uzawa,
                                          force_scale=abs(lam) * fs, solver=solver)
            except RuntimeError:
                cuts += 1
                if cuts > max_cutbacks:
                    raise
                lam = 0.5 * (lam0 + lam)
                continue
            # an accepted level: its pressing bonded pairs bond for the next (Contact.bond;
            # the forces at step.y are the same, so the step reports the bonded state)
            step.state = problem.contact.bond(amap.expand(step.y, lam), lam, step.state)
            y, cs, lam0 = step.y, step.state, lam
            if lam == float(target):
                break
            lam, cuts = float(target), 0
        out.append(step)
    return out
