"""Bound-constrained minimisation of a sparse SPD quadratic (the AT1 phase-field step).

    minimise 1/2 x^T A x - b^T x   subject to  lo <= x <= up   (componentwise)

by the primal-dual active set method of Hintermueller, Ito & Kunisch (2002, SIAM J. Optim.
13(3), 865-888), which is a semismooth Newton method on the complementarity function
mu = max(0, mu + c (x - up)) + min(0, mu + c (x - lo)), mu = b - A x the multiplier:

1. from (x, mu) predict the active sets U = {mu + c (x - up) > 0} (at the upper bound),
   L = {mu + c (x - lo) < 0} (at the lower bound), the rest I inactive;
2. x = up on U, x = lo on L, and A_II x_I = b_I - A_IA x_A (one sparse solve); mu = 0 on I,
   mu = b - A x on U and L;
3. stop when the sets repeat: then x is feasible and mu has the right signs (the KKT
   conditions hold exactly, up to the linear solve).

Why this method (docs/phasefield.md#at1): for an M-matrix A (the phase-field system with
the intrinsic-Delaunay Laplacian) it terminates in finitely many steps from any start
(HIK 2002, section 3), each step is one sparse direct solve of the size of the inactive
set, and the result sits exactly on its bounds (p = 1 exactly below the elastic limit),
unlike a projected gradient or penalty method, which approach the bounds only in the
limit; warm-started from the previous load step it needs 1-3 solves. ``c`` is taken per
component as diag(A) (the method is then invariant to a diagonal rescaling of the rows).

Without the M-matrix property (the plain cotangent Laplacian on a non-Delaunay mesh)
finite termination is not guaranteed: after ``max_iter`` steps, or when a set repeats an
earlier one (a cycle), the solve continues with projected Gauss-Seidel from the last
feasible iterate (monotone in the energy, convergent for SPD A) until the projected
gradient is below ``tol`` -- slow, but it does not fail.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

log = logging.getLogger(__name__)

__all__ = ["BoxQPResult", "box_qp", "solve_spd"]


@dataclass
class BoxQPResult:
    """x (n,) the minimiser, mu (n,) = b - A x the multiplier (> 0 where x = up pushes
    up, < 0 where x = lo, 0 inside), the active-set iterations (sparse solves), the
    projected Gauss-Seidel sweeps of the fallback (0 normally) and the KKT residual."""

    x: np.ndarray
    mu: np.ndarray
    iterations: int
    sweeps: int
    kkt: float


def solve_spd(A: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray:
    """A x = rhs for a sparse SPD A: SuperLU in symmetric mode without pivoting (its
    diagonal pivots are the Cholesky ones; also the AT2 solve of PhaseField.solve)."""
    lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options={"SymmetricMode": True})
    return lu.solve(rhs)


def kkt_residual(A: sp.spmatrix, b: np.ndarray, lo: np.ndarray, up: np.ndarray,
                 x: np.ndarray) -> float:
    """max over i of the projected-gradient violation |x_i - clip(x_i + mu_i / A_ii)|
    scaled by A_ii (0 exactly at a KKT point), mu = b - A x; it reads as a change of x."""
    mu = b - A @ x
    dg = A.diagonal()
    return float(np.max(np.abs(x - np.clip(x + mu / dg, lo, up)), initial=0.0))


def box_qp(A: sp.spmatrix, b: np.ndarray, lo: np.ndarray, up: np.ndarray,
           x0: np.ndarray | None = None, max_iter: int = 50, tol: float = 1e-12,
           max_sweeps: int = 100000) -> BoxQPResult:
    """Minimise 1/2 x^T A x - b^T x on lo <= x <= up (A (n, n) sparse SPD, lo <= up;
    infinite bounds allowed) by the primal-dual active set method (module docstring),
    warm-started at ``x0`` (clipped to the box). Raises ValueError on an empty box."""
    A = sp.csr_matrix(A)
    b, lo, up = (np.asarray(v, float) for v in (b, lo, up))
    n = len(b)
    if np.any(lo > up):
        raise ValueError("box_qp: a lower bound exceeds its upper bound")
    dg = A.diagonal()
    if np.any(~(dg > 0)):
        raise ValueError("box_qp: A needs a positive diagonal (SPD)")
    fixed = lo == up
    x = np.clip(np.ones(n) if x0 is None else np.asarray(x0, float), lo, up)
    mu = b - A @ x
    seen: set[bytes] = set()
    prev: bytes | None = None
    # a component at its bound with a zero multiplier (to round-off) is degenerate: it may
    # be called active or inactive with the same x. Without a margin round-off flips it
    # from one step to the next and the sets never repeat (measured: a warm start at the
    # previous solution, where most components are such, ran into max_iter); with it
    # such components count as active.
    margin = 1e-12 * np.maximum(1.0, np.maximum(np.where(np.isfinite(up), np.abs(up), 0.0),
                                                np.where(np.isfinite(lo), np.abs(lo), 0.0)))
    for it in range(1, max_iter + 1):
        U = ((mu / dg + (x - up) > -margin) | fixed) & np.isfinite(up)
        L = (mu / dg + (x - lo) < margin) & ~U & np.isfinite(lo)
        key = np.packbits(U).tobytes() + np.packbits(L).tobytes()
        if key == prev or (it > 1 and kkt_residual(A, b, lo, up, x) <= tol):
            # the sets repeat (KKT holds) or KKT holds to ``tol``: x is within tol of
            # its box, clipping it makes the bounds exact
            x = np.clip(x, lo, up)
            return BoxQPResult(x, b - A @ x, it - 1, 0, kkt_residual(A, b, lo, up, x))
        if key in seen:  # a cycle (no M-matrix): finish with the monotone method
            log.info("box_qp: active sets cycle after %d steps; projected Gauss-Seidel", it)
            break
        seen.add(key)
        prev = key
        x = np.where(U, up, np.where(L, lo, x))
        inactive = np.nonzero(~(U | L))[0]
        if len(inactive):
            act = np.nonzero(U | L)[0]
            Ai = A[inactive]  # the free rows, sliced once
            rhs = b[inactive] - Ai[:, act] @ x[act]
            x[inactive] = solve_spd(Ai[:, inactive].tocsc(), rhs)
        mu = b - A @ x
        mu[inactive] = 0.0
        if not np.all(np.isfinite(x)):
            raise FloatingPointError("box_qp: the reduced system is singular")
    else:
        log.info("box_qp: no active-set convergence in %d steps; projected Gauss-Seidel",
                 max_iter)
    x = np.clip(x, lo, up)
    return _projected_gauss_seidel(A, b, lo, up, x, tol, max_sweeps, max_iter)


def _projected_gauss_seidel(A: sp.csr_matrix, b: np.ndarray, lo: np.ndarray,
                            up: np.ndarray, x: np.ndarray, tol: float, max_sweeps: int,
                            iterations: int) -> BoxQPResult:
    """The fallback: Gauss-Seidel sweeps, each component projected on its bounds (exact
    minimisation along each coordinate, so the energy never increases), until the KKT
    residual is <= tol. Raises RuntimeError if ``max_sweeps`` do not do."""
    indptr, indices, data = A.indptr, A.indices, A.data
    dg = A.diagonal()
    n = len(b)
    for sweep in range(1, max_sweeps + 1):
        for i in range(n):
            s = b[i]
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                if j != i:
                    s -= data[k] * x[j]
            x[i] = min(max(s / dg[i], lo[i]), up[i])
        res = kkt_residual(A, b, lo, up, x)
        if res <= tol:
            return BoxQPResult(x, b - A @ x, iterations, sweep, res)
    raise RuntimeError(f"box_qp: projected Gauss-Seidel not converged in {max_sweeps} "
                       f"sweeps (KKT residual {res:.3g})")
