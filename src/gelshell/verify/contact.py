"""Contact verification: a thin sphere pressed by a rigid plate (Reissner's point load).

A full sphere (no holes) of radius R = 1, thickness t = 0.01 R, linear elastic at small
strain (the hydrogel's small-strain limit, :func:`gelshell.verify.obstacle.linear_material`,
E = 1, nu = 0.3), squeezed between two rigid frictionless plates that each approach its
centre by delta. By symmetry one eighth is modelled (symmetry planes x = 0, y = 0 and the
equator z = 0, which stands for the lower plate); the upper plate is the plane
z = R + t/2 - delta (the contact face is the mid-surface offset by t/2).

Reference: for delta << t the plate touches in a region much smaller than the bending
length sqrt(R t), i.e. it acts as a point force, and Reissner's shallow-shell solution
gives the pole's deflection under a point force F as delta = F R sqrt(3 (1 - nu^2)) /
(4 E t^2) (Reissner 1946, J. Math. Phys. 25; e.g. Vella, Ajdari, Vaziri & Boudaoud 2012,
PRL 109, 144302, eq. 1), so F = 4 E t^2 delta / (R sqrt(3 (1 - nu^2))). The membrane
compression of the whole sphere adds a compliance of relative order t / R (1 %).

The mesh is the octant face of an octahedron, subdivided into n^2 triangles, graded towards
the pole and projected onto the sphere: no parametric pole, no hole.

Beyond delta ~ 2t a perfect sphere stays on the branch whose contact region is a
flattened disc; the mirror-buckled branch (the cap inside the plate's mirror image, a ring
of contact, F ~ sqrt(delta); Pogorelov 1988, "Bendings of surfaces and stability of
shells", AMS) is reached through an imperfection: ``dimple`` gives the pole an initial
inward dimple of depth ``dimple * t`` over the polar angle 2 sqrt(t / R) (about two
bending lengths; profile (1 - (theta / theta_0)^2)^2), so the plate first touches a ring.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..bcs import Symmetry, build_constraints
from ..contact import PENALTY, Contact, Obstacle, solve_contact_path
from ..mesh import SurfaceMesh
from ..problem import ShellProblem
from ..shell.model import Section, ShellModel
from .obstacle import linear_material

__all__ = ["octant_sphere_mesh", "reissner_force", "PlateResult", "sphere_plate",
           "convergence_table"]


def octant_sphere_mesh(n: int, grade: float = 2.0, radius: float = 1.0) -> SurfaceMesh:
    """One eighth (x, y, z >= 0) of the sphere: the octahedron face x + y + z = 1 cut into
    n^2 triangles, graded towards the pole (0, 0, 1) (the distance s from the pole corner
    in barycentric terms maps to s ** grade) and projected radially onto the sphere.
    Edge and vertex sets ``sym_x``, ``sym_y``, ``sym_z`` (the boundaries on x = 0, y = 0,
    z = 0) and the vertex set ``pole``."""
    ids = -np.ones((n + 1, n + 1), np.int64)
    pts = []
    for i in range(n + 1):
        for j in range(n + 1 - i):
            ids[i, j] = len(pts)
            b = np.array([i, j, n - i - j], float) / n
            s = 1.0 - b[2]
            if s > 0:
                f = s ** grade / s
                b = np.array([b[0] * f, b[1] * f, 1.0 - s ** grade])
            pts.append(b / np.linalg.norm(b) * radius)
    tri = []
    for i in range(n):
        for j in range(n - i):
            tri.append((ids[i, j], ids[i + 1, j], ids[i, j + 1]))
            if j < n - i - 1:
                tri.append((ids[i + 1, j], ids[i + 1, j + 1], ids[i, j + 1]))
    P = np.array(pts)
    T = np.array(tri, np.int64)
    nrm = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    if np.einsum("ij,ij->i", nrm, P[T].mean(axis=1)).mean() < 0:
        T = T[:, ::-1]
    line_x = [ids[0, j] for j in range(n + 1)]          # i = 0: x = 0
    line_y = [ids[i, 0] for i in range(n + 1)]          # j = 0: y = 0
    line_z = [ids[i, n - i] for i in range(n + 1)]      # k = 0: z = 0

    def chain(v: list[int]) -> np.ndarray:
        return np.column_stack([v[:-1], v[1:]]).astype(np.int64)

    sets = {"sym_x": line_x, "sym_y": line_y, "sym_z": line_z}
    return SurfaceMesh(P, T, vertex_sets={**{k: np.array(v) for k, v in sets.items()},
                                          "pole": np.array([ids[0, 0]])},
                       edge_sets={k: chain(v) for k, v in sets.items()})


def reissner_force(delta: float, E: float = 1.0, t: float = 0.01, R: float = 1.0,
                   nu: float = 0.3) -> float:
    """F = 4 E t^2 delta / (R sqrt(3 (1 - nu^2))) (module docstring)."""
    return 4.0 * E * t * t * delta / (R * math.sqrt(3.0 * (1.0 - nu * nu)))


@dataclass
class PlateResult:
    """Plate force (whole sphere) per approach, with the solve's counts."""

    n: int
    n_triangles: int
    delta: np.ndarray        # (k,) approach of each plate
    force: np.ndarray        # (k,) force of one plate on the whole sphere
    tangential: np.ndarray   # (k,) magnitude of its tangential part
    in_contact: np.ndarray   # (k,) vertices in contact (eighth model)
    min_gap: np.ndarray      # (k,) smallest gap / t over all vertices
    uzawa: np.ndarray        # (k,) multiplier updates
    seconds: float
    pole_gap: np.ndarray | None = None  # (k,) the pole's gap / t (> 0: off the plate)


def sphere_plate(n: int, deltas: Sequence[float], t: float = 0.01, E: float = 1.0,
                 nu: float = 0.3, penalty: float = PENALTY, grade: float = 2.0,
                 tol: float = 1e-6, set_name: str | None = None,
                 dimple: float = 0.0) -> PlateResult:
    """Press the eighth sphere (:func:`octant_sphere_mesh`, n) with the upper plate to the
    approaches ``deltas`` (a path of load levels: lam = delta, the plate moves by -lam in
    z; a decreasing sequence unloads) and return the plate force on the whole sphere (4x
    the eighth's: the eighth holds a quarter of the upper cap). ``dimple``: depth / t of
    an initial inward dimple at the pole (module docstring; 0: the perfect sphere)."""
    t0 = time.perf_counter()
    mesh = octant_sphere_mesh(n, grade)
    P = mesh.points
    r = np.linalg.norm(P, axis=1)
    theta = np.arccos(np.clip(P[:, 2] / r, -1.0, 1.0))
    pole = int(np.argmin(theta))
    if dimple:
        th0 = 2.0 * math.sqrt(t)  # R = 1
        w = np.where(theta < th0, dimple * t * (1.0 - (theta / th0) ** 2) ** 2, 0.0)
        mesh = SurfaceMesh(P * ((r - w) / r)[:, None], mesh.triangles,
                           vertex_sets=mesh.vertex_sets, edge_sets=mesh.edge_sets)
    bcs = [Symmetry("sym_x", (1.0, 0.0, 0.0)), Symmetry("sym_y", (0.0, 1.0, 0.0)),
           Symmetry("sym_z", (0.0, 0.0, 1.0))]
    mirror, amap = build_constraints(mesh, bcs)
    sec = Section(t, linear_material(E, nu))
    model = ShellModel(mesh, sec, mirror_edges=mirror)
    _, _, K0 = model.energy_gradient_hessian(np.zeros(model.n_dof))
    plate = Obstacle("plate", "plane", point=(0.0, 0.0, 1.0 + 0.5 * t),
                     normal=(0.0, 0.0, -1.0), path=((0.0, 0.0, -1.0),), set=set_name)
    contact = Contact.build(mesh, {0: sec}, [plate], K0, penalty=penalty, tol=tol)
    problem = ShellProblem(model, contact=contact)
    steps = solve_contact_path(problem, amap, list(deltas))
    F, Ft, nc, gmin, uz, gp = [], [], [], [], [], []
    for s in steps:
        u = amap.expand(s.y, s.lam)
        rep = contact.obstacle_forces(u, s.lam, s.state)[0]
        F.append(4.0 * rep["normal"])
        Ft.append(4.0 * rep["tangential"])
        nc.append(rep["in_contact"])
        gmin.append(float(contact.gaps(u, s.lam).min()) / t)
        uz.append(s.uzawa)
        at = np.flatnonzero(contact.v == pole)  # (none if the pole may not touch)
        gp.append(float(contact.gaps(u, s.lam)[at[0]]) / t if len(at) else math.nan)
    return PlateResult(n, mesh.n_triangles, np.asarray(deltas, float), np.array(F),
                       np.array(Ft), np.array(nc), np.array(gmin), np.array(uz),
                       time.perf_counter() - t0, np.array(gp))


def convergence_table(ns: Sequence[int] = (8, 16, 32), delta: float = 1e-4) -> str:
    """Markdown rows: mesh, triangles, F / F_Reissner at the approach delta (= 0.01 t)."""
    rows = ["| n | triangles | F / F_Reissner | contact vertices | wall (s) |",
            "|---|---|---|---|---|"]
    for n in ns:
        r = sphere_plate(n, [delta], grade=2.5)
        rows.append(f"| {n} | {r.n_triangles} | {r.force[0] / reissner_force(delta):.4f} | "
                    f"{r.in_contact[0]} | {r.seconds:.1f} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover - the docs' table
    print(convergence_table())
