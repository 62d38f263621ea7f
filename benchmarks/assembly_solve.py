"""Assembly and linear-solve time per Newton iteration for three mesh sizes.

    python benchmarks/assembly_solve.py [--repeat 3]

Mesh: the capsule eighth model (hydrogel, t = 0.02 R, 4 thickness points) at three sizes,
symmetry planes on its cuts. Prints DOFs, the JAX compile time (first call, cached on disk
when GELSHELL_JAX_CACHE is set), and the median over --repeat runs of: element kernels +
assembly of energy/gradient/Hessian, reduction to the constrained system, factorisation and
solve with the default solver. The machines are shared and noisy: read ratios, not digits.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def capsule_model(h: float):
    """(mesh, affine map, ShellModel, u (n_dof,)) of the benchmark: the capsule eighth at
    element size h, symmetry planes on its cuts, at a small random displacement."""
    from gelshell.bcs import Symmetry, build_constraints
    from gelshell.geometry.capsule import capsule
    from gelshell.materials import Hydrogel
    from gelshell.shell.model import Section, ShellModel

    mesh = capsule("eighth", size=h)
    bcs = [Symmetry("sym_x", (1, 0, 0)), Symmetry("sym_y", (0, 1, 0)),
           Symmetry("sym_z", (0, 0, 1))]
    mirror, amap = build_constraints(mesh, bcs)
    model = ShellModel(mesh, Section(0.02, Hydrogel()), mirror_edges=mirror)
    u = amap.expand(1e-3 * np.random.default_rng(0).normal(size=amap.n_free), 0.0)
    return mesh, amap, model, u


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.06, 0.035, 0.0208])
    args = ap.parse_args()
    from gelshell.linsolve import make_solver

    solver = make_solver("auto")
    print(f"linear solver: {solver.name}")
    print(f"{'size':>7s} {'triangles':>9s} {'DOFs':>7s} {'compile s':>9s} {'assembly s':>10s} "
          f"{'reduce s':>8s} {'factor+solve s':>14s}")
    for h in args.sizes:
        mesh, amap, model, u = capsule_model(h)
        t0 = time.perf_counter()
        model.energy_gradient_hessian(u)
        compile_t = time.perf_counter() - t0
        ta, tr, ts = [], [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            _, g, K = model.energy_gradient_hessian(u)
            t1 = time.perf_counter()
            Kr = amap.reduce_matrix(K)
            r = amap.reduce_vector(g)
            t2 = time.perf_counter()
            solver.factorize(Kr).solve(r)
            t3 = time.perf_counter()
            ta.append(t1 - t0); tr.append(t2 - t1); ts.append(t3 - t2)
        print(f"{h:7.4f} {mesh.n_triangles:9d} {amap.n_free:7d} {compile_t:9.2f} "
              f"{statistics.median(ta):10.3f} {statistics.median(tr):8.3f} "
              f"{statistics.median(ts):14.3f}", flush=True)


if __name__ == "__main__":
    main()
