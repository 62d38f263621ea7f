"""Tie constraint: a slave surface glued to a master surface (the sensor on the heart).

What the tie does
-----------------
Each slave vertex s is projected, in the reference configuration, onto the closest point of
the master surface (a triangle set): the foot point lies in master triangle (i, j, k) with
barycentric weights (w_i, w_j, w_k). The slave's displacement is then the master's
interpolated displacement at the foot point,

    u_s = w_i u_i + w_j u_j + w_k u_k          (three relations per slave vertex),

which enters the solver through the affine constraint map (exact elimination,
:mod:`gelshell.constraints`): the slave vertices are no unknowns of their own. The relation
is linear, so an affine motion of the master (a rigid motion, a homogeneous stretch) is
reproduced exactly by the slave, whatever the two meshes are.

The foot point is found exactly, by :func:`gelshell.projection.project_slave` (a certified
KD-tree search and the exact point-triangle closest point; see that module).

A slave vertex whose closest master point is farther than the tolerance (``tol`` times the
master's size, the largest extent of its bounding box) is an error that names the vertex:
its index in the joined mesh and in its own mesh (:mod:`gelshell.parts` convention), its
coordinates and the distance found. Points off the master within the tolerance are accepted;
the slave then keeps its reference offset to the foot point as a constant translation
(the relation ties displacements, not positions). For the heart and the sensor both meshes
sample the same ellipsoid, and the sensor's vertices are off the heart's flat triangles by
the chordal sag, at most kappa r^2 / 2 (kappa the largest curvature, r a facet's
circumradius): measured 6.7e-4 = 2.2e-5 of the heart's size at the seed's sizes (heart 0.2
under the sensor), 3.1e-3 = 1.0e-4 at a coarse 2.0 / 0.5. So a tie of curved, independently
meshed surfaces needs either a tolerance well above 1e-6 (1e-3 covers both) or the
slave snapped onto the master first (:func:`snap_to_master`, which also makes the tied
slave follow a rigid motion of the master exactly).

The slave's edge angles stay free
---------------------------------
The discrete Kirchhoff-Love element (docs/theory.md#shell-kinematics) has no rotational
DOF at vertices; its
mid-edge angle phi_e is the deviation of the mid-edge director from the bisector of the two
adjacent faces, an edge-local DOF of the Morley type. For a Kirchhoff-Love shell the
director is the normal of the deformed mid-surface (no transverse shear), so once the
slave's mid-surface follows the master (through its vertex positions) its rotations follow
too, at the resolution of the slave mesh; the angles phi_e only settle the slave's own
bending energy for that shape. That is the right model of a thin sensor glued on its
mid-surface: the glue enforces continuity of displacement, and the sensor bends with the
heart because its shape is the heart's. Tying phi_e as well would be an over-constraint:
the master's director at a foot point is not defined on non-matching meshes (it jumps across
master edges, and the master's phi live on master edges only), the slave's dihedral angles
already carry the shape, and phi_e = 0 would turn the slave into the mid-edge-average
variant that does not converge on irregular meshes
(docs/theory.md#shell-kinematics). With every slave vertex
tied the slave's remaining unknowns are its edge angles, each with positive bending
stiffness, so the reduced tangent stays non-singular.

Limits (stated, not hidden): the sensor's mid-surface is placed on the heart's reference
surface (zero offset); a sensor of thickness t_s glued on its face sees, under bending of the
heart, an extra membrane strain of order (t_s / 2) times the change of curvature, which an
offset tie (u_s = N u_m + (R - I) d n, nonlinear) would capture. A slave mesh finer than
the master samples the master's piecewise-linear field, whose kinks at master edges the
slave sees as concentrated curvature; keep the master no coarser than about twice the
slave under the tied region (the heart generator's ``sensor_site`` size does this).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .dofs import DofLayout
from .mesh import SurfaceMesh
from .projection import (DEFAULT_TIE_TOL, TieError, TieProjection,  # noqa: F401 (re-exported)
                         closest_points_on_triangles, describe_vertex, master_triangles,
                         project_points, project_slave, slave_vertices, snap_to_master)

log = logging.getLogger(__name__)

__all__ = ["TieError", "Relation", "TieProjection", "closest_points_on_triangles",
           "project_points", "slave_vertices", "master_triangles", "project_slave",
           "relations_from_projection", "tie_constraints", "snap_to_master",
           "DEFAULT_TIE_TOL"]


@dataclass(frozen=True, eq=False)
class Relation:
    """``u[dof] = sum_k coeffs[k] * u[masters[k]]``, for :meth:`ConstraintBuilder.relate`."""

    dof: int
    masters: np.ndarray  # (k,) int
    coeffs: np.ndarray   # (k,) float
    what: str


def relations_from_projection(proj: TieProjection, label: str = "tie",
                              mesh: SurfaceMesh | None = None,
                              slave: str | int | None = None) -> list[Relation]:
    """Three relations ``u_s,c = sum_i w_i u_i,c`` per slave vertex (zero weights dropped)."""
    out: list[Relation] = []
    for s, mv, wv in zip(proj.slave.tolist(), proj.masters, proj.weights):
        keep = wv != 0.0
        mv, wv = mv[keep], wv[keep]
        who = describe_vertex(mesh, s, slave) if mesh is not None and slave is not None \
            else f"vertex {s}"
        for c, axis in enumerate("xyz"):
            out.append(Relation(DofLayout.vertex(s, c), DofLayout.vertex(mv, c), wv.copy(),
                                f"{label} at slave {who}, component {axis}"))
    return out


def tie_constraints(mesh: SurfaceMesh, slave: str | int, master: str | int,
                    tol: float = DEFAULT_TIE_TOL) -> list[Relation]:
    """The relations tying ``slave`` (a vertex/edge/triangle set or part id) to ``master``
    (a triangle set or part id): three per slave vertex, for
    :meth:`gelshell.constraints.ConstraintBuilder.relate` (or a BC list's :class:`Tie`).
    The slave's edge angles are left free (module docstring)."""
    proj = project_slave(mesh, slave, master, tol)
    return relations_from_projection(proj, f"tie of {slave!r} to {master!r}", mesh, slave)
