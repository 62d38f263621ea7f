"""The AT1 notched plate at b/l = 10: dissipated energy against Gc t b and the peak force
under mesh refinement (docs/phasefield.md#6-at1-an-elastic-threshold, section 6.6).

    python benchmarks/at1_notched_plate.py --caps                    # given cracks, seconds
    python benchmarks/at1_notched_plate.py --h-ratio 2 4 8           # U-notch 8 l, loaded
    python benchmarks/at1_notched_plate.py --h-ratio 4 --notch-width 0 [--precrack]
    python benchmarks/at1_notched_plate.py --h-ratio 2 4 --irreversibility bound

``--caps``: the phase field alone (H = 0) with p = 0 on a given crack, for the slit, the
U-notch of width 8 l and 12 l and a phase-field pre-crack: the geometric part of the
energy (the cap behind the crack's start) against its closed-form bound
:func:`gelshell.verify.fracture_cases.at1_tip_cap`.

Otherwise each mesh is :func:`notched_plate_model` (``h = l / ratio`` in the band) loaded
to lam 0.78 in steps of at most 0.1 (elastic up to the root, the force linear) and then in
steps of at most 0.005 (so that the peak, just before the crack runs at lam ~0.835, is
sampled to 0.005 in lam) until the crack separates the plate. One JSON line per mesh:
triangles, CPU and wall seconds, steps, staggered / Newton iterations, peak force, lam and
top displacement there, initiation, dissipated energy / (Gc t b) and where it lies
(:func:`notched_plate_energy`), the largest bound violation. Run meshes in separate
processes to time them; the machine is shared: read ratios.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def caps() -> None:
    """Energy of a given crack (p = 0 on its vertices, H = 0) per Gc t, for each notch."""
    from gelshell.geometry.plate import notched_plate
    from gelshell.phasefield import PhaseField
    from gelshell.verify.fracture_cases import NOTCH, at1_tip_cap

    Gc, l, t, a, W = NOTCH["Gc"], NOTCH["l"], NOTCH["t"], NOTCH["a"], NOTCH["width"]
    b = W - a
    for ratio in (2, 4, 8):
        for width in (0.0, 8.0, 12.0):
            m = notched_plate(W, NOTCH["height"], a, size=2 * l, refine_size=l / ratio,
                              refine_width=5 * l, notch_width=width * l)
            pf = PhaseField(m, Gc, l, 1e-3, t, precrack=m.vertex_sets["ligament"],
                            model="AT1")
            g = pf.crack_energy(pf.solve(np.zeros(m.n_vertices))) / (Gc * t)
            bound = at1_tip_cap(l, 0.5 * width * l)
            print(f"h = l/{ratio}, notch width {width:g} l: Gamma/(Gc t b) = {g / b:.4f}, "
                  f"cap = {(g - b) / l:.3f} l (radial-profile bound {bound / l:.4f} l)")
        # the phase-field pre-crack: p = 0 on the notch line, then on notch + ligament
        m = notched_plate(W, NOTCH["height"], a, size=2 * l, refine_size=l / ratio,
                          refine_width=5 * l, slit=False)
        g = []
        for sets in (("notch",), ("notch", "ligament")):
            pre = np.unique(np.concatenate([m.vertex_sets[s] for s in sets]))
            pf = PhaseField(m, Gc, l, 1e-3, t, precrack=pre, model="AT1")
            g.append(pf.crack_energy(pf.solve(np.zeros(m.n_vertices))) / (Gc * t))
        print(f"h = l/{ratio}, pre-crack: initial a + {(g[0] - a) / l:.3f} l, through "
              f"W + {(g[1] - W) / l:.3f} l: the loading dissipates {(g[1] - g[0]) / b:.4f} "
              f"Gc t b")


def run_one(ratio: float, notch_width: float, precrack: bool,
            irreversibility: str = "history") -> dict[str, object]:
    """One loaded run (see the module docstring)."""
    from gelshell.fracture import FractureOptions, run_fracture
    from gelshell.verify.fracture_cases import (bound_violation, notched_plate_checks,
                                                notched_plate_energy, notched_plate_model)

    c0, w0 = time.process_time(), time.perf_counter()
    model, prm = notched_plate_model(ratio, model="AT1", notch_width=notch_width,
                                     precrack=precrack, irreversibility=irreversibility)
    r1 = run_fracture(model, 0.78, n_steps=8, options=FractureOptions(dlam_max=0.1))
    r2 = run_fracture(model, 1.0, n_steps=44, options=FractureOptions(dlam_max=0.005),
                      state=r1.state)
    hist = r1.history + r2.history[1:]
    F = np.array([r.force for r in hist])
    k = int(np.argmax(F))
    b = prm["width"] - prm["a"]
    unit = prm["Gc"] * prm["t"] * b
    checks = {c.quantity: c.computed for c in notched_plate_checks(model, r2, prm)}
    ini = r2.initiation
    viol = max(bound_violation(r1), bound_violation(r2),
               float(np.max(r2.states[0].p - r1.state.p, initial=0.0)))
    return dict(h_ratio=ratio, notch_width=notch_width, precrack=precrack,
                irreversibility=irreversibility,
                triangles=model.mesh.n_triangles, cpu_s=time.process_time() - c0,
                wall_s=time.perf_counter() - w0, steps=len(hist) - 1,
                staggered=r1.stagger_iterations + r2.stagger_iterations,
                newton=r1.newton_iterations + r2.newton_iterations,
                F_peak=float(F[k]), lam_peak=float(hist[k].lam),
                disp_peak=float(hist[k].displacement_monitor), broken=r2.broken,
                initiation=None if ini is None else [float(ini.lam), float(ini.point[0]),
                                                     float(ini.point[1])],
                dissipated=(hist[-1].crack_energy - hist[0].crack_energy) / unit,
                where=notched_plate_energy(model, r2, prm),
                gamma_per_length=checks.get("Gamma / length", float("nan")) / (
                    prm["Gc"] * prm["t"]),
                max_dev_over_l=(checks.get("1 + max|y - H/2|", float("nan")) - 1.0)
                * prm["height"] / prm["l"],
                bound_violation=viol)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--caps", action="store_true", help="given cracks only (seconds)")
    ap.add_argument("--h-ratio", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    ap.add_argument("--notch-width", type=float, default=8.0, help="in units of l; 0: slit")
    ap.add_argument("--precrack", action="store_true", help="phase-field pre-crack, no slit")
    ap.add_argument("--irreversibility", choices=("history", "bound"), default="history",
                    help="AT1: history max(H_n, W+) or the bound p <= p_prev alone")
    a = ap.parse_args()
    if a.caps:
        caps()
        return
    for ratio in a.h_ratio:
        print(json.dumps(run_one(ratio, 0.0 if a.precrack else a.notch_width, a.precrack,
                                 a.irreversibility)),
              flush=True)


if __name__ == "__main__":
    main()
