"""Discrete Kirchhoff-Love kinematics with one angle per edge (docs/theory.md#shell-kinematics).

Checks: stencil topology; gradient and Hessian of the 21-DOF element energy vs finite
differences (all three slot kinds); rigid-motion invariance; the edge-angle sign convention
(both triangles of an edge see one director; sphere b -> -a/R); mesh convergence of the
bending energy of a cylinder on an irregular mesh, with and without the edge DOFs; the
mirror slot (symmetry plane, clamp); a large vmapped batch (LAPACK-hang guard; the kernel
time of the production element at seed sizes is benchmarks/assembly_solve.py).

JAX compiles once per array shape: every phi-only solve is padded to NPAD elements so one
compiled kernel serves all meshes.
"""

from __future__ import annotations

import faulthandler
import functools
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from gelshell._jax import jax_x64
from gelshell.shell import kinematics as K
from gelshell.shell.stencil import FREE, INTERIOR, MIRROR, Stencils, build_stencils, clamp_planes

jax = jax_x64()
import jax.numpy as jnp  # noqa: E402  (after jax_x64)

E_MOD, NU = 1.0, 0.3
NPAD = 8192  # padded batch of the phi-only kernels (largest mesh used: 8192 triangles)


# ----------------------------------------------------------------------------- material
def svk(gbar: Any, g: Any) -> Any:
    """St Venant-Kirchhoff plane-stress density per reference volume:
    E/(2(1-nu^2)) [(1-nu) tr(Em^2) + nu tr(Em)^2], Em = (gbar^-1 g - I)/2 (mixed)."""
    c = K.mm2(K.inv2(gbar), g)
    e00, e11 = 0.5 * (c[0, 0] - 1.0), 0.5 * (c[1, 1] - 1.0)
    e01, e10 = 0.5 * c[0, 1], 0.5 * c[1, 0]
    tr = e00 + e11
    tr2 = e00 ** 2 + e11 ** 2 + 2.0 * e01 * e10
    return E_MOD / (2.0 * (1.0 - NU ** 2)) * ((1.0 - NU) * tr2 + NU * tr ** 2)


# ----------------------------------------------------------------------------- kernels
def _energy_x(x: Any, sign: Any, kind: Any, pp: Any, pn: Any, qbar: Any, t: Any,
              variant: str = "sin") -> Any:
    """Element energy as a function of the flat 21-DOF vector x."""
    q, phi = K.unflatten_dofs(x)
    return K.element_energy(q, phi, sign, kind, pp, pn, qbar, svk, t, 4, variant)


@functools.cache
def single_kernels(variant: str = "sin") -> tuple[Any, Any, Any]:
    """Jitted value, gradient, Hessian of one element (21 DOFs)."""
    f = functools.partial(_energy_x, variant=variant)
    return jax.jit(f), jax.jit(jax.grad(f)), jax.jit(jax.hessian(f))


@functools.cache
def batch_vgh() -> Any:
    """Vmapped value + gradient + jax.hessian of the 21-DOF element energy."""
    def vgh(*args: Any) -> tuple[Any, Any, Any]:
        return _energy_x(*args), jax.grad(_energy_x)(*args), jax.hessian(_energy_x)(*args)
    return jax.jit(jax.vmap(vgh))


def _phi_energy(phi: Any, q: Any, sign: Any, kind: Any, pp: Any, pn: Any, abar: Any,
                bbar: Any, t: Any) -> Any:
    a, b = K.fundamental_forms(q, phi, sign, kind, pp, pn)
    return K.energy_from_forms(a, b, abar, bbar, svk, t, 4)


@functools.cache
def phi_kernel() -> Any:
    """Vmapped (energy, d/dphi, d2/dphi2) per element, positions fixed."""
    def f(*args: Any) -> tuple[Any, Any, Any]:
        return (_phi_energy(*args), jax.grad(_phi_energy)(*args),
                jax.hessian(_phi_energy)(*args))
    return jax.jit(jax.vmap(f, in_axes=(0,) * 8 + (None,)))


@functools.cache
def forms_kernel() -> Any:
    return jax.jit(jax.vmap(K.fundamental_forms))


@functools.cache
def directors_kernel() -> Any:
    return jax.jit(jax.vmap(K.midedge_directors))


def _pad(arr: np.ndarray) -> Any:
    """Pad the element axis to NPAD with copies of element 0 (results are sliced off)."""
    arr = np.asarray(arr)
    m = arr.shape[0]
    assert m <= NPAD
    return jnp.asarray(np.concatenate([arr, np.repeat(arr[:1], NPAD - m, axis=0)]))


class Patch:
    """A mesh with fixed positions; energy and Newton solve over the edge angles only."""

    def __init__(self, st: Stencils, x: np.ndarray, xbar: np.ndarray | None = None,
                 flat_reference: bool = False, thickness: float = 0.01) -> None:
        """x (n, 3) current positions; reference = xbar (default x) with its own bbar, or
        with bbar = 0 if flat_reference (a stress-free flat sheet with the metric of x)."""
        self.st, self.m, self.t = st, st.n_triangles, thickness
        q, _ = st.gather(x, np.zeros(st.n_edges))
        self.elem = [_pad(q), _pad(st.edge_sign.astype(float)), _pad(st.slot_kind),
                     _pad(st.plane_point), _pad(st.plane_normal)]
        qbar, _ = st.gather(x if xbar is None else xbar, np.zeros(st.n_edges))
        abar, bbar = forms_kernel()(_pad(qbar), jnp.zeros((NPAD, 3)), *self.elem[1:])
        self.abar = abar
        self.bbar = jnp.zeros_like(bbar) if flat_reference else bbar

    def evaluate(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-element energy (m,), gradient (m, 3), Hessian (m, 3, 3) w.r.t. edge angles."""
        e, g, h = phi_kernel()(_pad(phi[self.st.tri_edges]), *self.elem, self.abar,
                               self.bbar, self.t)
        return (np.asarray(e)[:self.m], np.asarray(g)[:self.m], np.asarray(h)[:self.m])

    def forms(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = forms_kernel()(self.elem[0], _pad(phi[self.st.tri_edges]), *self.elem[1:])
        return np.asarray(a)[:self.m], np.asarray(b)[:self.m]

    def solve_phi(self, fixed: np.ndarray | None = None, tol: float = 1e-12,
                  max_iter: int = 20) -> np.ndarray:
        """Newton on the edge angles (fixed (ne,) bool: held at 0); returns phi (ne,)."""
        st, ne = self.st, self.st.n_edges
        free = np.ones(ne, bool) if fixed is None else ~np.asarray(fixed)
        phi = np.zeros(ne)
        rows = np.repeat(st.tri_edges, 3, axis=1).ravel()
        cols = np.tile(st.tri_edges, (1, 3)).ravel()
        for _ in range(max_iter):
            _, g, h = self.evaluate(phi)
            grad = np.bincount(st.tri_edges.ravel(), g.ravel(), ne)
            hess = sp.coo_matrix((h.ravel(), (rows, cols)), shape=(ne, ne)).tocsc()
            step = np.zeros(ne)
            step[free] = spla.spsolve(hess[free][:, free], -grad[free])
            phi += step
            if np.abs(step).max() < tol:
                return phi
        raise AssertionError("phi Newton did not converge")


# ----------------------------------------------------------------------------- meshes
def rectangle(n: int, length: float, width: float, jitter: float,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Irregular triangulation of [0, length] x [0, width]: n x n cells, random diagonals,
    interior vertices moved by up to jitter * cell size (redrawn where a triangle would get
    less than 1/5 of its regular area, so no triangle is inverted or degenerate).
    Returns vertices ((n+1)^2, 2), triangles (2 n^2, 3), counter-clockwise."""
    x, y = np.meshgrid(np.linspace(0, length, n + 1), np.linspace(0, width, n + 1),
                       indexing="ij")
    v0 = np.stack([x.ravel(), y.ravel()], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    flip = (rng.random(a.size) < 0.5)[:, None]
    f1 = np.where(flip, np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    f2 = np.where(flip, np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    f = np.concatenate([f1, f2])
    eps = 1e-12
    redraw = ((v0[:, 0] > eps) & (v0[:, 0] < length - eps)
              & (v0[:, 1] > eps) & (v0[:, 1] < width - eps))
    v = v0.copy()
    min_area = 0.2 * 0.5 * length * width / n ** 2
    for _ in range(100):
        v[redraw] = v0[redraw] + rng.uniform(-jitter, jitter, (redraw.sum(), 2)) \
            * [length / n, width / n]
        e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
        bad = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) < min_area
        if not bad.any():
            return v, f
        keep = redraw.copy()
        redraw[:] = False
        redraw[f[bad].ravel()] = True
        redraw &= keep
    raise AssertionError("could not jitter the mesh")


def icosphere(level: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Subdivided icosahedron on a sphere, outward (counter-clockwise) triangles."""
    p = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p],
                  [0, -1, -p], [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]],
                 float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        st = build_stencils(f, len(v))
        mid = v[st.edges].sum(axis=1)
        v = np.concatenate([v, mid])
        e = st.tri_edges + len(v) - len(mid)  # new vertex of edge i (opposite vertex i)
        f = np.concatenate([np.stack([f[:, 0], e[:, 2], e[:, 1]], 1),
                            np.stack([f[:, 1], e[:, 0], e[:, 2]], 1),
                            np.stack([f[:, 2], e[:, 1], e[:, 0]], 1), e])
        v = v / np.linalg.norm(v, axis=1)[:, None]
    return radius * v / np.linalg.norm(v, axis=1)[:, None], f


def on_cylinder(v2: np.ndarray, radius: float) -> np.ndarray:
    """Map the plane (s, y) isometrically onto a cylinder of axis y: the plane normal +z
    becomes the outward normal, so b = -(1/R) c c^T with c the circumferential tangent."""
    s = v2[:, 0] / radius
    return np.stack([radius * np.sin(s), v2[:, 1], radius * np.cos(s)], axis=1)


# ----------------------------------------------------------------------------- stencils
def test_stencil_topology() -> None:
    rng = np.random.default_rng(3)
    v, f = rectangle(5, 1.0, 1.0, 0.3, rng)
    perm = rng.permutation(len(f))
    st = build_stencils(f[perm], len(v))
    st0 = build_stencils(f, len(v))
    assert np.array_equal(st.edges, st0.edges)  # edge numbering independent of triangle order
    assert st.n_edges == 3 * 25 + 2 * 5  # Euler: V - E + F = 1
    start, end = st.triangles[:, [1, 2, 0]], st.triangles[:, [2, 0, 1]]
    ends = st.edges[st.tri_edges]
    assert np.array_equal(np.sort(np.stack([start, end], -1), -1), ends)
    assert np.array_equal(st.edge_sign == 1, start < end)
    interior = st.slot_kind == INTERIOR
    assert (interior.sum() + (st.slot_kind == FREE).sum()) == 3 * len(f)
    assert (st.slot_kind == FREE).sum() == len(st.boundary_edges) == 20
    # the opposite vertex is off the edge and closes a triangle with it; own vertex if none
    opp = st.opposite
    assert np.all((opp != start) & (opp != end))
    assert np.array_equal(opp[~interior], st.triangles[~interior])
    tri_set = {tuple(sorted(t)) for t in st.triangles.tolist()}
    for fi, i in zip(*np.nonzero(interior)):
        assert tuple(sorted((start[fi, i], end[fi, i], opp[fi, i]))) in tri_set
    # the two sides of an interior edge run it in opposite directions
    e2 = st.edge_faces[:, 1] >= 0
    s1 = st.edge_sign[st.edge_faces[e2, 0], st.edge_slots[e2, 0]]
    s2 = st.edge_sign[st.edge_faces[e2, 1], st.edge_slots[e2, 1]]
    assert np.all(s1 == -s2)
    dm = st.dof_map()
    assert dm.shape == (len(f), 21) and dm.max() < st.layout.n_dof
    assert np.array_equal(dm[:, 18:] - 3 * st.n_vertices, st.tri_edges)
    assert np.array_equal(dm[:, 3:6] // 3, np.repeat(st.triangles[:, 1:2], 3, 1))


def test_stencil_errors_and_mirror() -> None:
    with pytest.raises(ValueError, match="non-manifold"):
        build_stencils(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), 5)
    with pytest.raises(ValueError, match="orient"):
        build_stencils(np.array([[0, 1, 2], [0, 1, 3]]), 4)
    with pytest.raises(ValueError, match="degenerate"):
        build_stencils(np.array([[0, 1, 1]]), 2)
    st = build_stencils(np.array([[0, 1, 2], [1, 3, 2]]), 4)
    inner = int(np.nonzero(st.edge_faces[:, 1] >= 0)[0][0])
    with pytest.raises(ValueError, match="boundary"):
        st.with_mirror([inner], [0, 0, 0], [1, 0, 0])
    b = st.boundary_edges[:2]
    st2 = st.with_mirror(b, [[0, 0, 0], [1, 1, 1]], [[2, 0, 0], [0, 0, 3]])
    assert np.array_equal(np.sort(st2.mirror_edges), np.sort(b))
    f, i = st2.edge_faces[b, 0], st2.edge_slots[b, 0]
    assert np.all(st2.slot_kind[f, i] == MIRROR)
    assert np.allclose(st2.plane_normal[f, i], [[1, 0, 0], [0, 0, 1]])
    assert (st2.slot_kind == MIRROR).sum() == 2 and (st.slot_kind == MIRROR).sum() == 0


# ----------------------------------------------------------------------------- one element
def curved_element(kinds: tuple[int, int, int]) -> dict[str, np.ndarray]:
    """A stencil on the curved surface z = 0.3 x^2 + 0.2 y^2 - 0.15 x y; slot 2 (edge q0-q1)
    gets a clamp plane when its kind is MIRROR."""
    xy = np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 0.9], [1.1, 1.0], [-0.7, 0.6], [0.6, -0.8]])
    z = 0.3 * xy[:, 0] ** 2 + 0.2 * xy[:, 1] ** 2 - 0.15 * xy[:, 0] * xy[:, 1]
    q = np.column_stack([xy, z])
    pp, pn = np.zeros((3, 3)), np.zeros((3, 3))
    for i, k in enumerate(kinds):
        if k != INTERIOR:
            q[3 + i] = q[i]  # what build_stencils stores where there is no neighbour
        if k == MIRROR:
            a, b = q[(i + 1) % 3], q[(i + 2) % 3]
            n = np.cross(q[1] - q[0], q[2] - q[0])
            pn[i] = np.cross(b - a, n) / np.linalg.norm(np.cross(b - a, n))
            pp[i] = 0.5 * (a + b)
    sign = np.array([1.0, -1.0, 1.0])
    return dict(q=q, sign=sign, kind=np.array(kinds), pp=pp, pn=pn)


def _args(el: dict[str, np.ndarray], q: np.ndarray, t: float = 0.1) -> tuple:
    return (jnp.asarray(el["sign"]), jnp.asarray(el["kind"]), jnp.asarray(el["pp"]),
            jnp.asarray(el["pn"]), jnp.asarray(q), t)


@pytest.mark.parametrize("variant", ["sin", "tan"])
def test_gradient_hessian_vs_finite_differences(variant: str) -> None:
    val, grad, hess = single_kernels(variant)
    el = curved_element((INTERIOR, FREE, MIRROR))
    rng = np.random.default_rng(7)
    args = _args(el, el["q"])
    x_ref = np.concatenate([el["q"].ravel(), np.zeros(3)])
    x_def = x_ref + np.concatenate([0.08 * rng.normal(size=18), 0.2 * rng.normal(size=3)])
    x_def[[12, 13, 14, 15, 16, 17]] = x_ref[[12, 13, 14, 15, 16, 17]] + 0.3  # unused slots
    for x0, at_ref in ((x_ref, True), (x_def, False)):
        g = np.asarray(grad(jnp.asarray(x0), *args))
        h = np.asarray(hess(jnp.asarray(x0), *args))
        assert np.all(np.isfinite(g)) and np.all(np.isfinite(h))
        eps = 1e-5
        g_fd = np.empty(21)
        h_fd = np.empty((21, 21))
        for j in range(21):
            d = np.zeros(21)
            d[j] = eps
            g_fd[j] = (float(val(jnp.asarray(x0 + d), *args))
                       - float(val(jnp.asarray(x0 - d), *args))) / (2 * eps)
            h_fd[:, j] = (np.asarray(grad(jnp.asarray(x0 + d), *args))
                          - np.asarray(grad(jnp.asarray(x0 - d), *args))) / (2 * eps)
        hscale = np.abs(h).max()
        assert hscale > 1e-4
        assert np.abs(h - h.T).max() <= 1e-12 * hscale
        assert np.abs(h_fd - h).max() <= 1e-7 * hscale
        if at_ref:
            # stress-free reference: zero energy and force
            assert abs(float(val(jnp.asarray(x0), *args))) <= 1e-16
            assert np.abs(g).max() <= 1e-13 * hscale
            assert np.abs(g_fd).max() <= 1e-9 * hscale
        else:
            assert np.abs(g_fd - g).max() <= 1e-8 * np.abs(g).max()
        # the replaced opposite slots (free, mirror) get exactly zero gradient
        assert np.all(g[12:18] == 0.0) and np.all(h[12:18] == 0.0) and np.all(h[:, 12:18] == 0.0)
        assert np.abs(g[9:12]).max() > 0 or at_ref


def _rotation(rng: np.random.Generator) -> np.ndarray:
    qm, r = np.linalg.qr(rng.normal(size=(3, 3)))
    qm = qm * np.sign(np.diag(r))
    return qm if np.linalg.det(qm) > 0 else -qm


@pytest.mark.parametrize("kinds", [(INTERIOR, INTERIOR, INTERIOR), (INTERIOR, FREE, INTERIOR)])
def test_rigid_motion_invariance(kinds: tuple[int, int, int]) -> None:
    val, grad, _ = single_kernels("sin")
    el = curved_element(kinds)
    rng = np.random.default_rng(11)
    rot, shift = _rotation(rng), rng.normal(size=3)
    args = _args(el, el["q"])
    x_ref = np.concatenate([el["q"].ravel(), np.zeros(3)])
    x_def = x_ref + np.concatenate([0.05 * rng.normal(size=18), 0.1 * rng.normal(size=3)])

    def moved(x: np.ndarray) -> np.ndarray:
        return np.concatenate([(x[:18].reshape(6, 3) @ rot.T + shift).ravel(), x[18:]])

    e_def = float(val(jnp.asarray(x_def), *args))
    g_def = np.asarray(grad(jnp.asarray(x_def), *args))
    assert e_def > 1e-6  # genuinely deformed
    # reference moved rigidly: zero energy and zero force
    assert abs(float(val(jnp.asarray(moved(x_ref)), *args))) <= 1e-14 * e_def
    assert np.abs(np.asarray(grad(jnp.asarray(moved(x_ref)), *args))).max() \
        <= 1e-11 * np.abs(g_def).max()
    # deformed state moved rigidly: same forms, same energy, forces rotated
    forms = jax.jit(K.fundamental_forms)
    s, k, pp, pn = args[:4]
    for x in (x_ref, x_def):
        qa, pa = K.unflatten_dofs(jnp.asarray(x))
        qb, pb = K.unflatten_dofs(jnp.asarray(moved(x)))
        a1, b1 = forms(qa, pa, s, k, pp, pn)
        a2, b2 = forms(qb, pb, s, k, pp, pn)
        assert np.abs(np.asarray(a1 - a2)).max() <= 1e-13
        assert np.abs(np.asarray(b1 - b2)).max() <= 1e-13
        assert np.abs(np.asarray(b1)).max() > 0.05  # curved: b is not trivially zero
    e_mov = float(val(jnp.asarray(moved(x_def)), *args))
    assert abs(e_mov - e_def) <= 1e-12 * e_def
    g_mov = np.asarray(grad(jnp.asarray(moved(x_def)), *args))
    g_rot = np.concatenate([(g_def[:18].reshape(6, 3) @ rot.T).ravel(), g_def[18:]])
    assert np.abs(g_mov - g_rot).max() <= 1e-10 * np.abs(g_def).max()


def test_clamp_slot_holds_reference_director() -> None:
    """A clamp plane (edge + reference normal) keeps the director of that edge at the
    reference normal while the edge vertices stay put, whatever the other vertex does."""
    el = curved_element((INTERIOR, INTERIOR, MIRROR))
    q0 = el["q"]
    n_ref = np.cross(q0[1] - q0[0], q0[2] - q0[0])
    n_ref /= np.linalg.norm(n_ref)
    rng = np.random.default_rng(5)
    dirs = jax.jit(K.midedge_directors)
    for _ in range(3):
        q = q0.copy()
        q[[2, 3, 4]] += 0.3 * rng.normal(size=(3, 3))  # move q2 and the neighbours
        d = np.asarray(dirs(jnp.asarray(q), jnp.zeros(3), *[jnp.asarray(el[k]) for k in
                                                           ("sign", "kind", "pp", "pn")]))
        assert np.abs(d[2] - n_ref).max() <= 1e-13
        assert np.abs(d[0] - n_ref).max() > 1e-2  # interior edges do move


@pytest.mark.parametrize("n_gauss", [3, 4])
def test_thickness_integration_inflated_cylinder(n_gauss: int) -> None:
    """Exact through-thickness energy of a cylinder R -> r with axial stretch lam.

    For a cylinder g(z) = a - 2 z b + z^2 c is exact: in reference arc-length coordinates
    gbar_ss(z) = (R + z)^2 / R^2, g_ss(z) = (r + z)^2 / R^2, and the volume factor is
    (R + z) / R. Compared with adaptive quadrature of the 3D SVK energy, also after a change
    of the 2D basis (a -> T^T a T for all forms), which must not change anything.
    """
    from scipy.integrate import quad

    big_r, r, lam, t = 1.0, 1.07, 0.97, 0.1
    abar, bbar = np.eye(2), np.diag([-1 / big_r, 0.0])
    a, b = np.diag([r ** 2 / big_r ** 2, lam ** 2]), np.diag([-r / big_r ** 2, 0.0])

    def density(z: float) -> float:
        e1 = 0.5 * ((r + z) ** 2 / (big_r + z) ** 2 - 1.0)
        e2 = 0.5 * (lam ** 2 - 1.0)
        w = E_MOD / (2 * (1 - NU ** 2)) * ((1 - NU) * (e1 ** 2 + e2 ** 2) + NU * (e1 + e2) ** 2)
        return w * (big_r + z) / big_r

    exact = 0.5 * quad(density, -t / 2, t / 2, epsabs=0, epsrel=1e-13)[0]
    energy = jax.jit(lambda *f: K.energy_from_forms(*f, svk, t, n_gauss))
    got = float(energy(*[jnp.asarray(m) for m in (a, b, abar, bbar)]))
    tmat = np.array([[1.0, 0.3], [0.2, 0.9]])
    got_t = float(energy(*[jnp.asarray(tmat.T @ m @ tmat) for m in (a, b, abar, bbar)]))
    tol = {3: 1e-8, 4: 1e-11}[n_gauss]
    assert abs(got / exact - 1) <= tol, (got, exact)
    # basis change: the parametric area scales by det T, the energy with it
    assert abs(got_t / (exact * np.linalg.det(tmat)) - 1) <= tol
    # the volume factor matters at this t/R: without it the energy differs by > 1e-4
    no_shift = 0.5 * quad(lambda z: density(z) * big_r / (big_r + z), -t / 2, t / 2)[0]
    assert abs(no_shift / exact - 1) > 1e-4


# ----------------------------------------------------------------------------- sphere
def test_edge_angle_sign_and_sphere_curvature() -> None:
    radius = 2.0
    v, f = icosphere(2, radius)
    st = build_stencils(f, len(v))
    # both triangles of every edge see the same mid-edge director, for any edge angles
    phi = np.random.default_rng(2).uniform(-0.5, 0.5, st.n_edges)
    q, ph = st.gather(v, phi)
    d = np.asarray(directors_kernel()(_pad(q), _pad(ph), _pad(st.edge_sign.astype(float)),
                                      _pad(st.slot_kind), _pad(st.plane_point),
                                      _pad(st.plane_normal)))[:st.n_triangles]
    ef, es = st.edge_faces, st.edge_slots
    assert np.all(ef[:, 1] >= 0)
    mismatch = np.abs(d[ef[:, 0], es[:, 0]] - d[ef[:, 1], es[:, 1]]).max()
    assert mismatch <= 1e-12
    # with flipped signs the two views disagree (the check can fail)
    st_bad = Stencils(**{**st.__dict__, "edge_sign": np.ones_like(st.edge_sign)})
    d_bad = np.asarray(directors_kernel()(_pad(q), _pad(ph), _pad(st_bad.edge_sign * 1.0),
                                          *[_pad(a) for a in (st.slot_kind, st.plane_point,
                                                              st.plane_normal)]))
    assert np.abs(d_bad[ef[:, 0], es[:, 0]] - d_bad[ef[:, 1], es[:, 1]]).max() > 0.1

    # outward normals: b -> -a/R once the edge angles are solved; O(h^2)
    errors, errors0 = [], []
    for level in (1, 2, 3):
        v, f = icosphere(level, radius)
        patch = Patch(build_stencils(f, len(v)), v, flat_reference=True)
        phi = patch.solve_phi()
        for p, out in ((phi, errors), (np.zeros_like(phi), errors0)):
            a, b = patch.forms(p)
            shape_op = np.linalg.solve(a, b)  # numpy, outside any kernel
            out.append(np.abs(radius * shape_op + np.eye(2)).max())
    assert errors[-1] < 5e-3
    assert errors[0] / errors[1] > 3.5 and errors[1] / errors[2] > 3.5
    assert min(errors0) > 0.1  # without the edge angles the icosphere's b is off by >10 %


# ----------------------------------------------------------------------------- cylinder
def cylinder_study(levels: tuple[int, ...] = (8, 16, 32, 64), radius: float = 1.0,
                   thickness: float = 0.01, jitter: float = 0.3) -> list[dict[str, float]]:
    """Bending energy of a unit square rolled onto a cylinder, irregular meshes.

    Reference: stress-free flat sheet with the metric of the mapped mesh (abar = a, bbar = 0),
    so the energy is pure bending. Exact: E/(2(1-nu^2)) (t^3/(12 R^2) + t^5/(320 R^4)) per area
    (the SVK density integrated exactly through the thickness). Rows: relative errors of the
    total energy with solved edge angles (err), with phi = 0 (err_phi0), of the elements of the
    central quarter [1/4, 3/4]^2 (err_core, err_core_phi0), and of b in that core (b_core).
    """
    dens = E_MOD / (2 * (1 - NU ** 2)) * (thickness ** 3 / (12 * radius ** 2)
                                          + thickness ** 5 / (320 * radius ** 4))
    rows = []
    for n in levels:
        v2, f = rectangle(n, 1.0, 1.0, jitter, np.random.default_rng(100 + n))
        x = on_cylinder(v2, radius)
        patch = Patch(build_stencils(f, len(x)), x, flat_reference=True, thickness=thickness)
        phi = patch.solve_phi()
        e1 = patch.evaluate(phi)[0]
        e0 = patch.evaluate(np.zeros_like(phi))[0]
        area = 0.5 * np.sqrt(np.linalg.det(np.asarray(patch.abar)[:patch.m]))
        c = v2[f].mean(axis=1)
        core = np.all((c > 0.25) & (c < 0.75), axis=1)
        # exact b in the element basis: b_ij = -(1/R) (e_i . c)(e_j . c)
        s = c[:, 0] / radius
        tang = np.stack([np.cos(s), np.zeros_like(s), -np.sin(s)], axis=1)
        e12 = np.stack([x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]], axis=1)
        ec = np.einsum("mij,mj->mi", e12, tang)
        b_exact = -np.einsum("mi,mj->mij", ec, ec) / radius
        _, b = patch.forms(phi)
        a_norm = np.abs(np.asarray(patch.abar)[:patch.m]).max(axis=(1, 2))
        b_err = np.abs(b - b_exact).max(axis=(1, 2)) * radius / a_norm
        rows.append(dict(
            n=n, triangles=len(f), err=e1.sum() / dens - 1.0, err_phi0=e0.sum() / dens - 1.0,
            err_core=e1[core].sum() / (dens * area[core].sum()) - 1.0,
            err_core_phi0=e0[core].sum() / (dens * area[core].sum()) - 1.0,
            b_core=b_err[core].max()))
    return rows


def test_cylinder_bending_converges_on_irregular_mesh(record_property: Any) -> None:
    rows = cylinder_study()
    # plain floats: a report property must serialise (pytest-xdist sends reports between
    # processes and cannot send numpy scalars)
    record_property("cylinder", [{k: float(v) for k, v in r.items()} for r in rows])
    err = np.array([abs(r["err"]) for r in rows])
    order = np.log2(err[:-1] / err[1:])
    slope = -np.polyfit(np.log([r["n"] for r in rows]), np.log(err), 1)[0]
    assert slope >= 0.9 and np.all(order >= 0.85), (order, slope)  # first order (free edges)
    assert err[-1] < 0.03
    # away from the free edges the element is (nearly) exact, b included
    assert all(abs(r["err_core"]) < 1e-3 for r in rows[1:])
    assert rows[-1]["b_core"] < 1e-2
    # without edge angles: no convergence on the irregular mesh (docs/theory.md#shell-kinematics)
    assert all(r["err_core_phi0"] > 0.1 for r in rows)
    assert rows[-1]["err_core_phi0"] >= rows[0]["err_core_phi0"]
    assert abs(rows[-1]["err_phi0"]) > 5 * err[-1]


# ----------------------------------------------------------------------------- mirror
def test_mirror_slot_equals_half_of_mirrored_strip() -> None:
    """A strip [0, 1] x [0, 0.5] with a symmetry plane x = 0 through its left edge behaves as
    the full mirrored strip [-1, 1] x [0, 0.5] under a deformation symmetric about x = 0."""
    v2, f = rectangle(8, 1.0, 0.5, 0.3, np.random.default_rng(21))
    n = len(v2)
    on_plane = np.abs(v2[:, 0]) < 1e-12
    # full mesh: mirror the vertices off the plane, reverse the mirrored triangles
    twin = np.arange(n)
    twin[~on_plane] = n + np.arange((~on_plane).sum())
    v2_full = np.concatenate([v2, v2[~on_plane] * [-1.0, 1.0]])
    f_full = np.concatenate([f, twin[f][:, ::-1]])

    def deform(p: np.ndarray) -> np.ndarray:
        x, y = p[:, 0], p[:, 1]
        r = 1.5
        return np.stack([r * np.sin(x / r) * (1 + 0.05 * y), y + 0.1 * x ** 2,
                         r * np.cos(x / r) - r + 0.2 * y ** 2 + 0.05 * x ** 2 * y], axis=1)

    def flat(p: np.ndarray) -> np.ndarray:
        return np.column_stack([p, np.zeros(len(p))])

    full = Patch(build_stencils(f_full, len(v2_full)), deform(v2_full), flat(v2_full),
                 thickness=0.05)
    phi_full = full.solve_phi()
    e_full = full.evaluate(phi_full)[0].sum()

    st = build_stencils(f, n)
    sym = st.boundary_edges[np.all(on_plane[st.edges[st.boundary_edges]], axis=1)]
    assert len(sym) == 8
    st_m = st.with_mirror(sym, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    half = Patch(st_m, deform(v2), flat(v2), thickness=0.05)
    fixed = np.zeros(st.n_edges, bool)
    fixed[st_m.mirror_edges] = True
    e_half = half.evaluate(half.solve_phi(fixed))[0].sum()
    assert e_full > 1e-6
    assert abs(2 * e_half - e_full) <= 1e-10 * e_full
    # by symmetry the solved full-strip angles vanish on the plane (director in the plane)
    st_full = full.st
    plane_edges = np.nonzero(np.all(np.abs(v2_full[st_full.edges, 0]) < 1e-12, axis=1))[0]
    assert len(plane_edges) == 8
    assert np.abs(phi_full[plane_edges]).max() < 1e-9
    assert np.abs(phi_full).max() > 1e-3
    # a free edge instead of the symmetry plane is measurably different (the test can fail)
    free = Patch(st, deform(v2), flat(v2), thickness=0.05)
    e_free = free.evaluate(free.solve_phi())[0].sum()
    assert abs(2 * e_free - e_full) > 1e-3 * e_full


# ----------------------------------------------------------------------------- batches
_LAPACK = {"lu", "lu_pivots_to_permutation", "cholesky", "eigh", "eig", "svd", "qr",
           "householder_product", "triangular_solve", "schur", "hessenberg", "tridiagonal",
           "tridiagonal_solve", "custom_linear_solve"}


def _primitives(jaxpr: Any) -> set[str]:
    names = set()
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for p in eqn.params.values():
            for sub in (p if isinstance(p, (list, tuple)) else [p]):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None:
                    names |= _primitives(getattr(inner, "jaxpr", inner))
    return names


def _random_batch(m: int, rng: np.random.Generator) -> list[Any]:
    el = curved_element((INTERIOR, FREE, MIRROR))
    qbar = el["q"][None] + 0.05 * rng.normal(size=(m, 6, 3))
    qbar[:, 4], qbar[:, 5] = qbar[:, 1], qbar[:, 2]
    x = np.concatenate([(qbar + 0.02 * rng.normal(size=(m, 6, 3))).reshape(m, 18),
                        0.05 * rng.normal(size=(m, 3))], axis=1)
    tile = [np.repeat(el[k][None], m, 0) for k in ("sign", "kind", "pp", "pn")]
    return [jnp.asarray(a) for a in [x, *tile, qbar, np.full(m, 0.1)]]


def test_large_vmapped_batch() -> None:
    """No LAPACK call in the batched kernel, and a 3000-element batch finishes (a hang fails
    instead of blocking). Kernel time at seed sizes: benchmarks/assembly_solve.py."""
    kern = batch_vgh()
    rng = np.random.default_rng(0)
    args = _random_batch(3000, rng)
    prims = _primitives(jax.make_jaxpr(kern)(*args).jaxpr)
    assert not prims & _LAPACK, prims & _LAPACK
    faulthandler.dump_traceback_later(300, exit=True)  # a hang fails instead of blocking
    try:
        e, g, h = jax.block_until_ready(kern(*args))
        assert e.shape == (3000,) and g.shape == (3000, 21) and h.shape == (3000, 21, 21)
        assert np.all(np.isfinite(np.asarray(h)))
    finally:
        faulthandler.cancel_dump_traceback_later()
