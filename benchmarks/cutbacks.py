"""The work thrown away in cut-back attempts, per attempt, and the answers of the run.

    python benchmarks/cutbacks.py CONFIG [--set PATH=VALUE ...] [--json OUT.json]
    python benchmarks/cutbacks.py --compare BEFORE.json AFTER.json

Runs one built-in config (by default at the coarse size of ``benchmarks/solvers.py``
``COARSE``; ``--seed`` for the config's own mesh) with ``run_fracture`` exactly as
``gelshell run`` runs it, after a short run that compiles the kernels, and records every
increment attempt the stepping makes: its load, status and reason, Newton iterations,
tangent assemblies, staggered iterations and CPU time. Printed: the totals of the accepted
and of the rejected attempts (cut back), the rejected ones by cause, the initiation
probes, and the answers of issue 14 point 3 (peak force and its displacement, the located
displacement at initiation, the initiation vertex, the final cracked set, the dissipated
energy, how the run ended). ``--json`` keeps them; ``--compare`` prints the relative
differences of two such files (the answers: peak force within 1 %, displacement at
initiation within 2 %, the same initiation vertex and crack set, dissipated energy within
3 %) and the ratio of the counts.

The attempts are counted by wrapping the stepping's increment solver in this process
(nothing in the library is changed), so the script also measures an older gelshell
(``PYTHONPATH=OLD/src``): the counts are deterministic, unlike the times.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solvers import overrides  # noqa: E402

#: the causes of a rejected attempt, by the start of its reason
CAUSES = (("p changes by", "dp_cut"), ("staggered iteration not contracting", "not contracting"),
          ("staggered iteration diverging", "diverging"),
          ("staggered iteration not converged", "max_stagger"), ("Newton", "Newton failed"))


def _cause(reason: str) -> str:
    for start, name in CAUSES:
        if reason.startswith(start):
            return name
    return reason[:40] or "?"


def run(name: str, sets: list[str], seed: bool) -> dict[str, Any]:
    """One run of config ``name``: its attempts and answers."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture, stepping
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path(name), ([] if seed else overrides(name)) + sets)
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    opts = _options(cfg)
    run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, opts)  # compile outside the count
    attempts: list[dict[str, Any]] = []
    phase = ["step"]
    real_solver, real_locate = stepping._increment_solver, stepping.locate_initiation

    def solver(o: Any) -> Any:
        inner = real_solver(o)

        def counted(model: Any, st: Any, lam: float, *args: Any, **kw: Any) -> Any:
            t0 = time.process_time()
            att = inner(model, st, lam, *args, **kw)
            attempts.append(dict(phase=phase[0], lam=float(lam), status=att.status,
                                 reason=att.reason, newton=int(att.newton),
                                 tangents=int(att.tangents), stagger=int(att.stagger),
                                 cpu=time.process_time() - t0))
            return att
        return counted

    def locate(*args: Any, **kw: Any) -> Any:
        phase[0] = "probe"
        try:
            return real_locate(*args, **kw)
        finally:
            phase[0] = "step"

    stepping._increment_solver, stepping.locate_initiation = solver, locate
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        stepping._increment_solver, stepping.locate_initiation = real_solver, real_locate
    ini = res.initiation
    cracked = (res.state.p < opts.crack_threshold) & model.can_crack(opts)
    peak = res.peak
    return dict(config=name, sets=sets, triangles=mesh.n_triangles, wall=wall, cpu=cpu,
                steps=len(res.history) - 1, attempts=attempts,
                peak_force=peak.force, peak_disp=peak.displacement_monitor,
                init_disp=ini.displacement if ini is not None else None,
                init_vertex=int(ini.vertex) if ini is not None else None,
                init_point=[float(c) for c in ini.point] if ini is not None else None,
                init_l=float(model.phasefield.l[ini.vertex]) if ini is not None else None,
                dissipated=res.dissipated, cracked=np.flatnonzero(cracked).tolist(),
                end=res.reason, at_break=bool(getattr(res.history[-1], "at_break", False)),
                converged_last=bool(res.history[-1].converged))


def totals(r: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Sums of the counts of the accepted, rejected and probe attempts, and of the
    rejected ones by cause."""
    out: dict[str, dict[str, float]] = {}
    for a in r["attempts"]:
        if a["phase"] == "probe":
            keys = ["probes"]
        elif a["status"] in ("converged", "broken", "stalled"):
            keys = ["accepted"]
        else:
            keys = ["rejected", "rejected: " + _cause(a["reason"])]
        for k in keys:
            t = out.setdefault(k, dict(n=0, stagger=0, newton=0, tangents=0, cpu=0.0))
            t["n"] += 1
            for c in ("stagger", "newton", "tangents", "cpu"):
                t[c] += a[c]
    return out


def report(r: dict[str, Any]) -> None:
    print(f"# {r['config']} {' '.join(r['sets'])} ({r['triangles']} triangles): "
          f"{r['steps']} steps, {r['wall']:.1f} s wall, {r['cpu']:.1f} CPU s; {r['end']}")
    print("| attempts | n | staggered | Newton | tangents | CPU s |\n|---|---|---|---|---|---|")
    for k, t in sorted(totals(r).items()):
        print(f"| {k} | {t['n']} | {t['stagger']} | {t['newton']} | {t['tangents']} | "
              f"{t['cpu']:.1f} |")
    for a in r["attempts"]:
        if a["phase"] == "step" and a["status"] not in ("converged", "broken", "stalled"):
            print(f"  rejected at lam {a['lam']:.6g}: {a['stagger']} staggered, "
                  f"{a['newton']} Newton, {a['tangents']} tangents: {a['reason']}")
    print(f"peak force {r['peak_force']:.6g} at {r['peak_disp']:.6g}; initiation at "
          f"{r['init_disp']}, vertex {r['init_vertex']}; dissipated {r['dissipated']:.6g}; "
          f"{len(r['cracked'])} cracked; last step converged {r['converged_last']}, "
          f"at_break {r['at_break']}")


def compare(a: dict[str, Any], b: dict[str, Any]) -> None:
    def rel(k: str) -> str:
        if a[k] is None or b[k] is None:
            return f"{a[k]} / {b[k]}"
        return f"{(b[k] / a[k] - 1.0) * 100.0:+.2f} %"

    ca, cb = set(a["cracked"]), set(b["cracked"])
    apart = (float(np.linalg.norm(np.subtract(a["init_point"], b["init_point"])) / a["init_l"])
             if a["init_point"] and b["init_point"] else float("nan"))
    print(f"{a['config']}: peak force {rel('peak_force')}, u at peak {rel('peak_disp')}, "
          f"u at initiation {rel('init_disp')}, dissipated {rel('dissipated')}; initiation "
          f"vertex {a['init_vertex']} / {b['init_vertex']} ({apart:.2f} l apart); cracked "
          f"common / union {len(ca & cb)} / {len(ca | cb)}; steps {a['steps']} / "
          f"{b['steps']}")
    ta, tb = totals(a), totals(b)
    for k in ("accepted", "rejected", "probes"):
        x, y = ta.get(k, {}), tb.get(k, {})
        print(f"  {k}: " + ", ".join(f"{c} {x.get(c, 0):.4g} -> {y.get(c, 0):.4g}"
                                     for c in ("n", "stagger", "newton", "tangents", "cpu")))
    print(f"  CPU s {a['cpu']:.1f} -> {b['cpu']:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", nargs="?")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--seed", action="store_true", help="the config's own mesh")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--log", type=Path, help="write the DEBUG log of the fracture solver "
                    "(each staggered iteration's dp, |r|, Newton) to this file")
    args = ap.parse_args()
    if args.compare:
        a, b = (json.loads(p.read_text()) for p in args.compare)
        compare(a, b)
        return
    if not args.config:
        ap.error("a config name (or --compare)")
    if args.log:
        import logging

        handler = logging.FileHandler(args.log, mode="w")
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        lg = logging.getLogger("gelshell.fracture")
        lg.setLevel(logging.DEBUG)
        lg.addHandler(handler)
    r = run(args.config, args.set, args.seed)
    report(r)
    if args.json:
        args.json.write_text(json.dumps(r, indent=1, default=float))


if __name__ == "__main__":
    main()
