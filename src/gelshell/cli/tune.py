"""``gelshell tune CONFIG --target survive|initiate ...``: the Gc (or recipe water
fraction) that meets a design goal, by bracketing and bisection on full runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _pair(text: str) -> tuple[str, float]:
    k, sep, v = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return k.strip(), float(v)


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    from .sweep import add_executor_options

    p = sub.add_parser("tune", help="find the Gc (or water fraction) that meets a target",
                       description="Answer a design question by full runs: (survive) the "
                                   "smallest Gc for which the device has no crack "
                                   "initiation (or is not broken) up to a load; (initiate) "
                                   "the Gc at which the crack initiates at a given "
                                   "displacement. Bracketing, then bisection; every "
                                   "evaluation is listed and kept in OUT.")
    p.add_argument("config", help="built-in example name or a .toml file")
    p.add_argument("--target", required=True, choices=("survive", "initiate"))
    at = p.add_mutually_exclusive_group(required=True)
    at.add_argument("--lam", type=float, help="target load factor")
    at.add_argument("--displacement", type=float,
                    help="target monitored displacement (lam x |prescribed displacement|)")
    p.add_argument("--criterion", choices=("initiation", "broken"), default="initiation",
                   help="survive means: no crack initiation (default) or not broken")
    p.add_argument("--parameter", default="Gc",
                   help="Gc (default) or an input of the --recipe table, e.g. water")
    p.add_argument("--recipe", type=Path, metavar="TABLE", help="recipe table (CSV/TOML)")
    p.add_argument("--fix", type=_pair, action="append", default=[], metavar="NAME=VALUE",
                   help="other recipe inputs, e.g. --fix filler=0.05")
    p.add_argument("--part", type=int, action="append", metavar="I",
                   help="[[parts]] index to tune (default: every part with a Gc)")
    p.add_argument("--start", type=float, help="first Gc (default: the config's)")
    p.add_argument("--bracket", type=float, nargs=2, metavar=("LO", "HI"),
                   help="initial bracket (recipe: default the table's data range)")
    p.add_argument("--rtol", type=float, default=0.01,
                   help="relative tolerance on Gc (default 0.01)")
    p.add_argument("--atol", type=float, default=None,
                   help="absolute tolerance on a recipe input (default 1e-3 x range)")
    p.add_argument("--factor", type=float, default=4.0,
                   help="bracketing step factor on Gc (default 4)")
    p.add_argument("--max-runs", type=int, default=40)
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override a configuration value for every run")
    p.add_argument("--out", "-o", type=Path, default=None,
                   help="tune folder (default results/<name>-tune; must be new)")
    add_executor_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..sweep import make_executor
    from ..tune import EVALUATION_COLUMNS, Target, tune
    from .run import resolve_config
    from .sweep import format_table, quiet_dask, run_line

    path = resolve_config(args.config)
    name = load_config(path, overrides=args.set).name
    out = args.out or Path("results") / f"{name}-tune"
    recipe = None
    if args.recipe:
        from ..recipe import read_recipe

        recipe = read_recipe(args.recipe)
    target = Target(args.target, lam=args.lam, displacement=args.displacement,
                    criterion=args.criterion)
    quiet_dask(args)
    with make_executor(args.dask, args.scheduler, args.workers) as ex:
        res = tune(path, target, out, parameter=args.parameter, parts=args.part,
                   recipe=recipe, fixed=dict(args.fix), start=args.start,
                   bracket=tuple(args.bracket) if args.bracket else None, rtol=args.rtol,
                   atol=args.atol, factor=args.factor, max_runs=args.max_runs, executor=ex,
                   retries=args.retries, overrides=args.set,
                   progress=lambda row, done, most: print(run_line(row, done, most, True),
                                                          file=sys.stderr, flush=True))
    rows = []
    for e in res.evaluations:
        d = dict(e.__dict__)
        d[args.parameter] = d.pop("value")
        d["survived"] = "?" if e.survived is None else ("yes" if e.survived else "no")
        rows.append(d)
    cols = [args.parameter if c == "value" else c for c in EVALUATION_COLUMNS
            if c not in ("folder", "final_lam")]
    print(format_table(rows, cols))
    print(f"target: {args.target} up to load factor {res.lam:.6g}"
          + (f" (displacement {args.displacement:g})" if args.displacement is not None
             else ""))
    print(("answer: " if res.converged else "not converged: ") + res.reason)
    if not res.monotone:
        print("warning: the outcomes are not monotone in the parameter")
    print(f"evaluations: {out / 'evaluations.csv'}")
    return 0 if res.converged else 1
