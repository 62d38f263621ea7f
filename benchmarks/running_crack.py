"""A test bench for the increment in which a crack runs at a fixed load (issue 14).

    python benchmarks/running_crack.py prepare notched-plate --out STATE.npz
    python benchmarks/running_crack.py prepare capsule-compression \
        --set geometry.params.size=0.05 --out STATE.npz
    python benchmarks/running_crack.py run STATE.npz [--variant plain relax1.7 ...]

``prepare`` runs a config (``gelshell.run.build_model`` / ``_options``, as ``gelshell run``
does) until its first step in which a crack runs (``StepRecord.running`` with a cracked
vertex: a slowly converging step at the smallest increment is flagged running too), and
saves the
state of the step before it (``FractureState.to_arrays``, its stepping restart entries
included, so the continued run takes the uninterrupted run's tangents and predictor), the
load of the running step and that step's reference numbers: staggered / Newton iterations,
tangents, the force after it, converged or not, and the cracked vertex set.

``run`` solves only that running increment from the saved state (the stepper's own
``increment`` and ``accept``, the increment set to the reference's, so no cutback is
re-run) once per variant, one after the other in this process after a warm-up that
compiles the kernels, and prints per variant: staggered / Newton iterations, tangent
assemblies, CPU seconds (``time.process_time``), converged or at the cap, the force after
it, the total energy (strain + crack) of the accepted state, the number of cracked
vertices (p < crack_threshold, pre-crack excluded) and their overlap with the reference
run's set (``common``) and with the first variant's (``first``). Counts are
deterministic; CPU seconds depend on the machine's load.

A variant is a name of :data:`VARIANTS` (a dict of ``FractureOptions`` overrides) or
``key=value[,key=value]`` of FractureOptions fields.

``run --profile`` also prints, per variant, where the increment's CPU time goes: calls and
exclusive CPU seconds of each part of a staggered iteration (:data:`PARTS`: tangent
assembly, factorisation, back-solves, gradients, line-search energies, the residual at the
updated p, the phase-field solve, the history, the break test, the contact update), from
wrappers around those functions (a part's time excludes the parts it calls, so the parts
add up; the rest is "other").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from typing import Any

import numpy as np

#: named variants: FractureOptions overrides of the running increment
VARIANTS: dict[str, dict[str, Any]] = {
    "plain": {},
    "relax1.5": {"relax_running": 1.5},
    "relax1.7": {"relax_running": 1.7},
    "relax1.9": {"relax_running": 1.9},
    "cap400": {"max_stagger_running": 400},
}


#: the parts of a running staggered iteration timed by ``--profile``: (label, module,
#: class, method); the residual at the updated p is FractureModel.forces without its
#: gradient, which counts as a gradient
PARTS: list[tuple[str, str, str, str]] = [
    ("tangent assembly", "gelshell.shell.model", "ShellModel", "energy_gradient_hessian"),
    ("factorisation", "gelshell.linsolve", "PardisoSolver", "factorize"),
    ("factorisation", "gelshell.linsolve", "SuperLUSolver", "factorize"),
    ("back-solve", "gelshell.linsolve", "_PardisoFactor", "solve"),
    ("back-solve", "gelshell.linsolve", "_SuperLUFactor", "solve"),
    ("gradient", "gelshell.shell.model", "ShellModel", "energy_gradient"),
    ("energy (line search)", "gelshell.shell.model", "ShellModel", "energy"),
    ("residual at the new p", "gelshell.fracture.model", "FractureModel", "forces"),
    ("phase-field solve", "gelshell.phasefield", "PhaseField", "solve"),
    ("history H", "gelshell.shell.model", "ShellModel", "driving_energy"),
    ("history H", "gelshell.phasefield", "PhaseField", "update_history"),
    ("break test", "gelshell.fracture.model", "FractureModel", "broken_by"),
    ("contact update", "gelshell.contact", "Contact", "update"),
]


class PartProfile:
    """Calls and exclusive CPU seconds (``time.process_time``: all threads) of the
    :data:`PARTS` while active (a context manager that wraps and restores the methods)."""

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}
        self.cpu: dict[str, float] = {}
        self._saved: list[tuple[type, str, Any]] = []
        self._stack: list[float] = []  # CPU seconds of the nested parts of each open call

    def _wrap(self, label: str, fn: Any) -> Any:
        def timed(*args: Any, **kw: Any) -> Any:
            t0 = time.process_time()
            self._stack.append(0.0)
            try:
                return fn(*args, **kw)
            finally:
                dt = time.process_time() - t0
                inner = self._stack.pop()
                self.cpu[label] = self.cpu.get(label, 0.0) + dt - inner
                self.calls[label] = self.calls.get(label, 0) + 1
                if self._stack:
                    self._stack[-1] += dt
        return timed

    def __enter__(self) -> "PartProfile":
        import importlib

        for label, mod, cls, meth in PARTS:
            c = getattr(importlib.import_module(mod), cls, None)
            if c is None or meth not in vars(c):
                continue
            self._saved.append((c, meth, vars(c)[meth]))
            setattr(c, meth, self._wrap(label, vars(c)[meth]))
        return self

    def __exit__(self, *exc: Any) -> None:
        for c, meth, fn in reversed(self._saved):
            setattr(c, meth, fn)
        self._saved.clear()

    def table(self, total: float) -> str:
        """The parts, their calls, CPU seconds and share of ``total`` CPU seconds."""
        lines = [f"  {'part':<24} {'calls':>6} {'CPU s':>7} {'share':>6}"]
        for label in dict.fromkeys(p[0] for p in PARTS):
            if label in self.calls:
                lines.append(f"  {label:<24} {self.calls[label]:>6} {self.cpu[label]:>7.2f} "
                             f"{self.cpu[label] / total:>6.1%}")
        rest = total - sum(self.cpu.values())
        lines.append(f"  {'other':<24} {'':>6} {rest:>7.2f} {rest / total:>6.1%}")
        return "\n".join(lines)


def _build(name: str, sets: list[str]) -> tuple[Any, Any, Any]:
    """(cfg, model, options) of an example config with overrides."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path(name), sets)
    model = build_model(cfg, build_mesh(cfg))
    return cfg, model, _options(cfg)


def _cracked(model: Any, p: np.ndarray, opts: Any) -> np.ndarray:
    """Indices of the cracked vertices (p < crack_threshold, pre-crack excluded)."""
    return np.nonzero((p < opts.crack_threshold) & model.can_crack(opts))[0]


def prepare(name: str, sets: list[str], out: str) -> None:
    """Run ``name`` to its first running step; save the state before it and the reference."""
    from gelshell.fracture import run_fracture

    cfg, model, opts = _build(name, sets)
    kept: dict[str, Any] = {"prev": None, "ref": None}
    clock = [time.process_time()]

    def callback(rec: Any, st: Any) -> bool:
        now = time.process_time()
        cpu, clock[0] = now - clock[0], now
        if rec.running and rec.cracked_vertices > 0 and kept["prev"] is not None:
            kept["ref"] = (rec, st.copy(), cpu)
            return True
        kept["prev"] = st.copy()
        logging.info("step %d lam %.6g force %.4g (%.1f CPU s)", rec.step, rec.lam,
                     rec.force, cpu)
        return False

    t0 = time.process_time()
    res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, callback=callback,
                       max_steps=cfg.solver.max_steps)
    if kept["ref"] is None:
        raise SystemExit(f"{name}: no running step ({res.reason})")
    rec, st, cpu = kept["ref"]
    prev = kept["prev"]
    arrays = {f"state.{k}": np.asarray(v) for k, v in prev.to_arrays().items()}
    arrays.update({
        "meta": np.asarray(json.dumps({"config": name, "sets": sets})),
        "ref.lam": rec.lam, "ref.stagger": rec.stagger_iterations,
        "ref.newton": rec.newton_iterations, "ref.tangents": rec.tangents,
        "ref.cutbacks": rec.cutbacks, "ref.converged": rec.converged,
        "ref.broken": rec.broken, "ref.force": rec.force, "ref.wall": rec.wall,
        "ref.cpu_step": cpu, "ref.cpu_run": time.process_time() - t0,
        "ref.strain_energy": rec.strain_energy, "ref.crack_energy": rec.crack_energy,
        "ref.p": st.p, "ref.cracked": _cracked(model, st.p, opts)})
    np.savez(out, **arrays)
    print(f"{name}: state at step {prev.step} (lam {prev.lam:.9g}), running step {rec.step} "
          f"at lam {rec.lam:.9g}: {rec.stagger_iterations} staggered, "
          f"{rec.newton_iterations} Newton, {rec.tangents} tangents, {rec.cutbacks} "
          f"cutbacks, converged {rec.converged}, force {rec.force:.6g}, "
          f"{len(arrays['ref.cracked'])} cracked; saved {out}")


def load(path: str) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
    """(cfg, model, options, state, reference) of a ``prepare`` file."""
    from gelshell.fracture import FractureState

    d = dict(np.load(path, allow_pickle=False))
    meta = json.loads(str(d["meta"]))
    cfg, model, opts = _build(meta["config"], meta["sets"])
    st = FractureState.from_arrays({k[len("state."):]: v for k, v in d.items()
                                    if k.startswith("state.")})
    ref = {k[len("ref."):]: v for k, v in d.items() if k.startswith("ref.")}
    ref["name"] = meta["config"]
    return cfg, model, opts, st, ref


def running_increment(cfg: Any, model: Any, opts: Any, st: Any, lam: float,
                      fresh_tangent: bool = False) -> tuple[Any, Any, Any, float]:
    """Solve the increment st.lam -> lam with ``opts`` as the stepper does (its tangent
    and predictor restored from the state); (record, accepted state, attempt, CPU s).
    ``fresh_tangent``: drop the restored tangent, as after a Newton failure (the
    reference's running attempt followed a failed attempt when its step had a Newton
    cutback: the coarse compressed capsule's did, and with the restored tangent its first
    mechanics solve fails instead)."""
    from gelshell.fracture.stepping import _Stepper

    run = _Stepper(model, cfg.solver.lam_end, cfg.solver.steps, opts, st)
    run.start()
    if fresh_tangent:
        run.tan.fac = None
    run.dlam = abs(lam - st.lam)
    c0 = time.process_time()
    att, n_cut, t0 = run.increment()
    cpu = time.process_time() - c0
    if abs(run.lam_try - lam) > 1e-12 * max(abs(lam), 1.0):
        # the attempt at lam failed (Newton) and was cut back: report where it went
        print(f"  (the increment was cut back {n_cut} times, to lam {run.lam_try:.9g} instead "
              f"of {lam:.9g})")
    rec = run.accept(att, n_cut, t0)
    return rec, run.st, att, cpu


def variant_options(opts: Any, v: str) -> Any:
    """``opts`` with the overrides of variant ``v``: names of :data:`VARIANTS` and
    ``key=value`` items, comma-separated."""
    kw: dict[str, Any] = {}
    for item in v.split(","):
        if item in VARIANTS:
            kw.update(VARIANTS[item])
        else:
            key, _, val = item.partition("=")
            cur = getattr(opts, key)
            if isinstance(cur, bool):
                kw[key] = val.lower() in ("1", "true", "yes")
            elif isinstance(cur, str):
                kw[key] = val
            elif isinstance(cur, int):
                kw[key] = int(val)
            else:  # float or None-able float
                kw[key] = None if val == "None" else float(val)
    return dataclasses.replace(opts, **kw)


def run_variants(path: str, variants: list[str], fresh_tangent: bool = False,
                 profile: bool = False) -> list[dict[str, Any]]:
    """One row per variant (see the module docstring); printed as they come; with
    ``profile`` each followed by its :class:`PartProfile` table."""
    from gelshell.fracture import run_fracture

    cfg, model, opts, st, ref = load(path)
    run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, opts)  # compile the kernels
    ref_set = set(int(i) for i in ref["cracked"])
    print(f"{ref['name']}: running increment lam {st.lam:.9g} -> {float(ref['lam']):.9g}; "
          f"reference: {int(ref['stagger'])} staggered, {int(ref['newton'])} Newton, "
          f"{int(ref['tangents'])} tangents, converged {bool(ref['converged'])}, force "
          f"{float(ref['force']):.6g}, {len(ref_set)} cracked, total energy "
          f"{float(ref['strain_energy'] + ref['crack_energy']):.8g}")
    print(f"{'variant':<28} {'status':<9} {'stag':>5} {'Newt':>5} {'tang':>5} {'CPU s':>7} "
          f"{'force':>11} {'E total':>13} {'crack':>11} {'cracked':>7} {'common':>6} {'first':>6}")
    rows = []
    for v in variants:
        o = variant_options(opts, v)
        prof = PartProfile()
        if profile:
            with prof:
                rec, new, att, cpu = running_increment(cfg, model, o, st, float(ref["lam"]),
                                                       fresh_tangent)
        else:
            rec, new, att, cpu = running_increment(cfg, model, o, st, float(ref["lam"]),
                                                   fresh_tangent)
        cr = set(int(i) for i in _cracked(model, new.p, o))
        row = dict(variant=v, status=att.status, stagger=rec.stagger_iterations,
                   newton=rec.newton_iterations, tangents=rec.tangents, cpu=cpu,
                   force=rec.force, energy=rec.strain_energy + rec.crack_energy,
                   crack=rec.crack_energy, cracked=len(cr), common=len(cr & ref_set),
                   p=new.p, set=cr)
        first = rows[0]["set"] if rows else cr
        rows.append(row)
        print(f"{v:<28} {att.status:<9} {row['stagger']:>5} {row['newton']:>5} "
              f"{row['tangents']:>5} {cpu:>7.1f} {rec.force:>11.5g} {row['energy']:>13.8g} "
              f"{row['crack']:>11.5g} {row['cracked']:>7} {row['common']:>6} "
              f"{len(cr & first):>6}", flush=True)
        if profile:
            print(prof.table(cpu), flush=True)
    if len(rows) > 1:
        base = rows[0]["p"]
        for r in rows[1:]:
            print(f"  max|p - p({rows[0]['variant']})| of {r['variant']}: "
                  f"{float(np.max(np.abs(r['p'] - base))):.3g}")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("prepare")
    a.add_argument("config")
    a.add_argument("--set", action="append", default=[], dest="sets")
    a.add_argument("--out", required=True)
    b = sub.add_parser("run")
    b.add_argument("state")
    b.add_argument("--variant", nargs="+", default=["plain"])
    b.add_argument("--fresh-tangent", action="store_true",
                   help="start without the restored tangent (see running_increment)")
    b.add_argument("--profile", action="store_true",
                   help="print where each variant's CPU time goes (PartProfile)")
    ap.add_argument("-v", action="store_true", help="INFO logging")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO if args.v else logging.WARNING,
                        format="%(asctime)s %(name)s %(message)s")
    if args.cmd == "prepare":
        prepare(args.config, args.sets, args.out)
    else:
        run_variants(args.state, args.variant, args.fresh_tangent, args.profile)


if __name__ == "__main__":
    main()
