"""Hand-written derivatives of the shell's fundamental forms (numba), for the tangent.

docs/theory.md#kernels-and-linear-solvers. The element energy is E(x) = Phi(f(x)) with
f = (a11, a12, a22, b11, b12, b22) the six form components of
:func:`gelshell.shell.kinematics.fundamental_forms` (x: the 21 element DOFs) and Phi the
material integrated over the thickness. Its Hessian is

    H = J^T Phi'' J + sum_k lam_k d2 f_k / dx2,    J = df/dx (6, 21),  lam = Phi'(f),

and the kinematic part (the second sum) was 70 % of the cost of the JAX tangent: AD
differentiates the whole chain of 3-vector operations in 21 directions twice. Here it
is written out instead, using the structure of the element:

* a_ab = e_a . e_b is quadratic in the vertices: a constant Hessian;
* b = [[II0 + II1, II0], [II0, II0 + II2]] with II_i = 2 h_i F(psi_i) (F = sin or tan),
  psi_i = theta_i / 2 + s_i phi_i, h_i = |n| / |e_i| and theta_i = atan2(y, x),
  x = n . n', y = -(n x n') . e / |e|. Each II_i is a smooth function of ten intermediates
  w = (n, n', e, phi_i): the face normal n, the neighbour's normal n' and the edge
  vector e. Its gradient and Hessian in w (10 x 10) are closed-form products
  (:func:`_edge_w`), and n, n' are *bilinear* in the positions (cross products of edge
  vectors), e linear, so the chain rule to the 13 positions and angle the edge sees is
  exact with two terms: J_w^T H_w J_w plus the constant second derivatives of the cross
  products weighted by dII/dn, dII/dn' (:func:`_edge_q`).
* the boundary slots only change where the far vertex o comes from: o = A z + const
  with z the gathered far vertex (interior: A = I; half-turn: A = 2 a a^T - I) or the
  triangle's own vertex q_i (mirror ghost: A = I - 2 m m^T); free slots have theta = 0.

Every element is independent, so the batch loops run over blocks of elements with
per-block scratch arrays (no allocation per element), serial by default and in parallel
(numba prange) with ``GELSHELL_KERNEL_THREADS`` > 1 (:func:`entry`). The JAX AD
kernels of :mod:`gelshell.shell.model` stay the reference: tests/test_fast_hessian.py
compares these derivatives with them for every slot kind and both variants.

numba is imported when this module is imported; :mod:`gelshell.shell.model` imports it
lazily and falls back to the JAX kernels when numba is missing.
"""

from __future__ import annotations

import atexit
import logging
import os
import threading
import types
from typing import Any, Sequence

import numpy as np

try:
    import numba as nb
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(
        "gelshell's fast tangent needs numba: pip install 'numba==0.68.0' (without it "
        "gelshell uses the slower JAX kernels)") from exc

__all__ = ["forms", "forms_jacobian", "element_hessians", "scatter_add", "vector_add",
           "gradient_add", "kernel_threads", "use_threads", "entry", "compile_for",
           "cached", "compile_in_background"]

log = logging.getLogger(__name__)


def kernel_threads() -> int:
    """Threads for the element loops: ``GELSHELL_KERNEL_THREADS`` if set, else 1.

    One by default for the reason PARDISO uses one (:mod:`gelshell.linsolve`): on the
    shared 2-core machine numba's OpenMP threads busy-wait, and two threads made the
    notched plate's tangent 1.5x *slower* with other runs on the machine (XLA already
    spreads the material kernel over both cores)."""
    text = os.environ.get("GELSHELL_KERNEL_THREADS", "").strip()
    if not text:
        return 1
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"GELSHELL_KERNEL_THREADS = {text!r}: expected a positive "
                         f"integer") from None
    if n < 1:
        raise ValueError(f"GELSHELL_KERNEL_THREADS = {n}: expected a positive integer")
    return n


def use_threads() -> int:
    """Set numba's thread count to :func:`kernel_threads` (at most numba's pool size)
    for the calls that follow in this thread; returns it."""
    n = min(kernel_threads(), int(nb.config.NUMBA_NUM_THREADS))
    if nb.get_num_threads() != n:
        nb.set_num_threads(n)
    return n

_OPTS = dict(cache=True, fastmath=False, nogil=True)
#: the helpers, only ever called from the entry kernels: no CPython or C wrapper to
#: compile (the wrapper of a 23-array function is long code of its own; ~1 of the first
#: compilation's ~16 CPU s)
_HELPER = dict(_OPTS, no_cpython_wrapper=True, no_cfunc_wrapper=True)


@nb.njit(inline="always", **_OPTS)
def _cadd(M, r0, c0, a, s):
    """M[r0:r0+3, c0:c0+3] += s * C(a), C(a)_ij = eps_ijk a_k (so u^T C(a) v = u . (v x a))."""
    M[r0, c0 + 1] += s * a[2]
    M[r0, c0 + 2] -= s * a[1]
    M[r0 + 1, c0] -= s * a[2]
    M[r0 + 1, c0 + 2] += s * a[0]
    M[r0 + 2, c0] += s * a[1]
    M[r0 + 2, c0 + 1] -= s * a[0]


@nb.njit(inline="always", **_OPTS)
def _angle_xT(n, npr, e):
    """(x, T, c0, c1, c2) of the dihedral angle theta = atan2(-T / |e|, x) between the
    normals n and n' about the edge e: x = n . n', c = n' x e, T = n . c."""
    x = n[0] * npr[0] + n[1] * npr[1] + n[2] * npr[2]
    c0 = npr[1] * e[2] - npr[2] * e[1]
    c1 = npr[2] * e[0] - npr[0] * e[2]
    c2 = npr[0] * e[1] - npr[1] * e[0]
    T = n[0] * c0 + n[1] * c1 + n[2] * c2
    return x, T, c0, c1, c2


@nb.njit(**_HELPER)
def _edge_w(n, npr, e, phi, s, free, tan, want_h, g, H, sv, sm):
    """II = 2 h F(psi) of one edge and its gradient g (10,) and (want_h) Hessian
    H (10, 10) in w = (n, n', e, phi). free: theta = 0 (n' unused). sv (6, 10) and
    sm (3, 10, 10) are scratch. Returns II."""
    gh, gp, gT, gx, gy = sv[0], sv[1], sv[2], sv[3], sv[4]
    Hh, Hp, Hy = sm[0], sm[1], sm[2]
    N = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    E2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    E = np.sqrt(E2)
    r = 1.0 / E
    r3 = r * r * r
    # h = N / E and its derivatives (n block 0:3, e block 6:9)
    h = N * r
    for a in range(10):
        gh[a] = 0.0
        gp[a] = 0.0
    for a in range(3):
        gh[a] = n[a] / N * r
        gh[6 + a] = -N * e[a] * r3
    if want_h:
        for a in range(10):
            for b in range(10):
                Hh[a, b] = 0.0
                Hp[a, b] = 0.0
        for a in range(3):
            for b in range(3):
                Hh[a, b] = -n[a] * n[b] / (N * N * N) * r
                Hh[a, 6 + b] = -n[a] / N * e[b] * r3
                Hh[6 + b, a] = Hh[a, 6 + b]
                Hh[6 + a, 6 + b] = 3.0 * N * e[a] * e[b] * r3 * r * r
            Hh[a, a] += r / N
            Hh[6 + a, 6 + a] -= N * r3
    # psi = theta / 2 + s phi
    gp[9] = s
    if not free:
        x, T, c0, c1, c2 = _angle_xT(n, npr, e)  # T = n . (n' x e); y = -T / E
        y = -T * r
        gT[0], gT[1], gT[2] = c0, c1, c2                       # n' x e
        gT[3] = e[1] * n[2] - e[2] * n[1]                      # e x n
        gT[4] = e[2] * n[0] - e[0] * n[2]
        gT[5] = e[0] * n[1] - e[1] * n[0]
        gT[6] = n[1] * npr[2] - n[2] * npr[1]                  # n x n'
        gT[7] = n[2] * npr[0] - n[0] * npr[2]
        gT[8] = n[0] * npr[1] - n[1] * npr[0]
        gT[9] = 0.0
        for a in range(10):
            gx[a] = 0.0
            gy[a] = 0.0
        for a in range(3):
            gx[a] = npr[a]
            gx[3 + a] = n[a]
        for a in range(9):
            gy[a] = -r * gT[a]
        for a in range(3):
            gy[6 + a] += T * e[a] * r3                          # -T d(1/E)/de
        R2 = x * x + y * y
        tx = -y / R2
        ty = x / R2
        for a in range(10):
            gp[a] += 0.5 * (tx * gx[a] + ty * gy[a])
        if want_h:
            # Hessian of y = -(r T): -(r T'' + T' r'^T + r' T'^T + T r'')
            for a in range(10):
                for b in range(10):
                    Hy[a, b] = 0.0
            _cadd(Hy, 0, 3, e, -r)                              # T_nn' = C(e)
            _cadd(Hy, 3, 0, e, r)                               # its transpose
            _cadd(Hy, 3, 6, n, -r)                              # T_n'e = C(n)
            _cadd(Hy, 6, 3, n, r)
            _cadd(Hy, 0, 6, npr, r)                             # T_ne = -C(n')
            _cadd(Hy, 6, 0, npr, -r)
            for a in range(9):
                for b in range(3):
                    v = gT[a] * e[b] * r3                       # -(T' r'^T), r' = -e r^3
                    Hy[a, 6 + b] += v
                    Hy[6 + b, a] += v
            for a in range(3):
                for b in range(3):
                    Hy[6 + a, 6 + b] -= T * 3.0 * e[a] * e[b] * r3 * r * r
                Hy[6 + a, 6 + a] += T * r3
            txx = 2.0 * x * y / (R2 * R2)
            tyy = -txx
            txy = (y * y - x * x) / (R2 * R2)
            for a in range(9):
                for b in range(9):
                    Hp[a, b] = 0.5 * (ty * Hy[a, b] + txx * gx[a] * gx[b]
                                      + txy * (gx[a] * gy[b] + gy[a] * gx[b])
                                      + tyy * gy[a] * gy[b])
            for a in range(3):
                Hp[a, 3 + a] += 0.5 * tx                        # x_nn' = I
                Hp[3 + a, a] += 0.5 * tx
        psi = 0.5 * np.arctan2(y, x) + s * phi
    else:
        psi = s * phi
    if tan:
        F = np.tan(psi)
        F1 = 1.0 + F * F
        F2 = 2.0 * F * F1
    else:
        F = np.sin(psi)
        F1 = np.cos(psi)
        F2 = -F
    for a in range(10):
        g[a] = 2.0 * (F * gh[a] + h * F1 * gp[a])
    if want_h:
        for a in range(10):
            for b in range(10):
                H[a, b] = 2.0 * (F * Hh[a, b] + F1 * (gh[a] * gp[b] + gp[a] * gh[b])
                                 + h * F2 * gp[a] * gp[b] + h * F1 * Hp[a, b])
    return 2.0 * h * F


@nb.njit(inline="always", **_OPTS)  # inlined: called with the constant rows 0 and 3
def _cross_jac(J, row, ca, cb, a, b):
    """J[row:row+3, 3v:3v+3] += d(a x b)/dq_v for a = sum_v ca[v] q_v, b = sum_v cb[v] q_v:
    d(a x b)/da = C(b), d(a x b)/db = -C(a)."""
    for v in range(4):
        if ca[v] != 0.0:
            _cadd(J, row, 3 * v, b, ca[v])
        if cb[v] != 0.0:
            _cadd(J, row, 3 * v, a, -cb[v])


@nb.njit(**_HELPER)
def _cross_hess(H, lam, ca, cb, s):
    """H (13, 13) += s * d2(lam . (a x b))/dq2: the (a, b) block is C(lam), (b, a) its
    transpose -C(lam)."""
    for v in range(4):
        for u in range(4):
            c = s * (ca[v] * cb[u] - cb[v] * ca[u])
            if c != 0.0:
                _cadd(H, 3 * v, 3 * u, lam, c)


@nb.njit(inline="always", **_OPTS)
def _first_form(q, f):
    """f[0:3] = (a11, a12, a22), the first fundamental form of the element q[0:3] (e1 =
    q1 - q0, e2 = q2 - q0; sums in the order of the components)."""
    a11 = 0.0
    a12 = 0.0
    a22 = 0.0
    for a in range(3):
        e1 = q[1, a] - q[0, a]
        e2 = q[2, a] - q[0, a]
        a11 += e1 * e1
        a12 += e1 * e2
        a22 += e2 * e2
    f[0] = a11
    f[1] = a12
    f[2] = a22


@nb.njit(inline="always", **_OPTS)
def _far_vertex(q, i, kind_i, pp_i, pn_i, o):
    """o (3,): the far vertex of edge i from the stencil positions q (6, 3): the
    neighbour q[3 + i]; for a ghost (kind 2) the reflection of q_i across the plane
    (pp, unit pn), o = (I - 2 m m^T) q_i + c; for a half-turn image (kind 3) about the
    axis (pp, unit pn), o = 2 c - reflect(q[3 + i])."""
    if kind_i == 2:
        d = 0.0
        for a in range(3):
            d += (q[i, a] - pp_i[a]) * pn_i[a]
        for a in range(3):
            o[a] = q[i, a] - 2.0 * d * pn_i[a]
    elif kind_i == 3:
        d = 0.0
        for a in range(3):
            d += (q[3 + i, a] - pp_i[a]) * pn_i[a]
        for a in range(3):
            o[a] = 2.0 * pp_i[a] - (q[3 + i, a] - 2.0 * d * pn_i[a])
    else:
        for a in range(3):
            o[a] = q[3 + i, a]


@nb.njit(inline="always", **_OPTS)
def _edge_vectors(q, o, st, en, w):
    """The intermediates of edge (st, en) with far vertex o into the scratch w: w[8], w[9]
    = q1 - q0, q2 - q0; w[7] = e = q_en - q_st; w[10], w[11] = q_st - q_en, o - q_en;
    w[5] = n = (q1 - q0) x (q2 - q0), w[6] = n' = (q_st - q_en) x (o - q_en)."""
    n, npr, e = w[5], w[6], w[7]
    ea, eb, ea2, eb2 = w[8], w[9], w[10], w[11]
    for a in range(3):
        ea[a] = q[1, a] - q[0, a]
        eb[a] = q[2, a] - q[0, a]
        e[a] = q[en, a] - q[st, a]
        ea2[a] = -e[a]
        eb2[a] = o[a] - q[en, a]
    n[0] = ea[1] * eb[2] - ea[2] * eb[1]
    n[1] = ea[2] * eb[0] - ea[0] * eb[2]
    n[2] = ea[0] * eb[1] - ea[1] * eb[0]
    npr[0] = ea2[1] * eb2[2] - ea2[2] * eb2[1]
    npr[1] = ea2[2] * eb2[0] - ea2[0] * eb2[2]
    npr[2] = ea2[0] * eb2[1] - ea2[1] * eb2[0]


@nb.njit(**_HELPER)
def _edge_q(q, i, phi_i, s_i, kind_i, pp_i, pn_i, tan, want_h, w, ww, g10, H10, J,
            g13, H13, idx, sv, sm):
    """II_i, its gradient g13 and (want_h) Hessian H13 in the 13 local variables
    (q0, q1, q2, o, phi_i), already mapped through o = A z (see the module docstring),
    and idx (13,): the element DOF each local variable lands on. Returns II_i."""
    st = (i + 1) % 3
    en = (i + 2) % 3
    free = kind_i == 1
    # local 13: q0, q1, q2, o (9..11), phi (12); the far vertex o and its map A
    o = w[0]
    _far_vertex(q, i, kind_i, pp_i, pn_i, o)
    A = ww  # do / dz of the far vertex
    for a in range(3):
        for b in range(3):
            A[a, b] = 0.0
    if kind_i == 2:  # the ghost's reflection: A = I - 2 m m^T
        for a in range(3):
            for b in range(3):
                A[a, b] = -2.0 * pn_i[a] * pn_i[b]
            A[a, a] += 1.0
        zbase = 3 * i
    elif kind_i == 3:  # the half-turn image: A = 2 m m^T - I
        for a in range(3):
            for b in range(3):
                A[a, b] = 2.0 * pn_i[a] * pn_i[b]
            A[a, a] -= 1.0
        zbase = 9 + 3 * i
    else:
        for a in range(3):
            A[a, a] = 1.0
        zbase = 9 + 3 * i
    for a in range(9):
        idx[a] = a
    for a in range(3):
        idx[9 + a] = zbase + a
    idx[12] = 18 + i
    # intermediates: n = (q1 - q0) x (q2 - q0), e = q_en - q_st, n' = (q_st - q_en) x (o - q_en)
    ca = w[1]
    cb = w[2]
    ca2 = w[3]
    cb2 = w[4]
    for v in range(4):
        ca[v] = 0.0
        cb[v] = 0.0
        ca2[v] = 0.0
        cb2[v] = 0.0
    ca[0], ca[1] = -1.0, 1.0
    cb[0], cb[2] = -1.0, 1.0
    ca2[st], ca2[en] = 1.0, -1.0
    cb2[3], cb2[en] = 1.0, -1.0
    _edge_vectors(q, o, st, en, w)
    n, npr, e = w[5], w[6], w[7]
    ea, eb, ea2, eb2 = w[8], w[9], w[10], w[11]
    val = _edge_w(n, npr, e, phi_i, s_i, free, tan, want_h, g10, H10, sv, sm)
    # J_w (10, 13)
    for a in range(10):
        for b in range(13):
            J[a, b] = 0.0
    _cross_jac(J, 0, ca, cb, ea, eb)
    if not free:
        _cross_jac(J, 3, ca2, cb2, ea2, eb2)
    for a in range(3):
        J[6 + a, 3 * en + a] = 1.0
        J[6 + a, 3 * st + a] = -1.0
    J[9, 12] = 1.0
    for b in range(13):
        acc = 0.0
        for a in range(10):
            acc += J[a, b] * g10[a]
        g13[b] = acc
    if want_h:
        # H13 = J^T H10 J + bilinear terms of n and n'
        T = sm[3]
        for a in range(10):
            for b in range(13):
                acc = 0.0
                for c in range(10):
                    acc += H10[a, c] * J[c, b]
                T[a, b] = acc
        for a in range(13):
            for b in range(a, 13):
                acc = 0.0
                for c in range(10):
                    acc += J[c, a] * T[c, b]
                H13[a, b] = acc
                H13[b, a] = acc
        _cross_hess(H13, g10[0:3], ca, cb, 1.0)
        if not free:
            _cross_hess(H13, g10[3:6], ca2, cb2, 1.0)
    # o = A z: transform the o row/column block (9..11)
    if kind_i != 0:
        t3 = sv[5]
        for a in range(3):
            acc = 0.0
            for c in range(3):
                acc += A[c, a] * g13[9 + c]
            t3[a] = acc
        for a in range(3):
            g13[9 + a] = t3[a]
        if want_h:
            for b in range(13):
                for a in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += A[c, a] * H13[9 + c, b]
                    t3[a] = acc
                for a in range(3):
                    H13[9 + a, b] = t3[a]
            for b in range(13):
                for a in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += H13[b, 9 + c] * A[c, a]
                    t3[a] = acc
                for a in range(3):
                    H13[b, 9 + a] = t3[a]
    return val


@nb.njit(**_HELPER)
def _element(x, X, sign, kind, pp, pn, tan, coef, f, Jf, Hk, q, w, ww, g10, H10,
             J, g13, H13, idx, sv, sm):
    """Forms f (6,), their Jacobian Jf (6, 21) and, when Hk is (21, 21) (not a (1, 1)
    placeholder), the contracted kinematic Hessian Hk = sum_k coef[k] d2 f_k/dx2 of one
    element. (Whether the Hessian is wanted is read from Hk's shape, not passed as a
    constant True / False: numba would compile the function once per constant.)"""
    want_h = Hk.shape[0] == 21
    for v in range(6):
        for a in range(3):
            q[v, a] = X[v, a] + x[3 * v + a]
    for k in range(6):
        for b in range(21):
            Jf[k, b] = 0.0
    if want_h:
        for a in range(21):
            for b in range(21):
                Hk[a, b] = 0.0
    # first form: e1 = q1 - q0, e2 = q2 - q0
    _first_form(q, f)
    for a in range(3):
        e1 = q[1, a] - q[0, a]
        e2 = q[2, a] - q[0, a]
        Jf[0, 3 + a] = 2.0 * e1
        Jf[0, a] = -2.0 * e1
        Jf[1, 3 + a] = e2
        Jf[1, 6 + a] = e1
        Jf[1, a] = -(e1 + e2)
        Jf[2, 6 + a] = 2.0 * e2
        Jf[2, a] = -2.0 * e2
    if want_h:
        # coef . a in (e1, e2) is [[2 c0, c1], [c1, 2 c2]] (x) I; e1 = q1 - q0, e2 = q2 - q0
        k11 = 2.0 * coef[0]
        k12 = coef[1]
        k22 = 2.0 * coef[2]
        S = ww
        S[0, 0] = k11 + 2.0 * k12 + k22
        S[0, 1] = -(k11 + k12)
        S[0, 2] = -(k12 + k22)
        S[1, 1] = k11
        S[1, 2] = k12
        S[2, 2] = k22
        S[1, 0] = S[0, 1]
        S[2, 0] = S[0, 2]
        S[2, 1] = S[1, 2]
        for u in range(3):
            for v in range(3):
                for a in range(3):
                    Hk[3 * u + a, 3 * v + a] += S[u, v]
    # second form: b11 = II0 + II1, b12 = II0, b22 = II0 + II2
    ii0 = 0.0
    ii1 = 0.0
    ii2 = 0.0
    for i in range(3):
        if i == 0:
            rows0 = 3
            c = coef[3] + coef[4] + coef[5]
        elif i == 1:
            rows0 = 3
            c = coef[3]
        else:
            rows0 = 5
            c = coef[5]
        val = _edge_q(q, i, x[18 + i], sign[i], kind[i], pp[i], pn[i], tan,
                      want_h and c != 0.0, w, ww, g10, H10, J, g13, H13, idx, sv, sm)
        if i == 0:
            ii0 = val
            for a in range(13):
                Jf[3, idx[a]] += g13[a]
                Jf[4, idx[a]] += g13[a]
                Jf[5, idx[a]] += g13[a]
        else:
            if i == 1:
                ii1 = val
            else:
                ii2 = val
            for a in range(13):
                Jf[rows0, idx[a]] += g13[a]
        if want_h and c != 0.0:
            for a in range(13):
                for b in range(13):
                    Hk[idx[a], idx[b]] += c * H13[a, b]
    f[3] = ii0 + ii1
    f[4] = ii0
    f[5] = ii0 + ii2


@nb.njit(**_HELPER)
def _scratch():
    return (np.empty((6, 3)), np.empty((12, 4)), np.empty((3, 3)), np.empty(10),
            np.empty((10, 10)), np.empty((10, 13)), np.empty(13), np.empty((13, 13)),
            np.empty(13, np.int64), np.empty((6, 13)), np.empty((4, 10, 13)))


@nb.njit(**_HELPER)
def _gather(u, dofs, xe):
    for a in range(21):
        xe[a] = u[dofs[a]]


@nb.njit(**_OPTS)  # serial; its parallel twin: _PARALLEL
def forms_jacobian(u, dmap, X, sign, kind, pp, pn, ids, tan, f, Jf, nblk):
    """Forms f (n, 6) and Jacobians Jf (n, 6, 21) of the elements ids (n,) (filled in
    place).

    u (n_dof,) the DOF vector, dmap (m, 21) element DOF map, X (m, 6, 3) reference stencil
    positions, sign (m, 3) float, kind (m, 3) int, pp / pn (m, 3, 3) slot planes or axes,
    tan: variant "tan"; nblk: number of element blocks the threads share (a few per
    thread)."""
    n = ids.shape[0]
    nblk = max(1, min(n, nblk))
    coef = np.zeros(6)
    for blk in nb.prange(nblk):
        q, w, ww, g10, H10, J, g13, H13, idx, sv, sm = _scratch()
        Hk = np.empty((1, 1))
        xe = np.empty(21)
        for k in range(blk * n // nblk, (blk + 1) * n // nblk):
            el = ids[k]
            _gather(u, dmap[el], xe)
            _element(xe, X[el], sign[el], kind[el], pp[el], pn[el], tan, coef,
                     f[k], Jf[k], Hk, q, w, ww, g10, H10, J, g13, H13, idx, sv, sm)


@nb.njit(**_OPTS)  # serial; its parallel twin: _PARALLEL
def element_hessians(u, dmap, X, sign, kind, pp, pn, ids, tan, lam, hphi, g, H, nblk):
    """Element gradients g (n, 21) = J^T lam and Hessians H (n, 21, 21) =
    J^T hphi J + sum_k lam_k d2 f_k (filled in place) of the elements ids (n,);
    lam (n, 6) = dPhi/df and hphi (n, 6, 6) = d2 Phi/df2 of the material, other
    arguments as in :func:`forms_jacobian`."""
    n = ids.shape[0]
    nblk = max(1, min(n, nblk))
    for blk in nb.prange(nblk):
        q, w, ww, g10, H10, J, g13, H13, idx, sv, sm = _scratch()
        f = np.empty(6)
        Jf = np.empty((6, 21))
        T = np.empty((6, 21))
        xe = np.empty(21)
        la = np.empty(6)  # lam[k] copied: writable, as forms_jacobian's coef (one _element)
        for k in range(blk * n // nblk, (blk + 1) * n // nblk):
            el = ids[k]
            _gather(u, dmap[el], xe)
            He = H[k]
            for c in range(6):
                la[c] = lam[k, c]
            _element(xe, X[el], sign[el], kind[el], pp[el], pn[el], tan, la,
                     f, Jf, He, q, w, ww, g10, H10, J, g13, H13, idx, sv, sm)
            hp = hphi[k]
            for a in range(21):
                acc = 0.0
                for c in range(6):
                    acc += Jf[c, a] * la[c]
                g[k, a] = acc
            for c in range(6):
                for b in range(21):
                    acc = 0.0
                    for d in range(6):
                        acc += hp[c, d] * Jf[d, b]
                    T[c, b] = acc
            for a in range(21):
                for b in range(a, 21):
                    acc = 0.0
                    for c in range(6):
                        acc += Jf[c, a] * T[c, b]
                    if b == a:
                        He[a, a] += acc
                    else:
                        s = 0.5 * (He[a, b] + He[b, a]) + acc
                        He[a, b] = s
                        He[b, a] = s


@nb.njit(**_OPTS)
def scatter_add(scatter, ids, H, data):
    """data[scatter[ids[k], j]] += H[k].ravel()[j] for element matrices H (n, 21, 21)
    and the pattern's CSR positions scatter (m, 441) (serial: elements share entries)."""
    for k in range(ids.shape[0]):
        He = H[k]
        s = scatter[ids[k]]
        j = 0
        for a in range(21):
            for b in range(21):
                data[s[j]] += He[a, b]
                j += 1


@nb.njit(**_OPTS)
def vector_add(dmap, ids, g, out):
    """out[dmap[ids[k], a]] += g[k, a] for element vectors g (n, 21)."""
    for k in range(ids.shape[0]):
        d = dmap[ids[k]]
        for a in range(21):
            out[d[a]] += g[k, a]


@nb.njit(**_OPTS)
def gradient_add(dmap, ids, Jf, lam, out):
    """out[dmap[ids[k], a]] += (Jf[k]^T lam[k])[a]: element gradients J^T dPhi/df."""
    for k in range(ids.shape[0]):
        d = dmap[ids[k]]
        for a in range(21):
            acc = 0.0
            for c in range(6):
                acc += Jf[k, c, a] * lam[k, c]
            out[d[a]] += acc


# ----------------------------------------------------------------------------- forms only
# The energy of a line-search trial needs the forms f only, not their Jacobian: computing
# J as well made the forms pass (:func:`forms_jacobian`) about three quarters of an
# energy evaluation of the coarse capsule (docs/seed_devices.md, session 12). The functions
# below compute f by the very operations of :func:`_element` / :func:`_edge_q` /
# :func:`_edge_w`, in the same order (fastmath off: no reassociation, no fused
# multiply-add), so f is the same to the bit; tests/test_fast_hessian.py checks that.

@nb.njit(**_HELPER)
def _edge_value(n, npr, e, phi, s, free, tan):
    """II = 2 h F(psi) of one edge in w = (n, n', e, phi): the value of :func:`_edge_w`."""
    N = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    E2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    E = np.sqrt(E2)
    r = 1.0 / E
    h = N * r
    if not free:
        x, T, _, _, _ = _angle_xT(n, npr, e)
        y = -T * r
        psi = 0.5 * np.arctan2(y, x) + s * phi
    else:
        psi = s * phi
    if tan:
        F = np.tan(psi)
    else:
        F = np.sin(psi)
    return 2.0 * h * F


@nb.njit(**_HELPER)
def _edge_q_value(q, i, phi_i, s_i, kind_i, pp_i, pn_i, tan, w):
    """II_i of edge i from the six stencil positions q (6, 3): the value of
    :func:`_edge_q` (w (12, 4) scratch)."""
    st = (i + 1) % 3
    en = (i + 2) % 3
    free = kind_i == 1
    o = w[0]
    _far_vertex(q, i, kind_i, pp_i, pn_i, o)
    _edge_vectors(q, o, st, en, w)
    return _edge_value(w[5], w[6], w[7], phi_i, s_i, free, tan)


@nb.njit(**_HELPER)
def _element_forms(x, X, sign, kind, pp, pn, tan, f, q, w):
    """Forms f (6,) of one element: those of :func:`_element`, without derivatives."""
    for v in range(6):
        for a in range(3):
            q[v, a] = X[v, a] + x[3 * v + a]
    _first_form(q, f)
    ii0 = 0.0
    ii1 = 0.0
    ii2 = 0.0
    for i in range(3):  # a loop, not three calls with the constants 0, 1, 2: one compilation
        val = _edge_q_value(q, i, x[18 + i], sign[i], kind[i], pp[i], pn[i], tan, w)
        if i == 0:
            ii0 = val
        elif i == 1:
            ii1 = val
        else:
            ii2 = val
    f[3] = ii0 + ii1
    f[4] = ii0
    f[5] = ii0 + ii2


@nb.njit(**_OPTS)  # serial; its parallel twin: _PARALLEL
def forms(u, dmap, X, sign, kind, pp, pn, ids, tan, f, nblk):
    """Forms f (n, 6) of the elements ids (n,) (filled in place): those of
    :func:`forms_jacobian` to the bit, without the Jacobian; arguments as there."""
    n = ids.shape[0]
    nblk = max(1, min(n, nblk))
    for blk in nb.prange(nblk):
        q = np.empty((6, 3))
        w = np.empty((12, 4))
        xe = np.empty(21)
        for k in range(blk * n // nblk, (blk + 1) * n // nblk):
            el = ids[k]
            _gather(u, dmap[el], xe)
            _element_forms(xe, X[el], sign[el], kind[el], pp[el], pn[el], tan, f[k], q, w)


# ----------------------------------------------------------------------------- compiling
# Compile strategy (docs/theory.md#kernels-and-linear-solvers). The three batch loops
# above are compiled serial (prange runs as range); their parallel twins (the same
# Python functions, compiled with parallel=True) are used only when
# GELSHELL_KERNEL_THREADS > 1. Why: the default is one thread, and numba's parfor passes
# made the first compilation ~1.5x dearer for no gain there; both give the same results
# to the bit (the same loop body in the same order per element; tests/test_startup.py).
# Each helper compiled on its own (not inline="always") is called with run-time values
# only: numba types an int or bool constant argument as a literal and compiles the
# callee once per value (_edge_q_value was compiled three times for i = 0, 1, 2,
# _cross_jac twice for its rows 0 and 3, _element twice for want_h False / True and a
# read-only lam; ~3 of the first compilation's ~22 CPU s; tests/test_startup.py).

#: the entry kernels :mod:`gelshell.shell.model` calls (the others are inlined or called
#: from these and compiled with them)
ENTRY = ("forms", "forms_jacobian", "element_hessians", "scatter_add", "vector_add",
         "gradient_add")


def _twin(fn: Any) -> Any:
    """The parallel twin of a serial batch loop: the same code under its own name (numba
    caches by the function's qualified name and bytecode, not its options, so the twin
    must not share the serial one's name)."""
    py = fn.py_func
    name = f"{py.__name__}_parallel"
    twin = types.FunctionType(py.__code__, py.__globals__, name, py.__defaults__,
                              py.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = py.__doc__
    return nb.njit(parallel=True, **_OPTS)(twin)


_PARALLEL = {name: _twin(globals()[name]) for name in ("forms", "forms_jacobian",
                                                        "element_hessians")}
_BACKGROUND: dict[str, Any] = {}


def entry(name: str) -> Any:
    """The dispatcher of entry kernel ``name`` for this thread's kernel threads
    (:func:`use_threads`): the serial one for one thread, else the parallel twin."""
    if name in _PARALLEL and use_threads() > 1:
        return _PARALLEL[name]
    return globals()[name]


def compile_for(calls: Sequence[tuple[str, tuple]]) -> None:
    """Compile the entry kernels (:func:`entry`) for the argument types of ``calls``
    ((kernel name, example arguments) pairs), without running them: each signature is
    loaded from numba's on-disk cache when it is there (``cache=True``), compiled and
    cached if not."""
    for name, args in calls:
        if name not in ENTRY:
            raise ValueError(f"compile_for: {name!r} is not an entry kernel {ENTRY}")
        entry(name).compile(tuple(nb.typeof(a) for a in args))


def cached(calls: Sequence[tuple[str, tuple]]) -> bool:
    """Whether numba's on-disk cache holds the entry kernels of ``calls`` for their
    argument types (loading nothing; for the run's "compiling" message)."""
    for name, args in calls:
        disp = entry(name)
        sig = tuple(nb.typeof(a) for a in args)
        if sig in disp.overloads:
            continue
        cache = getattr(disp, "_cache", None)
        try:
            key = cache._index_key(sig, disp.targetctx.codegen())
            if cache._cache_file._load_index().get(key) is None:
                return False
        except Exception:  # noqa: BLE001 - numba internals changed: say "compiling"
            return False
    return True


def compile_in_background(calls: Sequence[tuple[str, tuple]]) -> threading.Thread:
    """Start :func:`compile_for` in a thread (once per process; later calls return the
    same thread) and return it.

    Why: a first run on a machine compiles the kernels for ~18 CPU s before its first
    energy; started before the mesh and the JAX kernels are built, the compilation runs
    while they do (gmsh and XLA release the GIL, so the second core works; numba's own
    passes and JAX's tracing are Python and share the GIL). The thread only compiles (it
    never runs a kernel, so no threading layer is touched from two threads); a call in
    the main thread that needs a signature still being compiled waits for it on numba's
    compiler lock, then finds it compiled. At exit (:func:`_at_exit`) the process waits
    for the thread: a thread still inside LLVM while the interpreter tears down could
    crash the exit. The command line, which knows that nothing else will run, ends the
    process at once instead (:func:`abandon_at_exit`)."""
    th = _BACKGROUND.get("thread")
    if th is None:
        def work() -> None:
            try:
                compile_for(calls)
            except Exception as exc:  # noqa: BLE001 - the main thread compiles instead
                _BACKGROUND["error"] = exc
                log.debug("background compilation of the numba kernels failed: %s", exc)

        th = threading.Thread(target=work, name="gelshell-numba-compile", daemon=True)
        _BACKGROUND["thread"] = th
        th.start()
        atexit.register(_at_exit)
    return th


def abandon_at_exit(status: int) -> None:
    """Let the process end with exit status ``status`` without waiting for a background
    compilation that is still running (:func:`_at_exit`); for a program's own exit only
    (the ``gelshell`` command: :func:`gelshell.cli.main`), never a library's call.

    Why: on a cold machine the compilation runs ~20 s, and a run whose configuration
    fails at the mesh (a set name the mesh lacks) returned its one-line error at once but
    the process then waited for the thread. Not a daemon thread left to die with the
    interpreter: its LLVM code would race the teardown. ``os._exit`` ends every thread
    at once, before any teardown; what it leaves is safe: numba writes each cache file
    to a temporary name and renames it (an abandoned one is a stray ``*.tmp.*`` file),
    and an index entry whose data file is missing is a cache miss (numba.core.caching)."""
    _BACKGROUND["abandon"] = int(status)


def _at_exit() -> None:
    """The atexit handler of the background compilation: nothing if it has ended; else
    join it, or with :func:`abandon_at_exit` flush the output and end the process now."""
    th = _BACKGROUND.get("thread")
    if th is None or not th.is_alive():
        return
    status = _BACKGROUND.get("abandon")
    if status is None:
        th.join()
        return
    import sys

    log.debug("exit without waiting for the background compilation of the numba kernels")
    logging.shutdown()  # what the skipped atexit handlers would flush
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(status)
