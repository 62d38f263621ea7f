"""The parts of one Newton iteration of a fracture run against the mesh size, and their
fixed cost (the part that does not shrink with the mesh).

    python benchmarks/iteration_cost.py                       # N = 250 ... 8000
    python benchmarks/iteration_cost.py --triangles 500 1000 --repeat 7
    python benchmarks/iteration_cost.py --profile 1000        # cProfile at ~1,000 triangles

Device: the notched plate of ``notched-plate`` (the example config: hydrogel, AT2, its
BCs), meshed uniformly (``size = refine_size = h``, h chosen for the requested triangle
count), loaded to lam = 0.3 (below its peak at ~0.42) and brought near equilibrium by
one Newton step from the prescribed displacement, with the phase field of that
state. At each size, after a compiling warm-up of every part, each part is timed
``--repeat`` times in a row (median):

* energy: the strain energy at frozen p (what a line search evaluates);
* gradient: the mechanics residual at (u, p) (``FractureModel.forces``);
* tangent: energy, gradient and Hessian into CSR (``ShellProblem.energy_gradient_hessian``);
* reduce: T^T K T and T^T r (``AffineMap.reduce_matrix`` / ``reduce_vector``);
* factor+solve: the default symmetric solver on the reduced tangent (pattern analysed);
* driving: the element driving energy Wbar+ (``ShellModel.driving_energy``);
* phase field: S(H) p = d (``PhaseField.solve``);
* point: the coupled residual of the monolithic scheme (``CoupledSystem.point``);
* jacobian: the coupled Jacobian in its kept pattern (``CoupledSystem.jacobian``);
* LU+solve: the general solver on the coupled Jacobian.

and two sums: a staggered Newton iteration (gradient + tangent + reduce + factor+solve +
energy: one line-search trial) and a monolithic iteration (point + jacobian + LU+solve).
Each column is fitted with t = a + b N on the sizes up to 2,500 triangles (:func:`fit`
says why); the table gives a (the fixed cost per call), b N at 1,000, the share
a / t(1000), and the growth exponent k of t ~ N^k over all sizes. The timed part also counts what JAX
traces and compiles (``jax.monitoring`` events) and the numba signatures added: with a
warm cache both must be 0.

Clock: CPU seconds of this process (``time.process_time``: all its threads), with
numba and PARDISO on one thread (their defaults) and XLA asked for one by ``XLA_FLAGS``
set before JAX starts, so that a machine loaded by other processes changes the numbers
little (a wall clock on the shared 2-core machine varied 3x between runs; three CPU-time
runs of the same code agreed within ~15 % per part); ``--wall`` times the
wall clock instead (then XLA keeps its threads). The profile at ``--profile`` says where
the fixed part goes.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time
from collections import Counter
from typing import Any, Callable

import numpy as np

PARTS = ("energy", "gradient", "tangent", "reduce", "factor+solve", "driving",
         "phase field", "point", "jacobian", "LU+solve")
SUMS = {"staggered iteration": ("gradient", "tangent", "reduce", "factor+solve", "energy"),
        "monolithic iteration": ("point", "jacobian", "LU+solve")}


class CompileCounter:
    """Counts JAX traces and backend compilations (``jax.monitoring`` duration events)
    while installed, and the numba signatures added to :mod:`gelshell.shell.fastforms`'s
    kernels."""

    EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "traces",
              "/jax/core/compile/backend_compile_duration": "compilations"}

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self._numba0 = 0

    def _listener(self, event: str, duration: float, **kw: Any) -> None:
        if event in self.EVENTS:
            self.counts[self.EVENTS[event]] += 1

    @staticmethod
    def numba_signatures() -> int:
        try:
            from gelshell.shell import fastforms
        except ImportError:
            return 0
        return sum(len(getattr(v, "signatures", ())) for v in vars(fastforms).values()
                   if hasattr(v, "signatures"))

    def __enter__(self) -> "CompileCounter":
        import jax.monitoring

        jax.monitoring.register_event_duration_secs_listener(self._listener)
        self._numba0 = self.numba_signatures()
        return self

    def __exit__(self, *exc: Any) -> None:
        import jax.monitoring

        jax.monitoring.unregister_event_duration_listener(self._listener)
        self.counts["numba signatures"] += self.numba_signatures() - self._numba0


def setup(triangles: float) -> dict[str, Any]:
    """The notched plate at ~``triangles`` triangles and its loaded state (see the module
    docstring); a dict of the objects the parts call."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture.monolithic import CoupledSystem
    from gelshell.linsolve import make_general_solver, make_solver
    from gelshell.run import build_mesh, build_model

    h = float(np.sqrt(2.45 / triangles))  # uniform plate of area 1: N ~ 2.45 / h^2
    cfg = load_config(example_path("notched-plate"), [
        f"geometry.params.size={h}", f"geometry.params.refine_size={h}"])
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    amap, pf, lam = model.amap, model.phasefield, 0.3
    p = model.p_initial.copy()
    pe = pf.element_field(p)
    problem = model.problem.with_phase(pe)
    solver = make_solver("auto")
    u0 = amap.expand(np.zeros(amap.n_free), lam)
    _, g, K = problem.energy_gradient_hessian(u0, lam)
    y = -solver.factorize(amap.reduce_matrix(K)).solve(amap.reduce_vector(g))
    u = amap.expand(y, lam)
    Hn = pf.update_history(np.zeros(pf.n), model.shell.driving_energy(u, pe))
    system = CoupledSystem(model)
    q = system.q_of(p)
    return dict(mesh=mesh, model=model, amap=amap, pf=pf, lam=lam, p=p, pe=pe, u=u, y=y,
                Hn=Hn, problem=problem, solver=solver, general=make_general_solver("auto"),
                system=system, q=q)


def parts(s: dict[str, Any]) -> dict[str, Callable[[], Any]]:
    """The timed calls of one size, by part name."""
    model, amap, pf, problem, system = (s[k] for k in ("model", "amap", "pf", "problem",
                                                        "system"))
    u, p, pe, lam, Hn, y, q = (s[k] for k in ("u", "p", "pe", "lam", "Hn", "y", "q"))
    _, g, K = problem.energy_gradient_hessian(u, lam)
    Kr, rr = amap.reduce_matrix(K), amap.reduce_vector(g)
    pt = system.point(Hn, lam, y, q)
    J = system.jacobian(pt)
    res = pt.residual()
    return {
        "energy": lambda: problem.energy(u, lam),
        "gradient": lambda: model.forces(u, p, lam),
        "tangent": lambda: problem.energy_gradient_hessian(u, lam),
        "reduce": lambda: (amap.reduce_matrix(K), amap.reduce_vector(g)),
        "factor+solve": lambda: s["solver"].factorize(Kr).solve(rr),
        "driving": lambda: model.shell.driving_energy(u, pe),
        "phase field": lambda: pf.solve(Hn),
        "point": lambda: system.point(Hn, lam, y, q),
        "jacobian": lambda: system.jacobian(pt),
        "LU+solve": lambda: s["general"].factorize(J).solve(res),
    }


#: the clock of the timings (see the module docstring); main() may switch it to the wall
CLOCK: Callable[[], float] = time.process_time


def measure(triangles: float, repeat: int) -> tuple[dict[str, Any], Counter[str]]:
    """One size: its row (medians per part) and the compilations of the timed part."""
    s = setup(triangles)
    calls = parts(s)
    for fn in calls.values():  # warm-up: compile every kernel, analyse every pattern
        fn()
        fn()
    row: dict[str, Any] = dict(triangles=s["mesh"].n_triangles, dofs=s["amap"].n_free)
    with CompileCounter() as cc:
        for name, fn in calls.items():
            ts = []
            for _ in range(repeat):
                t0 = CLOCK()
                fn()
                ts.append(CLOCK() - t0)
            row[name] = statistics.median(ts)
    for name, members in SUMS.items():
        row[name] = sum(row[k] for k in members)
    return row, cc.counts


#: the fixed part is fitted on the sizes up to this many triangles (see :func:`fit`)
FIT_UP_TO = 2500


def fit(n: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """(a, b) of t = a + b N by least squares in relative error over the sizes N <=
    FIT_UP_TO (each size weighs the same). Why not all sizes, or a + b N^k: above a few
    thousand triangles the factorisations grow faster than N and the element loops leave
    the caches, and a fit through those sizes puts that growth into k and a (a three-
    parameter fit gave k = 1.2 to 1.5 and a 2x apart on two runs of the same code); the
    fixed part is what remains as N -> 0, which the small sizes measure."""
    sel = n <= FIT_UP_TO
    if sel.sum() < 2:
        sel = np.ones_like(n, bool)
    A = np.column_stack([np.ones(sel.sum()), n[sel]]) / t[sel, None]
    a, b = np.linalg.lstsq(A, np.ones(sel.sum()), rcond=None)[0]
    return float(a), float(b)


def exponent(n: np.ndarray, t: np.ndarray) -> float:
    """Least-squares slope of log t against log N over all sizes."""
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def read_table(path: str) -> list[dict[str, Any]]:
    """The rows of a table this script printed (for ``--refit``)."""
    lines = [ln for ln in open(path) if ln.startswith("| ")]
    head = [h.strip() for h in lines[0].strip().strip("|").split("|")]
    out = []
    for ln in lines[1:]:
        vals = [v.strip().replace(",", "") for v in ln.strip().strip("|").split("|")]
        if len(vals) != len(head) or not vals[0].isdigit():
            break
        row = dict(zip(head, map(float, vals)))
        row["triangles"], row["dofs"] = int(row["triangles"]), int(row.pop("DOFs"))
        out.append(row)
    return out


def profile(triangles: float, repeat: int, top: int = 30) -> None:
    """cProfile of ``repeat`` calls of every part at one size (after the warm-up)."""
    s = setup(triangles)
    calls = parts(s)
    for fn in calls.values():
        fn()
        fn()
    print(f"{s['mesh'].n_triangles} triangles, {s['amap'].n_free} DOFs")
    for group, members in SUMS.items():
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        for _ in range(repeat):
            for k in members:
                calls[k]()
        prof.disable()
        print(f"\n### {group}: {(time.perf_counter() - t0) / repeat:.4f} s per iteration "
              f"(under the profiler)")
        pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--triangles", type=float, nargs="+",
                    default=[250, 500, 1000, 2000, 4000, 8000])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--profile", type=float, help="cProfile at this triangle count instead")
    ap.add_argument("--wall", action="store_true", help="time the wall clock, XLA threaded")
    ap.add_argument("--refit", metavar="FILE", help="refit the table printed to FILE")
    args = ap.parse_args()
    import os

    global CLOCK
    if args.wall:
        CLOCK = time.perf_counter
    else:  # before JAX starts: XLA's CPU client on one thread
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen"
                                   "=false intra_op_parallelism_threads=1").strip()

    from gelshell._jax import default_jax_cache

    # as the command line does: a second run of a size loads its kernels from the cache
    os.environ.setdefault("GELSHELL_JAX_CACHE", default_jax_cache())
    if args.profile:
        profile(args.profile, args.repeat)
        return
    rows, compiled = [], Counter()
    if args.refit:
        rows, compiled = read_table(args.refit), Counter({"not measured (--refit)": 1})
    for n in [] if args.refit else args.triangles:
        row, cc = measure(n, args.repeat)
        rows.append(row)
        compiled.update(cc)
        print(f"# {row['triangles']} triangles ({row['dofs']} DOFs): staggered iteration "
              f"{row['staggered iteration']:.4f} s, monolithic {row['monolithic iteration']:.4f}"
              f" s; compiled in the timed part: {dict(cc) or 'nothing'}", flush=True)
    cols = PARTS + tuple(SUMS)
    clock = "wall" if args.wall else "CPU (one thread)"
    print(f"\nmedians of {args.repeat} calls, {clock} seconds\n")
    print("| triangles | DOFs | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 2))
    for r in rows:
        print(f"| {r['triangles']:,} | {r['dofs']:,} | "
              + " | ".join(f"{r[k]:.4f}" for k in cols) + " |")
    if len(rows) >= 2:
        n = np.array([r["triangles"] for r in rows], float)
        print(f"\nfit t = a + b N (relative least squares, N <= {FIT_UP_TO:,}); k: the "
              f"growth exponent over all sizes (t ~ N^k)\n\n| part | a (fixed) s | b N at "
              f"1,000 s | t(1000) s | a / t(1000) | k |\n|---|---|---|---|---|---|")
        for c in cols:
            t = np.array([r[c] for r in rows])
            a, b = fit(n, t)
            t1k = a + b * 1000.0
            print(f"| {c} | {a:.4f} | {b * 1000.0:.4f} | {t1k:.4f} | {a / t1k:.0%} | "
                  f"{exponent(n, t):.2f} |")
    print(f"\nJAX traces / compilations and numba signatures in the timed parts: "
          f"{dict(compiled) or 'none'}")


if __name__ == "__main__":
    main()
