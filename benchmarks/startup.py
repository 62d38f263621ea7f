"""Where the seconds of a fresh process go before the first steps end: imports, meshing,
model set-up, numba compilation, JAX tracing / lowering / XLA compilation, per kernel.

    python benchmarks/startup.py                      # quick start: a cold, then a warm run
    python benchmarks/startup.py --runs cold warm warm --steps 2
    python benchmarks/startup.py --config notched-plate --set solver.max_steps=3
    python benchmarks/startup.py --full --out runs    # the whole quick-start run (to the break),
                                                      # results kept in runs/cold-0, runs/warm-1
    python benchmarks/startup.py --no-background      # numba compiled when first called
    python benchmarks/startup.py --no-prepare         # JAX kernels compiled when first called

Each run is a fresh Python process (what a user's ``gelshell run`` is) running
``run_config`` on the quick-start configuration (``capsule-compression-glued`` at element
size 0.05, ``--steps`` steps, no pictures). "cold": empty caches (``NUMBA_CACHE_DIR``,
``GELSHELL_JAX_CACHE`` and ``XDG_CACHE_HOME`` point into a new temporary folder: a fresh
install's first run); "warm": the same folders again (a second run). The child reports, on
the CPU clock of the process (``time.process_time``: all its threads) and the wall clock:
the phases (imports, mesh, model, step 0, step 1, ...), and per kernel the JAX events
(``jax.monitoring``: jaxpr tracing, lowering to MLIR, XLA backend compilation; the names
are the jitted functions') and the numba compilations (``numba:compile`` events of the
top-level dispatchers; a cache hit is no event). The parent adds the process's wall and
CPU (user + sys, from ``wait4``) including the interpreter's start. Read the counts and the
ratios cold : warm; on a loaded machine the wall is 3-6x an idle one's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

QUICK_CONFIG = "capsule-compression-glued"
QUICK = ["geometry.params.size=0.05"]  # the README's quick start (this config only)
JAX_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
              "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
              "/jax/core/compile/backend_compile_duration": "compile"}


# ----------------------------------------------------------------------------- child
def child(args: argparse.Namespace) -> dict[str, Any]:
    """One run in this (fresh) process; returns the measurements."""
    clock = {"phase": "imports"}
    phases: dict[str, list[float]] = {}
    t_cpu, t_wall = time.process_time(), time.perf_counter()

    def mark(name: str) -> None:
        """End the current phase, start ``name``."""
        nonlocal t_cpu, t_wall
        c, w = time.process_time(), time.perf_counter()
        phases[clock["phase"]] = [c - t_cpu, w - t_wall]
        clock["phase"] = name
        t_cpu, t_wall = c, w

    import numpy  # noqa: F401
    import scipy.sparse  # noqa: F401
    mark("import gelshell")
    import gelshell.run as grun
    from gelshell.cli.run import resolve_config
    from gelshell.config import load_config
    mark("import jax")
    from gelshell._jax import jax_x64
    jax = jax_x64()
    import jax.monitoring
    mark("import numba + fastforms")
    try:
        from gelshell.shell import fastforms  # noqa: F401
        import numba.core.event as nev
    except ImportError:
        nev = None
    mark("config")

    kernels: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    by_phase: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))

    def on_jax(event: str, duration: float, **kw: Any) -> None:
        kind = JAX_EVENTS.get(event)
        if kind is None:
            return
        name = str(kw.get("fun_name", "?"))
        kernels[f"jax {name}"][kind] += duration
        kernels[f"jax {name}"][kind + " n"] += 1
        by_phase[clock["phase"]][f"jax {kind}"] += duration

    jax.monitoring.register_event_duration_secs_listener(on_jax)
    if nev is not None:
        class NumbaTimer(nev.Listener):
            """Wall seconds of each top-level numba compilation (nested ones inside)."""

            def __init__(self) -> None:
                self.stack: list[tuple[str, float]] = []

            def on_start(self, event: Any) -> None:
                d = event.data["dispatcher"]
                self.stack.append((getattr(d, "__qualname__", str(d)), time.perf_counter()))

            def on_end(self, event: Any) -> None:
                name, t0 = self.stack.pop()
                if not self.stack:
                    dt = time.perf_counter() - t0
                    kernels[f"numba {name}"]["compile"] += dt
                    kernels[f"numba {name}"]["compile n"] += 1
                    by_phase[clock["phase"]]["numba compile"] += dt

        nev.register("numba:compile", NumbaTimer())

    quick = QUICK if args.config == QUICK_CONFIG else []
    cfg = load_config(resolve_config(args.config), overrides=quick + list(args.set)
                      + ([] if args.full else [f"solver.max_steps={args.steps}"]))
    build_mesh, build_model = grun.build_mesh, grun.build_model

    def timed_mesh(*a: Any, **k: Any) -> Any:
        mark("mesh")
        return build_mesh(*a, **k)

    def timed_model(*a: Any, **k: Any) -> Any:
        mark("model")
        out = build_model(*a, **k)
        mark("step 0")
        return out

    steps: list[int] = []

    def on_step(rec: Any) -> None:
        steps.append(int(rec.step))
        mark(f"step {rec.step + 1}")

    grun.build_mesh, grun.build_model = timed_mesh, timed_model
    if args.no_background and nev is not None:  # compile on first call, as before
        from gelshell.shell import fastforms as ff
        ff.compile_in_background = lambda calls: None
    if args.no_prepare:  # the JAX kernels compiled on first call, not in a thread ahead
        from gelshell.shell.model import ShellModel
        ShellModel.prepare_kernels = lambda self: None  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as out:
        folder = Path(args.out) if args.out else Path(out) / "run"
        summary = grun.run_config(cfg, folder, quiet=True, pictures=False, on_step=on_step)
    last = clock["phase"]
    mark("end")
    phases["finish"] = phases.pop(last)
    return {"phases": phases, "kernels": kernels, "by_phase": by_phase, "steps": len(steps),
            "status": summary.status}


# ----------------------------------------------------------------------------- parent
def run_child(kind: str, caches: Path, args: argparse.Namespace, i: int) -> dict[str, Any]:
    """One fresh process on the caches in ``caches``; adds its wall and CPU."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(caches / "numba"),
               GELSHELL_JAX_CACHE=str(caches / "jax"), XDG_CACHE_HOME=str(caches / "xdg"))
    out = caches / f"{kind}-{time.time_ns()}.json"
    cmd = [sys.executable, __file__, "--child", str(out), "--config", args.config,
           "--steps", str(args.steps)] + (["--full"] if args.full else []) \
        + (["--no-background"] if args.no_background else []) \
        + (["--no-prepare"] if args.no_prepare else []) \
        + (["--out", str(Path(args.out) / f"{kind}-{i}")] if args.out else [])
    for s in args.set:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"the {kind} run failed (status {status})")
    res = json.loads(out.read_text())
    res.update(kind=kind, wall=wall, cpu=ru.ru_utime + ru.ru_stime)
    return res


def table(runs: list[dict[str, Any]]) -> str:
    """The phase and kernel tables of the runs side by side (CPU s / wall s)."""
    names = [r["kind"] for r in runs]
    lines = ["| phase | " + " | ".join(f"{n} CPU s | {n} wall s" for n in names) + " |",
             "|---|" + "---|---|" * len(runs)]
    phases = list(dict.fromkeys(p for r in runs for p in r["phases"]))
    for p in phases:
        cells = [r["phases"].get(p, [float("nan")] * 2) for r in runs]
        lines.append(f"| {p} | " + " | ".join(f"{c:.2f} | {w:.2f}" for c, w in cells) + " |")
    lines.append("| whole process (incl. interpreter start) | "
                 + " | ".join(f"{r['cpu']:.2f} | {r['wall']:.2f}" for r in runs) + " |")
    lines += ["", "compile work inside the phases (wall s: JAX trace / lower / XLA compile, "
              "numba compile):", "",
              "| phase | " + " | ".join(names) + " |", "|---|" + "---|" * len(runs)]
    for p in phases:
        cells = []
        for r in runs:
            d = r["by_phase"].get(p, {})
            cells.append(" / ".join(f"{d.get(k, 0.0):.2f}" for k in
                                    ("jax trace", "jax lower", "jax compile", "numba compile")))
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    lines += ["", "per kernel (wall s; n = events):", "",
              "| kernel | " + " | ".join(f"{n} trace / lower / compile (n)" for n in names)
              + " |", "|---|" + "---|" * len(runs)]
    kern = sorted({k for r in runs for k in r["kernels"]},
                  key=lambda k: -max(sum(v for kk, v in r["kernels"].get(k, {}).items()
                                         if not kk.endswith(" n")) for r in runs))
    for k in kern:
        cells = []
        for r in runs:
            d = r["kernels"].get(k, {})
            n = int(max(d.get("trace n", 0), d.get("compile n", 0)))
            cells.append(f"{d.get('trace', 0):.2f} / {d.get('lower', 0):.2f} / "
                         f"{d.get('compile', 0):.2f} ({n})" if d else "-")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=QUICK_CONFIG)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--steps", type=int, default=1, help="steps after step 0 (max_steps)")
    ap.add_argument("--full", action="store_true", help="the whole run (no max_steps)")
    ap.add_argument("--runs", nargs="+", default=["cold", "warm"], choices=["cold", "warm"])
    ap.add_argument("--out", help="keep the runs' results folders in OUT/<kind>-<i>")
    ap.add_argument("--no-background", action="store_true",
                    help="no background compilation of the numba kernels")
    ap.add_argument("--no-prepare", action="store_true",
                    help="no background compilation of the JAX kernels")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        args.child.write_text(json.dumps(child(args)))
        return
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="gelshell-startup-") as tmp:
        caches = Path(tmp)
        runs = []
        for i, kind in enumerate(args.runs):
            if kind == "cold":  # empty caches again
                for sub in ("numba", "jax", "xdg"):
                    d = caches / sub
                    if d.exists():
                        import shutil
                        shutil.rmtree(d)
            runs.append(run_child(kind, caches, args, i))
    quick = QUICK if args.config == QUICK_CONFIG else []
    print(f"{args.config} {' '.join(quick + args.set)}, steps {runs[0]['steps']} "
          f"({runs[0]['status']}); load average before {load[0]:.2f} after "
          f"{os.getloadavg()[0]:.2f}")
    print(table(runs))


if __name__ == "__main__":
    main()
