"""The linear shell obstacle course (MacNeal & Harder 1985; Belytschko et al. 1985).

Three classic linear benchmarks of curved shells, each a reduced (symmetric) model solved
as one linear step from the stress-free reference state, ``K u = f`` (the Hessian of the
strain energy at u = 0, reduced by the constraints' affine map):

* ``scordelis-lo`` — Scordelis-Lo roof under self-weight: vertical displacement at the
  midpoint of the free edge, reference 0.3024 (tolerance 2 %);
* ``pinched-hemisphere`` — hemisphere with an 18 deg hole under two pairs of opposite
  radial point loads: radial displacement under a load, reference 0.094 (3 %);
* ``pinched-cylinder`` — cylinder with rigid end diaphragms pinched by two opposite radial
  loads: displacement under the load, reference 1.8248e-5 (5 %).

Meshes are structured parametric triangulations built here in numpy (a regular or jittered
(s1, s2) grid mapped onto the cylinder or sphere, optionally graded towards a corner,
with the cell diagonals all one way or alternating), outward oriented, with named edge and
vertex sets. Linear elasticity (E, nu) is the small-strain limit of the hydrogel with
mu = E / (2 (1 + nu)), chi = E nu / ((1 + nu)(1 - 2 nu)) (plane stress is condensed at every
thickness point, so the plane-stress modulus follows).

Setups, references and measured convergence tables: ``docs/verification.md``. The tables
are reproduced by ``python -m gelshell.verify.obstacle [CASE ...]``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..bcs import BC, Displacement, Symmetry, build_constraints
from ..constraints import AffineMap
from ..dofs import DofLayout
from ..linsolve import make_solver
from ..loads import ExternalWork, Load, PointForce
from ..materials import Hydrogel
from ..mesh import MeshError, SurfaceMesh
from ..shell.model import Section, ShellModel
from .cases import Check

log = logging.getLogger(__name__)

__all__ = ["linear_material", "linear_solve", "dead_load_vector", "param_grid_mesh",
           "scordelis_lo_mesh", "hemisphere_mesh", "pinched_cylinder_mesh", "ObstacleResult",
           "solve_scordelis_lo", "solve_pinched_hemisphere", "solve_pinched_cylinder",
           "scordelis_lo", "pinched_hemisphere", "pinched_cylinder", "convergence_table",
           "format_table", "MESHES", "REFERENCES"]

# case -> (reference value, relative tolerance); sources in the solve_* docstrings
REFERENCES: dict[str, tuple[float, float]] = {
    "scordelis-lo": (0.3024, 0.02),
    "pinched-hemisphere": (0.094, 0.03),
    "pinched-cylinder": (1.8248e-5, 0.05),
}


# ----------------------------------------------------------------------------- helpers
def linear_material(E: float, nu: float) -> Hydrogel:
    """Hydrogel whose small-strain limit is linear elasticity with Young's modulus E and
    Poisson ratio nu (mu and chi are the Lame constants; K = 0: no residual stiffness)."""
    return Hydrogel(mu=E / (2.0 * (1.0 + nu)), chi=E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
                    K=0.0)


def linear_solve(model: ShellModel, amap: AffineMap, f: np.ndarray, lam: float = 1.0,
                 solver: str = "auto") -> np.ndarray:
    """Linear response u (n_dof,) = K^-1 f about the reference state.

    K is the Hessian of the strain energy at u = 0 (the reference state is stress-free, so
    its gradient there is the zero vector up to round-off and is kept in the residual);
    f (n_dof,) the external force vector. Prescribed values of the affine map enter at load
    factor ``lam``: u = T y + g0 + lam g1 with T^T K T y = T^T (f - grad - K (g0 + lam g1)).
    """
    f = np.asarray(f, float)
    if f.shape != (model.n_dof,):
        raise ValueError(f"f must have shape ({model.n_dof},), got {f.shape}")
    if amap.n != model.n_dof:
        raise ValueError(f"the affine map has {amap.n} DOFs, the model {model.n_dof}")
    _, grad, K = model.energy_gradient_hessian(np.zeros(model.n_dof))
    u0 = amap.g(lam)
    rhs = amap.reduce_vector(f - grad - K @ u0)
    Kr = amap.reduce_matrix(K)
    y = make_solver(solver).factorize(Kr).solve(rhs)
    return amap.T @ y + u0


def dead_load_vector(mesh: SurfaceMesh, traction: Sequence[float],
                     n_dof: int | None = None) -> np.ndarray:
    """Full force vector (n_dof,) of a dead load ``traction`` (3,) per unit (faceted)
    reference area, lumped to the vertices with the barycentric areas (one third of each
    adjacent triangle: the consistent load of a constant traction for linear
    interpolation of u). Angle DOFs get zero."""
    dofs = DofLayout.of(mesh)
    f = np.zeros(dofs.n_dof if n_dof is None else n_dof)
    f[:dofs.n_displacement] = (mesh.vertex_areas[:, None]
                               * np.asarray(traction, float)[None, :]).ravel()
    return f


# ----------------------------------------------------------------------------- meshes
def _corner_graded(s1: np.ndarray, s2: np.ndarray, power: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Grade the unit square towards the corner (0, 0): every point moves along its ray
    from the corner, r -> r ** power with r = max(s1, s2) (the squares r = const map to
    squares). Unlike a tensor-product grading s_a -> s_a ** power, which leaves cells of
    aspect ratio ~power n ** (power - 1) along the far sides (with jitter they become
    slivers: a 64 x 64 jittered pinched cylinder came out 49 % too stiff), this keeps every
    cell's aspect ratio below ~power; power = 1 is the identity. Points (N,) each."""
    if power == 1.0:
        return s1, s2
    r = np.maximum(s1, s2)
    scale = np.where(r > 0, r, 1.0) ** (power - 1.0)
    return s1 * scale, s2 * scale


def param_grid_mesh(n1: int, n2: int, mapping: Callable[[np.ndarray, np.ndarray], np.ndarray],
                    outward: Callable[[np.ndarray], np.ndarray],
                    side_names: tuple[str, str, str, str],
                    pattern: str = "regular", jitter: float = 0.0, seed: int = 0,
                    grade: float = 1.0,
                    corners: dict[str, tuple[int, int]] | None = None) -> SurfaceMesh:
    """Structured triangulation of the parameter square mapped onto a surface.

    The grid has (n1 + 1) x (n2 + 1) vertices at parameters (i / n1, j / n2), graded
    towards the corner s = (0, 0) by ``grade`` (see :func:`_corner_graded`; 1 = uniform);
    ``jitter`` moves interior grid indices by up to +-jitter (< 0.5) cells before grading,
    so the jitter scales with the local cell size. ``pattern`` "regular" splits every cell
    by the same diagonal, "alternating" flips the diagonal in a checkerboard.
    ``mapping(s1, s2)`` -> points (N, 3); ``outward(points)`` (N, 3) -> the wanted normal
    direction (triangles are oriented so that their normals agree with it; MeshError if
    the orientation is not consistent). ``side_names`` name the edge (and vertex) sets of
    the sides s1 = 0, s1 = 1, s2 = 0, s2 = 1; ``corners`` names one-vertex sets by grid
    index (i, j), negative indices allowed.
    """
    if pattern not in ("regular", "alternating"):
        raise ValueError(f"pattern must be 'regular' or 'alternating', got {pattern!r}")
    if not 0.0 <= jitter < 0.5:
        raise ValueError(f"jitter must be in [0, 0.5), got {jitter!r}")
    i, j = np.meshgrid(np.arange(n1 + 1, dtype=float), np.arange(n2 + 1, dtype=float),
                       indexing="ij")
    if jitter:
        rng = np.random.default_rng(seed)
        inner = (i > 0) & (i < n1) & (j > 0) & (j < n2)
        k = int(inner.sum())
        i[inner] += rng.uniform(-jitter, jitter, k)
        j[inner] += rng.uniform(-jitter, jitter, k)
    s1, s2 = _corner_graded((i / n1).ravel(), (j / n2).ravel(), grade)
    pts = np.asarray(mapping(s1, s2), float)
    idx = np.arange((n1 + 1) * (n2 + 1)).reshape(n1 + 1, n2 + 1)
    a, b = idx[:-1, :-1], idx[1:, :-1]
    c, d = idx[1:, 1:], idx[:-1, 1:]
    flip = np.zeros(a.shape, bool)
    if pattern == "alternating":
        ii, jj = np.meshgrid(np.arange(n1), np.arange(n2), indexing="ij")
        flip = (ii + jj) % 2 == 1
    t1 = np.where(flip[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1))
    t2 = np.where(flip[..., None], np.stack([b, c, d], -1), np.stack([a, c, d], -1))
    tri = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    p = pts[tri]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    side = np.einsum("ij,ij->i", nrm, outward(p.mean(axis=1)))
    if np.all(side < 0):
        tri = tri[:, ::-1]
    elif not np.all(side > 0):
        raise MeshError("param_grid_mesh: the mapped grid is folded or not orientable "
                        f"({int((side <= 0).sum())} of {len(side)} triangles disagree)")

    def chain(v: np.ndarray) -> np.ndarray:
        return np.column_stack([v[:-1], v[1:]])

    lines = [idx[0, :], idx[-1, :], idx[:, 0], idx[:, -1]]
    edges = {name: chain(v) for name, v in zip(side_names, lines)}
    verts = {name: np.asarray(v) for name, v in zip(side_names, lines)}
    for name, (ci, cj) in (corners or {}).items():
        verts[name] = np.array([idx[ci, cj]])
    return SurfaceMesh(pts, tri, vertex_sets=verts, edge_sets=edges)


def scordelis_lo_mesh(n: int, pattern: str = "regular", jitter: float = 0.0,
                      seed: int = 0, R: float = 25.0, L: float = 50.0,
                      half_angle_deg: float = 40.0) -> SurfaceMesh:
    """Quarter of the Scordelis-Lo roof, n x n cells (angle x length).

    Axes: cylinder axis y, roof crown on the z axis; mid-surface
    (R sin th, y, R cos th), 0 <= th <= 40 deg, 0 <= y <= L/2. Edge sets: ``sym_x``
    (th = 0, plane x = 0), ``free`` (th = 40 deg), ``sym_y`` (y = 0), ``diaphragm``
    (y = L/2); vertex set ``probe`` at the midpoint of the free edge (th = 40 deg, y = 0).
    """
    th = math.radians(half_angle_deg)

    def mapping(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
        a = s1 * th
        return np.column_stack([R * np.sin(a), s2 * L / 2, R * np.cos(a)])

    def outward(x: np.ndarray) -> np.ndarray:
        return np.column_stack([x[:, 0], np.zeros(len(x)), x[:, 2]])

    return param_grid_mesh(n, n, mapping, outward, ("sym_x", "free", "sym_y", "diaphragm"),
                           pattern, jitter, seed, corners={"probe": (-1, 0)})


def hemisphere_mesh(n: int, pattern: str = "regular", jitter: float = 0.0, seed: int = 0,
                    R: float = 10.0, hole_deg: float = 18.0) -> SurfaceMesh:
    """Quarter of the hemisphere with a polar hole, n x n cells (azimuth x latitude).

    Mid-surface R (sin a cos b, sin a sin b, cos a), azimuth 0 <= b <= 90 deg, polar angle
    hole_deg <= a <= 90 deg (equator at z = 0). Edge sets: ``sym_y`` (b = 0, plane y = 0),
    ``sym_x`` (b = 90 deg, plane x = 0), ``equator``, ``hole``; vertex sets ``A`` = (R, 0, 0),
    ``B`` = (0, R, 0) (load points) and ``pin`` (on the hole edge in the plane y = 0).
    """
    a0 = math.radians(hole_deg)

    def mapping(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
        b = s1 * math.pi / 2
        a = math.pi / 2 - s2 * (math.pi / 2 - a0)
        return R * np.column_stack([np.sin(a) * np.cos(b), np.sin(a) * np.sin(b), np.cos(a)])

    return param_grid_mesh(n, n, mapping, lambda x: x, ("sym_y", "sym_x", "equator", "hole"),
                           pattern, jitter, seed,
                           corners={"A": (0, 0), "B": (-1, 0), "pin": (0, -1)})


def pinched_cylinder_mesh(n_theta: int, n_axial: int, pattern: str = "regular",
                          jitter: float = 0.0, seed: int = 0,
                          grade: float = 1.0, R: float = 300.0,
                          L: float = 600.0) -> SurfaceMesh:
    """One eighth of the pinched cylinder, n_theta x n_axial cells.

    Axes: cylinder axis y, load on the z axis; mid-surface (R sin th, y, R cos th),
    0 <= th <= 90 deg, 0 <= y <= L/2 (y = 0 the middle section). ``grade`` clusters the
    grid towards the load point (:func:`_corner_graded`; the cells there are about
    grade / n**grade of the sides, i.e. 2 / n**2 for grade 2). Edge sets: ``sym_x`` (th = 0,
    plane x = 0), ``sym_z`` (th = 90 deg, plane z = 0), ``sym_y`` (y = 0), ``diaphragm``
    (y = L/2); vertex set ``load`` = (0, 0, R).
    """
    def mapping(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
        a = s1 * math.pi / 2
        return np.column_stack([R * np.sin(a), s2 * L / 2, R * np.cos(a)])

    def outward(x: np.ndarray) -> np.ndarray:
        return np.column_stack([x[:, 0], np.zeros(len(x)), x[:, 2]])

    return param_grid_mesh(n_theta, n_axial, mapping, outward,
                           ("sym_x", "sym_z", "sym_y", "diaphragm"), pattern, jitter, seed,
                           grade=grade, corners={"load": (0, 0)})


# ----------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class ObstacleResult:
    """One solve of a benchmark: the compared value, the mesh size and the wall time."""

    case: str
    mesh: str
    n_vertices: int
    n_triangles: int
    n_dof: int
    value: float
    seconds: float
    extra: dict[str, float]

    @property
    def error(self) -> float:
        ref = REFERENCES[self.case][0]
        return abs(self.value - ref) / abs(ref)


def _solve(mesh: SurfaceMesh, section: Section, bcs: list[BC], loads: list[Load],
           traction: Sequence[float] | None = None) -> tuple[ShellModel, np.ndarray]:
    """Build model and constraints from the BCs, assemble f and solve the linear step;
    returns the model and the full displacement vector u (n_dof,)."""
    mirror, amap = build_constraints(mesh, bcs)
    model = ShellModel(mesh, section, mirror_edges=mirror)
    f = ExternalWork(mesh, loads, model.n_dof).f
    if traction is not None:
        f = f + dead_load_vector(mesh, traction, model.n_dof)
    return model, linear_solve(model, amap, f)


def _vertex(mesh: SurfaceMesh, name: str) -> int:
    v = mesh.vertex_sets[name]
    if len(v) != 1:
        raise MeshError(f"vertex set {name!r} should hold one vertex, has {len(v)}")
    return int(v[0])


def solve_scordelis_lo(n: int = 16, pattern: str = "regular", jitter: float = 0.0,
                       seed: int = 0) -> ObstacleResult:
    """Scordelis-Lo roof (MacNeal & Harder 1985, Finite Elem. Anal. Des. 1, fig. 5;
    Belytschko et al. 1985, CMAME 51): R 25, L 50, 80 deg arc, t 0.25, E 4.32e8, nu 0,
    self-weight 90 per unit area (dead load in -z), rigid diaphragms at the curved ends
    (u_x = u_z = 0, u_y and the rotation about the edge free), straight edges free.
    Quarter model (planes x = 0 and y = 0 are symmetry planes; the load needs no factor,
    it is distributed). Compared: -u_z at the midpoint of the free edge, reference 0.3024
    (Belytschko et al. 1985; MacNeal & Harder quote 0.3086 from deep-shell theory)."""
    t0 = time.perf_counter()
    mesh = scordelis_lo_mesh(n, pattern, jitter, seed)
    bcs: list[BC] = [Symmetry("sym_x", (1.0, 0.0, 0.0)), Symmetry("sym_y", (0.0, 1.0, 0.0)),
                     Displacement.fixed("diaphragm", "xz")]
    model, u = _solve(mesh, Section(0.25, linear_material(4.32e8, 0.0)), bcs, [],
                      traction=(0.0, 0.0, -90.0))
    d = model.dofs.displacements(u)
    v = _vertex(mesh, "probe")
    return ObstacleResult("scordelis-lo", f"{n}x{n} {pattern}" + (f" jitter {jitter}"
                          if jitter else ""), mesh.n_vertices, mesh.n_triangles, model.n_dof,
                          float(-d[v, 2]), time.perf_counter() - t0,
                          {"u_x probe": float(d[v, 0])})


def solve_pinched_hemisphere(n: int = 16, pattern: str = "regular", jitter: float = 0.0,
                             seed: int = 0) -> ObstacleResult:
    """Pinched hemisphere with an 18 deg hole (MacNeal & Harder 1985, fig. 6): R 10,
    t 0.04, E 6.825e7, nu 0.3, radial point loads of 2 alternating in and out at 90 deg
    on the equator (full model). Quarter model with symmetry planes x = 0, y = 0; each
    load sits on one symmetry plane, so the quarter carries half of it: +1 along x at A =
    (R, 0, 0), -1 along y at B = (0, R, 0). Hole and equator free; u_z held at one vertex
    of the hole edge against the rigid translation (its reaction is zero: the loads are
    horizontal). Compared: radial displacement u_x at A (outward), reference 0.094
    (MacNeal & Harder 1985)."""
    t0 = time.perf_counter()
    mesh = hemisphere_mesh(n, pattern, jitter, seed)
    bcs: list[BC] = [Symmetry("sym_x", (1.0, 0.0, 0.0)), Symmetry("sym_y", (0.0, 1.0, 0.0)),
                     Displacement.fixed("pin", "z")]
    loads: list[Load] = [PointForce("A", (1.0, 0.0, 0.0)), PointForce("B", (0.0, -1.0, 0.0))]
    model, u = _solve(mesh, Section(0.04, linear_material(6.825e7, 0.3)), bcs, loads)
    d = model.dofs.displacements(u)
    a, b = _vertex(mesh, "A"), _vertex(mesh, "B")
    return ObstacleResult("pinched-hemisphere", f"{n}x{n} {pattern}" + (
        f" jitter {jitter}" if jitter else ""), mesh.n_vertices, mesh.n_triangles,
        model.n_dof, float(d[a, 0]), time.perf_counter() - t0, {"-u_y at B": float(-d[b, 1])})


def solve_pinched_cylinder(n_theta: int = 16, n_axial: int = 16, pattern: str = "regular",
                           jitter: float = 0.0, seed: int = 0,
                           grade: float = 1.0) -> ObstacleResult:
    """Pinched cylinder with rigid end diaphragms (MacNeal & Harder 1985, fig. 8;
    Belytschko et al. 1985): R 300, L 600, t 3, E 3e6, nu 0.3, two opposite radial loads
    P = 1 at the middle section. One-eighth model with symmetry planes x = 0, y = 0, z = 0;
    the load point lies on the planes x = 0 and y = 0, so the eighth carries P / 4 (the
    opposite load is represented by the plane z = 0). Diaphragm at y = L/2: u_x = u_z = 0.
    Compared: inward radial displacement -u_z under the load, reference 1.8248e-5 (series
    solution quoted by Belytschko et al. 1985)."""
    t0 = time.perf_counter()
    mesh = pinched_cylinder_mesh(n_theta, n_axial, pattern, jitter, seed, grade)
    bcs: list[BC] = [Symmetry("sym_x", (1.0, 0.0, 0.0)), Symmetry("sym_y", (0.0, 1.0, 0.0)),
                     Symmetry("sym_z", (0.0, 0.0, 1.0)), Displacement.fixed("diaphragm", "xz")]
    loads: list[Load] = [PointForce("load", (0.0, 0.0, -0.25))]
    model, u = _solve(mesh, Section(3.0, linear_material(3e6, 0.3)), bcs, loads)
    d = model.dofs.displacements(u)
    v = _vertex(mesh, "load")
    g = "" if grade == 1.0 else f" grade {grade:g}"
    return ObstacleResult("pinched-cylinder", f"{n_theta}x{n_axial} {pattern}{g}" + (
        f" jitter {jitter}" if jitter else ""), mesh.n_vertices, mesh.n_triangles,
        model.n_dof, float(-d[v, 2]), time.perf_counter() - t0, {})



# ----------------------------------------------------------------------------- registry
_IRREGULAR = {"pattern": "alternating", "jitter": 0.25, "seed": 1}

#: case -> {"default": solver kwargs, "fine": kwargs, "table": [kwargs, ...]}; the verify
#: cases check the default (or fine) mesh twice: regular and irregular (diagonals
#: alternating, interior nodes jittered by up to 1/4 cell).
MESHES: dict[str, dict[str, object]] = {
    "scordelis-lo": {"default": {"n": 40}, "fine": {"n": 64},
                     "table": [{"n": n} for n in (8, 16, 24, 32, 40, 48, 64, 96)]},
    "pinched-hemisphere": {"default": {"n": 40}, "fine": {"n": 64},
                           "table": [{"n": n} for n in (8, 16, 24, 32, 40, 48, 64)]},
    "pinched-cylinder": {"default": {"n_theta": 40, "n_axial": 40, "grade": 2.0},
                         "fine": {"n_theta": 64, "n_axial": 64, "grade": 2.0},
                         "table": [{"n_theta": n, "n_axial": n, "grade": 2.0}
                                   for n in (8, 16, 24, 32, 40, 48, 64)]
                         + [{"n_theta": n, "n_axial": n} for n in (16, 32, 64, 96)]},
}

_SOLVERS: dict[str, Callable[..., ObstacleResult]] = {
    "scordelis-lo": solve_scordelis_lo,
    "pinched-hemisphere": solve_pinched_hemisphere,
    "pinched-cylinder": solve_pinched_cylinder,
}

# compared quantity per case (column "quantity" of ``gelshell verify``, <= 16 characters)
_QUANTITY = {"scordelis-lo": "-w free edge", "pinched-hemisphere": "u_r at load A",
             "pinched-cylinder": "-w at load"}


def _checks(name: str, fine: bool) -> list[Check]:
    """The verify checks of a case: its default (or fine) mesh, regular and irregular."""
    ref, tol = REFERENCES[name]
    kw = dict(MESHES[name]["fine" if fine else "default"])  # type: ignore[call-overload]
    out = []
    for label, extra in (("", {}), (" irr", _IRREGULAR)):
        r = _SOLVERS[name](**kw, **extra)
        log.info("%s %s: %.6g (reference %.6g, %.2f %%), %d DOFs, %.1f s", name, r.mesh,
                 r.value, ref, 100 * r.error, r.n_dof, r.seconds)
        out.append(Check(name, _QUANTITY[name] + label, ref, r.value, tol))
    return out


def scordelis_lo(fine: bool = False) -> list[Check]:
    """Scordelis-Lo roof (MacNeal & Harder 1985): -w at the free-edge midpoint, reference
    0.3024, 2 %; quarter model 40 x 40 cells (fine 64 x 64), regular and irregular."""
    return _checks("scordelis-lo", fine)


def pinched_hemisphere(fine: bool = False) -> list[Check]:
    """Pinched hemisphere with an 18 deg hole (MacNeal & Harder 1985): radial displacement
    under the load, reference 0.094, 3 %; quarter model 40 x 40 (fine 64 x 64)."""
    return _checks("pinched-hemisphere", fine)


def pinched_cylinder(fine: bool = False) -> list[Check]:
    """Pinched cylinder with end diaphragms (Belytschko et al. 1985): displacement under
    the load, reference 1.8248e-5, 5 %; eighth model 40 x 40 graded towards the load
    (fine 64 x 64)."""
    return _checks("pinched-cylinder", fine)


def convergence_table(name: str, levels: Sequence[dict[str, object]] | None = None,
                      irregular: bool = True) -> list[ObstacleResult]:
    """Solve case ``name`` on the meshes of its table (``MESHES[name]["table"]`` unless
    ``levels`` is given), each regular and (``irregular``) irregular."""
    levels = MESHES[name]["table"] if levels is None else levels  # type: ignore[assignment]
    variants: list[dict[str, object]] = [{}] + ([_IRREGULAR] if irregular else [])
    out = []
    for kw in levels:  # type: ignore[union-attr]
        for extra in variants:
            r = _SOLVERS[name](**kw, **extra)
            log.info("%s %s: %.6g (%.2f %%), %.1f s", name, r.mesh, r.value, 100 * r.error,
                     r.seconds)
            out.append(r)
    return out


def format_table(results: Sequence[ObstacleResult]) -> str:
    """Markdown table: mesh, triangles, DOFs, computed value, signed relative error
    (computed / reference - 1) and wall time of each result."""
    lines = ["| mesh | triangles | DOFs | computed | rel. error | time |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in results:
        rel = r.value / REFERENCES[r.case][0] - 1.0
        lines.append(f"| {r.mesh} | {r.n_triangles} | {r.n_dof} | {r.value:.5g} | "
                     f"{100 * rel:+.2f} % | {r.seconds:.1f} s |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gelshell.verify.obstacle [CASE ...]``: print the convergence tables."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m gelshell.verify.obstacle",
                                 description="Convergence tables of the linear obstacle course "
                                             "(docs/verification.md).")
    ap.add_argument("cases", nargs="*", help=f"cases (default: all of {', '.join(MESHES)})")
    args = ap.parse_args(argv)
    names = args.cases or list(MESHES)
    unknown = [n for n in names if n not in MESHES]
    if unknown:
        ap.error(f"unknown case {unknown[0]!r}; known: {', '.join(MESHES)}")
    for name in names:
        ref = REFERENCES[name][0]
        print(f"\n{name} (reference {ref:g})\n")
        print(format_table(convergence_table(name)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
