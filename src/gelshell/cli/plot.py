"""``gelshell plot RESULTS_DIR``: (re)draw the pictures of a run from its results folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("plot", help="(re)draw the pictures of a results folder",
                       description="Draw the load curve and the contours of stress and "
                                   "phase field of a run from its results folder alone "
                                   "(manifest.json, history.csv, fields.pvd), into that "
                                   "folder, and print the files written.")
    p.add_argument("folder", type=Path, metavar="RESULTS_DIR",
                   help="a folder written by gelshell run")
    p.add_argument("--levels", type=float, nargs="+", default=None, metavar="X",
                   help="contour levels (values of the curve's abscissa) instead of the "
                        "run's output.contour_levels")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..pictures import draw_pictures

    for f in draw_pictures(args.folder, args.levels):
        print(f)
    return 0
