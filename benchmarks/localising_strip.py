"""Which equilibrium each fracture scheme reaches where a damaged strip localises.

    python benchmarks/localising_strip.py                         # default increments
    python benchmarks/localising_strip.py --dlam-max 0.005        # small increments
    python benchmarks/localising_strip.py --dlam-min 1            # one increment
    python benchmarks/localising_strip.py --set dp_cut=0.2        # a FractureOptions field

A jittered 20 x 4 hydrogel strip (2 x 0.5, t = 0.05, the material and phase field of
tests/test_monolithic.py) with both ends clamped (left end fixed in x, y, z; right end
pulled in x to a stretch of 1.6, y and z held) is run from the unloaded state to its end
by the staggered and by the monolithic scheme, one after the other in this process, with
the same options. The clamps make the damage nearly homogeneous until it localises in a
softening bifurcation (the homogeneous strip of docs/phasefield.md section 3.2 localises
only through round-off); which crack a run then reaches depends on its path. Printed per
scheme: the load and place (x) of the break (the first step whose force drops below half
of the one before), the peak force, the final crack energy Gamma and total energy
(strain + Gamma), steps and iterations; and, with ``--steps``, every step's load, force
and min p with its place.

Why: the session-9 review note "monolithic Newton from the undamaged state can find a
different equilibrium" (a strip stepped straight to a large load). The question it answers
is whether the two schemes, which solve the same equations (docs/phasefield.md section 5),
differ in the equilibrium they pick, and at which increments. Counts are deterministic;
CPU seconds depend on the machine's load.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, FractureResult, run_fracture
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel
from gelshell.phasefield import PhaseFieldParams
from gelshell.shell.model import Section


def strip(nx: int = 20, ny: int = 4, stretch: float = 1.6) -> FractureModel:
    """The clamped jittered strip of the module docstring."""
    mesh = rectangle(nx, ny, 2.0, 0.5, jitter=0.3, seed=1)
    bcs = [Displacement.fixed("left", "xyz"),
           Displacement.prescribed("right", x=(stretch - 1.0) * 2.0, y=0.0, z=0.0)]
    return FractureModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)),
                         PhaseFieldParams(0.15, 0.1), bcs)


def summary(model: FractureModel, res: FractureResult) -> dict[str, object]:
    """The break (load, x of the min p), peak force, Gamma, total energy, counts."""
    xs = model.mesh.points[:, 0]
    f = res.column("force")
    drop = [i for i in range(1, len(f)) if f[i] < 0.5 * f[i - 1]]
    st, last = res.state, res.history[-1]
    brk = res.states[drop[0]] if drop else None
    E = model.forces(st.u, st.p, st.lam)[0]
    return {"break lam": None if brk is None else round(brk.lam, 5),
            "break x": None if brk is None else round(float(xs[np.argmin(brk.p)]), 3),
            "peak F": float(f.max()), "final min p": float(st.p.min()),
            "final x": round(float(xs[np.argmin(st.p)]), 3),
            "Gamma": last.crack_energy, "E + Gamma": E + last.crack_energy,
            "steps": len(res.history) - 1,
            "stagger": sum(r.stagger_iterations for r in res.history),
            "newton": sum(r.newton_iterations for r in res.history)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dlam-max", type=float, default=None)
    ap.add_argument("--dlam-min", type=float, default=None)
    ap.add_argument("--set", nargs="*", default=[], help="FractureOptions field=value")
    ap.add_argument("--steps", action="store_true", help="print every step")
    args = ap.parse_args()
    model = strip()
    xs = model.mesh.points[:, 0]
    extra = {k: float(v) for k, v in (s.split("=", 1) for s in args.set)}
    for scheme in ("staggered", "monolithic"):
        opts = FractureOptions(scheme=scheme, dlam_max=args.dlam_max, dlam_min=args.dlam_min,
                               stop_when_broken=False, keep_states=True)
        opts = dataclasses.replace(opts, **extra)  # type: ignore[arg-type]
        t0 = time.process_time()
        res = run_fracture(model, 1.0, n_steps=1, options=opts)
        cpu = time.process_time() - t0
        print(f"{scheme}: {res.reason}, {cpu:.1f} CPU s")
        for k, v in summary(model, res).items():
            print(f"    {k}: {v:.6g}" if isinstance(v, float) else f"    {k}: {v}")
        if args.steps:
            for r, st in zip(res.history, res.states):
                print(f"      lam {r.lam:.5f}  F {r.force:.5g}  min p {st.p.min():.4f} at "
                      f"x {xs[np.argmin(st.p)]:.3f}  dp {r.dp:.3g}  stagger "
                      f"{r.stagger_iterations}  Newton {r.newton_iterations}")


if __name__ == "__main__":
    main()
