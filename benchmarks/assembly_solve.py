"""Assembly and linear-solve time per Newton iteration for three mesh sizes.

    python benchmarks/assembly_solve.py [--repeat 3]

Mesh: the capsule eighth model (hydrogel, t = 0.02 R, 4 thickness points) at three sizes,
symmetry planes on its cuts. Prints DOFs, the first-call time (JAX and numba compilation;
cached on disk when GELSHELL_JAX_CACHE is set and numba's cache is warm), and the median
over --repeat runs of: the tangent assembly (energy, gradient, Hessian into CSR) with the
new kernels (numba kinematics + JAX material, ``kernels="numba"``) and with the old JAX
chained-AD kernels (``kernels="jax"``) side by side, their ratio, the reduction to the
constrained system, and factorisation + solve with the default solver. Both kernels run
in one process, one after the other, on the same state. The machines are shared and
noisy: read ratios, not digits.

Then the rest of a modified-Newton iteration (docs/seed_devices.md, session 12: about
half of a staggered run's time): the energy of a line-search trial (``energy``), a
gradient (``energy_gradient``) and one back-substitution with the factorised tangent
(``solve``); ``iteration`` is their sum, what an iteration that reuses its tangent cost
with the energy-first line search (since session 12 an accepted full step evaluates the
gradient only: gradient + solve).
``--no-old`` skips the JAX chained-AD tangent (its compilation takes minutes at the
finest size); ``--cpu`` times CPU seconds of the process (all threads) instead of wall.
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


CLOCK = time.perf_counter


def _median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = CLOCK()
        fn()
        ts.append(CLOCK() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.06, 0.035, 0.0208])
    ap.add_argument("--no-old", action="store_true", help="skip the JAX chained-AD tangent")
    ap.add_argument("--cpu", action="store_true", help="CPU seconds instead of wall")
    args = ap.parse_args()
    global CLOCK
    if args.cpu:
        CLOCK = time.process_time
    import copy

    from gelshell.linsolve import make_solver

    solver = make_solver("auto")
    print(f"linear solver: {solver.name}")
    print(f"{'size':>7s} {'triangles':>9s} {'DOFs':>7s} {'first s':>7s} {'new s':>7s} "
          f"{'old s':>7s} {'old/new':>7s} {'reduce s':>8s} {'factor+solve s':>14s} "
          f"{'energy s':>8s} {'gradient s':>10s} {'solve s':>7s} {'iteration s':>11s}")
    for h in args.sizes:
        mesh, amap, model, u = capsule_model(h)
        old = copy.copy(model)  # the same model on the JAX chained-AD kernels
        old._fast = None
        old.kernels = "jax"
        t0 = time.perf_counter()
        _, g, K = model.energy_gradient_hessian(u)
        first = time.perf_counter() - t0
        if not args.no_old:
            old.energy_gradient_hessian(u)  # compile
        Kr = amap.reduce_matrix(K)  # builds the reduction map once
        solver.factorize(Kr)        # PARDISO's analysis, kept while the pattern stays
        t_new = _median_time(lambda: model.energy_gradient_hessian(u), args.repeat)
        t_old = (np.nan if args.no_old else
                 _median_time(lambda: old.energy_gradient_hessian(u), args.repeat))
        t_red = _median_time(lambda: (amap.reduce_matrix(K), amap.reduce_vector(g)),
                             args.repeat)
        r = amap.reduce_vector(g)
        t_fac = _median_time(lambda: solver.factorize(Kr).solve(r), args.repeat)
        fac = solver.factorize(Kr)
        model.energy(u)
        model.energy_gradient(u)  # compile the energy's and the gradient's kernels
        # a new u for every gradient (a Newton iterate is never where the last gradient
        # was: a model may keep the kinematics of the last gradient for the same u)
        us = iter([u * (1.0 + 1e-9 * k) for k in range(2 * args.repeat + 2)])
        t_e = _median_time(lambda: model.energy(next(us)), args.repeat)
        t_g = _median_time(lambda: model.energy_gradient(next(us)), args.repeat)
        t_s = _median_time(lambda: fac.solve(r), args.repeat)
        print(f"{h:7.4f} {mesh.n_triangles:9d} {amap.n_free:7d} {first:7.2f} {t_new:7.3f} "
              f"{t_old:7.3f} {t_old / t_new:7.1f} {t_red:8.3f} {t_fac:14.3f} "
              f"{t_e:8.4f} {t_g:10.4f} {t_s:7.4f} {t_e + t_g + t_s:11.4f}", flush=True)


if __name__ == "__main__":
    main()
