"""The monolithic scheme: one load increment solved by Newton on (u, p) together
(docs/phasefield.md#5-the-monolithic-scheme).

Unknowns: the reduced mechanics DOFs y (u = T y + g(lam)) and the reduced phase field q on
the free vertices (p_free = P q: a tied pair is one unknown; the pre-crack keeps p = 0,
vertices without phase field p = 1). The equations are those the staggered fixed point
satisfies (:mod:`gelshell.fracture.staggered`), so both schemes have the same solutions:

    R_u = T^T [grad E(u; p_e) - lam f_ext]                       = 0
    R_p = P^T [-2 d (1 - p) + 2 L_c p + 2 (1 - K) a t H p]_free  = 0,
    H   = max(H_n, S(u, p_e)),   S = spread(Wbar+(u, p_e)),   p_e = mean of the nodal p.

R_p = 0 is S(H) p = d, the system :meth:`PhaseField.solve` solves at fixed H. The history
max is kept inside the iteration (semi-smooth Newton: its derivative is taken on the
active set S > H_n), so the history of an accepted increment is max(H_n, S(u)) exactly as
in the staggered scheme. There is no energy whose gradient is (R_u, R_p) (g acts on the
element mean in the mechanics but on the vertex in the phase-field functional, and the
max), so the Jacobian is not symmetric: it is factorised by a general sparse LU
(:func:`gelshell.linsolve.make_general_solver`) and the line search uses a residual merit
function instead of an energy. The reasons, the alternatives and the measurements are in
docs/phasefield.md. AT1 unknowns (bounds 0 <= p <= p_n) replace R_p by its semismooth
active-set form (R_p where the bound is inactive, 2 diag (q - bound) where it holds q;
docs/phasefield.md#65-the-monolithic-scheme-with-at1). The increment of a running crack,
where Newton finds no nearby solution, is solved by a pseudo-transient continuation of the
same equations (:meth:`Monolithic._transient`,
docs/phasefield.md#the-running-crack-pseudo-transient-continuation). With
``irreversibility="bound"`` the AT1 vertices' H is S itself (no max,
:meth:`PhaseField.update_history`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..assembly import product_map
from ..contact import ContactState
from ..linsolve import Factorization, LinearSolver, make_general_solver, make_solver
from ..newton import TangentCache, contact_start
from ..shell.coupling import coupling_terms, element_columns
from .model import FractureModel
from .staggered import LEVEL_FLOOR, Attempt, _watch, stagger
from .state import FractureOptions, FractureState

log = logging.getLogger(__name__)

__all__ = ["CoupledSystem", "CoupledPoint", "Monolithic"]

#: a monolithic attempt gives up when its merit has dropped by less than 20 % over this
#: many iterations (past a limit point there is no nearby solution: the merit then
#: stalls at a positive value with ever shorter steps; on the notched plate such attempts
#: crawled at |R_u| ~ const with alpha 1e-3...1e-1)
STAGNATION = 2

#: the pseudo-time step of :meth:`Monolithic._transient`: the first (1: about half the
#: staggered update of p), its floor (below it the attempt fails) and its cap (beyond it
#: a step is a Newton step to round-off)
TRANSIENT_DTAU0 = 1.0
TRANSIENT_DTAU_MIN = 1e-4
TRANSIENT_DTAU_MAX = 1e12
TRANSIENT_GROW = 2.0
#: pseudo-time steps with one factorised Jacobian at most
TRANSIENT_REUSE = 4

#: the largest eigenvalue of the staggered map's linearisation above which a converged
#: monolithic increment is an unstable solution (:meth:`CoupledSystem.staggered_rate`):
#: the staggered iteration converges locally to a fixed point whose rate is below 1
STABLE_RATE = 1.0

#: monolithic solves per increment with contact (Uzawa updates of the multipliers between
#: them, gelshell.contact): two or three are typical
MAX_UZAWA = 30


@dataclass
class CoupledPoint:
    """The coupled residual at one iterate (y, q) of an increment at load ``lam`` with the
    history H_n: u (n_dof,), p (n,), p_e (m,), the strain energy E, the full mechanics
    residual r (n_dof,) and its reduced rr (n_free,), the force level, the element driving
    energy W (m,), H (n,), R_p (n_q,), the scaling of R_p (n_q,) (half its diagonal)
    and the frozen contact multipliers of r and of a Jacobian there (None without
    obstacles; :meth:`Monolithic.snapshot` keeps them for an exact resume)."""

    lam: float
    Hn: np.ndarray
    y: np.ndarray
    q: np.ndarray
    u: np.ndarray
    p: np.ndarray
    pe: np.ndarray
    E: float
    r: np.ndarray
    rr: np.ndarray
    level: float
    W: np.ndarray
    H: np.ndarray
    Rp: np.ndarray
    diag: np.ndarray
    at_bound: np.ndarray | None = None  # (n_q,) AT1 unknowns held at a bound (see _finish)
    contact: ContactState | None = None

    @property
    def rn(self) -> float:
        return float(np.linalg.norm(self.rr))

    def residual(self) -> np.ndarray:
        """(n_free + n_q,) the stacked coupled residual (R_u, R_p)."""
        return np.concatenate([self.rr, self.Rp])


class CoupledSystem:
    """The coupled residual and its Jacobian for one :class:`FractureModel` (the blocks,
    derived in docs/phasefield.md#5-the-monolithic-scheme):

    * J_uu = T^T K T, the reduced shell tangent at frozen p_e;
    * J_up = T^T G M P, G (n_dof, m) the assembled d grad_e / d p_e, M the (m, n) mean;
    * J_pu = P^T diag(2 (1 - K) a t p [S > H_n]) A D T, A the spread (n, m) and D (m, n_dof)
      the assembled d Wbar+_e / du;
    * J_pp = P^T [2 diag(d + (1 - K) a t H) + 2 L_c]_ff P
      + P^T diag(2 (1 - K) a t p [S > H_n]) A diag(d Wbar+_e / d p_e) M P.
    """

    def __init__(self, model: FractureModel) -> None:
        pf = model.phasefield
        self.model = model
        self.pf = pf
        self.P = pf._P.tocsr()  # noqa: SLF001 - (n_free_vertices, n_q) tied-pair reduction
        self.Pt = self.P.T.tocsr()  # built once: SciPy's .T makes a new matrix per call
        self.free = pf.free
        self.n_q = int(self.P.shape[1])
        self.n_y = model.amap.n_free
        # (m, n_q): d p_e / d q
        self.Mq = (pf._mean[:, self.free] @ self.P).tocsr()  # noqa: SLF001
        self.A = pf._spread[self.free].tocsr()  # noqa: SLF001 - (n_free_vertices, m)
        f = self.free
        self.c = 2.0 * (1.0 - pf.K[f]) * pf.a[f] * pf.t[f]  # (n_free_vertices,)
        self.Lf = pf.Lc[f].tocsr()  # (n_free_vertices, n): a row slice costs ~0.5 ms a call
        self.Lff = self.Lf[:, f].tocsr()
        self._keys: np.ndarray | None = None  # the kept pattern of the Jacobian (sorted)
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None
        # the layout of the Jacobian's blocks (built at the first call) and the positions
        # of its entries in the kept pattern
        self._layout: _JacobianLayout | None = None
        self._last: tuple[_JacobianLayout, np.ndarray] | None = None
        self.bounded = pf.has_bounds  # AT1 vertices: bounds 0 <= p <= p_n on q
        self.Lc_diag = self.Lff.diagonal()  # (n_free_vertices,)
        # the frozen contact multipliers of the current Newton solve (None: no obstacles);
        # the Monolithic solver updates them between solves (gelshell.contact)
        self.contact_state = None
        # the smallest force level of the tests (LEVEL_FLOOR times the largest level of
        # the load path; the Monolithic solver sets it per increment): as in the staggered
        # scheme, a load that unloads to zero must not take the tolerance to round-off
        self.level_floor = 0.0
        self.set_bounds(None)

    def set_bounds(self, p_prev: np.ndarray | None) -> None:
        """The bounds of the unknowns q for an increment from the accepted p_prev (n,)
        (:meth:`PhaseField.bounds`; AT2 unknowns unbounded) and the box of the line search:
        the bounds where finite, [0, 1] elsewhere (the seed's projection, unchanged for AT2)."""
        self.lo, self.up = self.pf.bounds(p_prev)
        self.box = (np.where(np.isfinite(self.lo), self.lo, 0.0),
                    np.where(np.isfinite(self.up), self.up, 1.0))

    # ------------------------------------------------------------------ fields
    def p_of(self, q: np.ndarray) -> np.ndarray:
        """(n,) nodal phase field from the unknowns q (n_q,)."""
        p = np.ones(self.pf.n)
        p[self.pf.precrack] = 0.0
        p[self.free] = self.P @ q
        return p

    def q_of(self, p: np.ndarray) -> np.ndarray:
        """(n_q,) the unknowns of a nodal field (the mean over a tied pair)."""
        return self.pf.q_of(p)

    def point(self, Hn: np.ndarray, lam: float, y: np.ndarray, q: np.ndarray
              ) -> CoupledPoint:
        """The coupled residual at (y, q)."""
        model, pf = self.model, self.pf
        p = self.p_of(q)
        u = model.amap.expand(y, lam)
        pe = pf.element_field(p)
        E, r, level = model.forces(u, p, lam, self.contact_state)
        level = max(level, self.level_floor)
        W = model.shell.driving_energy(u, pe)
        return self._finish(Hn, lam, y, q, u, p, pe, E, r, level, W)

    def _finish(self, Hn: np.ndarray, lam: float, y: np.ndarray, q: np.ndarray,
                u: np.ndarray, p: np.ndarray, pe: np.ndarray, E: float, r: np.ndarray,
                level: float, W: np.ndarray) -> CoupledPoint:
        pf, f = self.pf, self.free
        H = pf.update_history(Hn, W)
        half_diag = pf.d[f] + 0.5 * self.c * H[f]
        Rp_f = 2.0 * (half_diag * p[f] - pf.rhs[f] + self.Lf @ p)
        if self.bounded:  # AT1 has no d: scale its rows by the whole diagonal of S(H)
            half_diag = np.where(pf.at1[f], half_diag + self.Lc_diag, half_diag)
        Rp, dg = self.Pt @ Rp_f, self.Pt @ half_diag
        at_bound = None
        if self.bounded:
            # AT1: the complementarity conditions of the bounds as the semismooth equation
            # q - clip(q - R_p / (2 diag), lo, up) = 0 times 2 diag (the projected form of
            # the primal-dual active set method, HIK 2002): R_p where the clip is inactive,
            # 2 diag (q - bound) where it holds q at a bound
            z = np.clip(q - Rp / (2.0 * dg), self.lo, self.up)
            at_bound = (z == self.lo) | (z == self.up)
            Rp = np.where(at_bound, 2.0 * dg * (q - z), Rp)
        return CoupledPoint(lam, Hn, y, q, u, p, pe, E, r, self.model.amap.reduce_vector(r),
                            level, W, H, Rp, dg, at_bound, self.contact_state)

    def keep_pattern(self, keys: np.ndarray) -> None:
        """Keep the Jacobian pattern of the sorted entry keys (row * n + column); a resumed
        run restores the interrupted run's, whose explicit zeros change PARDISO's rounding."""
        n = self.n_y + self.n_q
        self._keys = np.asarray(keys, np.int64)
        indptr = np.zeros(n + 1, np.int64)
        np.add.at(indptr, self._keys // n + 1, 1)
        self._pattern = (np.cumsum(indptr), (self._keys % n).astype(np.int64))
        self._last = None

    def jacobian(self, pt: CoupledPoint, shift: np.ndarray | None = None) -> sp.csr_matrix:
        """The coupled Jacobian (n_y + n_q square, CSR) at ``pt``, in a pattern kept across
        calls so that PARDISO keeps its symbolic analysis; ``shift`` (n_q,) is added to the
        diagonal of J_pp (the pseudo-time term of :meth:`Monolithic._transient`).

        The blocks are filled through linear maps built once (:class:`_JacobianLayout`):
        each block is a product of fixed sparse matrices with one factor whose values
        change, so its entries are one sparse matrix-vector product of those values
        (SciPy's block products cost ~10 ms per call at 1,000 triangles whatever the
        mesh size, as much as the tangent itself there; benchmarks/iteration_cost.py)."""
        model, pf, f = self.model, self.pf, self.free
        problem = model.problem.with_phase(pt.pe).with_contact(self.contact_state)
        _, _, K = problem.energy_gradient_hessian(pt.u, pt.lam)
        ct = coupling_terms(model.shell, pt.u, pt.pe)
        Juu = model.amap.reduce_matrix(K)
        lay = self._layout
        if lay is None or not lay.fits(Juu):
            lay = self._layout = _JacobianLayout(self, Juu)
        if self._last is None or self._last[0] is not lay:  # a new layout or kept pattern
            if self._keys is None or not lay.within(self._keys):
                # the kept pattern: the structure of every block (a resumed run's kept
                # keys are a part of it); PARDISO analyses it once
                self.keep_pattern(lay.keys if self._keys is None
                                  else np.union1d(self._keys, lay.keys))
            self._last = (lay, np.searchsorted(self._keys, lay.keys))  # type: ignore[assignment]
        S = pf.nodal_driving(ct.W)
        act = pf.history_active(S, pt.Hn)[f]  # the vertices where H = S
        w = self.c * pt.p[f] * act  # (n_free_vertices,) d R_p,i / d S_i
        diag = 2.0 * (pf.d[f] + 0.5 * self.c * pt.H[f])
        data = lay.values(Juu.data, ct.dgrad_dpe, w, ct.dW_dx, diag, ct.dW_dpe)
        qdiag = np.zeros(self.n_q)
        if pt.at_bound is not None:  # rows of q held at a bound: d(2 diag (q - bound))/dq
            data[lay.q_rows] *= (~pt.at_bound)[lay.q_row_of]
            qdiag += np.where(pt.at_bound, 2.0 * pt.diag, 0.0)
        if shift is not None:
            qdiag += shift
        data[lay.q_diag] += qdiag
        out = np.zeros(len(self._keys))  # type: ignore[arg-type]
        out[self._last[1]] = data  # type: ignore[index]
        indptr, indices = self._pattern  # type: ignore[misc]
        n = self.n_y + self.n_q
        return sp.csr_matrix((out, indices, indptr), shape=(n, n), copy=False)

    def staggered_rate(self, pt: CoupledPoint, solver: LinearSolver,
                       tol: float = 1e-3) -> tuple[float, int | None]:
        """(mu, n_neg): the largest real part of an eigenvalue of the staggered map's
        linearisation at ``pt``, and the number of negative pivots of J_uu there (None
        when the solver does not report an inertia).

        The staggered iteration maps q to G(q) = S(H(u(q), q))^-1 d with u(q) the
        mechanics' equilibrium at frozen q; at a solution its derivative is

            Phi = D0^-1 (J_pu J_uu^-1 J_up - D1),

        D0 = P^T [2 diag(d + (1 - K) a t H) + 2 L_c] P the phase-field matrix S(H) and
        D1 = J_pp - D0 the dependence of H on p_e (blocks of :meth:`jacobian`). The state
        is one the staggered iteration converges to (a stable fixed point) when mu < 1
        and n_neg = 0; mu > 1 means the staggered iteration started next to it moves
        away (the unstable diffuse branch of a localising strip,
        docs/phasefield.md#which-equilibrium). J_pu's rows vanish where the history is
        inactive, so only the loading vertices feed back. AT1 unknowns held at a bound
        (``pt.at_bound``: p = 1 below the threshold, p = p_n where the damage would heal)
        do not move under a small perturbation of a solution with strict
        complementarity, so Phi is taken on the others only. ``solver`` factorises J_uu
        (a symmetric one reports its inertia); Phi is applied matrix-free (one solve with
        J_uu and one with D0 a product) inside ARPACK (``tol`` on mu)."""
        import scipy.sparse.linalg as spla

        J = self.jacobian(pt)
        ny, f = self.n_y, self.free
        Juu = J[:ny, :ny].tocsr()
        Jup = J[:ny, ny:].tocsr()
        Jpu = J[ny:, :ny].tocsr()
        diag = 2.0 * (self.pf.d[f] + 0.5 * self.c * pt.H[f])
        D0 = (self.Pt @ (sp.diags(diag) + 2.0 * self.Lff) @ self.P).tocsr()
        D1 = (J[ny:, ny:] - D0).tocsr()
        if pt.at_bound is not None:  # AT1: the unknowns off their bounds only
            F = np.flatnonzero(~pt.at_bound)
            Jup, Jpu = Jup[:, F], Jpu[F]
            D0, D1 = D0[F][:, F], D1[F][:, F]
        D0 = D0.tocsc()
        fac = solver.factorize(Juu)
        d0 = spla.splu(D0)

        def phi(v: np.ndarray) -> np.ndarray:
            v = np.asarray(v, float).reshape(-1)
            return d0.solve(Jpu @ fac.solve(Jup @ v) - D1 @ v)

        n = int(D0.shape[0])
        v0 = np.ones(n)  # deterministic start (ARPACK's default is random)
        if n < 3:  # ARPACK needs k < n - 1: a dense eigenvalue problem
            M = np.column_stack([phi(e) for e in np.eye(n)]) if n else np.zeros((0, 0))
            mu = float(np.max(np.linalg.eigvals(M).real, initial=0.0))
        elif not np.any(phi(v0)):  # nothing feeds back (no loading vertex): Phi = 0
            mu = 0.0
        else:
            op = spla.LinearOperator((n, n), matvec=phi, dtype=float)
            vals = spla.eigs(op, k=1, which="LR", tol=tol, v0=v0,
                             ncv=min(n - 1, 20), return_eigenvectors=False)
            mu = float(np.max(vals.real))
        inertia = fac.inertia
        return mu, None if inertia is None else int(inertia[1])


class _JacobianLayout:
    """The structure of the coupled Jacobian of a :class:`CoupledSystem` and the linear
    maps that fill it (docs/phasefield.md#5-the-monolithic-scheme for the blocks):

    * J_uu = T^T K T: the reduced tangent's entries (its pattern fixed while K's is);
    * J_up = T^T G M P: linear in the element values d grad_e / d p_e (m, 21);
    * J_pu = P^T W A D T: linear in w_i A_ie d Wbar+_e / d x_k over the entries (i, e)
      of the spread A and the element's DOFs k;
    * J_pp = P^T diag(2 (d + (1 - K) a t H)) P + 2 P^T L_c P + P^T W A diag(dW/dp_e) M P:
      linear in the diagonal, constant, and linear in w_i A_ie dW/dp_e.

    Every block keeps all its structural entries (zero or not), so the pattern is the
    same at every call (built by :func:`gelshell.assembly.product_map`, which does the
    sparse products once)."""

    def __init__(self, cs: CoupledSystem, Juu: sp.csr_matrix) -> None:
        shell, T, P, Pt = cs.model.shell, cs.model.amap.T.tocsr(), cs.P, cs.Pt
        n_y, n = cs.n_y, cs.n_y + cs.n_q
        self.n_y = n_y
        self.uu = (Juu.shape, Juu.indptr, Juu.indices)
        dmap = np.asarray(shell.dof_map, np.int64)  # (m, 21)
        m, k = dmap.shape
        A = cs.A.tocoo()  # (n_free_vertices, m) spread
        self.a_row, self.a_col, self.a_val = A.row.astype(np.int64), A.col.astype(np.int64), A.data
        blocks: list[tuple[np.ndarray, np.ndarray, sp.csr_matrix | None]] = []
        uu_rows = np.repeat(np.arange(Juu.shape[0], dtype=np.int64), np.diff(Juu.indptr))
        blocks.append((uu_rows, Juu.indices.astype(np.int64), None))
        # J_up: V = G (n_dof, m), entry (e, k) at (dmap[e, k], e)
        r, c, self.M_up = product_map(T.T, dmap.reshape(-1), np.repeat(np.arange(m), k),
                                      cs.Mq)
        blocks.append((r, c + n_y, self.M_up))
        # J_pu: V = W A D (n_free_vertices, n_dof), entry (a, k) at (a_row, dmap[a_col, k])
        r, c, self.M_pu = product_map(Pt, np.repeat(self.a_row, k),
                                      dmap[self.a_col].reshape(-1), T)
        blocks.append((r + n_y, c, self.M_pu))
        # J_pp: the diagonal term, the Laplacian term and the coupling term
        nf = len(cs.free)
        r, c, self.M_d = product_map(Pt, np.arange(nf), np.arange(nf), P)
        blocks.append((r + n_y, c + n_y, self.M_d))
        Lq = (Pt @ (2.0 * cs.Lff) @ P).tocoo()
        blocks.append((Lq.row.astype(np.int64) + n_y, Lq.col.astype(np.int64) + n_y, None))
        r, c, self.M_pp = product_map(Pt, self.a_row, self.a_col, cs.Mq)
        blocks.append((r + n_y, c + n_y, self.M_pp))
        diag = np.arange(cs.n_q, dtype=np.int64) + n_y
        blocks.append((diag, diag, None))
        self.keys = np.unique(np.concatenate([rr * n + cc for rr, cc, _ in blocks]))
        self.pos = [np.searchsorted(self.keys, rr * n + cc) for rr, cc, _ in blocks]
        self.L_data = Lq.data
        self.q_diag = self.pos[-1]
        rows = self.keys // n
        self.q_rows = np.nonzero(rows >= n_y)[0]
        self.q_row_of = rows[self.q_rows] - n_y

    def fits(self, Juu: sp.csr_matrix) -> bool:
        """True when J_uu has the structure this layout was built for."""
        shape, indptr, indices = self.uu
        return Juu.shape == shape and ((Juu.indptr is indptr and Juu.indices is indices) or (
            np.array_equal(Juu.indptr, indptr) and np.array_equal(Juu.indices, indices)))

    def within(self, keys: np.ndarray) -> bool:
        """True when every entry of this layout is in the sorted pattern ``keys``."""
        pos = np.minimum(np.searchsorted(keys, self.keys), len(keys) - 1)
        return bool(np.array_equal(keys[pos], self.keys))

    def values(self, uu: np.ndarray, dgrad_dpe: np.ndarray, w: np.ndarray,
               dW_dx: np.ndarray, diag: np.ndarray, dW_dpe: np.ndarray) -> np.ndarray:
        """(len(keys),) the Jacobian's entries in this layout's order: J_uu's data ``uu``,
        the coupling values of :func:`gelshell.shell.coupling.coupling_terms`, the weights
        w (n_free_vertices,) and the diagonal 2 (d + (1 - K) a t H) (n_free_vertices,)."""
        wa = w[self.a_row] * self.a_val  # (nnz A,) w_i A_ie
        parts = (uu, self.M_up @ np.asarray(dgrad_dpe).reshape(-1),
                 self.M_pu @ (wa[:, None] * np.asarray(dW_dx)[self.a_col]).reshape(-1),
                 self.M_d @ diag, self.L_data, self.M_pp @ (wa * np.asarray(dW_dpe)[self.a_col]))
        data = np.zeros(len(self.keys))
        for pos, v in zip(self.pos, parts):  # positions unique within a block
            data[pos] += v
        return data


class Monolithic:
    """The monolithic increment solver of one run: called like
    :func:`~gelshell.fracture.staggered.stagger` and returning the same :class:`Attempt`.

    It keeps, between increments, the general sparse solver (a PARDISO handle costs ~0.17 s
    to create, its symbolic analysis is kept while the Jacobian's pattern stays the same)
    and the last factorised Jacobian, which the next increment starts from (modified
    Newton: the Jacobian is re-assembled only when the merit function drops by less than
    ``tangent_contraction`` squared with a full step, or a step fails).

    Newton on (y, q) with a backtracking line search on the merit function

        phi = |R_u|^2 / (tol_r level)^2 + |R_p / (2 diag)|^2 / tol_p^2

    (each residual in units of its own acceptance tolerance, R_p scaled by the diagonal of
    S(H) so that it reads as a change of p); q is projected on [0, 1] after each step (on
    its bounds 0 <= q <= q_n for AT1 unknowns, whose R_p is the semismooth active-set
    residual of :meth:`CoupledSystem._finish`, see the module docstring). An
    increment is accepted as the staggered scheme would accept it: at the last iterate,
    p* = solve(H(u)), max |p* - p| <= tol_p and the mechanics residual at (u, p*) <= tol_r
    times the force level; the accepted state is (u, p*, H). Status "cut" when Newton does
    not converge (iteration limit ``max_monolithic``, failed line search, a merit that
    stagnates) or p changes by more than ``dp_cut`` above the smallest increment; at the
    smallest increment (a running crack) a failure goes to the pseudo-transient
    continuation :meth:`_transient` (``transients`` counts them; ``max_transient = 0``: not
    tried), and if that fails too to the staggered iteration for that increment
    (``fallbacks`` counts them; the attempt then has staggered iterations > 0).
    """

    def __init__(self, opts: FractureOptions) -> None:
        self.opts = opts
        self.solver: LinearSolver | None = None
        self.fac: Factorization | None = None
        self.system: CoupledSystem | None = None
        self.fac_at: CoupledPoint | None = None  # where fac was assembled
        # where the solver analysed the current pattern: PARDISO's nonsymmetric analysis
        # (matching and scaling) depends on the values, so an exact resume redoes it there
        # (the point, the pattern, the pseudo-time shift of J_pp if it was a pseudo-time
        # step's Jacobian: Monolithic._transient)
        self._analysed: tuple[CoupledPoint | None, np.ndarray | None,
                              np.ndarray | None] = (None, None, None)
        self.fallbacks = 0
        self.transients = 0  # increments handed to the pseudo-transient continuation
        self.unstable = 0    # converged increments rejected as unstable (_unstable)
        self._stab_solver: LinearSolver | None = None  # factorises J_uu for the test
        self.jacobians = 0

    def snapshot(self) -> dict[str, np.ndarray]:
        """The ``mono_*`` entries of an exact resume
        (:meth:`gelshell.fracture.stepping._Stepper.snapshot`): the kept Jacobian pattern
        and where the cached Jacobian was assembled (if one is cached), and where (with
        which pseudo-time shift, ``monoa_shift``) PARDISO analysed the pattern; with
        obstacles each point's contact multipliers too (``mono_contact_*``,
        ``monoa_contact_*``): the contact blocks of J_uu depend on them (the pairs with
        lam_n - rho g > 0), and the coarse capsule-compression's resumed step, its
        Jacobian rebuilt at the initial multipliers, cut back to another load.

        Why they are taken from the point and not from the state: the Jacobian is
        assembled in one of the increment's Uzawa solves, at the multipliers before that
        solve's update, not at the accepted ones."""
        out: dict[str, np.ndarray] = {}
        if self.system is not None and self.system._keys is not None:  # noqa: SLF001
            out["mono_pattern"] = self.system._keys  # noqa: SLF001
        for tag, pt in (("", self.fac_at if self.fac is not None else None),
                        ("a", self._analysed[0])):
            if pt is not None:
                out.update({f"mono{tag}_H": pt.Hn, f"mono{tag}_lam": np.asarray(pt.lam),
                            f"mono{tag}_y": pt.y, f"mono{tag}_q": pt.q})
                if pt.contact is not None:
                    out.update(pt.contact.to_arrays(f"mono{tag}_"))
        if self._analysed[0] is not None and self._analysed[2] is not None:
            out["monoa_shift"] = self._analysed[2]
        return out

    def restore(self, model: FractureModel, opts: FractureOptions,
                r: Mapping[str, np.ndarray]) -> None:
        """Rebuild the kept pattern and the cached Jacobian of :meth:`snapshot`'s entries."""
        if "mono_pattern" not in r and "mono_y" not in r:
            return
        self.system, self.solver = CoupledSystem(model), make_general_solver(
            opts.newton.linear_solver)
        if "mono_pattern" in r:
            self.system.keep_pattern(np.array(r["mono_pattern"], np.int64))
        cs = self.system
        for tag in ("a", ""):  # the analysis first, then the cached factors
            if f"mono{tag}_y" in r:
                cs.contact_state = ContactState.from_arrays(r, f"mono{tag}_")
                pt = cs.point(np.array(r[f"mono{tag}_H"], float), float(r[f"mono{tag}_lam"]),
                              np.array(r[f"mono{tag}_y"], float),
                              np.array(r[f"mono{tag}_q"], float))
                shift = r.get("monoa_shift") if tag == "a" else None
                fac = self._factorize(pt, Attempt("failed"),
                                      None if shift is None else np.array(shift, float))
                if tag == "":
                    self.fac, self.fac_at = fac, pt
        cs.contact_state = None  # as between increments (set per solve by _with_contact)

    def __call__(self, model: FractureModel, st: FractureState, lam: float, y0: np.ndarray,
                 y_fallback: np.ndarray | None, opts: FractureOptions, tan: TangentCache,
                 fscale: float, can_cut: bool, watch: np.ndarray | None = None,
                 peak_level: float = 0.0) -> Attempt:
        """One increment from ``st`` to ``lam`` (arguments as for
        :func:`~gelshell.fracture.staggered.stagger`; ``peak_level``, the largest force
        level of the load path, floors the force level of the tests at
        :data:`~gelshell.fracture.staggered.LEVEL_FLOOR` times it, in Newton and in the
        staggered fallback)."""
        if self.system is None or self.system.model is not model:
            self.system, self.fac = CoupledSystem(model), None
        self.system.level_floor = LEVEL_FLOOR * peak_level
        if self.solver is None:
            self.solver = make_general_solver(opts.newton.linear_solver)
        contact = model.contact is not None and st.contact is not None
        if contact:
            out = self._with_contact(model, st, lam, y0, opts, can_cut, watch)
        else:
            out = self._newton(st, lam, y0, opts, can_cut, watch)
        if out.status == "failed" and y_fallback is not None and out.newton <= 2:
            # the predictor led nowhere (as the staggered scheme, try the last solution;
            # with obstacles at the multipliers too, as the first solve)
            again = self._with_contact(model, st, lam, y_fallback, opts, can_cut, watch) \
                if contact else self._newton(st, lam, y_fallback, opts, can_cut, watch)
            again.newton += out.newton
            again.tangents += out.tangents
            out = again
        unstable = out.status == "converged" and self._unstable(model, st, lam, opts, out)
        if out.status != "failed" and not unstable:
            # at the smallest increment a change of p beyond dp_cut is a running crack, as
            # in the staggered iteration (the break test FractureModel.unstable_drop
            # reads it), whichever solve reached the state
            out.running = out.running or (not can_cut and out.dp > opts.dp_cut)
            return out
        if can_cut:
            # p was moving fast when Newton gave up: a crack about to run, as a staggered
            # iteration that does not contract (the stepping then jumps to the smallest
            # increment after ``stuck_jump`` such cuts); an unstable solution is the
            # same: past the bifurcation the damage localises, a crack is about to run
            out.status, out.stuck = "cut", unstable or out.dp > opts.dp_target
            return out
        newton, tangents = out.newton, out.tangents
        if opts.max_transient > 0 and not unstable:
            # a running crack at a fixed load: follow the coupled system in pseudo time to
            # its steady state (the staggered fixed point)
            log.info("monolithic Newton failed at the smallest increment (lam = %.6g: %s): "
                     "pseudo-transient continuation", lam, out.reason)
            self.transients += 1
            if model.contact is not None and st.contact is not None:
                out = self._with_contact(model, st, lam, y0, opts, can_cut, watch,
                                         transient=True)
            else:
                out = self._transient(st, lam, y0, opts, watch)
            out.newton += newton
            out.tangents += tangents
            if out.status in ("converged", "broken"):
                return out
            newton, tangents = out.newton, out.tangents
        self.fallbacks += 1
        log.info("monolithic scheme failed at the smallest increment (lam = %.6g: %s): "
                 "staggered iteration for this increment (fallback %d)", lam, out.reason,
                 self.fallbacks)
        att = stagger(model, st, lam, y0, y_fallback, opts, tan, fscale, can_cut, watch,
                      peak_level)
        # the failed attempts' counts are the increment's; their iterates (and any crack
        # seen in them) are not
        att.newton += newton
        att.tangents += tangents
        return att

    def _unstable(self, model: FractureModel, st: FractureState, lam: float,
                  opts: FractureOptions, out: Attempt) -> bool:
        """True when the converged increment ``out`` is an unstable solution: a state the
        staggered iteration started next to it would move away from
        (:meth:`CoupledSystem.staggered_rate` mu > :data:`STABLE_RATE`). ``out`` then
        says so (status "cut", reason). Why: Newton on (R_u, R_p) converges to whichever
        root is near, and past a softening bifurcation the diffuse-damage root is still
        near while the staggered scheme (and the physics: any perturbation) localises the
        damage into a crack (docs/phasefield.md#which-equilibrium). Not tested with
        ``stable_only`` off."""
        cs = self.system
        assert cs is not None
        if not opts.stable_only:
            return False
        if self._stab_solver is None:
            self._stab_solver = make_solver(opts.newton.linear_solver)
            if hasattr(self._stab_solver, "refinement"):
                # ARPACK wants mu to 1e-3: MKL's default iterative refinement (two steps
                # per solve: three solves and two products) buys digits the test never
                # reads; without it the test's solves cost about a third (PardisoSolver)
                self._stab_solver.refinement = 0  # type: ignore[attr-defined]
        cs.contact_state = out.contact
        try:
            pt = cs.point(st.H, lam, np.asarray(out.y, float), cs.q_of(out.p))  # type: ignore[arg-type]
            mu, neg = cs.staggered_rate(pt, self._stab_solver)
        except Exception as exc:  # noqa: BLE001 - ARPACK's errors, a singular J_uu: the
            # increment stays accepted (as without the test), the log says why
            log.warning("stability test of the increment to lam = %.6g failed (%s): "
                        "accepted untested", lam, exc)
            return False
        finally:
            cs.contact_state = None
        log.debug("monolithic increment to lam = %.6g: staggered rate mu = %.4g, %s "
                  "negative pivots of J_uu", lam, mu, neg)
        if mu <= STABLE_RATE:
            return False
        self.unstable += 1
        out.status = "cut"
        out.reason = (f"unstable solution: the staggered iteration moves away from it "
                      f"(mu = {mu:.3g} > {STABLE_RATE:g})")
        log.info("monolithic increment to lam = %.6g rejected: %s", lam, out.reason)
        return True

    def _with_contact(self, model: FractureModel, st: FractureState, lam: float,
                      y0: np.ndarray, opts: FractureOptions, can_cut: bool,
                      watch: np.ndarray | None, transient: bool = False) -> Attempt:
        """Newton on (y, q) at frozen contact multipliers, Uzawa update, repeated (each
        solve from the last) until the update is feasible (no penetration, no pair
        changed status: :meth:`gelshell.contact.Contact.update`) and the solve at the
        updated multipliers needs no iteration (the acceptance test passes at once: the
        multipliers changed by less than tol_r of the force level). ``transient``: each
        solve by :meth:`_transient` instead of :meth:`_newton` (a running crack). The bonded
        pairs that press in the accepted state ``st`` bond first
        (:meth:`gelshell.contact.Contact.bond`, as in the staggered scheme)."""
        assert self.system is not None and model.contact is not None
        cs = model.contact.bond(st.u, st.lam, st.contact)  # type: ignore[arg-type]
        y, p0 = np.array(y0, float), st.p
        newton = tangents = 0
        running, first = False, None
        out = Attempt("failed", reason="contact multipliers not converged")
        for _ in range(MAX_UZAWA):
            self.system.contact_state = cs
            out = (self._transient(st, lam, y, opts, watch, p0=p0) if transient else
                   self._newton(st, lam, y, opts, can_cut, watch, p0=p0))
            steps = out.newton
            newton += steps
            tangents += out.tangents
            out.newton, out.tangents = newton, tangents
            # the increment's, not the last solve's: a crack that ran in the first solve
            # (110 pseudo-time steps at the coarse sheared capsule's break) and a crack
            # first seen there; the later solves start from its p and move it little, so
            # with the last solve's flag the break test (FractureModel.unstable_drop)
            # never saw the running crack and the run followed the post-break path
            running = out.running = running or out.running
            first = out.first_crack = first if first is not None else out.first_crack
            if out.status != "converged":
                break
            new, rep = model.contact.update(out.u, lam, cs)  # type: ignore[arg-type]
            out.contact, out.contact_ok = new, rep.feasible
            if rep.feasible and steps == 0:
                break
            cs, y, p0 = new, out.y, out.p  # type: ignore[assignment]
        else:
            out.status, out.reason = "failed", (f"contact multipliers not converged in "
                                                f"{MAX_UZAWA} monolithic solves")
        self.system.contact_state = None
        return out

    def _newton(self, st: FractureState, lam: float, y0: np.ndarray, opts: FractureOptions,
                can_cut: bool, watch: np.ndarray | None,
                p0: np.ndarray | None = None) -> Attempt:
        """Newton on (y, q) from (y0, q(p0)) (p0 default: p_n); status converged, cut (p
        moved too far) or failed (not converged: the caller decides)."""
        cs = self.system
        assert cs is not None and self.solver is not None
        out = Attempt("failed")
        if cs.bounded:
            cs.set_bounds(st.p)
        p0 = st.p if p0 is None else p0
        y0 = np.array(y0, float)
        y1 = self._feasible(lam, y0, p0)
        if y1 is not y0:  # from the projected start, and if that fails from y0 itself
            out = self._newton_from(st, lam, y1, p0, opts, can_cut, watch)
            if out.status != "failed":
                return out
            log.debug("monolithic Newton from the feasible start failed (%s): from the "
                      "predictor", out.reason)
            again = self._newton_from(st, lam, y0, p0, opts, can_cut, watch)
            again.newton += out.newton
            again.tangents += out.tangents
            return again
        return self._newton_from(st, lam, y0, p0, opts, can_cut, watch)

    def _newton_from(self, st: FractureState, lam: float, y0: np.ndarray, p0: np.ndarray,
                     opts: FractureOptions, can_cut: bool,
                     watch: np.ndarray | None) -> Attempt:
        """:meth:`_newton` from exactly (y0, q(p0))."""
        cs = self.system
        assert cs is not None and self.solver is not None
        out = Attempt("failed")
        pt = cs.point(st.H, lam, y0, cs.q_of(p0))
        tol_u = opts.tol_r * pt.level + opts.newton.atol
        merits: list[float] = []
        fresh = False
        k = 0
        while True:
            # acceptance, exactly the staggered test (see the class docstring)
            phi = self._merit(pt, pt, opts)
            if len(merits) == k:
                merits.append(phi)
            out.E, out.r, out.rn, out.force_level = pt.E, pt.r, pt.rn, pt.level
            out.y, out.u, out.p, out.H = pt.y, pt.u, pt.p, pt.H
            out.dp = float(np.max(np.abs(pt.p - st.p)))
            if watch is not None and out.first_crack is None:
                _watch(out, watch, pt.p, k, opts)
            if can_cut and out.dp > opts.dp_cut:
                out.status = "cut"
                out.reason = f"p changes by {out.dp:.3g} > dp_cut = {opts.dp_cut}"
                return out
            if pt.rn <= opts.tol_r * pt.level + opts.newton.atol:
                done = self._accept(pt, st, opts, out)
                if done:
                    return out
            if k >= opts.max_monolithic:
                out.reason = f"monolithic Newton not converged in {k} iterations"
                return out
            if len(merits) > STAGNATION + 1 and merits[-1] > 0.8 * merits[-1 - STAGNATION]:
                out.reason = (f"monolithic Newton stagnates (merit {merits[-1]:.3g} after "
                              f"{k} iterations)")
                return out
            if self.fac is None:
                self.fac = self._factorize(pt, out)
                self.fac_at = pt
                fresh = True
                if self.fac is None:
                    return out
            dx = -self.fac.solve(pt.residual())
            trial = self._line_search(pt, dx, phi, opts) if np.all(np.isfinite(dx)) else None
            if trial is None:
                self.fac = None
                if fresh:
                    out.reason = "monolithic line search failed with a fresh Jacobian"
                    return out
                continue
            pt, alpha = trial
            k += 1
            out.newton = k
            slow = alpha < 1.0 or self._merit(pt, pt, opts) > \
                opts.tangent_contraction ** 2 * phi
            if slow:
                self.fac = None
            fresh = False
            log.debug("monolithic it %d at lam = %.6g: |R_u| = %.3e (tol %.3e), "
                      "max|R_p/2diag| = %.3e, alpha = %.3g", k, lam, pt.rn, tol_u,
                      float(np.max(np.abs(pt.Rp / (2 * pt.diag)), initial=0.0)), alpha)

    def _feasible(self, lam: float, y: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The start y (n_free,) of a Newton solve with the obstacles' new penetrations
        projected onto their contact faces when that lowers the mechanics' energy at the
        phase field p (n,) (:func:`gelshell.newton.contact_start`, the staggered
        mechanics' start; y itself without obstacles). Why: a predictor that moves
        vertices through a plate made the coarse capsule-compression's monolithic Newton
        stagnate after 3 iterations at most increments (merit 1e7-1e8: the residual of
        the pairs entering contact), so its increments were cut to a tenth of the
        staggered scheme's (docs/contact.md, "Entering contact inside a Newton step")."""
        cs = self.system
        assert cs is not None
        model = cs.model
        if model.contact is None or cs.contact_state is None:
            return y
        problem = model.problem.with_phase(cs.pf.element_field(p)).with_contact(
            cs.contact_state)
        E, g = problem.energy_gradient(model.amap.expand(y, lam), lam)
        r = model.amap.reduce_vector(g)
        y2, _, r2 = contact_start(problem, model.amap, y, lam, float(E), r)
        # the merit here is the residual, not the energy: a projection that lowers the
        # energy but raises the residual made the 0.14-size capsule's first increment
        # stagnate (tests/test_monolithic_contact.py)
        return y2 if np.linalg.norm(r2) < np.linalg.norm(r) else y

    def _transient(self, st: FractureState, lam: float, y0: np.ndarray,
                   opts: FractureOptions, watch: np.ndarray | None,
                   p0: np.ndarray | None = None) -> Attempt:
        """Pseudo-transient continuation of the coupled system at the fixed load ``lam``
        from (y0, q(p0)) (p0 default: p_n): the increment of a running crack, where Newton
        finds no solution near the last state (the path snaps back).

        Step k solves, by one Newton step with the residual-merit line search,

            R_u(y, q) = 0,    R_p(y, q) + 2 diag_k (q - q_k) / dtau_k = 0

        (backward Euler in a pseudo time on the phase-field rows only, a differential-
        algebraic form: the mechanics stays at equilibrium, Coffey, Kelley & Keyes 2003,
        SIAM J. Sci. Comput. 25, 553-569; diag_k the scaling of R_p, so that dtau is
        dimensionless and a small dtau moves p by about dtau times the staggered update
        R_p / (2 diag)). dtau grows by switched evolution relaxation, dtau_k+1 = dtau_k
        |F_k| / |F_k+1| with F the scaled steady residual (sqrt of the merit), capped at
        ``TRANSIENT_DTAU_MAX`` (Kelley & Keyes 1998, SIAM J. Numer. Anal. 35, 508-523); a
        failed line search divides it by 10. At a steady state the pseudo-time term is
        zero: the solution is the staggered fixed point, accepted by the same test
        (:meth:`_accept`). Why this and not more Newton: the running crack has no
        equilibrium near the state it starts from, so Newton's merit stalls (the cutbacks
        reach the smallest increment); the pseudo time makes each step a well-posed,
        nearby viscous problem (small dtau: J_pp dominated by the positive shift) and lets
        the crack advance as far per step as the residual's decrease allows. Why not the
        staggered iteration: it advances by one fixed-point update per 2-5 mechanics
        solves (100-200 iterations per running increment were measured). Irreversibility
        and bounds as in :meth:`_newton` (H = max(H_n, S) with the increment's H_n, q
        projected on its box). As the staggered scheme, while the crack runs (p moved by
        more than ``dp_cut``, or more than ``max_stagger`` steps) the break test is made
        at every iterate with ``stop_when_broken``. Status converged, broken or failed
        (``max_transient`` steps, dtau below ``TRANSIENT_DTAU_MIN``, a failed
        factorisation); newton counts the pseudo-time steps, tangents the Jacobians."""
        cs = self.system
        assert cs is not None and self.solver is not None
        model = cs.model
        out = Attempt("failed")
        if cs.bounded:
            cs.set_bounds(st.p)
        pt = cs.point(st.H, lam, np.array(y0, float), cs.q_of(st.p if p0 is None else p0))
        self.fac = None  # the cached Newton Jacobian: not that of a pseudo-time step
        dtau = TRANSIENT_DTAU0
        phi = self._merit(pt, pt, opts)
        fac: Factorization | None = None  # made (with w and fresh) in the first step
        fresh = False
        k = age = 0  # steps, steps since the last factorisation
        while True:
            out.E, out.r, out.rn, out.force_level = pt.E, pt.r, pt.rn, pt.level
            out.y, out.u, out.p, out.H = pt.y, pt.u, pt.p, pt.H
            out.dp = float(np.max(np.abs(pt.p - st.p)))
            if watch is not None and out.first_crack is None:
                _watch(out, watch, pt.p, k, opts)
            out.running = out.running or out.dp > opts.dp_cut or k > opts.max_stagger
            if pt.rn <= opts.tol_r * pt.level + opts.newton.atol and \
                    self._accept(pt, st, opts, out):
                log.info("pseudo-transient continuation at lam = %.6g converged in %d "
                         "steps (%d Jacobians)", lam, k, out.tangents)
                return out
            if k > 0 and out.running and opts.stop_when_broken:
                force = model.monitored_force(pt.r, pt.u, lam, cs.contact_state)
                rule = model.broken_by(pt.p, force, st, lam, opts)
                if rule:
                    out.status, out.reason = "broken", f"{rule} (while the crack ran)"
                    return out
            if k >= opts.max_transient:
                out.reason = f"pseudo-transient continuation not converged in {k} steps"
                return out
            if fac is None:
                w = 2.0 * pt.diag / dtau
                fac = self._factorize(pt, out, shift=w)
                fresh = True
                if fac is None:
                    return out
            dx = -fac.solve(pt.residual())  # the pseudo-time term is zero at (y_k, q_k)
            trial = self._line_search(pt, dx, phi, opts, (pt.q, w)) \
                if np.all(np.isfinite(dx)) else None
            if trial is None:
                fac = None
                if fresh:
                    dtau *= 0.1
                if dtau < TRANSIENT_DTAU_MIN:
                    out.reason = (f"pseudo-transient continuation: no step at dtau = "
                                  f"{dtau:.3g}")
                    return out
                continue
            prev, (pt, alpha) = pt, trial
            k += 1
            out.newton = k
            phi_new = self._merit(pt, pt, opts)
            # modified Newton in pseudo time: the factorised J + w (and dtau with it) is
            # kept while a full step contracts the step's own residual as in _newton, for
            # at most TRANSIENT_REUSE steps (else dtau could not grow: 68 steps with one
            # Jacobian at dtau = 1 were measured on the coarse sheared capsule);
            # a new one gets dtau by SER (the steady residual's decrease, at least
            # TRANSIENT_GROW: while the crack runs the steady residual grows, and SER
            # alone would shrink dtau to a crawl) or, after a backtracked step, alpha dtau
            age += 1
            if alpha < 1.0 or age >= TRANSIENT_REUSE or self._merit(
                    pt, prev, opts, (prev.q, w)) > opts.tangent_contraction ** 2 * phi:
                fac, age = None, 0
                ser = np.sqrt(phi / max(phi_new, 1e-300))
                dtau = min(dtau * (max(ser, TRANSIENT_GROW) if alpha == 1.0 else alpha),
                           TRANSIENT_DTAU_MAX)
                if dtau < TRANSIENT_DTAU_MIN:  # backtracked steps shrank it to nothing
                    out.reason = (f"pseudo-transient continuation: dtau = {dtau:.3g} after "
                                  f"{k} steps")
                    return out
            fresh = False
            phi = phi_new
            log.debug("pseudo-time step %d at lam = %.6g: |R_u| = %.3e, merit %.3e, "
                      "alpha = %.3g, next dtau = %.3g, dp = %.3g", k, lam, pt.rn, phi,
                      alpha, dtau, out.dp)

    def _accept(self, pt: CoupledPoint, st: FractureState, opts: FractureOptions,
                out: Attempt) -> bool:
        """The staggered acceptance test at the iterate ``pt``; on success fills ``out``
        with the accepted state (u, p* = solve(H), H) and its residual at p*."""
        cs = self.system
        assert cs is not None
        p_star = cs.pf.solve(pt.H, st.p)
        if not float(np.max(np.abs(p_star - pt.p))) <= opts.tol_p:
            return False
        E, r, level = cs.model.forces(pt.u, p_star, pt.lam, cs.contact_state)
        level = max(level, cs.level_floor)
        rn = float(np.linalg.norm(cs.model.amap.reduce_vector(r)))
        if not rn <= opts.tol_r * level + opts.newton.atol:
            return False
        out.status, out.reason = "converged", ""
        out.p, out.E, out.r, out.rn, out.force_level = p_star, E, r, rn, level
        out.dp = float(np.max(np.abs(p_star - st.p)))
        return True

    def _factorize(self, pt: CoupledPoint, out: Attempt,
                   shift: np.ndarray | None = None) -> Factorization | None:
        cs = self.system
        assert cs is not None and self.solver is not None
        J = cs.jacobian(pt, shift)
        if cs._keys is not self._analysed[1]:  # noqa: SLF001 - a new pattern: PARDISO
            self._analysed = (pt, cs._keys, shift)  # noqa: SLF001 - analyses J (values too)
        out.tangents += 1
        self.jacobians += 1
        try:
            return self.solver.factorize(J)
        except Exception as exc:  # noqa: BLE001 - singular Jacobian, solver failure
            out.reason = f"factorisation of the coupled Jacobian failed: {exc}"
            return None

    @staticmethod
    def _merit(pt: CoupledPoint, ref: CoupledPoint, opts: FractureOptions,
               pseudo: tuple[np.ndarray, np.ndarray] | None = None) -> float:
        """phi at ``pt`` with the scales (force level, diagonal of S) of ``ref``; with
        ``pseudo`` = (q_k, w) (n_q,) of the residual R_p + w (q - q_k) of a pseudo-time
        step (:meth:`_transient`)."""
        su = opts.tol_r * ref.level + opts.newton.atol
        Rp = pt.Rp if pseudo is None else pt.Rp + pseudo[1] * (pt.q - pseudo[0])
        zp = Rp / (2.0 * ref.diag * opts.tol_p)
        return float((pt.rn / su) ** 2 + zp @ zp)

    def _line_search(self, pt: CoupledPoint, dx: np.ndarray, phi0: float,
                     opts: FractureOptions,
                     pseudo: tuple[np.ndarray, np.ndarray] | None = None
                     ) -> tuple[CoupledPoint, float] | None:
        """Backtracking (halving) along dx from ``pt`` until the merit satisfies Armijo,
        phi <= (1 - 2 c alpha) phi0 (its slope along an exact Newton direction is -2 phi0);
        q projected on [0, 1] (AT1 unknowns on their bounds). None when ``max_backtracks``
        halvings do not do. ``pseudo``: the merit of a pseudo-time step (:meth:`_merit`)."""
        cs = self.system
        assert cs is not None
        ny = cs.n_y
        c = opts.newton.armijo
        alpha = 1.0
        for _ in range(opts.newton.max_backtracks + 1):
            y = pt.y + alpha * dx[:ny]
            q = np.clip(pt.q + alpha * dx[ny:], *cs.box)
            trial = cs.point(pt.Hn, pt.lam, y, q)
            if np.isfinite(trial.E) and np.all(np.isfinite(trial.rr)):
                phi = self._merit(trial, pt, opts, pseudo)
                if phi <= (1.0 - 2.0 * c * alpha) * phi0:
                    return trial, alpha
            alpha *= 0.5
        return None
