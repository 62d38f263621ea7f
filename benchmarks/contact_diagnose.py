"""Why the mechanics solves of a contact run take many Newton iterations (docs/contact.md).

Runs a fracture case of ``benchmarks/contact_newton.py`` with the line search of
``newton.modified_newton`` instrumented and prints, per mechanics solve (step, staggered
iteration) and per Newton iteration: the accepted step length alpha, whether the tangent
was fresh, the pairs that enter / leave the active set (positive normal force) along the
full step, the deepest penetration of the full step over the thickness, the negative
pivots of the factorised tangent, and the energy change of the full step split into the
contact part and the rest, each against the quadratic model of the tangent (the excess
says which part's nonlinearity makes Armijo cut the step). Before the first Newton
iteration of each step it prints the predictor's new penetrations (pairs with no force
whose gap is negative at the guess).

Usage::

    python benchmarks/contact_diagnose.py compression --lam 0.3 --steps 18
"""

from __future__ import annotations

import argparse
import collections
from typing import Any

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("case")
    ap.add_argument("--lam", type=float, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--quiet", action="store_true", help="only the per-solve summary")
    ap.add_argument("--no-feasible-start", action="store_true",
                    help="start each mechanics solve where the predictor put it")
    args = ap.parse_args()

    import gelshell.newton as N
    import gelshell.fracture.staggered as S
    from contact_newton import CASES
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    name, over, lam0, n0 = CASES[args.case]
    cfg = load_config(example_path(name), over + args.set)
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    opts = _options(cfg)
    C = model.contact
    ctx: dict[str, Any] = {"lam": None, "k": 0, "rows": [], "solve": None}
    solves: list[dict[str, Any]] = []
    totals = collections.Counter()

    orig_bt, orig_mn, orig_fac = N._energy_backtrack, S.modified_newton, N.TangentCache.factorize

    def factorize(self: Any, amap: Any, K: Any, origin: Any = None) -> Any:
        fac = orig_fac(self, amap, K, origin)
        ctx["neg"] = (fac.inertia or (0, -1))[1]
        return fac

    def backtrack(problem: Any, amap: Any, y: np.ndarray, lam: float, dy: np.ndarray,
                  E0: float, slope: float, options: Any) -> Any:
        alpha = orig_bt(problem, amap, y, lam, dy, E0, slope, options)
        cs = problem.contact_state
        u0, u1 = amap.expand(y, lam), amap.expand(y + dy, lam)
        g0, g1 = C.gaps(u0, lam), C.gaps(u1, lam)
        a0 = (cs.lam_n - C.rho * g0) > 0
        a1 = (cs.lam_n - C.rho * g1) > 0
        Ec0, gc0, Kc0 = C.energy_gradient_hessian(u0, lam, cs)
        du = u1 - u0
        Ec1 = C.energy(u1, lam, cs)
        E1 = problem.energy(u1, lam)
        mod_c = float(gc0 @ du + 0.5 * du @ (Kc0 @ du))
        mod_all = 0.5 * slope if ctx["fresh_next"] else float("nan")
        dEc = Ec1 - Ec0
        dEr = (E1 - E0) - dEc
        row = dict(alpha=alpha, fresh=ctx["fresh_next"], enter=int(np.sum(a1 & ~a0)),
                   leave=int(np.sum(a0 & ~a1)), active=int(a0.sum()),
                   pen=float(min(g1.min(), 0.0) / (2 * C.h[0])), neg=ctx.get("neg", -1),
                   dE=E1 - E0, model=mod_all, exc_c=dEc - mod_c,
                   exc_r=dEr - (mod_all - mod_c), slope=slope)
        ctx["solve"]["its"].append(row)
        ctx["fresh_next"] = False
        return alpha

    def mn(problem: Any, amap: Any, y0: np.ndarray, lam: float, *a: Any, **kw: Any) -> Any:
        cs = problem.contact_state
        g = C.gaps(amap.expand(y0, lam), lam)
        newpen = (g < 0) & ~(cs.lam_n > 0)
        if ctx["lam"] != lam:
            ctx["lam"], ctx["k"] = lam, 0
        ctx["k"] += 1
        sol = dict(lam=lam, k=ctx["k"], its=[], newpen=int(newpen.sum()),
                   pen0=float(min(g.min(), 0.0) / (2 * C.h[0])),
                   active=int((cs.lam_n > 0).sum()))
        ctx["solve"] = sol
        solves.append(sol)
        ctx["fresh_next"] = False  # set by the factorisation of a new tangent
        res = orig_mn(problem, amap, y0, lam, *a, **kw)
        sol.update(newton=res.iterations, tangents=res.tangents, conv=res.converged,
                   fallback=res.iterations > len(sol["its"]))
        return res

    def wrap_fac(self: Any, amap: Any, K: Any, origin: Any = None) -> Any:
        ctx["fresh_next"] = True
        return factorize(self, amap, K, origin)

    N._energy_backtrack, S.modified_newton = backtrack, mn
    N.TangentCache.factorize = wrap_fac
    from contact_newton import feasible_start
    try:
        with feasible_start(not args.no_feasible_start):
                res = run_fracture(model, lam0 if args.lam is None else args.lam,
                               n0 if args.steps is None else args.steps, opts)
    finally:
        N._energy_backtrack, S.modified_newton = orig_bt, orig_mn
        N.TangentCache.factorize = orig_fac
    h = res.history
    print(f"# {args.case}: {len(h) - 1} steps, {res.newton_iterations} Newton, "
          f"{res.stagger_iterations} staggered, {sum(r.tangents for r in h)} tangents; "
          f"{res.reason}")
    for s in solves:
        its = s["its"]
        cut = sum(1 for r in its if r["alpha"] is not None and r["alpha"] < 1)
        ent = sum(r["enter"] for r in its)
        lea = sum(r["leave"] for r in its)
        print(f"lam {s['lam']:.5f} k {s['k']}: {s.get('newton')} Newton, "
              f"{s.get('tangents')} tangents, conv {s.get('conv')}, fallback "
              f"{s.get('fallback')}; active {s['active']}, predictor new penetrations "
              f"{s['newpen']} (min gap/t {s['pen0']:+.2e}); cut {cut} of {len(its)}; "
              f"enter {ent}, leave {lea}")
        totals.update(solves=1, newton=s.get("newton") or 0, tangents=s.get("tangents") or 0,
                      cut=cut, its=len(its))
        if args.quiet:
            continue
        for r in its:
            a = r["alpha"]
            print(f"    alpha {('fail' if a is None else f'{a:.4g}'):>8} fresh "
                  f"{int(r['fresh'])} neg {r['neg']:>3} active {r['active']:>3} "
                  f"+{r['enter']:<3} -{r['leave']:<3} pen/t {r['pen']:+.2e} "
                  f"dE {r['dE']:+.3e} model {r['model']:+.3e} excess contact "
                  f"{r['exc_c']:+.3e} rest {r['exc_r']:+.3e}")
    print("# totals", dict(totals))


if __name__ == "__main__":
    main()
