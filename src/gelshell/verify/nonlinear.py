"""Nonlinear verification cases: a cantilever rolled up into a circle by an end moment and a
neo-Hookean balloon inflated through its pressure maximum.

* ``rollup`` — Sze, Liu & Lo (2004, Finite Elem. Anal. Des. 40, 1551-1569), "cantilever
  subjected to end moment": L 12, b 1, t 0.1, E 1.2e6, nu 0, end moment up to
  M_max = 2 pi EI / L = 50 pi / 3. Exact (elastica with constant curvature kappa = M / EI):
  the tip is at (sin(kappa L) / kappa, (1 - cos(kappa L)) / kappa), the end section turned
  by kappa L; at M_max the strip closes into a circle. The material is the hydrogel with
  chi = 0 (nu = 0) and mu = E / 2; its moment deviates from the linear EI kappa by
  0.075 (kappa t)^2 = 2e-4 at M_max (uniaxial neo-Hookean, lambda = 1 - kappa z), far below
  the 1 % tolerance. The load is :class:`gelshell.loads.EndMoment` (a conservative moment
  about the fixed y axis, work conjugate to the rotation of the end's mid-edge directors).
  The model is the half width (0 <= y <= b/2) with a symmetry plane at y = 0: the planar
  path is the benchmark, and the full-width strip under this fixed-axis moment loses
  stability out of its plane before closing (negative total-tangent eigenvalue from
  M / M_max ~ 0.8, measured; the one-diagonal triangulation then acts as the imperfection
  that takes the path out of the plane). The symmetry plane removes those antisymmetric
  modes without changing the planar solution.
* ``balloon`` — a sphere of radius R and thickness H = R / 100 (an eighth with three
  symmetry planes), hydrogel with chi = 1000 mu, inflated by a follower pressure. Reference:
  the incompressible thin-membrane closed form p R / (mu H) = 2 (1/l - 1/l^7), l = r / R,
  maximum at l = 7^(1/6) (the neo-Hookean case c2 = 0 of the Mooney-Rivlin membrane
  relation p = 4 H/R (1/l - 1/l^7)(c1 + c2 l^2), c1 = mu/2; Beatty 1987, Appl. Mech. Rev.
  40, 1699-1734; Holzapfel 2000, "Nonlinear Solid Mechanics", balloon inflation). The compressible, finite-thickness solution of the same model
  (:func:`balloon_pressure_model`) differs from it by less than 0.1 % here. The path is
  followed through the maximum by :func:`gelshell.newton.solve_arclength`; the checked
  points are then solved under volume control (:func:`volume_control`, the pressure as
  the unknown that enforces V = l^3 V0).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..bcs import Clamp, Symmetry, build_constraints
from ..constraints import AffineMap
from ..loads import EndMoment, Pressure, enclosed_volume, volume_derivatives
from ..materials import Hydrogel
from ..mesh import SurfaceMesh
from ..newton import Control, NewtonOptions, newton_controlled, solve_arclength, solve_path
from ..problem import ShellProblem
from ..shell.model import Section, ShellModel
from ..geometry.simple import rectangle
from .cases import Check

log = logging.getLogger(__name__)

__all__ = ["ScaledCheck", "rollup", "rollup_run", "rollup_tip_exact", "balloon", "balloon_run",
           "octant_sphere", "balloon_pressure_incompressible", "balloon_pressure_model",
           "volume_control"]


@dataclass(frozen=True)
class ScaledCheck(Check):
    """A :class:`Check` whose error is ``|computed - reference| / scale`` (for references
    that are zero, e.g. a position error measured in units of the length L)."""

    scale: float = 1.0

    @property
    def error(self) -> float:
        return abs(self.computed - self.reference) / abs(self.scale)


# ----------------------------------------------------------------------------- roll-up
ROLLUP = dict(L=12.0, b=1.0, t=0.1, E=1.2e6)


def rollup_tip_exact(kappa: float, L: float) -> np.ndarray:
    """(2,) exact tip (x, z) of a cantilever along +x bent to constant curvature kappa
    towards +z (the root at the origin)."""
    if abs(kappa) < 1e-300:
        return np.array([L, 0.0])
    return np.array([math.sin(kappa * L) / kappa, (1.0 - math.cos(kappa * L)) / kappa])


def rollup_run(nx: int = 32, ny: int = 1, fractions: tuple[float, ...] = (0.5, 1.0),
               steps: int = 16,
               options: NewtonOptions = NewtonOptions(rtol=1e-10, etol=1e-16,
                                                      max_iter=60)) -> dict:
    """Roll the half-width strip up to each M / M_max in ``fractions`` (increasing).

    Returns a dict with ``rows`` (one per fraction: fraction, tip (x, z), exact tip,
    end rotation alpha, Newton steps and iterations), ``mesh``, ``completed``, ``reason``
    and ``time``. Load stepping: :func:`gelshell.newton.solve_path` with ``steps``
    increments per M_max (it cuts back where Newton needs it), one call per fraction so that
    each lands exactly on its load level. Newton tolerance relative to the end moment's
    nodal forces (lam |dW/du| at the reference state).
    """
    L, b, t, E = ROLLUP["L"], ROLLUP["b"], ROLLUP["t"], ROLLUP["E"]
    EI = E * b * t ** 3 / 12.0
    M = 2.0 * math.pi * EI / L
    mesh = rectangle(nx, ny, L, b / 2)
    section = Section(t, Hydrogel(mu=E / 2, chi=0.0, K=0.0))
    mirror, amap = build_constraints(mesh, [Clamp("left"), Symmetry("bottom", (0, 1, 0))])
    model = ShellModel(mesh, section, mirror_edges=mirror)
    # half the moment on the half width; -y: the strip curls towards +z
    problem = ShellProblem(model, [EndMoment("right", (0.0, -M / 2, 0.0), anchor="left")])
    moment = problem.external.potentials[0]
    f_ref = float(np.linalg.norm(amap.reduce_vector(moment(np.zeros(model.n_dof))[1])))
    t0 = time.perf_counter()
    y, lam = np.zeros(amap.n_free), 0.0
    rows, completed, reason = [], True, "completed"
    for frac in fractions:
        path = solve_path(problem, amap, lam_end=frac, lam0=lam, y0=y,
                          n_steps=max(1, round(steps * (frac - lam))), options=options,
                          force_scale=lambda lam: abs(lam) * f_ref)
        if not path.completed:
            completed, reason = False, path.reason
            break
        y, lam = path.steps[-1].y, path.steps[-1].lam
        u = amap.expand(y, lam)
        x = model.positions(u)[mesh.vertex_sets["right"]].mean(axis=0)
        rows.append(dict(fraction=frac, tip=np.array([x[0], x[2]]),
                         exact=rollup_tip_exact(frac * M / EI, L),
                         alpha=float(np.mean(moment.angles(u))),
                         steps=len(path.steps),
                         iterations=sum(s.newton.iterations for s in path.steps)))
    return dict(rows=rows, mesh=mesh, completed=completed, reason=reason,
                time=time.perf_counter() - t0)


def rollup(fine: bool = False) -> list[Check]:
    """Cantilever rolled up by an end moment (Sze et al. 2004): at M = M_max / 2 the tip is
    at the exact half-circle position, at M_max the strip closes into a circle (tip at the
    root, end rotation 2 pi); position errors in units of L, 1 % tolerance."""
    L = ROLLUP["L"]
    out = rollup_run(nx=64 if fine else 32)
    name = "rollup"
    rows = {r["fraction"]: r for r in out["rows"]}
    if not out["completed"] or 0.5 not in rows or 1.0 not in rows:
        log.warning("rollup: %s", out["reason"])
        return [ScaledCheck(name, "tip-root gap @M", 0.0, math.nan, 0.01, scale=L)]
    h, f = rows[0.5], rows[1.0]
    return [ScaledCheck(name, "tip x @M/2", float(h["exact"][0]), float(h["tip"][0]), 0.01,
                        scale=L),
            ScaledCheck(name, "tip z @M/2", float(h["exact"][1]), float(h["tip"][1]), 0.01,
                        scale=L),
            ScaledCheck(name, "tip-root gap @M", 0.0, float(np.linalg.norm(f["tip"])), 0.01,
                        scale=L),
            Check(name, "end angle @M", 2.0 * math.pi, abs(f["alpha"]), 0.01)]


# ----------------------------------------------------------------------------- balloon
def octant_sphere(n: int, R: float = 1.0) -> SurfaceMesh:
    """The positive octant of a sphere: one octahedron face split into n^2 triangles and
    projected radially onto the sphere of radius R (outward orientation). Edge and vertex
    sets ``x0``, ``y0``, ``z0`` on the planes x = 0, y = 0, z = 0."""
    if n < 1:
        raise ValueError(f"octant_sphere: n must be >= 1, got {n}")
    idx = -np.ones((n + 1, n + 1), np.int64)
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    for k, (i, j) in enumerate(ij):
        idx[i, j] = k
    g = np.array([(i, j, n - i - j) for i, j in ij], float)
    p = R * g / np.linalg.norm(g, axis=1, keepdims=True)
    tri = []
    for i in range(n):
        for j in range(n - i):
            tri.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if i + j < n - 1:
                tri.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    t = np.array(tri, np.int64)
    nrm = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    if np.sum(nrm * p[t].mean(axis=1)) < 0:
        t = t[:, [0, 2, 1]]

    def chain(v: np.ndarray) -> np.ndarray:
        return np.column_stack([v[:-1], v[1:]])

    edges = {"x0": chain(idx[0, :n + 1]), "y0": chain(idx[:n + 1, 0]),
             "z0": chain(np.array([idx[i, n - i] for i in range(n + 1)]))}
    verts = {k: np.unique(v) for k, v in edges.items()}
    return SurfaceMesh(p, t, vertex_sets=verts, edge_sets=edges)


def balloon_pressure_incompressible(l: float | np.ndarray) -> float | np.ndarray:
    """p R / (mu H) of an incompressible neo-Hookean thin spherical membrane at l = r / R."""
    return 2.0 * (1.0 / l - 1.0 / l ** 7)


def _equibiaxial_dW(l: np.ndarray, mu: float, chi: float) -> np.ndarray:
    """dW/dl of the hydrogel (docs/theory.md#hydrogel, intact) in equibiaxial plane stress, in-plane
    stretch l (any shape). Plane stress dW/dlambda3 = 0 is the quadratic
    (chi l^4 + mu) lambda3^2 - chi l^2 lambda3 - mu = 0 (positive root); by stationarity
    dW/dl = 2 mu (l - 1/l) + 2 chi (J - 1) l lambda3, J = l^2 lambda3."""
    A = chi * l ** 4 + mu
    lam3 = (chi * l ** 2 + np.sqrt(chi ** 2 * l ** 4 + 4.0 * mu * A)) / (2.0 * A)
    J = l * l * lam3
    return 2.0 * mu * (l - 1.0 / l) + 2.0 * chi * (J - 1.0) * l * lam3


def balloon_pressure_model(l: float, mu: float, chi: float, H: float, R: float,
                           n_points: int = 64) -> float:
    """p R / (mu H) of the gelshell model of a sphere (compressible hydrogel, Kirchhoff-Love
    kinematics through the thickness) under uniform inflation to mid-surface radius l R.

    At height z the in-plane stretch is (l R + z)/(R + z) (g(z) = a (1 + z/r)^2,
    docs/theory.md#thickness-integration)
    and the reference volume element (1 + z/R)^2 dA dz; from dE/dl = p dV/dl with
    V = 4/3 pi (l R)^3: p = 1/(l^2 R) * int (1 + z/R) W'((l R + z)/(R + z)) dz, integrated
    here by Gauss-Legendre with ``n_points`` points. It tends to the incompressible closed
    form as chi / mu -> infinity and H / R -> 0.
    """
    xi, w = np.polynomial.legendre.leggauss(n_points)
    z, w = 0.5 * H * xi, 0.5 * H * w
    lz = (l * R + z) / (R + z)
    p = float(np.sum(w * (1.0 + z / R) * _equibiaxial_dW(lz, mu, chi))) / (l * l * R)
    return p * R / (mu * H)


def volume_control(model: ShellModel, amap: AffineMap, triangles: np.ndarray,
                   V_target: float, V_scale: float) -> Control:
    """The control ``(V(u) - V_target) / V_scale = 0`` for :func:`newton_controlled`: the
    volume enclosed by ``triangles`` (with the origin) prescribed, the load factor of the
    pressure its Lagrange multiplier."""
    d = model.dofs.vertex(triangles).reshape(-1)

    def control(y: np.ndarray, lam: float) -> tuple[float, np.ndarray, float]:
        u = amap.expand(y, lam)
        V, gv, _ = volume_derivatives(model.positions(u), triangles)
        gu = np.zeros(model.n_dof)
        np.add.at(gu, d, gv.reshape(-1))
        return (V - V_target) / V_scale, amap.reduce_vector(gu) / V_scale, \
            float(gu @ amap.dg(lam)) / V_scale

    return control


BALLOON = dict(R=1.0, H=0.01, mu=1.0, chi=1000.0)
BALLOON_STRETCHES = (1.2, 7.0 ** (1.0 / 6.0), 1.6, 2.0)


def balloon_run(n: int = 16, stretches: tuple[float, ...] = BALLOON_STRETCHES,
                options: NewtonOptions = NewtonOptions(rtol=1e-9)) -> dict:
    """Inflate the octant balloon (``n``^2 triangles) by arc length past l = max(stretches),
    then solve each stretch in ``stretches`` under volume control from the nearest path
    point. The load factor is p R / (mu H) (pressure load mu H / R).

    Returns a dict with ``path`` (list of (l, pR/muH, negative pivots) per arc-length step),
    ``rows`` (l, pR/muH, incompressible and model references, ``discrete``: the model
    reference times A_h R / (3 V_h) of the polyhedron, the pressure of its homothetic
    inflation, mean-radius stretch),
    ``completed``, ``reason``, ``time``, ``mesh``.
    """
    R, H, mu, chi = BALLOON["R"], BALLOON["H"], BALLOON["mu"], BALLOON["chi"]
    mesh = octant_sphere(n, R)
    bcs = [Symmetry("x0", (1, 0, 0)), Symmetry("y0", (0, 1, 0)), Symmetry("z0", (0, 0, 1))]
    mirror, amap = build_constraints(mesh, bcs)
    model = ShellModel(mesh, Section(H, Hydrogel(mu=mu, chi=chi, K=0.0)), mirror_edges=mirror)
    problem = ShellProblem(model, [Pressure(mu * H / R)])
    tri = mesh.triangles
    V0 = enclosed_volume(mesh.points, tri)
    # homothetic inflation of the polyhedron: p = dE/dV scales with its area / (3 volume)
    ratio = float(mesh.triangle_areas.sum() * R / (3.0 * V0))

    def stretch(y: np.ndarray, lam: float) -> float:
        return (enclosed_volume(model.positions(amap.expand(y, lam)), tri) / V0) ** (1 / 3)

    def load_gradient(u: np.ndarray, lam: float) -> np.ndarray:
        return -problem.external.work(u)[1]

    t0 = time.perf_counter()
    l_max = max(stretches)
    path = solve_arclength(problem, amap, dlam0=0.2, max_steps=60, options=options,
                           stop=lambda s: stretch(s.y, s.lam) >= l_max, ds_max=None,
                           load_gradient=load_gradient)
    pts = [(stretch(s.y, s.lam), s.lam, s.y, s.newton.inertia) for s in path.steps]
    out = dict(mesh=mesh, completed=path.completed, reason=path.reason,
               path=[(p[0], p[1], None if p[3] is None else p[3][1]) for p in pts], rows=[])
    if not path.completed:
        out["time"] = time.perf_counter() - t0
        return out
    states = [(1.0, 0.0, np.zeros(amap.n_free))] + [(p[0], p[1], p[2]) for p in pts]
    for l in stretches:
        l0, lam0, y0 = min(states, key=lambda s: abs(s[0] - l))
        # start from the nearest path point, scaled radially towards the target volume
        u0 = amap.expand(y0, lam0)
        x0 = model.positions(u0) * (l / l0)
        y_start = amap.reduce(model.dofs.from_displacements(x0 - mesh.points,
                                                            model.dofs.angles(u0)))
        nr = newton_controlled(problem, amap, y_start, lam0,
                               volume_control(model, amap, tri, l ** 3 * V0, V0),
                               options=options, load_gradient=load_gradient)
        if not nr.converged:
            out.update(completed=False, reason=f"volume control at l = {l:.4g}: {nr.reason}")
            break
        x = model.positions(amap.expand(nr.y, nr.lam))
        out["rows"].append(dict(
            l=l, p=nr.lam, ref=float(balloon_pressure_incompressible(l)),
            model=balloon_pressure_model(l, mu, chi, H, R),
            discrete=balloon_pressure_model(l, mu, chi, H, R) * ratio,
            l_radius=float(np.linalg.norm(x, axis=1).mean() / R),
            negative=None if nr.inertia is None else nr.inertia[1],
            iterations=nr.iterations))
    out["time"] = time.perf_counter() - t0
    return out


def balloon(fine: bool = False) -> list[Check]:
    """Neo-Hookean balloon (eighth sphere, H/R = 0.01, chi = 1000 mu) inflated through its
    pressure maximum by arc length: p R/(mu H) at l = 1.2, 7^(1/6) (peak), 1.6, 2 under
    volume control vs 2 (1/l - 1/l^7), 1 % tolerance."""
    out = balloon_run(n=32 if fine else 16)
    checks = [Check("balloon", f"pR/muH @l={r['l']:.3f}", r["ref"], r["p"], 0.01)
              for r in out["rows"]]
    if not out["completed"] or len(checks) < len(BALLOON_STRETCHES):
        log.warning("balloon: %s", out["reason"])
        checks.append(Check("balloon", "path", 1.0, math.nan, 0.01))
    return checks
