"""The crack initiation of coarse seed configs by both schemes: the first cracked step's
load and monitored displacement against the located ones, and what locating costs.

    python benchmarks/initiation.py                      # biosensor-gc0.6 and notched plate
    python benchmarks/initiation.py notched-plate --schemes staggered
    python benchmarks/initiation.py biosensor-gc0.6 --size seed   # the seed's own mesh

Each configuration is built once (``gelshell.run.build_mesh`` / ``build_model`` /
``_options``, as ``gelshell run`` builds it, with the coarse overrides of ``COARSE``) and
run with ``run_fracture`` once per scheme in this process, after a short run that compiles
the kernels. One run gives both answers: the initiation record keeps the step's own values
(``step_lam``, ``step_displacement``) beside the located ones
(docs/phasefield.md#locating-the-initiation). The cost of locating (its probe increments,
their Newton and staggered iterations, wall and CPU seconds) is taken by wrapping
``locate_initiation`` in this process; the ratio to the run's CPU seconds is what survives
a loaded machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

#: the coarse meshes: the biosensor as in tests/test_seed_examples.py, the notched plate as
#: it is configured
COARSE = {"biosensor-gc0.6": ["geometry.params.heart_size=2.5",
                              "geometry.params.sensor_site_size=0.6",
                              "geometry.params.sensor_size=0.6"],
          "notched-plate": []}


def run_one(name: str, schemes: list[str], size: str = "coarse") -> list[dict[str, Any]]:
    """One row per scheme of config ``name`` (``size`` "seed": without the overrides)."""
    import gelshell.fracture.stepping as stepping
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    calls: list[dict[str, Any]] = []
    original = stepping.locate_initiation

    def timed(*args: Any, **kw: Any) -> Any:
        t, c = time.perf_counter(), time.process_time()
        out = original(*args, **kw)
        calls.append(dict(wall=time.perf_counter() - t, cpu=time.process_time() - c,
                          loc=out))
        return out

    cfg = load_config(example_path(name), COARSE.get(name, []) if size == "coarse" else [])
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    base = _options(cfg)
    run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, base)  # compile outside the rows
    rows = []
    stepping.locate_initiation = timed
    try:
        for scheme in schemes:
            opts = dataclasses.replace(base, scheme=scheme)
            calls.clear()
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts)
            row: dict[str, Any] = dict(config=name, scheme=scheme, tri=mesh.n_triangles,
                                       wall=time.perf_counter() - t0,
                                       cpu=time.process_time() - c0,
                                       steps=len(res.history) - 1,
                                       newton=res.newton_iterations,
                                       stagger=res.stagger_iterations,
                                       tangents=sum(r.tangents for r in res.history),
                                       end=res.reason)
            ini = res.initiation
            if ini is not None:
                row.update(step=ini.step, step_lam=ini.step_lam,
                           step_disp=ini.step_displacement, lam=ini.lam,
                           disp=ini.displacement, width=ini.lam_tolerance,
                           probes=ini.probes, point=tuple(float(c) for c in ini.point))
            if calls:
                loc = calls[0]["loc"]
                row.update(loc_wall=calls[0]["wall"], loc_cpu=calls[0]["cpu"],
                           loc_newton=loc.newton, loc_stagger=loc.stagger,
                           loc_tangents=loc.tangents)
            rows.append(row)
    finally:
        stepping.locate_initiation = original
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    head = ("config (triangles)", "scheme", "step: lam, displacement", "located: lam, "
            "displacement (bracket)", "probes (Newton, staggered, tangents)",
            "run: Newton, staggered, tangents", "CPU s locating / run", "initiation point")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        if "step" not in r:
            print(f"| {r['config']} ({r['tri']}) | {r['scheme']} | no crack | | | | | |")
            continue
        pt = ", ".join(f"{c:.4g}" for c in r["point"])
        cost = (f"{r.get('loc_cpu', 0.0):.2f} / {r['cpu']:.1f} "
                f"({100 * r.get('loc_cpu', 0.0) / r['cpu']:.1f} %)")
        print(f"| {r['config']} ({r['tri']}) | {r['scheme']} | step {r['step']}: "
              f"{r['step_lam']:.5f}, {r['step_disp']:.5g} | {r['lam']:.6f}, "
              f"{r['disp']:.6g} ({r['width']:.1e}) | {r['probes']} "
              f"({r.get('loc_newton', 0)}, {r.get('loc_stagger', 0)}, "
              f"{r.get('loc_tangents', 0)}) | {r['newton']}, {r['stagger']}, "
              f"{r['tangents']} | {cost} | ({pt}) |")
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["config"], {})[r["scheme"]] = r
    for c, w in by.items():
        if all(s in w and "step" in w[s] for s in ("staggered", "monolithic")):
            a, b = w["staggered"], w["monolithic"]
            print(f"{c}: displacement at initiation monolithic vs staggered, step "
                  f"{(b['step_disp'] / a['step_disp'] - 1) * 100:+.2f} %, located "
                  f"{(b['disp'] / a['disp'] - 1) * 100:+.3f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("configs", nargs="*", default=list(COARSE))
    ap.add_argument("--schemes", nargs="+", default=["staggered", "monolithic"])
    ap.add_argument("--size", choices=["coarse", "seed"], default="coarse")
    args = ap.parse_args()
    rows = []
    for name in args.configs:
        rows += run_one(name, args.schemes, args.size)
    print_table(rows)


if __name__ == "__main__":
    main()
