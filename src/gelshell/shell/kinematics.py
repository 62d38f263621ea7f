"""One-element kinematics of the discrete Kirchhoff-Love shell with one angle per edge.

docs/theory.md#shell-kinematics; the family of libshell's MidedgeAngleSin/Tan formulations
(Weischedel 2012,
Grinspun et al. 2006). Pure JAX functions of one triangle's stencil, meant to be vmapped
over elements. No ``jnp.linalg`` anywhere (jax 0.10.2 hangs on LAPACK custom calls in large
vmapped batches, docs/theory.md#kernels-and-linear-solvers): the 2x2 algebra is written out.

Element data (one triangle; see :mod:`gelshell.shell.stencil` for the slot kinds):

* ``q`` (6, 3): [q0, q1, q2, qo0, qo1, qo2]; edge i is opposite q_i (edge 0 = (q1, q2),
  edge 1 = (q2, q0), edge 2 = (q0, q1)), run by the triangle from q[i+1] to q[i+2]; qo_i is
  the far vertex of the neighbour across edge i.
* ``phi`` (3,): edge angles; ``sign`` (3,): +-1, the triangle's orientation of each edge;
  ``kind`` (3,) int: 0 interior, 1 free boundary, 2 mirror, 3 half-turn; ``plane_point``
  (3, 3) and ``plane_normal`` (3, 3, unit): the mirror plane of each slot (kind 2) or its
  rotation axis (kind 3; ignored otherwise).

Sign conventions (derived and tested in tests/test_kinematics.py):

* n = (q1 - q0) x (q2 - q0) (the mesh must be consistently oriented); the second form is
  b_ab = d_a d_b r . n, i.e. positive where the surface curves *towards* n. A sphere with
  outward normals has b = -a / R; the metric at height z along n is g(z) = a - 2 z b + z^2 c.
* theta_i, the signed dihedral angle of edge i, is the angle from n to the neighbour's
  normal n', positive when n' leans towards the interior of this triangle (a valley seen
  from n, b > 0). It is symmetric: both triangles of an edge compute the same theta.
  theta = atan2(-(n x n') . e_hat, n . n') with e_hat this triangle's directed edge.
* psi_i = theta_i / 2 + sign_i * phi_e is the tilt of the mid-edge director d_i from n
  towards the triangle's interior: d_i = cos(psi) n_hat + sin(psi) t_i, t_i = n_hat x e_hat
  (the in-plane edge normal pointing inwards). At phi = 0, d is the bisector of n and n'.
  The two triangles of an edge run it in opposite directions (opposite signs), so a given
  phi_e rotates both views of the director the same way: d is shared by the edge.
* II_i = 2 h_i sin(psi_i) (Sin) or 2 h_i tan(psi_i) (Tan), h_i the altitude from q_i, and
  b = [[II0 + II1, II0], [II0, II0 + II2]] in the basis e1 = q1 - q0, e2 = q2 - q0. This is
  b_ab = -d_a r . d_b d for the director field linear between the edge midpoints.

Boundary slots: kind 1 (free) sets theta = 0 (phi stays a free DOF: the director tilts
freely about the edge). Kind 2 (mirror) replaces the opposite vertex by the ghost
reflection of q_i across the slot's plane; with phi held 0 by the solver the director is
then the projection of n onto the plane: a symmetry plane keeps it in the plane, a clamp
plane (spanned by the edge and the reference normal) keeps it at the reference normal.
The replaced (gathered) opposite position gets zero gradient. Kind 3 (half-turn) takes
the Q-image of the gathered far vertex, a real vertex on the other side of the model
(:mod:`gelshell.shell.stencil`), so that position keeps its gradient.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from gelshell._jax import jax_x64

__all__ = [
    "face_normal", "altitudes", "dihedral_angle", "opposite_positions", "edge_thetas",
    "edge_tilts", "midedge_directors", "fundamental_forms", "reference_forms",
    "thickness_quadrature", "energy_from_forms", "element_energy", "flatten_dofs",
    "unflatten_dofs", "inv2", "det2", "mm2",
]

MaterialFn = Callable[..., Any]


def _jnp() -> Any:
    jax_x64()
    import jax.numpy as jnp

    return jnp


def _norm(v: Any) -> Any:
    jnp = _jnp()
    return jnp.sqrt(jnp.sum(v * v, axis=-1))


def det2(m: Any) -> Any:
    """Determinant of a 2x2 matrix (..., 2, 2), written out (no LAPACK)."""
    return m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]


def inv2(m: Any) -> Any:
    """Inverse of a 2x2 matrix (..., 2, 2), written out (no LAPACK)."""
    jnp = _jnp()
    adj = jnp.stack([jnp.stack([m[..., 1, 1], -m[..., 0, 1]], -1),
                     jnp.stack([-m[..., 1, 0], m[..., 0, 0]], -1)], -2)
    return adj / det2(m)[..., None, None]


def mm2(p: Any, q: Any) -> Any:
    """Product of 2x2 matrices (..., 2, 2), written out elementwise: batched tiny
    dot_generals are slow on CPU inside vmap."""
    jnp = _jnp()
    r00 = p[..., 0, 0] * q[..., 0, 0] + p[..., 0, 1] * q[..., 1, 0]
    r01 = p[..., 0, 0] * q[..., 0, 1] + p[..., 0, 1] * q[..., 1, 1]
    r10 = p[..., 1, 0] * q[..., 0, 0] + p[..., 1, 1] * q[..., 1, 0]
    r11 = p[..., 1, 0] * q[..., 0, 1] + p[..., 1, 1] * q[..., 1, 1]
    return jnp.stack([jnp.stack([r00, r01], -1), jnp.stack([r10, r11], -1)], -2)


def face_normal(q0: Any, q1: Any, q2: Any) -> Any:
    """Unnormalised normal (q1 - q0) x (q2 - q0) = 2 area n_hat, (3,)."""
    jnp = _jnp()
    return jnp.cross(q1 - q0, q2 - q0)


def _edges(q: Any) -> tuple[Any, Any]:
    """Start and end points (3, 3) of the triangle's directed edges i = q[i+1] -> q[i+2]."""
    v = q[:3]
    return v[np.array([1, 2, 0])], v[np.array([2, 0, 1])]


def altitudes(q: Any) -> Any:
    """(3,) altitude h_i from vertex q_i to edge i; q (>=3, 3)."""
    start, end = _edges(q)
    two_area = _norm(face_normal(q[0], q[1], q[2]))
    return two_area / _norm(end - start)


def dihedral_angle(n: Any, n_nb: Any, edge: Any) -> Any:
    """Signed dihedral angle from normal n to neighbour normal n_nb across ``edge``.

    n, n_nb (..., 3) unnormalised normals (the angle is invariant to their lengths);
    edge (..., 3) this triangle's directed edge vector. Positive when n_nb leans towards the
    interior of this triangle. atan2 form: finite value and derivatives at theta = 0
    (unlike acos), defined up to |theta| < pi.
    """
    jnp = _jnp()
    y = -jnp.sum(jnp.cross(n, n_nb) * edge, axis=-1) / _norm(edge)
    x = jnp.sum(n * n_nb, axis=-1)
    return jnp.arctan2(y, x)


def opposite_positions(q: Any, kind: Any, plane_point: Any, plane_normal: Any) -> Any:
    """(3, 3) effective far vertex across each edge.

    kind 0: the gathered q[3 + i]; kind 2: the reflection of q_i across the slot's plane
    (ghost); kind 1: the reflection of q_i across the edge line (coplanar, theta = 0,
    keeps the unused dihedral finite); kind 3: the half-turn image Q q[3 + i] about the
    slot's axis (point ``plane_point``, unit direction ``plane_normal``), Q x = c +
    2 ((x - c) . a) a - (x - c). jnp.where selects, so unused inputs get zero gradient.
    """
    jnp = _jnp()
    v = q[:3]
    start, end = _edges(q)
    k = jnp.asarray(kind)[:, None]
    # one reflection across the slot's plane (c, n) serves both ghosts: the mirror ghost
    # reflects q_i; the half-turn about the axis (c, a) is the reflection across the plane
    # normal to a, then the point reflection through c: Q x = 2 c - reflect(x)
    src = jnp.where(k == 3, q[3:], v)
    ghost = src - 2.0 * jnp.sum((src - plane_point) * plane_normal, -1)[:, None] * plane_normal
    d = end - start
    s = jnp.sum((v - start) * d, -1) / jnp.sum(d * d, -1)
    coplanar = 2.0 * (start + s[:, None] * d) - v
    return jnp.where(k == 0, q[3:], jnp.where(k == 2, ghost, jnp.where(
        k == 3, 2.0 * plane_point - ghost, coplanar)))


def edge_thetas(q: Any, kind: Any, plane_point: Any, plane_normal: Any) -> Any:
    """(3,) signed dihedral angle theta_i of each edge (0 on free boundary slots)."""
    jnp = _jnp()
    start, end = _edges(q)
    opp = opposite_positions(q, kind, plane_point, plane_normal)
    n = face_normal(q[0], q[1], q[2])
    # the neighbour runs edge i backwards: its vertices (end, start, opp)
    n_nb = jnp.cross(start - end, opp - end)
    theta = dihedral_angle(n[None, :], n_nb, end - start)
    return jnp.where(jnp.asarray(kind) == 1, 0.0, theta)


def edge_tilts(q: Any, phi: Any, sign: Any, kind: Any, plane_point: Any,
               plane_normal: Any) -> Any:
    """(3,) psi_i = theta_i / 2 + sign_i phi_i: tilt of the mid-edge director from the face
    normal towards the triangle's interior."""
    return 0.5 * edge_thetas(q, kind, plane_point, plane_normal) + sign * phi


def midedge_directors(q: Any, phi: Any, sign: Any, kind: Any, plane_point: Any,
                      plane_normal: Any) -> Any:
    """(3, 3) unit mid-edge directors d_i = cos(psi) n_hat + sin(psi) t_i as seen by this
    triangle (t_i: unit in-plane normal of edge i pointing inwards). Both variants share
    the direction; for post-processing and for checking that neighbours agree."""
    jnp = _jnp()
    psi = edge_tilts(q, phi, sign, kind, plane_point, plane_normal)
    start, end = _edges(q)
    n = face_normal(q[0], q[1], q[2])
    n_hat = n / _norm(n)
    e_hat = (end - start) / _norm(end - start)[:, None]
    t_in = jnp.cross(n_hat[None, :], e_hat)
    return jnp.cos(psi)[:, None] * n_hat[None, :] + jnp.sin(psi)[:, None] * t_in


def fundamental_forms(q: Any, phi: Any, sign: Any, kind: Any, plane_point: Any,
                      plane_normal: Any, variant: str = "sin") -> tuple[Any, Any]:
    """First and second fundamental forms (a, b), each (2, 2), of one triangle.

    q (6, 3), phi (3,), sign (3,), kind (3,), plane_point (3, 3), plane_normal (3, 3);
    variant "sin" (II = 2 h sin psi, default) or "tan" (II = 2 h tan psi).
    """
    jnp = _jnp()
    e1 = q[1] - q[0]
    e2 = q[2] - q[0]
    a12 = jnp.dot(e1, e2)
    a = jnp.stack([jnp.stack([jnp.dot(e1, e1), a12]), jnp.stack([a12, jnp.dot(e2, e2)])])
    psi = edge_tilts(q, phi, sign, kind, plane_point, plane_normal)
    if variant == "sin":
        f = jnp.sin(psi)
    elif variant == "tan":
        f = jnp.tan(psi)
    else:
        raise ValueError(f"variant must be 'sin' or 'tan', got {variant!r}")
    ii = 2.0 * altitudes(q) * f
    b = jnp.stack([jnp.stack([ii[0] + ii[1], ii[0]]), jnp.stack([ii[0], ii[0] + ii[2]])])
    return a, b


def reference_forms(qbar: Any, sign: Any, kind: Any, plane_point: Any, plane_normal: Any,
                    variant: str = "sin") -> tuple[Any, Any]:
    """Reference (abar, bbar): the forms of the reference positions qbar (6, 3) at phi = 0."""
    jnp = _jnp()
    return fundamental_forms(qbar, jnp.zeros(3, dtype=qbar.dtype), sign, kind,
                             plane_point, plane_normal, variant)


def thickness_quadrature(a: Any, b: Any, abar: Any, bbar: Any, thickness: Any,
                         n_gauss: int = 4) -> tuple[Any, Any, Any]:
    """Gauss-Legendre points through the thickness (docs/theory.md#thickness-integration).

    Returns gbar (n_gauss, 2, 2), g (n_gauss, 2, 2) and weights w (n_gauss,) such that
    the element energy is sum_k w_k W(gbar_k, g_k) for a density W per reference volume:
    g(z) = a - 2 z b + z^2 b a^-1 b (likewise gbar), z = xi t / 2 on [-t/2, t/2], and
    w_k = area_bar * (t/2) w_xi * sqrt(det gbar(z) / det abar) (the volume shifter).
    """
    jnp = _jnp()
    xi, wxi = np.polynomial.legendre.leggauss(int(n_gauss))
    half = 0.5 * thickness
    z = half * jnp.asarray(xi)
    c = mm2(mm2(b, inv2(a)), b)
    cbar = mm2(mm2(bbar, inv2(abar)), bbar)
    zz = z[:, None, None]
    g = a[None] - 2.0 * zz * b[None] + zz ** 2 * c[None]
    gbar = abar[None] - 2.0 * zz * bbar[None] + zz ** 2 * cbar[None]
    det_abar = det2(abar)
    area_bar = 0.5 * jnp.sqrt(det_abar)
    w = area_bar * half * jnp.asarray(wxi) * jnp.sqrt(det2(gbar) / det_abar)
    return gbar, g, w


def energy_from_forms(a: Any, b: Any, abar: Any, bbar: Any, material_fn: MaterialFn,
                      thickness: Any, n_gauss: int = 4, material_args: tuple = ()) -> Any:
    """Element energy from current and reference forms (all (2, 2)).

    material_fn(gbar (2, 2), g (2, 2), *material_args) -> energy density per reference
    volume (scalar), or a tuple whose first entry is that density (e.g.
    ``gelshell.materials.hydrogel_density(gbar, g, gp, params) -> (W, Wplus)`` with
    material_args = (gp, params)). material_args are passed unchanged to every thickness
    point (per-element values such as the element phase field can be vmapped).
    """
    jax = jax_x64()
    jnp = _jnp()
    gbar, g, w = thickness_quadrature(a, b, abar, bbar, thickness, n_gauss)

    def density(gb: Any, gg: Any) -> Any:
        out = material_fn(gb, gg, *material_args)
        return out[0] if isinstance(out, tuple) else out

    return jnp.sum(w * jax.vmap(density)(gbar, g))


def element_energy(q: Any, phi: Any, sign: Any, kind: Any, plane_point: Any,
                   plane_normal: Any, qbar: Any, material_fn: MaterialFn, thickness: Any,
                   n_gauss: int = 4, variant: str = "sin", material_args: tuple = ()) -> Any:
    """Reference implementation of the element energy of docs/theory.md#shell-kinematics.

    q (6, 3) current and qbar (6, 3) reference stencil positions (reference phi = 0), other
    element data as in :func:`fundamental_forms`; see :func:`energy_from_forms`.
    """
    a, b = fundamental_forms(q, phi, sign, kind, plane_point, plane_normal, variant)
    abar, bbar = reference_forms(qbar, sign, kind, plane_point, plane_normal, variant)
    return energy_from_forms(a, b, abar, bbar, material_fn, thickness, n_gauss, material_args)


def flatten_dofs(q: Any, phi: Any) -> Any:
    """(21,) element DOF vector [q0 xyz, ..., qo2 xyz, phi0, phi1, phi2]."""
    jnp = _jnp()
    return jnp.concatenate([jnp.reshape(q, (18,)), phi])


def unflatten_dofs(x: Any) -> tuple[Any, Any]:
    """Inverse of :func:`flatten_dofs`: x (21,) -> q (6, 3), phi (3,)."""
    jnp = _jnp()
    return jnp.reshape(x[:18], (6, 3)), x[18:]
