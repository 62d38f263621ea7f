"""Linear solvers: both back-ends solve symmetric indefinite systems to round-off."""

import os

import numpy as np
import pytest
import scipy.sparse as sp

from gelshell.linsolve import available_solvers, make_solver


def _indefinite(n: int = 300, seed: int = 0) -> sp.csr_matrix:
    """A 2D Laplacian-like SPD matrix shifted to be indefinite (symmetric)."""
    rng = np.random.default_rng(seed)
    main = 4.0 + rng.uniform(0, 0.1, n)
    A = sp.diags([main, -np.ones(n - 1), -np.ones(n - 1), -np.ones(n - 17), -np.ones(n - 17)],
                 [0, 1, -1, 17, -17], format="csr")
    return (A - 2.5 * sp.identity(n)).tocsr()


@pytest.mark.parametrize("name", available_solvers())
def test_solves_indefinite_system(name):
    A = _indefinite()
    x = np.random.default_rng(1).normal(size=A.shape[0])
    b = A @ x
    fac = make_solver(name).factorize(A)
    np.testing.assert_allclose(fac.solve(b), x, rtol=1e-10, atol=1e-10)
    B = np.column_stack([b, 2 * b])
    np.testing.assert_allclose(fac.solve(B)[:, 1], 2 * x, rtol=1e-10, atol=1e-10)


def test_pardiso_inertia_counts_negative_eigenvalues():
    if "pardiso" not in available_solvers():
        pytest.skip("pypardiso not available on this platform")
    A = _indefinite(200)
    ev = np.linalg.eigvalsh(A.toarray())
    pos, neg = make_solver("pardiso").factorize(A).inertia
    assert (pos, neg) == (int((ev > 0).sum()), int((ev < 0).sum()))
    assert neg > 0


def test_unknown_solver_name():
    with pytest.raises(ValueError, match="unknown linear solver 'mumps'"):
        make_solver("mumps")


def test_pardiso_threads_from_the_environment(monkeypatch):
    from gelshell.linsolve import pardiso_threads

    monkeypatch.delenv("GELSHELL_PARDISO_THREADS", raising=False)
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    assert pardiso_threads() == 1
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    assert pardiso_threads() == 3
    monkeypatch.setenv("GELSHELL_PARDISO_THREADS", "2")
    assert pardiso_threads() == 2
    monkeypatch.setenv("GELSHELL_PARDISO_THREADS", "two")
    with pytest.raises(ValueError, match="GELSHELL_PARDISO_THREADS = 'two'"):
        pardiso_threads()
    monkeypatch.setenv("GELSHELL_PARDISO_THREADS", "0")
    with pytest.raises(ValueError, match="positive integer"):
        pardiso_threads()


def test_pardiso_solver_applies_its_thread_count(monkeypatch):
    """The count reaches MKL itself (read back from the library, not from our return)."""
    if "pardiso" not in available_solvers():
        pytest.skip("pypardiso not available on this platform")
    for n in (2, 1):
        monkeypatch.setenv("GELSHELL_PARDISO_THREADS", str(n))
        solver = make_solver("pardiso")
        lib = getattr(solver._handle, "libmkl", None)  # noqa: SLF001
        if lib is None or not hasattr(lib, "MKL_Get_Max_Threads"):
            pytest.skip("this MKL does not expose its thread count")
        assert int(lib.MKL_Get_Max_Threads()) == n
        assert solver.threads == n


def test_pardiso_refactorises_a_same_pattern_matrix_correctly():
    """The symbolic analysis is reused while the pattern stays: each new matrix (same
    pattern, new values, changed inertia) and a matrix of another pattern solve to
    round-off and report their own inertia."""
    if "pardiso" not in available_solvers():
        pytest.skip("pypardiso not available on this platform")
    solver = make_solver("pardiso")
    rng = np.random.default_rng(3)
    base = _indefinite(200)
    for shift in (0.0, 1.0, -1.5, 2.5):
        A = (base + shift * sp.identity(200)).tocsr()
        x = rng.normal(size=200)
        fac = solver.factorize(A)
        np.testing.assert_allclose(fac.solve(A @ x), x, rtol=1e-9, atol=1e-9)
        ev = np.linalg.eigvalsh(A.toarray())
        assert fac.inertia == (int((ev > 0).sum()), int((ev < 0).sum()))
    other = _indefinite(150, seed=5)
    x = rng.normal(size=150)
    np.testing.assert_allclose(solver.factorize(other).solve(other @ x), x, rtol=1e-9,
                               atol=1e-9)
    A = (base + 0.5 * sp.identity(200)).tocsr()  # back to the first pattern
    x = rng.normal(size=200)
    np.testing.assert_allclose(solver.factorize(A).solve(A @ x), x, rtol=1e-9, atol=1e-9)


def test_pardiso_survives_a_failed_factorisation():
    """A factorisation that fails after PARDISO freed its memory (pypardiso raises on an
    empty row) must not leave the old pattern's analysis marked as valid: the next
    factorisation of that pattern used to run phase 22 on freed memory, and MKL killed the
    process (SIGSEGV). Run in a subprocess, so that a regression fails this test instead
    of killing the test run."""
    import subprocess
    import sys

    if "pardiso" not in available_solvers():
        pytest.skip("pardiso not installed")
    script = """
import numpy as np, scipy.sparse as sp
from gelshell.linsolve import PardisoSolver
n = 50
A = sp.random(n, n, density=0.1, random_state=1)
A = sp.csr_matrix(A + A.T + 10 * sp.eye(n))
s = PardisoSolver()
s.factorize(A)
B = A.tolil(); B[n - 1, :] = 0; B[:, n - 1] = 0
B = sp.csr_matrix(B); B.eliminate_zeros()
try:
    s.factorize(B)
except Exception:
    pass
else:
    raise SystemExit("the matrix with an empty row was factorised")
x = s.factorize(A).solve(np.ones(n))
assert np.linalg.norm(A @ x - 1) < 1e-10
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])


def test_the_mkl_library_is_looked_up_once_per_process(monkeypatch):
    """After one PARDISO handle, PYPARDISO_MKL_RT names the library that handle loaded, so
    later handles (and child processes) skip pypardiso's recursive search; a user's own
    setting is kept."""
    pytest.importorskip("pypardiso")
    from gelshell.linsolve import pardiso_handle

    monkeypatch.delenv("PYPARDISO_MKL_RT", raising=False)
    first = pardiso_handle(-2)
    assert os.environ["PYPARDISO_MKL_RT"] == first.libmkl._name
    second = pardiso_handle(11)
    assert second.libmkl._name == first.libmkl._name
    own = os.path.join(os.path.dirname(first.libmkl._name), ".",
                       os.path.basename(first.libmkl._name))  # the same file, spelt otherwise
    monkeypatch.setenv("PYPARDISO_MKL_RT", own)
    assert pardiso_handle(-2).libmkl._name == own
    assert os.environ["PYPARDISO_MKL_RT"] == own


def test_pardiso_solve_phase_matches_pypardiso_and_a_stale_factor_stays_right():
    """A factor of the solver's latest factorisation solves by PARDISO's solve phase
    alone: the same bits as pypardiso's checked ``solve``. Factors made before another
    factorisation of the same solver still solve their own matrices, in any order (each
    is factorised again when needed)."""
    if "pardiso" not in available_solvers():
        pytest.skip("pypardiso not available on this platform")
    solver = make_solver("pardiso")
    A = _indefinite(250)
    B = (A + sp.diags(np.linspace(0.0, 0.3, A.shape[0]))).tocsr()
    x = np.random.default_rng(2).normal(size=A.shape[0])
    fa = solver.factorize(A)
    fast = fa.solve(A @ x)
    slow = solver._handle.solve(fa._A, A @ x)  # noqa: SLF001 - pypardiso's own path
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_allclose(fast, x, rtol=1e-10, atol=1e-10)
    fb = solver.factorize(B)  # the handle now holds B's factors
    for fac, M in ((fa, A), (fb, B), (fb, B), (fa, A), (fb, B)):
        np.testing.assert_allclose(fac.solve(M @ x), x, rtol=1e-10, atol=1e-10)
    with pytest.raises(ValueError, match="right-hand side of shape"):
        fb.solve(np.ones(3))


def test_pardiso_refines_a_solve_only_after_perturbed_pivots():
    """refinement = 0 (iparm(8)): no iterative refinement step (iparm(7) counts those
    made) when no pivot was perturbed, and the solution is still right to round-off;
    MKL's default (2, refinement None) makes two on every solve."""
    if "pardiso" not in available_solvers():
        pytest.skip("pypardiso not available on this platform")
    from gelshell.linsolve import PardisoSolver

    A = _indefinite(300)
    x = np.random.default_rng(4).normal(size=A.shape[0])
    solver = PardisoSolver()
    solver.refinement = 0
    fac = solver.factorize(A)
    np.testing.assert_allclose(fac.solve(A @ x), x, rtol=1e-10, atol=1e-10)
    assert solver._handle.iparm[13] == 0  # no perturbed pivot  # noqa: SLF001
    assert solver._handle.iparm[6] == 0  # noqa: SLF001
    default = make_solver("pardiso")
    assert default.refinement is None
    default.factorize(A).solve(A @ x)
    assert default._handle.iparm[6] == 2  # noqa: SLF001
