"""Sparse linear solvers behind one small interface.

Newton's tangent of a shell is symmetric but indefinite away from stable equilibria (and in
the reduced system of a constrained model), so the direct solvers are used in their
*symmetric indefinite* modes:

* ``"pardiso"``: Intel MKL PARDISO through pypardiso (matrix type -2, upper triangle, Bunch-
  Kaufman pivoting with perturbation): about 0.3 s to factorise and 0.03 s to solve the
  35k-DOF capsule system (docs/theory.md#kernels-and-linear-solvers). It also reports
  the inertia (numbers of positive/negative pivots), which tells a stable equilibrium from
  an unstable one.
* ``"superlu"``: SciPy's SuperLU with ``permc_spec="MMD_AT_PLUS_A"``, ``SymmetricMode`` and
  ``diag_pivot_thresh=0.1`` (1.6 s for the same system). SuperLU's default MMD ordering
  without these options took 275 s for a 60k-DOF shell system: never use it.

``make_solver("auto")`` picks PARDISO where pypardiso imports and works, SuperLU otherwise,
and logs the choice.

PARDISO's threads: MKL's default (one per core) busy-waits when the cores are shared with
other work, and the staggered fracture runs make hundreds of factorisations of mid-size
systems: on a shared 2-core machine one thread made a coarse run nearly twice as fast as
MKL's default (docs/seed_devices.md#changes-elsewhere-found-by-these-runs);
``benchmarks/pardiso_threads.py`` measures the factorisation alone. So PARDISO uses
``GELSHELL_PARDISO_THREADS`` threads if that is set, else ``MKL_NUM_THREADS`` if set, else 1.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.sparse as sp

log = logging.getLogger(__name__)

__all__ = ["Factorization", "LinearSolver", "make_solver", "available_solvers",
           "make_general_solver"]


class Factorization(Protocol):
    """A factorised matrix: ``solve(b)`` for (n,) or (n, k) right-hand sides."""

    def solve(self, b: np.ndarray) -> np.ndarray: ...

    @property
    def inertia(self) -> tuple[int, int] | None: ...


class LinearSolver(Protocol):
    name: str

    def factorize(self, A: sp.spmatrix) -> Factorization: ...


# ----------------------------------------------------------------------------- SuperLU
@dataclass
class _SuperLUFactor:
    lu: object

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self.lu.solve(np.asarray(b, float))  # type: ignore[attr-defined]

    @property
    def inertia(self) -> tuple[int, int] | None:
        return None


class SuperLUSolver:
    """SciPy SuperLU with the symmetric-mode options that make it usable for shells."""

    name = "superlu"

    def factorize(self, A: sp.spmatrix) -> _SuperLUFactor:
        from scipy.sparse.linalg import splu

        A = sp.csc_matrix(A)
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                  options={"SymmetricMode": True})
        return _SuperLUFactor(lu)


# ----------------------------------------------------------------------------- PARDISO
class _PardisoFactor:
    """The factors of ``A`` (as PARDISO stores it) made by ``owner``, a
    :class:`PardisoSolver`, valid while its handle has factorised nothing else since
    (``generation`` counts the owner's factorisations).

    Why the generation: while it is the owner's, :meth:`solve` runs PARDISO's solve phase
    (33) at once. pypardiso's own ``solve`` first checks A (sorted indices, empty rows) and
    compares it entry by entry with the matrix it factorised last (0.2 of 4.2 ms CPU per
    solve of the coarse capsule's 6k-DOF tangent, docs/seed_devices.md, session 12), and
    it cannot tell which of two factors holds the handle's factors. A factor of an older
    generation has lost its factors to a later factorisation: it factorises its matrix
    again (through the owner, so that the owner's kept analysis and pattern stay
    consistent) and becomes the owner's current factor. (pypardiso's ``solve`` of an
    older matrix factorised it again too, but left the handle's record of the factorised
    matrix at the later one, whose next solve then used the older matrix's factors.)"""

    def __init__(self, owner: "PardisoSolver", A: sp.csr_matrix, generation: int) -> None:
        self._owner = owner
        self._A = A
        self._generation = generation
        it = owner._handle.iparm  # type: ignore[attr-defined]
        self._inertia = (int(it[21]), int(it[22]))  # iparm(22), iparm(23): +/- pivots

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        if b.shape[:1] != (self._A.shape[0],):
            raise ValueError(f"right-hand side of shape {b.shape} for a matrix of "
                             f"{self._A.shape[0]} rows")
        if self._owner.generation != self._generation:
            log.debug("PARDISO: factorising a stale factor's matrix again")
            self._generation = self._owner.factorize(self._A)._generation  # noqa: SLF001
        h = self._owner._handle  # noqa: SLF001
        h.set_phase(33)
        x = h._call_pardiso(self._A, np.asfortranarray(b))  # noqa: SLF001
        return np.asarray(x).reshape(b.shape)

    @property
    def inertia(self) -> tuple[int, int] | None:
        return self._inertia


def pardiso_handle(mtype: int):  # -> pypardiso.PyPardisoSolver
    """A new pypardiso handle of matrix type ``mtype``, the MKL library looked up once per
    process. Why: unless ``PYPARDISO_MKL_RT`` names the library, pypardiso searches the
    environment's lib folders recursively for every handle (0.2-0.3 s of CPU in a
    pip-installed environment, where the loader does not know MKL); every run, static solve
    and sweep task makes handles. After the first handle the library it loaded is put into
    ``PYPARDISO_MKL_RT`` (unless the user set it), so later handles, and child processes
    such as Dask workers, load the same file without the search."""
    import pypardiso

    handle = pypardiso.PyPardisoSolver(mtype=mtype)
    path = getattr(getattr(handle, "libmkl", None), "_name", None)
    if path and "PYPARDISO_MKL_RT" not in os.environ:
        os.environ["PYPARDISO_MKL_RT"] = path
    return handle


class PardisoSolver:
    """MKL PARDISO (pypardiso), real symmetric indefinite (mtype -2).

    One PyPardisoSolver handle is kept per solver object (made by :func:`pardiso_handle`:
    the first handle of a process looks up the MKL library, ~0.2-0.3 s).
    A new ``factorize`` releases the previous factors, so a factor object is valid until
    the next ``factorize`` of the same solver (the Newton loop holds one at a time).
    """

    name = "pardiso"
    mtype = -2  # real symmetric indefinite; the general solver below uses 11
    #: PARDISO's iparm(8), the iterative refinement steps of a solve, set after each
    #: factorisation (pypardiso lets PARDISO fill in MKL's defaults at the first one);
    #: None keeps MKL's default for the symmetric indefinite type, 2, which refines every
    #: solve: three solves and two products with A instead of one. 0 refines (two steps)
    #: only when the factorisation perturbed pivots: a solve of the coarse capsule's
    #: 6k-DOF tangent 3.4x faster (1.3 against 4.4 ms CPU), solutions different by 4e-14
    #: relative (residual 3e-14 against 2e-14). Not the default: that round-off changes
    #: the notched plate's path at the level of the staggered tolerances from its fifth
    #: step on (force +3e-4 relative there; peak force +0.17 %, dissipated energy -1.6 %,
    #: 86 instead of 99 cracked vertices where the run stops inside the running crack),
    #: while the coarse glued capsule keeps every count with differences at round-off
    #: (docs/seed_devices.md, session 12). The general solver keeps MKL's default too.
    refinement: int | None = None

    def __init__(self) -> None:
        import pypardiso  # noqa: F401  (ImportError -> caller falls back)

        self._handle = pardiso_handle(self.mtype)
        self._handle.set_statistical_info_off()
        # (shape, indptr, indices) of the analysed pattern; None before the first factorize
        self._pattern: tuple[tuple[int, int], np.ndarray, np.ndarray] | None = None
        self._triu: tuple | None = None  # (shape, indptr, indices, mask, upper idx, ptr)
        self.threads = set_pardiso_threads(self._handle, pardiso_threads())
        self.generation = 0  # factorisations made (a factor is valid while it is the last)

    def factorize(self, A: sp.spmatrix) -> _PardisoFactor:
        """Factorise A (its upper triangle). The symbolic analysis (fill-reducing ordering,
        PARDISO phase 11) is kept while the sparsity pattern stays the same, and only the
        numerical factorisation (phase 22) is redone: in a Newton or staggered loop the
        pattern never changes, and the analysis is about half of a full factorisation of a
        shell tangent (``benchmarks/pardiso_threads.py``: the refactorisation takes 0.5-0.65
        of a full factorisation of a 33k-DOF capsule tangent)."""
        h = self._handle
        upper = self._stored(A)
        pat = self._pattern
        same = (pat is not None and upper.shape == pat[0] and upper.nnz == len(pat[2])
                and np.array_equal(upper.indptr, pat[1])
                and np.array_equal(upper.indices, pat[2]))
        # forget the analysed pattern until this factorisation has succeeded: a failure
        # after PARDISO's memory was freed (pypardiso raises on an empty row, say) must not
        # leave a pattern whose analysis is gone, or the next phase 22 runs on freed
        # memory and MKL segfaults (seen: a run killed by SIGSEGV in libmkl_core)
        self._pattern = None
        if same:
            h.set_phase(22)
            h._call_pardiso(upper, np.zeros((upper.shape[0], 1)))  # noqa: SLF001
            # what pypardiso's own factorize records, so that solve() runs phase 33 only
            h.factorized_A = (h._hash_csr_matrix(upper)  # noqa: SLF001
                              if upper.nnz > h.size_limit_storage else upper.copy())
        else:
            if pat is not None:
                h.free_memory(everything=True)
            h.factorize(upper)  # phase 12: analysis + numerical factorisation
        self._pattern = (upper.shape, upper.indptr.copy(), upper.indices.copy())
        if self.refinement is not None:
            h.iparm[7] = self.refinement  # iparm(8), read by the solve phase
        self.generation += 1
        return self._factor(self, upper, self.generation)

    def _stored(self, A: sp.spmatrix) -> sp.csr_matrix:
        """The part of A that PARDISO reads: the upper triangle (CSR, sorted indices)."""
        return self._upper(A)

    @staticmethod
    def _factor(owner: "PardisoSolver", stored: sp.csr_matrix,
                generation: int) -> "_PardisoFactor":
        return _PardisoFactor(owner, stored, generation)

    def _upper(self, A: sp.spmatrix) -> sp.csr_matrix:
        """The upper triangle of A as sorted CSR. For a CSR A with the pattern of the
        previous call (every Newton iteration) only its data is selected through a
        cached mask: sp.triu rebuilds the structure each time (15 ms at 33k DOFs)."""
        c = self._triu
        if (c is not None and sp.isspmatrix_csr(A) and A.shape == c[0]
                and A.nnz == len(c[3])
                and ((A.indptr is c[1] and A.indices is c[2])
                     or (np.array_equal(A.indptr, c[1]) and np.array_equal(A.indices, c[2])))):
            return sp.csr_matrix((A.data[c[3]], c[4], c[5]), shape=A.shape)
        A = sp.csr_matrix(A)
        if not A.has_sorted_indices:
            A = A.sorted_indices()
        rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
        mask = A.indices >= rows
        upper = sp.csr_matrix((A.data[mask], A.indices[mask], np.concatenate(
            [[0], np.cumsum(np.bincount(rows[mask], minlength=A.shape[0]))])),
            shape=A.shape)
        self._triu = (A.shape, A.indptr, A.indices, mask, upper.indices, upper.indptr)
        return upper


def pardiso_threads() -> int:
    """Threads for PARDISO: ``GELSHELL_PARDISO_THREADS``, else ``MKL_NUM_THREADS``, else 1
    (see the module docstring)."""
    for var in ("GELSHELL_PARDISO_THREADS", "MKL_NUM_THREADS"):
        text = os.environ.get(var, "").strip()
        if text:
            try:
                n = int(text)
            except ValueError:
                raise ValueError(f"{var} = {text!r}: expected a positive integer") from None
            if n < 1:
                raise ValueError(f"{var} = {n}: expected a positive integer")
            return n
    return 1


def set_pardiso_threads(handle: object, n: int) -> int:
    """Set MKL's thread count through the library pypardiso loaded; returns the count MKL
    reports afterwards (or n if the library does not expose the call)."""
    import ctypes

    lib = getattr(handle, "libmkl", None)
    try:
        lib.MKL_Set_Num_Threads(ctypes.c_int(int(n)))  # type: ignore[union-attr]
        return int(lib.MKL_Get_Max_Threads())  # type: ignore[union-attr]
    except AttributeError:
        log.debug("MKL thread control not available; PARDISO uses MKL's default")
        return n


def available_solvers() -> list[str]:
    """Names of the solvers that work in this environment, best first."""
    names = []
    try:
        PardisoSolver()
        names.append("pardiso")
    except Exception:  # noqa: BLE001 - any failure to load MKL means "not available"
        pass
    names.append("superlu")
    return names


_CHOSEN: dict[str, str] = {}


def make_solver(name: str = "auto") -> LinearSolver:
    """A solver by name: ``"auto"`` (PARDISO if available, else SuperLU), ``"pardiso"``,
    ``"superlu"``. Raises ValueError for an unknown name, ImportError (naming the package)
    when PARDISO is asked for explicitly and cannot be loaded."""
    if name not in ("auto", "pardiso", "superlu"):
        raise ValueError(f"unknown linear solver {name!r}; use 'auto', 'pardiso' or 'superlu'")
    if name in ("auto", "pardiso"):
        try:
            solver: LinearSolver = PardisoSolver()
        except Exception as exc:  # noqa: BLE001
            if name == "pardiso":
                raise ImportError("the PARDISO solver needs pypardiso (and MKL): "
                                  "pip install pypardiso") from exc
            solver = SuperLUSolver()
            if _CHOSEN.get(name) != solver.name:
                log.info("linear solver: SciPy SuperLU (pypardiso unavailable: %s)", exc)
    else:
        solver = SuperLUSolver()
    if _CHOSEN.get(name) != solver.name:
        log.info("linear solver: %s", solver.name)
        _CHOSEN[name] = solver.name
    return solver


# ----------------------------------------------------------------------------- nonsymmetric
# The coupled (u, p) Jacobian of the monolithic fracture Newton is not symmetric (no single
# energy has the staggered equations as its gradient: docs/phasefield.md#5-the-monolithic-scheme),
# so it needs a general LU: PARDISO's real nonsymmetric mode (mtype 11: METIS ordering,
# maximum-weight matching and scaling, pivot perturbation) or SuperLU with partial
# pivoting. Neither reports an inertia.
class _GeneralPardisoFactor(_PardisoFactor):
    @property
    def inertia(self) -> tuple[int, int] | None:
        return None  # iparm(22/23) count pivot signs only for symmetric indefinite matrices


class GeneralPardisoSolver(PardisoSolver):
    """MKL PARDISO, real nonsymmetric (mtype 11), the full matrix in CSR; the symbolic
    analysis is kept while the pattern stays the same (as :class:`PardisoSolver`)."""

    name = "pardiso-general"
    mtype = 11
    refinement = None  # MKL's default (see PardisoSolver.refinement)

    def _stored(self, A: sp.spmatrix) -> sp.csr_matrix:
        full = sp.csr_matrix(A, dtype=float, copy=True)
        full.sum_duplicates()
        full.sort_indices()
        return full

    @staticmethod
    def _factor(owner: PardisoSolver, stored: sp.csr_matrix,
                generation: int) -> _PardisoFactor:
        return _GeneralPardisoFactor(owner, stored, generation)


class GeneralSuperLUSolver:
    """SciPy SuperLU for a general square matrix: COLAMD column ordering and partial
    pivoting (SuperLU's defaults for unsymmetric matrices)."""

    name = "superlu-general"

    def factorize(self, A: sp.spmatrix) -> _SuperLUFactor:
        from scipy.sparse.linalg import splu

        return _SuperLUFactor(splu(sp.csc_matrix(A, dtype=float), permc_spec="COLAMD"))


def make_general_solver(name: str = "auto") -> LinearSolver:
    """A solver for nonsymmetric matrices by the name of :func:`make_solver`: ``"auto"``
    (PARDISO mtype 11 where pypardiso works, else SuperLU), ``"pardiso"``, ``"superlu"``."""
    if name not in ("auto", "pardiso", "superlu"):
        raise ValueError(f"unknown linear solver {name!r}; use 'auto', 'pardiso' or 'superlu'")
    if name == "superlu":
        return GeneralSuperLUSolver()
    try:
        return GeneralPardisoSolver()
    except Exception as exc:  # noqa: BLE001
        if name == "pardiso":
            raise ImportError("the PARDISO solver needs pypardiso (and MKL): "
                              "pip install pypardiso") from exc
        log.info("nonsymmetric linear solver: SciPy SuperLU (pypardiso unavailable: %s)", exc)
        return GeneralSuperLUSolver()
