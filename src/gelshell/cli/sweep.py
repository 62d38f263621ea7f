"""``gelshell sweep CONFIG --set key=v1,v2,...``: one run per combination of values,
serially or on Dask; a summary table (CSV) and plot."""

from __future__ import annotations

import argparse
import sys
import math
from pathlib import Path
from typing import Any, Sequence


def add_executor_options(p: argparse.ArgumentParser) -> None:
    """--dask / --scheduler / --workers / --retries (shared with ``gelshell tune``)."""
    g = p.add_argument_group("parallel runs (Dask; pip install 'gelshell[dask]')")
    g.add_argument("--dask", action="store_true",
                   help="run on a local Dask cluster (processes, see --workers)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS, e.g. tcp://host:8786 "
                        "(workers need gelshell and the same file system)")
    g.add_argument("--workers", type=int, default=2,
                   help="local cluster: worker processes of one thread each (default 2)")
    g.add_argument("--retries", type=int, default=1,
                   help="re-runs of a task that raised before it is reported failed "
                        "(default 1)")


def quiet_dask(args: argparse.Namespace) -> None:
    """Dask's scheduler logs at INFO by its own configuration; keep the terminal to
    gelshell's lines unless -vv."""
    import logging

    if getattr(args, "verbose", 0) < 2 and (args.dask or args.scheduler):
        try:
            import distributed  # noqa: F401 - its import applies Dask's logging config
        except ImportError:
            return
        for name in ("distributed", "dask"):
            logging.getLogger(name).setLevel(logging.WARNING)


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("sweep", help="run a configuration for several parameter values",
                       description="Run CONFIG once per combination of the values given "
                                   "with --set PATH=V1,V2,... (a single value is a fixed "
                                   "override). Each run writes its own results folder "
                                   "inside OUT; OUT/summary.csv collects them and "
                                   "OUT/sweep.png plots initiation displacement and peak "
                                   "force against the swept value.")
    p.add_argument("config", help="built-in example name or a .toml file")
    p.add_argument("--set", action="append", default=[], metavar="PATH=V1,V2,...",
                   required=True, help="values of a configuration path, e.g. "
                                       "--set parts[0].Gc=1e-4,2e-4,3e-4")
    p.add_argument("--recipe", type=Path, metavar="TABLE",
                   help="recipe table (CSV/TOML): --set of one of its inputs (e.g. "
                        "water=0.7,0.8) sets mu, chi, Gc of the fracturing parts")
    p.add_argument("--part", type=int, action="append", metavar="I",
                   help="[[parts]] index the recipe applies to (default: parts with Gc)")
    p.add_argument("--out", "-o", type=Path, default=None,
                   help="sweep folder (default results/<name>-sweep; must be new)")
    p.add_argument("--pictures", action="store_true", help="pictures of every run")
    add_executor_options(p)
    p.set_defaults(func=run)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.5g}"
    return str(v)


def format_table(rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> str:
    """Fixed-width text table of the given columns."""
    cells = [[_fmt(r.get(c, "")) for c in cols] for r in rows]
    w = [max([len(c)] + [len(x[i]) for x in cells]) for i, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w[i]) for i, c in enumerate(cols))]
    lines += ["  ".join(x[i].rjust(w[i]) for i in range(len(cols))) for x in cells]
    return "\n".join(lines)


def run_line(row: dict[str, Any], done: int, total: int, at_most: bool = False) -> str:
    """The line printed as one run of a sweep (or a tune) ends: a running count
    (``[done/total]``; ``[done, at most total]`` for a search that may stop early), its
    name, how it ended, initiation (or "no crack"), peak force and wall time."""
    def num(key: str) -> float:
        try:
            return float(row.get(key, math.nan))
        except (TypeError, ValueError):
            return math.nan

    count = f"[{done}, at most {total}]" if at_most else f"[{done}/{total}]"
    head = f"{count} {row.get('name', '')}: {row.get('status', '')}"
    if row.get("status") == "failed":
        return f"{head}: {row.get('error', '')}"
    u = num("initiation_displacement")
    ini = (f"initiation at u = {u:.4g} (load factor {num('initiation_lam'):.4g})"
           if math.isfinite(u) else "no crack")
    return (f"{head}, {ini}, peak force {_fmt(num('peak_force'))}, "
            f"{_fmt(num('wall'))} s")


def run(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..sweep import make_executor, parse_sweep, run_sweep
    from .run import resolve_config

    path = resolve_config(args.config)
    name = load_config(path).name
    out = args.out or Path("results") / f"{name}-sweep"
    recipe = None
    if args.recipe:
        from ..recipe import read_recipe

        recipe = read_recipe(args.recipe)
    spec = parse_sweep(args.set)
    quiet_dask(args)
    with make_executor(args.dask, args.scheduler, args.workers) as ex:
        print(f"sweep into {out}: one line per finished run", file=sys.stderr, flush=True)
        res = run_sweep(path, spec, out, executor=ex, retries=args.retries,
                        pictures=args.pictures, recipe=recipe, recipe_parts=args.part,
                        progress=lambda row, done, total: print(run_line(row, done, total),
                                                                file=sys.stderr, flush=True))
    cols = ["index", *res.keys, "status", "initiation_displacement", "peak_force",
            "peak_displacement", "wall", "error"]
    print(format_table(res.rows, cols))
    n_fail = len(res.failed)
    print(f"{len(res.rows)} runs, {n_fail} failed; summary: {res.summary}"
          + (f", plot: {res.plot}" if res.plot else ""))
    return 1 if n_fail else 0
