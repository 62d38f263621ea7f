"""Newton cost of contact against the augmented-Lagrangian penalty (docs/contact.md).

For each case and each penalty factor (the ``[[obstacle]] penalty`` key, rho = penalty x
the vertex's reference diagonal stiffness) this runs, in this one process one after the
other, and prints one table row: steps, Newton iterations, staggered iterations (static
case: multiplier updates), tangent assemblies, CPU seconds (``time.process_time``, the
run only: the mesh, the model and a short compiling run are outside), the monitored force
and the first obstacle's normal force at the end with their relative differences to the
first penalty's, the smallest gap over the thickness at the end (negative: penetration)
and the pairs in contact (stuck). The counts do not depend on the
machine's load; CPU is the second measure.

Cases:

* ``compression``: coarse ``capsule-compression`` (``geometry.params.size=0.05``, 2,019
  triangles), frictionless plates, to lam 0.3 (u/R = 0.09, before the crack), 18 steps asked (the stepping adapts them;
  ``--set solver.dlam_max=...`` holds them fixed);
* ``shear``: coarse ``capsule-shear`` (``geometry.params.size=0.06``), bonded plates, the
  squeeze (to lam 0.3) and a little of the slide, to lam 0.35, 14 steps asked;
* ``seed``: ``capsule-compression`` at the seed's mesh (no size override, 11k triangles),
  its first 8 steps (lam 8/60; ``--lam 0.05 --steps 3``: the first 3);
* ``compression-full``: the coarse ``capsule-compression`` run of ``gelshell run`` (to the
  break; the row's end names where and when the crack started);
* ``shear-full``: the coarse ``capsule-shear`` run of ``gelshell run`` (to the break);
* ``sphere``: the Reissner sphere-plate verification (:func:`gelshell.verify.contact.
  sphere_plate`, n = 16, grade 2.5, delta = 0.01 t and a static path to 2 t).

``--feasible-start both`` runs each penalty without and with the feasible start of the
mechanics Newton (:meth:`gelshell.contact.Contact.feasible_start`), one after the other in
this process: the before / after of session 12.

Usage::

    python benchmarks/contact_newton.py compression shear --penalties 100 30 10 3 1
    python benchmarks/contact_newton.py compression-full --penalties 10 --feasible-start both
"""

from __future__ import annotations

import argparse
import contextlib
import time
from typing import Any, Iterator

import numpy as np

#: case -> (config, overrides, lam_end, steps)
CASES: dict[str, tuple[str, list[str], float, int]] = {
    "compression": ("capsule-compression", ["geometry.params.size=0.05"], 0.3, 18),
    "shear": ("capsule-shear", ["geometry.params.size=0.06"], 0.35, 14),
    "seed": ("capsule-compression", [], 8 / 60, 8),
    "compression-full": ("capsule-compression", ["geometry.params.size=0.05"], 1.0, 60),
    "shear-full": ("capsule-shear", ["geometry.params.size=0.06"], 1.0, 40),
}


@contextlib.contextmanager
def feasible_start(on: bool) -> Iterator[None]:
    """With ``on`` False, the mechanics Newton starts where the predictor put it, new
    penetrations included (``newton.contact_start`` returns its start unchanged): the
    code before session 12, for a before / after in one process."""
    import gelshell.newton as N

    orig = N.contact_start
    if not on:
        N.contact_start = lambda problem, amap, y, lam, E, r: (y, E, r)
    try:
        yield
    finally:
        N.contact_start = orig


def run_fracture_case(case: str, penalties: list[float], lam_end: float | None = None,
                      steps: int | None = None, extra: list[str] | None = None,
                      modes: tuple[bool, ...] = (True,), history: str | None = None
                      ) -> list[dict[str, Any]]:
    """One row per penalty and start mode (:func:`feasible_start`) of a fracture case of
    :data:`CASES` (``extra``: more config overrides, e.g. ``solver.dlam_max=...`` for the
    same steps at every penalty; ``history``: a folder for one CSV of the steps per
    row)."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    name, over, lam0, n0 = CASES[case]
    lam_end = lam0 if lam_end is None else lam_end
    steps = n0 if steps is None else steps
    rows = []
    for k, (pen, mode) in enumerate((p, m) for p in penalties for m in modes):
        cfg = load_config(example_path(name),
                          over + list(extra or []) + [f"obstacle[0].penalty={pen!r}"])
        mesh = build_mesh(cfg)
        model = build_model(cfg, mesh)
        opts = _options(cfg)
        if k == 0:  # compile the kernels outside the measured runs
            run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, opts)
        t0, c0 = time.perf_counter(), time.process_time()
        with feasible_start(mode):
            res = run_fracture(model, lam_end, steps, opts)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        h, st = res.history, res.state
        gap = model.contact.gaps(st.u, st.lam) / (2.0 * model.contact.h)  # type: ignore[union-attr]
        if history:  # per step: lam, force, Newton, staggered, tangents, pairs in contact
            tag = f"{case}-p{pen:g}-{'feasible' if mode else 'predictor'}"
            np.savetxt(f"{history}/{tag}.csv", [
                (r.lam, r.force, r.newton_iterations, r.stagger_iterations, r.tangents,
                 next(iter(r.obstacles.values()))[-1] if r.obstacles else 0)
                for r in h], delimiter=",",
                header="lam,force,newton,stagger,tangents,contact", comments="")
        rows.append(dict(case=case, tri=mesh.n_triangles, penalty=pen, feasible=mode,
                         steps=len(h) - 1,
                         newton=res.newton_iterations, stagger=res.stagger_iterations,
                         tangents=sum(r.tangents for r in h), cpu=cpu, wall=wall,
                         lam=h[-1].lam, force=h[-1].force, min_gap=float(gap.min()),
                         normal=next(iter(h[-1].obstacles.values()))[0],
                         stuck=int(np.count_nonzero(st.contact.stuck)),  # type: ignore[union-attr]
                         contact=int(np.count_nonzero(
                             model.contact.in_contact(st.contact))),  # type: ignore[union-attr]
                         end=_ending(res)))
    return rows


def _ending(res: Any) -> str:
    """How the run ended and, if it cracked, where and when the crack started."""
    ini = res.initiation
    if ini is None:
        return res.reason
    pt = ", ".join(f"{c:.3f}" for c in ini.point)
    return (f"{res.reason}; crack at lam {ini.lam:.5f} (step {ini.step}) at ({pt}); "
            f"peak force {res.peak.force:.5e} at lam {res.peak.lam:.5f}")


def run_sphere(penalties: list[float]) -> list[dict[str, Any]]:
    """One row per penalty of the Reissner sphere-plate path (counts of the static solver:
    Newton iterations and multiplier updates summed over the load levels)."""
    import gelshell.contact as C
    from gelshell.verify.contact import reissner_force, sphere_plate

    t = 0.01
    deltas = [0.01 * t] + [f * t for f in (0.25, 0.5, 1.0, 1.5, 2.0)]
    counts = {"newton": 0, "tangents": 0}
    step_fn, egh = C.solve_contact_step, C.Contact.energy_gradient_hessian

    def counted_step(*a: Any, **k: Any) -> Any:
        s = step_fn(*a, **k)
        counts["newton"] += s.newton
        return s

    def counted_egh(self: Any, *a: Any, **k: Any) -> Any:
        counts["tangents"] += 1
        return egh(self, *a, **k)

    sphere_plate(8, deltas[:1], grade=2.5)  # compile
    rows = []
    C.solve_contact_step, C.Contact.energy_gradient_hessian = counted_step, counted_egh
    try:
        for pen in penalties:
            counts.update(newton=0, tangents=0)
            c0, t0 = time.process_time(), time.perf_counter()
            r = sphere_plate(16, deltas, penalty=pen, grade=2.5)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
            rows.append(dict(case="sphere", tri=r.n_triangles, penalty=pen,
                             steps=len(r.delta), newton=counts["newton"],
                             stagger=int(np.sum(r.uzawa)), tangents=counts["tangents"],
                             cpu=cpu, wall=wall, lam=float(r.delta[-1]),
                             force=float(r.force[-1]), min_gap=float(np.min(r.min_gap)),
                             normal=float(r.force[-1]), stuck=0,
                             contact=int(r.in_contact[-1]),
                             end=f"F/F_R(0.01 t) = "
                                 f"{r.force[0] / reissner_force(deltas[0]):.7f}"))
    finally:
        C.solve_contact_step, C.Contact.energy_gradient_hessian = step_fn, egh
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    head = ("case (triangles)", "penalty", "start", "steps", "Newton", "staggered / updates",
            "tangents", "CPU s", "lam", "force at the end", "vs first", "normal force",
            "vs first", "min gap / t", "in contact (stuck)", "end")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    first: dict[str, dict[str, Any]] = {}
    for r in rows:
        r0 = first.setdefault(r["case"], r)
        rel = (r["force"] - r0["force"]) / abs(r0["force"]) if r0["force"] else 0.0
        reln = (r["normal"] - r0["normal"]) / abs(r0["normal"]) if r0["normal"] else 0.0
        mode = {True: "feasible", False: "predictor"}.get(r.get("feasible"), "-")
        print(f"| {r['case']} ({r['tri']}) | {r['penalty']:g} | {mode} | {r['steps']} | "
              f"{r['newton']} | {r['stagger']} | {r['tangents']} | {r['cpu']:.1f} | "
              f"{r['lam']:.4g} | {r['force']:.7e} | {rel:+.1e} | {r['normal']:.7e} | "
              f"{reln:+.1e} | {r['min_gap']:+.1e} | {r['contact']} ({r['stuck']}) | "
              f"{r['end']} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="+", choices=[*CASES, "sphere"])
    ap.add_argument("--penalties", nargs="+", type=float, default=[100, 30, 10, 3, 1])
    ap.add_argument("--lam", type=float, default=None, help="lam_end (fracture cases)")
    ap.add_argument("--steps", type=int, default=None, help="steps (fracture cases)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="a config override (fracture cases; repeatable)")
    ap.add_argument("--feasible-start", choices=["on", "off", "both"], default="on",
                    help="new penetrations of the predictor projected onto the obstacle "
                         "(both: off, then on, per penalty; fracture cases)")
    ap.add_argument("--history", default=None, metavar="DIR",
                    help="write each fracture row's steps to DIR/CASE-pPENALTY-START.csv")
    args = ap.parse_args()
    modes = {"on": (True,), "off": (False,), "both": (False, True)}[args.feasible_start]
    rows: list[dict[str, Any]] = []
    for case in args.cases:
        rows += run_sphere(args.penalties) if case == "sphere" else \
            run_fracture_case(case, args.penalties, args.lam, args.steps, args.set, modes,
                              args.history)
        print_table([r for r in rows if r["case"] == case])


if __name__ == "__main__":
    main()
