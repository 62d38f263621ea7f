"""``gelshell run NAME|FILE.toml``: run a built-in example or a user's configuration."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("run", help="run a built-in example or a configuration file",
                       description="Run a simulation. Results go to OUT (default "
                                   "results/<name>) as they are computed; Ctrl-C stops "
                                   "cleanly, and after a kill at any moment --resume "
                                   "continues to the uninterrupted run's result (the "
                                   "configuration must be the run's; docs/results.md).")
    p.add_argument("config", help="built-in example name (gelshell examples) or a .toml file")
    p.add_argument("--out", "-o", type=Path, default=None, help="results folder")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override a configuration value, e.g. --set parts[0].Gc=1e-4")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted or killed run from its last checkpoint")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.add_argument("--no-pictures", action="store_true", help="skip the PNG pictures")
    p.set_defaults(func=run)


def resolve_config(name: str) -> Path:
    """A path for a built-in example name or a configuration file."""
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        return p
    from ..examples import example_path

    return example_path(name)


def run(args: argparse.Namespace) -> int:
    from ..config import ConfigError, load_config
    from ..run import run_config

    path = resolve_config(args.config)
    if path.exists() and not path.is_file():  # a FIFO or a device: reading may never end
        raise ConfigError(f"{path}: not a regular file; give a configuration file (.toml)")
    cfg = load_config(path, overrides=args.set)
    summary = run_config(cfg, args.out, resume=args.resume, quiet=args.quiet,
                         pictures=False if args.no_pictures else None)
    ini = summary.initiation
    print(f"{cfg.name}: {summary.status} after {summary.steps} steps in "
          f"{summary.wall:.1f} s ({summary.reason})")
    print(f"  peak force {summary.peak_force:.6g} at displacement "
          f"{summary.peak_displacement:.6g}")
    if ini:
        pt = ", ".join(f"{v:.4g}" for v in ini["point"])
        print(f"  crack initiation at step {ini['step']} (load factor {ini['lam']:.4g}) "
              f"at ({pt})")
    else:
        print("  no crack initiation")
    print(f"  results: {summary.folder}")
    return 0 if summary.status in ("completed", "broken") else 1
