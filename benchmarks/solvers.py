"""The staggered and the monolithic fracture scheme side by side on coarse seed configs.

    python benchmarks/solvers.py                       # every seed config + notched plate
    python benchmarks/solvers.py capsule-shear notched-plate --schemes staggered
    python benchmarks/solvers.py --size seed capsule-shear   # the seed's own mesh
    python benchmarks/solvers.py notched-plate --schemes monolithic monolithic-staggered
    python benchmarks/solvers.py capsule-shear --set solver.dlam_max=0.025   # extra overrides

Each configuration is built once (``gelshell.run.build_mesh`` / ``build_model``, the
coarse overrides of ``COARSE`` unless ``--size seed``) and run with ``run_fracture`` exactly
as ``gelshell run`` runs it (same options), once per scheme, one after the other in this
process. A first short run compiles the kernels, so compilation is in no row. One row per
(config, scheme): wall time, increments, Newton iterations, tangent assemblies,
factorisations, the time in the tangent assembly (element Hessians and scatter), in the
factorisation, in the phase field (its solves and the driving energy) and the rest; then
the answers (peak force and its displacement, displacement at initiation, dissipated
energy, how the run ended) and, per config, the ratio staggered : monolithic of the wall
and CPU time, with the relative differences of the answers, the distance between the two
first cracked vertices in units of the phase-field length l there (issue 14 point 3: within
one l) and the overlap of the two final cracked vertex sets (common / union: the same
crack pattern is a ratio near 1; a run stopped at the break inside a running increment
stops at some point of the moving crack, so the sets of two schemes can differ at the
tip). The machines are shared and
noisy: the ratio is what survives (CPU seconds more than wall seconds under load).
Scheme ``monolithic-staggered`` is the monolithic scheme with its running-crack increments
handed to the staggered iteration (``max_transient = 0``, the scheme before the
pseudo-transient continuation).

The times are taken by wrapping a few library methods in this process (nothing in the
library measures itself).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time
from collections import defaultdict
from typing import Any, Callable

import numpy as np

#: Coarse meshes: the coarsest on which each device still cracks as at the seed size
#: (capsule compression and matrix: the meshes of tests/test_seed_examples.py; shear:
#: docs/seed_devices.md's coarse quarter; biosensor: the tests' coarse heart).
COARSE = {
    "notched-plate": [],
    "capsule-compression": ["geometry.params.size=0.05"],
    "capsule-shear": ["geometry.params.size=0.06"],
    "capsule-compression-glued": ["geometry.params.size=0.05"],
    "capsule-shear-glued": ["geometry.params.size=0.06"],
    "matrix": ["geometry.params.size=0.05"],
    "biosensor": ["geometry.params.heart_size=1.5", "geometry.params.sensor_site_size=0.5",
                  "geometry.params.sensor_size=0.3"],
}

#: every built-in config (``gelshell.examples``), the AT1 variants and the glued-cap
#: capsules included
CONFIGS = ["notched-plate", "notched-plate-at1", "capsule-compression",
           "capsule-compression-glued", "capsule-shear", "capsule-shear-glued",
           "matrix-gc0.1", "matrix-gc0.2", "matrix-gc0.3", "biosensor-gc0.3",
           "biosensor-gc0.6", "biosensor-gc0.6-at1", "biosensor-gc1.2"]


def overrides(name: str) -> list[str]:
    """The coarse overrides of a config: those of the longest ``COARSE`` name it starts
    with (``capsule-compression-glued`` has the compressed capsule's; the notched plate's
    AT1 variant keeps its own refined mesh)."""
    if name == "notched-plate-at1":
        return []
    keys = [k for k in COARSE if name.startswith(k)]
    return COARSE[max(keys, key=len)] if keys else []


class Timers:
    """Wall time and call count of a few methods, by category, while installed."""

    def __init__(self) -> None:
        self.time: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._undo: list[Callable[[], None]] = []

    def wrap(self, owner: Any, name: str, category: str) -> None:
        original = getattr(owner, name)

        @functools.wraps(original)
        def timed(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return original(*args, **kw)
            finally:
                self.time[category] += time.perf_counter() - t0
                self.calls[category] += 1

        setattr(owner, name, timed)
        self._undo.append(lambda: setattr(owner, name, original))

    def reset(self) -> None:
        self.time.clear()
        self.calls.clear()

    def remove(self) -> None:
        for undo in reversed(self._undo):
            undo()
        self._undo.clear()


def install_timers() -> Timers:
    """Wrap the tangent assembly, the factorisations and the phase-field work."""
    from gelshell import linsolve
    from gelshell.phasefield import PhaseField
    from gelshell.shell.model import ShellModel

    t = Timers()
    t.wrap(ShellModel, "energy_gradient_hessian", "assembly")
    for cls in (linsolve.PardisoSolver, linsolve.SuperLUSolver):
        t.wrap(cls, "factorize", "factorisation")
    t.wrap(PhaseField, "solve", "phase field")
    t.wrap(ShellModel, "driving_energy", "phase field")
    return t


def run_one(name: str, scheme: str, size: str, timers: Timers,
            extra: list[str] | None = None) -> dict[str, Any]:
    """One run of config ``name`` with ``scheme``; its row. ``extra``: overrides after the
    coarse ones (both schemes at the same increments: a bonded answer depends on them,
    docs/contact.md#bonding-at-accepted-states-session-13)."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path(name),
                      (overrides(name) if size == "coarse" else []) + list(extra or []))
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    opts = _options(cfg)
    if scheme == "monolithic-staggered":  # the running crack by the staggered fallback
        opts = dataclasses.replace(opts, scheme="monolithic", max_transient=0)
    elif scheme != "staggered" or hasattr(opts, "scheme"):
        opts = dataclasses.replace(opts, scheme=scheme)
    # compile the kernels of this mesh outside the measured run
    run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, opts)
    timers.reset()
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    h = res.history
    peak = res.peak
    ini = res.initiation
    # the located initiation (docs/phasefield.md#locating-the-initiation)
    ini_disp = ini.displacement if ini is not None else np.nan
    cracked = (res.state.p < opts.crack_threshold) & model.can_crack(opts)
    row = dict(config=name, scheme=scheme, triangles=mesh.n_triangles,
               dofs=model.amap.n_free, wall=wall, cpu=cpu, steps=len(h) - 1,
               newton=res.newton_iterations, stagger=res.stagger_iterations,
               tangents=timers.calls["assembly"],
               factorisations=timers.calls["factorisation"],
               t_assembly=timers.time["assembly"],
               t_factor=timers.time["factorisation"],
               t_phase=timers.time["phase field"],
               peak_force=peak.force, peak_disp=peak.displacement_monitor,
               init_disp=ini_disp, dissipated=res.dissipated,
               cracked=int(np.sum(cracked)), cracked_set=np.flatnonzero(cracked),
               init_point=(np.asarray(ini.point, float) if ini is not None
                           else np.full(3, np.nan)),
               init_l=(float(model.phasefield.l[ini.vertex]) if ini is not None
                       else np.nan),
               end=res.reason)
    row["t_other"] = wall - row["t_assembly"] - row["t_factor"] - row["t_phase"]
    return row


def print_table(rows: list[dict[str, Any]]) -> None:
    head = ("config", "scheme", "tri", "wall s", "CPU s", "steps", "Newton", "stagger",
            "tangents", "factor.", "assembly", "factor s", "phase", "other", "peak F",
            "u peak", "u init", "dissipated", "cracked", "end")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        vals = (r["config"], r["scheme"], r["triangles"], f"{r['wall']:.1f}",
                f"{r['cpu']:.1f}", r["steps"], r["newton"], r["stagger"], r["tangents"],
                r["factorisations"], f"{r['t_assembly']:.1f}", f"{r['t_factor']:.1f}",
                f"{r['t_phase']:.1f}", f"{r['t_other']:.1f}", f"{r['peak_force']:.5g}",
                f"{r['peak_disp']:.5g}", f"{r['init_disp']:.5g}", f"{r['dissipated']:.5g}",
                r["cracked"], r["end"][:40])
        print("| " + " | ".join(str(v) for v in vals) + " |")
    by: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        by[r["config"]][r["scheme"]] = r
    pairs = {c: w for c, w in by.items() if "staggered" in w and "monolithic" in w}
    if pairs:
        print("\n| config | staggered : monolithic (wall) | (CPU) | peak F | u init "
              "| dissipated | cracked | initiation apart / l | cracked sets: common / union "
              "|\n|---|---|---|---|---|---|---|---|---|")
        for c, w in pairs.items():
            a, b = w["staggered"], w["monolithic"]

            def rel(key: str) -> str:
                return f"{(b[key] / a[key] - 1.0) * 100.0:+.2f} %"

            apart = float(np.linalg.norm(a["init_point"] - b["init_point"]) / a["init_l"])
            common = np.intersect1d(a["cracked_set"], b["cracked_set"]).size
            union = np.union1d(a["cracked_set"], b["cracked_set"]).size
            print(f"| {c} | {a['wall'] / b['wall']:.2f} | {a['cpu'] / b['cpu']:.2f} | "
                  f"{rel('peak_force')} | {rel('init_disp')} | {rel('dissipated')} | "
                  f"{a['cracked']} / {b['cracked']} | {apart:.2f} | {common} / {union} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("configs", nargs="*", default=CONFIGS)
    ap.add_argument("--schemes", nargs="+", default=["staggered", "monolithic"])
    ap.add_argument("--size", choices=["coarse", "seed"], default="coarse")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="an extra configuration override for every run (repeatable)")
    args = ap.parse_args()
    from gelshell.fracture import FractureOptions

    schemes = list(args.schemes)
    if "monolithic" in schemes and not hasattr(FractureOptions(), "scheme"):
        print("(this gelshell has no monolithic scheme: staggered only)")
        schemes = [s for s in schemes if s != "monolithic"]
    timers = install_timers()
    rows = []
    try:
        for name in args.configs:
            for scheme in schemes:
                rows.append(run_one(name, scheme, args.size, timers, args.set))
                r = rows[-1]
                print(f"# {name} {scheme}: {r['wall']:.1f} s ({r['cpu']:.1f} CPU s), "
                      f"{r['steps']} steps, {r['newton']} Newton, {r['stagger']} staggered, "
                      f"{r['tangents']} tangents, peak {r['peak_force']:.6g}, u init "
                      f"{r['init_disp']:.6g}, dissipated {r['dissipated']:.6g}, "
                      f"{r['cracked']} cracked, {r['end']}", flush=True)
    finally:
        timers.remove()
    print_table(rows)


if __name__ == "__main__":
    main()
