"""``gelshell examples``: list the built-in configurations."""

from __future__ import annotations

import argparse


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("examples", help="list the built-in example configurations",
                       description="List the built-in configurations (run one with "
                                   "gelshell run NAME; --show NAME prints its TOML).")
    p.add_argument("--show", metavar="NAME",
                   help="print an example's configuration, every key explained in a comment "
                        "(docs/config.md has the full reference)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..examples import example_names, example_path, example_summary

    if args.show:
        from ..configref import annotate_toml

        print(annotate_toml(example_path(args.show).read_text()), end="")
        return 0
    for name in example_names():
        print(f"{name:28s} {example_summary(name)}")
    return 0
