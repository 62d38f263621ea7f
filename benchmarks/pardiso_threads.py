"""PARDISO factorisation time on shell tangents: full vs. numerical-only, 1 vs. 2 threads.

    python benchmarks/pardiso_threads.py [--repeat 5] [--sizes 0.06 0.0208]

Mesh: the capsule eighth model (hydrogel, t = 0.02 R) with its symmetry planes; the reduced
tangent at a small random displacement. For 1 and 2 MKL threads
(``gelshell.linsolve.set_pardiso_threads``) prints the median over --repeat calls of a
full factorisation (analysis + numerical, what a new pattern costs) and of a
refactorisation of the same pattern with new values (what ``PardisoSolver.factorize`` does
inside a Newton or staggered loop), each followed by one solve. The library's default is
one thread (``gelshell.linsolve`` docstring); run this idle and while the machine is busy.
"""

from __future__ import annotations

import argparse
import statistics
import time



def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.06, 0.0208])
    args = ap.parse_args()
    from assembly_solve import capsule_model  # the same model (this folder is on sys.path)
    from gelshell.linsolve import make_solver, set_pardiso_threads

    solver = make_solver("pardiso")
    print(f"{'size':>7s} {'DOFs':>7s} {'threads':>7s} {'full s':>7s} {'refactor s':>10s} "
          f"{'ratio':>6s}")
    for h in args.sizes:
        _, amap, model, u = capsule_model(h)
        _, g, K = model.energy_gradient_hessian(u)
        A, b = amap.reduce_matrix(K), amap.reduce_vector(g)
        for n in (1, 2):
            set_pardiso_threads(solver._handle, n)  # noqa: SLF001 - the benchmark's subject
            full, refac = [], []
            for k in range(args.repeat):
                solver._pattern = None  # noqa: SLF001 - force the analysis
                t0 = time.perf_counter()
                solver.factorize(A).solve(b)
                full.append(time.perf_counter() - t0)
                A2 = A.copy()
                A2.data *= 1.0 + 1e-3 * (k + 1)
                t0 = time.perf_counter()
                solver.factorize(A2).solve(b)
                refac.append(time.perf_counter() - t0)
            f, r = statistics.median(full), statistics.median(refac)
            print(f"{h:7.4f} {A.shape[0]:7d} {n:7d} {f:7.3f} {r:10.3f} {r / f:6.2f}")

if __name__ == "__main__":
    main()
