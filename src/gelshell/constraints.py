"""Linear constraints as one affine map ``u = T y + g(lam)``.

Every kinematic condition of a model — fixed or prescribed displacement components,
symmetry planes (normal displacement zero), held edge angles, ties of a slave surface to a
master surface — is a linear relation between DOFs. They all enter the solver the same way:
the full DOF vector ``u`` (n,) is an affine function of the independent unknowns ``y``
(n_free,) and of the load factor ``lam``,

    u = T y + g0 + lam * g1 (+ sum_j G_j phi_j(lam)),

so the reduced residual is ``T^T r`` and the reduced tangent ``T^T K T``. A dependent DOF is
eliminated exactly (no penalty, no Lagrange multiplier, so the reduced tangent keeps the
definiteness of the physical one).

:class:`ConstraintBuilder` collects relations ``u_d = sum_k c_k u_{m_k} + v0 + lam * v1`` and
resolves chains (a slave that depends on a DOF that is itself dependent) by substitution.

A prescribed value may also be a piecewise-linear function of the load factor (a sequence
of measured frames, :mod:`gelshell.bcs.field`): values at knots 0 < k_1 < ... < k_K, zero
at lam = 0, linear between knots and held beyond the last. It is written on the hat
functions phi_j of the union of all such knots (a piecewise-linear function on some of the
knots is exactly piecewise linear on their union), so chains resolve it like v0 and v1,
and ``g(lam)`` and its derivative stay a matrix-vector product. Without such values the map
is the affine one above, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .assembly import product_map

__all__ = ["AffineMap", "ConstraintBuilder", "ConstraintError"]


class ConstraintError(ValueError):
    """Contradictory or circular constraints, with the DOF that causes it."""


@dataclass(frozen=True, eq=False)
class AffineMap:
    """``u = T y + g0 + lam g1 + G^T phi(lam)``; T (n, n_free) CSR, g0 and g1 (n,); knots
    (K,) and G (K, n) the piecewise-linear part (module docstring; K = 0 without one)."""

    T: sp.csr_matrix
    g0: np.ndarray
    g1: np.ndarray
    free: np.ndarray  # (n_free,) the full-DOF index each reduced unknown stands for
    # relations (dependent DOF, master DOFs, coefficients), each listed before any relation
    # of its masters: the order in which forces on dependents pass down to their masters
    transfers: tuple[tuple[int, np.ndarray, np.ndarray], ...] = ()
    # what is derived from T once: reduce_matrix's linear map from K.data to
    # (T^T K T).data for K's pattern ("map"), |T|^T for reduce_abs ("abs_T") and T^T
    # for reduce_vector ("T_t")
    _reduction: dict = field(default_factory=dict, repr=False, compare=False)
    knots: np.ndarray = field(default_factory=lambda: np.zeros(0))
    G: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.T.shape[0])

    @property
    def n_free(self) -> int:
        return int(self.T.shape[1])

    def expand(self, y: np.ndarray, lam: float) -> np.ndarray:
        """Full DOF vector (n,) from reduced unknowns (n_free,) at load factor ``lam``."""
        return self.T @ y + self.g(lam)

    def g(self, lam: float) -> np.ndarray:
        """(n,) the prescribed part of u at load factor ``lam``."""
        out = self.g0 + lam * self.g1
        if self.G is not None:
            out = out + _hats(self.knots, lam) @ self.G
        return out

    def dg(self, lam: float) -> np.ndarray:
        """(n,) d g / d lam at ``lam`` (at a knot: the slope of the segment after it, the
        direction a load path goes on)."""
        if self.G is None:
            return self.g1
        return self.g1 + _hat_slopes(self.knots, lam) @ self.G

    def reduce(self, u: np.ndarray) -> np.ndarray:
        """Reduced unknowns of a full vector that satisfies the constraints."""
        return np.asarray(u)[self.free]

    def reduce_vector(self, r: np.ndarray) -> np.ndarray:
        """T^T r (n_free,) of a full vector r (n,) (T^T is built once: SciPy's ``.T``
        makes a new matrix on every call, ~10x the product itself)."""
        Tt = self._reduction.get("T_t")
        if Tt is None:
            Tt = self._reduction["T_t"] = self.T.T.tocsr()
        return Tt @ r

    def reduce_abs(self, v: np.ndarray) -> np.ndarray:
        """|T|^T v (n_free,) of a non-negative full vector v (n,): an upper bound of how
        entry-wise errors of v reach the reduced unknowns (|T|^T is built once)."""
        if "abs_T" not in self._reduction:
            self._reduction["abs_T"] = abs(self.T).T.tocsr()
        return self._reduction["abs_T"] @ v

    def reduce_matrix(self, K: sp.spmatrix) -> sp.csr_matrix:
        """T^T K T. For a CSR K the pattern of the product depends only on K's pattern,
        so the product is computed once as a sparse linear map from K.data to the
        reduced data and every later K of the same pattern (each Newton iteration's
        tangent) costs one sparse matrix-vector product instead of two sparse matrix
        products (docs/theory.md#kernels-and-linear-solvers)."""
        if not sp.isspmatrix_csr(K) or not K.has_sorted_indices:
            return (self.T.T @ K @ self.T).tocsr()
        red = self._reduction.get("map")
        if red is None or not _same_pattern(red[0], K):
            red = (K, *_reduction_map(self.T, K))
            self._reduction["map"] = red
        _, M, indices, indptr = red
        return sp.csr_matrix((M @ K.data, indices, indptr),
                             shape=(self.n_free, self.n_free), copy=False)

    def reactions(self, r: np.ndarray) -> np.ndarray:
        """Nodal forces (n,) with the residual of every related DOF passed on to its masters
        (virtual work: a dependent u_d = sum c_k u_k carries force r_d to u_k as c_k r_d).
        At fixed or prescribed DOFs this is the reaction of the support, including what a
        tied slave transmits through a fixed master; at free DOFs it vanishes at an
        equilibrium."""
        out = np.array(r, float)
        for d, masters, coeffs in self.transfers:
            out[masters] += coeffs * out[d]
            out[d] = 0.0
        return out

    @property
    def is_selection(self) -> bool:
        """True when T only selects DOFs (plain Dirichlet conditions)."""
        return bool(self.T.nnz == self.n_free and np.all(self.T.data == 1.0))


def _segment(knots: np.ndarray, lam: float) -> tuple[np.ndarray, int]:
    """(k, i): the knots with 0 prepended (K + 1,) and the segment [k_i, k_{i+1}) that
    holds ``lam`` (-1 before 0, K at or beyond the last knot)."""
    k = np.concatenate([[0.0], knots])
    return k, int(np.searchsorted(k, lam, side="right")) - 1


def _hats(knots: np.ndarray, lam: float) -> np.ndarray:
    """(K,) phi_j(lam): hat functions on 0 = k_0 < k_1 < ... < k_K (the zero knot's own hat
    left out: every value there is 0), the last one held at 1 beyond k_K. At most two are
    non-zero: those of the segment's ends."""
    k, i = _segment(knots, lam)
    out = np.zeros(len(knots))
    if i >= len(knots):
        out[-1] = 1.0
    elif i >= 0:
        t = (lam - k[i]) / (k[i + 1] - k[i])
        if i >= 1:
            out[i - 1] = 1.0 - t
        out[i] = t
    return out


def _hat_slopes(knots: np.ndarray, lam: float) -> np.ndarray:
    """(K,) d phi_j / d lam on the segment that starts at or contains ``lam``."""
    k, i = _segment(knots, lam)
    out = np.zeros(len(knots))
    if 0 <= i < len(k) - 1:
        h = k[i + 1] - k[i]
        if i >= 1:
            out[i - 1] = -1.0 / h
        out[i] = 1.0 / h
    return out


def _same_pattern(A: sp.csr_matrix, B: sp.csr_matrix) -> bool:
    if A.indices is B.indices and A.indptr is B.indptr:
        return True
    return (A.shape == B.shape and A.nnz == B.nnz and np.array_equal(A.indptr, B.indptr)
            and np.array_equal(A.indices, B.indices))


def _reduction_map(T: sp.csr_matrix, K: sp.csr_matrix
                   ) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """(M, indices, indptr) with (T^T K T).data = M @ K.data for every K of K's pattern:
    entry k = (i, j) of K contributes T_ia T_jb to the reduced entry (a, b)
    (:func:`gelshell.assembly.product_map`)."""
    nf = T.shape[1]
    rows = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
    r, c, M = product_map(T.T, rows, K.indices, T)
    indptr = np.zeros(nf + 1, np.int64)
    np.add.at(indptr, r + 1, 1)
    indptr = np.cumsum(indptr)
    dtype = np.int32 if max(len(r), nf) < 2 ** 31 - 1 else np.int64
    return M, c.astype(dtype), indptr.astype(dtype)


@dataclass
class ConstraintBuilder:
    """Collects linear DOF relations and builds the :class:`AffineMap`."""

    n: int
    _rel: dict[int, tuple[np.ndarray, np.ndarray, float, float]] = field(default_factory=dict)
    _origin: dict[int, str] = field(default_factory=dict)
    # dof -> (knots (K,), values (K,)): a piecewise-linear prescribed value (fix_path)
    _path: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def _check(self, dofs: np.ndarray) -> None:
        if dofs.size and (dofs.min() < 0 or dofs.max() >= self.n):
            raise ConstraintError(f"DOF index out of range 0..{self.n - 1}")

    def _add(self, d: int, masters: np.ndarray, coeffs: np.ndarray, v0: float, v1: float,
             what: str) -> None:
        if d in self._rel:
            old = self._rel[d]
            same = (d not in self._path and len(old[0]) == len(masters) == 0
                    and np.isclose(old[2], v0)
                    and np.isclose(old[3], v1))
            if not same:
                raise ConstraintError(f"DOF {d} is constrained twice: by {self._origin[d]} "
                                      f"and by {what}")
            return
        self._rel[d] = (masters, coeffs, float(v0), float(v1))
        self._origin[d] = what

    def fix(self, dofs: np.ndarray, value: float | np.ndarray = 0.0,
            scaled: float | np.ndarray = 0.0, what: str = "a fixed condition") -> None:
        """``u_d = value + lam * scaled`` for each DOF d (prescribed or fixed)."""
        dofs = np.atleast_1d(np.asarray(dofs, np.int64))
        self._check(dofs)
        v0 = np.broadcast_to(np.asarray(value, float), dofs.shape)
        v1 = np.broadcast_to(np.asarray(scaled, float), dofs.shape)
        empty_i, empty_c = np.zeros(0, np.int64), np.zeros(0)
        for d, a, b in zip(dofs.tolist(), v0.tolist(), v1.tolist()):
            self._add(d, empty_i, empty_c, a, b, what)

    def fix_path(self, dofs: np.ndarray, knots: np.ndarray, values: np.ndarray,
                 what: str = "a prescribed path") -> None:
        """``u_d = f_d(lam)`` for each DOF d, f_d piecewise linear through (0, 0) and
        (knots[j], values[j, i]) for d = dofs[i], held beyond the last knot (module
        docstring); knots (K,) increasing and > 0, values (K, len(dofs))."""
        dofs = np.atleast_1d(np.asarray(dofs, np.int64))
        self._check(dofs)
        knots = np.asarray(knots, float)
        values = np.asarray(values, float).reshape(len(knots), len(dofs))
        if not (len(knots) and knots[0] > 0 and np.all(np.diff(knots) > 0)):
            raise ConstraintError(f"{what}: the load factors of the frames must be > 0 and "
                                  f"increasing, got {knots.tolist()}")
        empty_i, empty_c = np.zeros(0, np.int64), np.zeros(0)
        for i, d in enumerate(dofs.tolist()):
            if d in self._rel:
                raise ConstraintError(f"DOF {d} is constrained twice: by "
                                      f"{self._origin[d]} and by {what}")
            self._add(d, empty_i, empty_c, 0.0, 0.0, what)
            self._path[d] = (knots, values[:, i])

    def relate(self, dof: int, masters: np.ndarray, coeffs: np.ndarray,
               what: str = "a linear relation") -> None:
        """``u_dof = sum_k coeffs[k] * u[masters[k]]``."""
        masters = np.asarray(masters, np.int64)
        coeffs = np.asarray(coeffs, float)
        self._check(np.append(masters, dof))
        if dof in masters.tolist():
            raise ConstraintError(f"DOF {dof} cannot depend on itself ({what})")
        if self._redundant(int(dof), masters, coeffs):
            return
        self._add(int(dof), masters, coeffs, 0.0, 0.0, what)

    def _redundant(self, dof: int, masters: np.ndarray, coeffs: np.ndarray) -> bool:
        """True when ``dof`` and all ``masters`` are already prescribed (no masters of their
        own) with values that satisfy u_dof = sum coeffs[k] u_masters[k] at every load
        factor: the relation adds nothing (e.g. a symmetry cut's pair both held at 0)."""
        rels = [self._rel.get(d) for d in [dof, *masters.tolist()]]
        if any(d in self._path for d in [dof, *masters.tolist()]):
            return False
        if any(r is None or len(r[0]) for r in rels):
            return False
        (_, _, a0, a1), rest = rels[0], rels[1:]  # type: ignore[misc]
        b0 = sum(c * r[2] for c, r in zip(coeffs, rest))  # type: ignore[index]
        b1 = sum(c * r[3] for c, r in zip(coeffs, rest))  # type: ignore[index]
        return bool(np.isclose(a0, b0) and np.isclose(a1, b1))

    def build(self) -> AffineMap:
        """Resolve chains and return the affine map (ConstraintError on a cycle)."""
        dependent = np.zeros(self.n, bool)
        dependent[list(self._rel)] = True
        free = np.nonzero(~dependent)[0]
        col_of = np.full(self.n, -1, np.int64)
        col_of[free] = np.arange(len(free))
        resolved: dict[int, tuple[dict[int, float], float, float]] = {}
        finished: list[int] = []  # relations with masters, masters' relations first
        # the piecewise-linear values on the union of all knots (module docstring)
        knots = np.unique(np.concatenate([k for k, _ in self._path.values()])) \
            if self._path else np.zeros(0)
        zero = np.zeros(len(knots))
        path = {d: np.interp(knots, np.concatenate([[0.0], k]), np.concatenate([[0.0], v]))
                for d, (k, v) in self._path.items()}
        g2: dict[int, np.ndarray] = {}

        def resolve(d: int, stack: tuple[int, ...]) -> tuple[dict[int, float], float, float]:
            if d in resolved:
                return resolved[d]
            if d in stack:
                raise ConstraintError(f"circular constraints through DOF {d} "
                                      f"({self._origin[d]})")
            masters, coeffs, v0, v1 = self._rel[d]
            row: dict[int, float] = {}
            g0, g1 = v0, v1
            p2 = path.get(d, zero)
            for mm, cc in zip(masters.tolist(), coeffs.tolist()):
                if dependent[mm]:
                    sub, s0, s1 = resolve(mm, stack + (d,))
                    for k, v in sub.items():
                        row[k] = row.get(k, 0.0) + cc * v
                    g0 += cc * s0
                    g1 += cc * s1
                    if mm in g2:
                        p2 = p2 + cc * g2[mm]
                else:
                    row[mm] = row.get(mm, 0.0) + cc
            resolved[d] = (row, g0, g1)
            if p2 is not zero and len(knots):
                g2[d] = p2
            if len(masters):
                finished.append(d)
            return resolved[d]

        rows = [free]
        cols = [np.arange(len(free))]
        vals = [np.ones(len(free))]
        g0 = np.zeros(self.n)
        g1 = np.zeros(self.n)
        for d in self._rel:
            row, a, b = resolve(d, ())
            g0[d], g1[d] = a, b
            if row:
                ks = np.fromiter(row.keys(), np.int64)
                rows.append(np.full(len(ks), d))
                cols.append(col_of[ks])
                vals.append(np.fromiter(row.values(), float))
        T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.n, len(free)))
        T.sum_duplicates()
        T.eliminate_zeros()
        transfers = tuple((d, self._rel[d][0], self._rel[d][1]) for d in reversed(finished))
        G = None
        if len(knots):
            G = np.zeros((len(knots), self.n))
            for d, v in g2.items():
                G[:, d] = v
        return AffineMap(T=T, g0=g0, g1=g1, free=free, transfers=transfers, knots=knots, G=G)
