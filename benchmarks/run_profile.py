"""Where the CPU time of a fracture run goes: cProfile of one warm run, split into parts.

    python benchmarks/run_profile.py                         # coarse glued capsule + notched plate
    python benchmarks/run_profile.py notched-plate --top 40 --out np.prof
    python benchmarks/run_profile.py capsule-shear-glued --scheme monolithic

Each config is built and run as ``benchmarks/solvers.py`` runs it (its coarse overrides,
``run_fracture`` with the options of ``gelshell run``, a short compiling run first, so no
JAX tracing or numba compilation is in the profile), once, under cProfile on the CPU clock
(``time.process_time``: all threads of the process, so a loaded machine changes it less
than the wall clock). Prints the run's counts, then the CPU seconds, share, calls and
milliseconds per call of the parts (the cumulative time of the functions that do them,
inclusive), the "rest" (the total minus the parts), and the top functions by self time.

The parts: the tangent assembly, the (PARDISO or SuperLU) factorisations of the mechanics,
the phase-field solve and the driving energy (these four are ``benchmarks/solvers.py``'s
assembly / factorisation / phase field), and what its "other" consists of: the gradient
(residual) evaluations, the energies of the line search, the back-substitutions, the
reduction of the tangent through the constraint map, the round-off floor, the contact
terms, and the stepping's bookkeeping of an accepted step (less the residual share of
the force rule, whose tangent, factorisation and gradients are counted above). (The phase
field's SuperLU factorisations are inside its solve: the factorisation row counts the
mechanics' only.)
cProfile adds a few per cent per Python call: read the shares and the ratios before/after
of one machine, not the digits.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import pstats
import time

from solvers import overrides

#: (label, file suffix, function name): the parts, their cumulative CPU time
PARTS = [("tangent assembly", "shell/model.py", "energy_gradient_hessian"),
         ("factorisation", "linsolve.py", "factorize"),
         ("phase-field solve", "phasefield.py", "solve"),
         ("driving energy", "shell/model.py", "driving_energy"),
         ("gradients", "shell/model.py", "energy_gradient"),
         ("energies", "shell/model.py", "element_energies"),
         ("back-solves", "linsolve.py", "solve"),
         ("reduce tangent", "constraints.py", "reduce_matrix"),
         ("round-off floor", "newton.py", "round_off_floor"),
         ("contact", "contact.py", "energy_gradient"),
         ("accepted steps", "stepping.py", "accept")]
#: parts whose own time is less that of a nested function whose work the parts above
#: count: the force rule's residual share (a tangent, a factorisation, two gradients)
LESS = {"accepted steps": ("fracture/model.py", "residual_share")}


def cumulative(stats: pstats.Stats, suffix: str, func: str,
               exclude: tuple[str, ...] = ()) -> tuple[float, int]:
    """(cumulative seconds, calls) of the functions ``func`` defined in a file ending in
    ``suffix``; with ``exclude``, less their calls from functions of those names (the
    SuperLU factorisations the phase field makes: they are its solve's)."""
    t, n = 0.0, 0
    items = stats.stats.items()  # type: ignore[attr-defined]
    for (path, _, name), (_, nc, _, ct, callers) in items:
        if name != func or not path.endswith(suffix):
            continue
        t, n = t + ct, n + nc
        for (_, _, cname), (_, cnc, _, cct) in callers.items():
            if cname in exclude:
                t, n = t - cct, n - cnc
    return t, n


def profile(name: str, scheme: str, top: int, out: str | None) -> None:
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path(name), overrides(name))
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    opts = _options(cfg)
    if scheme != "staggered":
        opts = dataclasses.replace(opts, scheme=scheme)
    run_fracture(model, 1e-3 * cfg.solver.lam_end, 1, opts)  # compile outside the profile
    prof = cProfile.Profile(time.process_time)
    c0, t0 = time.process_time(), time.perf_counter()
    prof.enable()
    res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts)
    prof.disable()
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    print(f"## {name} ({scheme}, {mesh.n_triangles} triangles, {model.amap.n_free} DOFs): "
          f"CPU {cpu:.2f} s, wall {wall:.2f} s; {len(res.history) - 1} steps, "
          f"{res.newton_iterations} Newton, {res.stagger_iterations} staggered; {res.reason}")
    if out:
        prof.dump_stats(out)
    stats = pstats.Stats(prof)
    print("| part | CPU s | share | calls | ms per call |\n|---|---|---|---|---|")
    seen = 0.0
    for label, suffix, func in PARTS:
        excl = ("solve_spd", "splu") if label == "factorisation" else ()
        t, n = cumulative(stats, suffix, func, excl)
        if label in LESS:
            t -= cumulative(stats, *LESS[label])[0]
        seen += t
        print(f"| {label} | {t:.2f} | {100 * t / cpu:.1f} % | {n} | "
              f"{1e3 * t / max(n, 1):.2f} |")
    print(f"| rest | {cpu - seen:.2f} | {100 * (cpu - seen) / cpu:.1f} % | | |")
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(top)
    print("\n".join(line for line in s.getvalue().splitlines()
                    if line.strip() and "function calls" not in line))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("configs", nargs="*", default=["capsule-compression-glued", "notched-plate"])
    ap.add_argument("--scheme", default="staggered", choices=["staggered", "monolithic"])
    ap.add_argument("--top", type=int, default=25, help="functions by self time")
    ap.add_argument("--out", help="write the (last) profile here (pstats format)")
    args = ap.parse_args()
    for name in args.configs:
        profile(name, args.scheme, args.top, args.out)


if __name__ == "__main__":
    main()
