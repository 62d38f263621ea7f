"""Assembly of element vectors and matrices into global arrays.

The sparsity pattern depends only on the element-to-DOF map, so it is computed once per
mesh (:class:`SparsePattern`); each Newton iteration then only scatters element values into
the CSR data array with one ``np.bincount`` — no COO sorting, no duplicate summation by
SciPy, no Python loop over elements (scikit-fem's "assembly as a pure function" idea with a
cached pattern).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

__all__ = ["SparsePattern", "assemble_vector", "product_map"]


@dataclass(frozen=True, eq=False)
class SparsePattern:
    """CSR structure of ``sum_e P_e^T K_e P_e`` for an element DOF map.

    Attributes
    ----------
    n : number of global DOFs
    indptr, indices : CSR structure (sorted column indices)
    scatter : (m * k * k,) position in the CSR data array of every element-matrix entry
    """

    n: int
    indptr: np.ndarray
    indices: np.ndarray
    scatter: np.ndarray

    @classmethod
    def from_dofs(cls, element_dofs: np.ndarray, n: int) -> "SparsePattern":
        """Pattern for ``element_dofs`` (m, k) int with global DOFs in 0..n-1."""
        dofs = np.asarray(element_dofs, np.int64)
        m, k = dofs.shape
        rows = np.repeat(dofs, k, axis=1).reshape(-1)
        cols = np.tile(dofs, (1, k)).reshape(-1)
        key = rows * n + cols
        uniq, inverse = np.unique(key, return_inverse=True)
        r, c = uniq // n, uniq % n
        indptr = np.zeros(n + 1, np.int64)
        np.add.at(indptr, r + 1, 1)
        indptr = np.cumsum(indptr)
        return cls(n=n, indptr=indptr, indices=c.astype(np.int64),
                   scatter=inverse.reshape(-1).astype(np.int64))

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    def matrix(self, element_matrices: np.ndarray) -> sp.csr_matrix:
        """Assemble (m, k, k) element matrices into an (n, n) CSR matrix."""
        data = np.bincount(self.scatter, weights=np.asarray(element_matrices).reshape(-1),
                           minlength=self.nnz)
        return self.csr(data)

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        """The (n, n) CSR matrix of this pattern with values ``data`` (nnz,) (not copied).

        The index arrays are shared by every matrix of the pattern, in the index dtype
        SciPy would pick (int32 below 2^31): SciPy otherwise scans and downcasts them on
        every construction."""
        indices, indptr = self._index_arrays
        return sp.csr_matrix((data, indices, indptr), shape=(self.n, self.n), copy=False)

    @cached_property
    def _index_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        dtype = np.int32 if max(self.nnz, self.n) < 2 ** 31 - 1 else np.int64
        return self.indices.astype(dtype), self.indptr.astype(dtype)


def assemble_vector(element_dofs: np.ndarray, element_vectors: np.ndarray, n: int) -> np.ndarray:
    """Sum (m, k) element vectors into an (n,) global vector through (m, k) DOF indices."""
    return np.bincount(np.asarray(element_dofs).reshape(-1),
                       weights=np.asarray(element_vectors).reshape(-1), minlength=n)


def product_map(L: sp.spmatrix, rows: np.ndarray, cols: np.ndarray, R: sp.spmatrix
                ) -> tuple[np.ndarray, np.ndarray, sp.csr_matrix]:
    """The sparse product L V R as a linear map of V's values, for a V whose structure
    is fixed: entries v_k at (rows[k], cols[k]) (k < K; repeated positions are summed).

    Returns (out_rows, out_cols, M): the entries of L V R are ``M @ v`` at (out_rows,
    out_cols) (unique positions in row-major order; M is (n_out, K) CSR). Every entry
    L_ia R_bj of every v_k at (a, b) is kept, zero or not, so the structure does not
    depend on the values.

    Why: a Newton iteration that assembles T^T K T or a coupled Jacobian from the same
    structures every time pays SciPy's sparse products (index checks, symbolic passes,
    sorting) on every call, a cost that does not shrink with the mesh; with the map built
    once a call is one sparse matrix-vector product."""
    L, R = sp.csc_matrix(L), sp.csr_matrix(R)
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)

    def expand(ptr: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions in the index/data arrays, owner) of every stored entry of the lines
        ``at``: line at[j] contributes ptr[at[j]]..ptr[at[j] + 1] - 1, each owned by j."""
        cnt = ptr[at + 1] - ptr[at]
        owner = np.repeat(np.arange(len(at)), cnt)
        start = np.repeat(ptr[at] - (np.cumsum(cnt) - cnt), cnt)
        return start + np.arange(len(owner)), owner

    pos_l, k1 = expand(L.indptr.astype(np.int64), rows)  # column a of L
    i, cl = L.indices[pos_l].astype(np.int64), L.data[pos_l]
    pos_r, own2 = expand(R.indptr.astype(np.int64), cols[k1])  # row b of R
    j = R.indices[pos_r].astype(np.int64)
    coef = cl[own2] * R.data[pos_r]
    n_cols = R.shape[1]
    uniq, inv = np.unique(i[own2] * n_cols + j, return_inverse=True)
    M = sp.csr_matrix((coef, (inv.reshape(-1), k1[own2])), shape=(len(uniq), len(rows)))
    return uniq // n_cols, uniq % n_cols, M
