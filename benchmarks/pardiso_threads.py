"""PARDISO factorisation time against MKL's thread count, on shell tangents.

    python benchmarks/pardiso_threads.py [--repeat 5] [--sizes 0.06 0.0208]

Mesh: the capsule eighth model (hydrogel, t = 0.02 R) with its symmetry planes; the reduced
tangent at a small random displacement. Prints the median over --repeat factor+solve calls
for 1 and 2 threads (``gelshell.linsolve.set_pardiso_threads``) and their ratio. The
library's default is one thread (``gelshell.linsolve`` docstring); run this with the machine
idle and again while it is busy to see why.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.06, 0.0208])
    args = ap.parse_args()
    from gelshell.bcs import Symmetry, build_constraints
    from gelshell.geometry.capsule import capsule
    from gelshell.linsolve import make_solver, set_pardiso_threads
    from gelshell.materials import Hydrogel
    from gelshell.shell.model import Section, ShellModel

    solver = make_solver("pardiso")
    print(f"{'size':>7s} {'DOFs':>7s} {'1 thread s':>10s} {'2 threads s':>11s} "
          f"{'2 / 1':>6s}")
    for h in args.sizes:
        mesh = capsule("eighth", size=h)
        bcs = [Symmetry("sym_x", (1, 0, 0)), Symmetry("sym_y", (0, 1, 0)),
               Symmetry("sym_z", (0, 0, 1))]
        mirror, amap = build_constraints(mesh, bcs)
        model = ShellModel(mesh, Section(0.02, Hydrogel()), mirror_edges=mirror)
        u = amap.expand(1e-3 * np.random.default_rng(0).normal(size=amap.n_free), 0.0)
        _, g, K = model.energy_gradient_hessian(u)
        A, b = amap.reduce_matrix(K), amap.reduce_vector(g)
        med = {}
        for n in (1, 2):
            set_pardiso_threads(solver._handle, n)  # noqa: SLF001 - the benchmark's subject
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                solver.factorize(A).solve(b)
                times.append(time.perf_counter() - t0)
            med[n] = statistics.median(times)
        print(f"{h:7.4f} {A.shape[0]:7d} {med[1]:10.3f} {med[2]:11.3f} "
              f"{med[2] / med[1]:6.2f}")


if __name__ == "__main__":
    main()
