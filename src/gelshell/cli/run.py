"""``gelshell run NAME|FILE.toml``: run a built-in example or a user's configuration."""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Any, Sequence

log = logging.getLogger(__name__)


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("run", help="run a built-in example or a configuration file",
                       description="Run a simulation. Results go to OUT (default "
                                   "results/<name>) as they are computed; Ctrl-C stops "
                                   "cleanly, and after a kill at any moment --resume "
                                   "continues to the uninterrupted run's result (the "
                                   "configuration must be the run's; docs/results.md). "
                                   "Exit status: 0 completed or broken (also when the run "
                                   "stopped inside the running increment at the break); "
                                   "3 the same but with steps that did not converge; 1 "
                                   "stopped early, interrupted or failed; 2 bad input.")
    p.add_argument("config", help="built-in example name (gelshell examples) or a .toml file")
    p.add_argument("--out", "-o", type=Path, default=None, help="results folder")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override a configuration value, e.g. --set parts[0].Gc=1e-4")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted or killed run from its last checkpoint")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.add_argument("--no-pictures", action="store_true", help="skip the PNG pictures")
    p.set_defaults(func=run)


def resolve_config(name: str | Path) -> Path:
    """The configuration file that the command line's NAME|FILE.toml means (``run``,
    ``sweep``, ``tune`` and ``info --config`` all ask here: one rule for all).

    * A path (it ends in ``.toml`` or holds a ``/``): that file.
    * A bare word that is a built-in example's name (``gelshell examples``): the built-in,
      unless a regular file of that name is in the working folder: then that file, with a
      WARNING naming the built-in it shadows. A directory (or anything else that is not a
      regular file) of that name is ignored, logged at INFO with its path.
    * Any other word: the regular file of that name; else a one-line error that lists the
      built-in names.

    Why: results go to ``results/NAME`` but ``--out NAME`` is natural, and then the next
    ``gelshell run NAME`` in that folder found the results directory and failed ("not a
    regular file"). A directory can never be a configuration, so taking the built-in
    costs nothing; a regular file of that name was put there by the user (and was read
    before this rule), so it still wins, but loudly, since the built-in of that name is
    what the docs tell a user to run. ``./NAME`` names the local path without doubt.
    """
    from ..examples import example_names, example_path
    from ..schema import ConfigError

    text = str(name)
    p = Path(text)
    if p.suffix == ".toml" or "/" in text or os.sep in text:
        return p
    builtin = text in example_names()
    if builtin:
        if p.is_file():
            log.warning("%s: the file %s is read, not the built-in example %r that it "
                        "shadows (give ./%s to mean the file and silence this)", text,
                        p.resolve(), text, text)
            return p
        if p.exists():
            log.info("%s: the built-in example is run; %s is not a configuration file "
                     "and is ignored", text, p.resolve())
        return example_path(text)
    if p.is_file():
        return p
    known = ", ".join(example_names())
    if p.exists():
        raise ConfigError(f"{text}: not a regular file; give a configuration file (.toml) "
                          f"or a built-in example name ({known})")
    raise ConfigError(f"{text}: no such configuration file or built-in example "
                      f"(built-in: {known})")


def run(args: argparse.Namespace) -> int:
    from ..config import ConfigError, blame, load_config
    from ..run import run_config

    cfg = load_config(resolve_config(args.config), overrides=args.set)
    try:
        summary = run_config(cfg, args.out, resume=args.resume, quiet=args.quiet,
                             pictures=False if args.no_pictures else None)
    except ConfigError as exc:  # a check against the mesh: name the --set if it was one
        raise ConfigError(blame(str(exc), args.set, cfg.source)) from None
    print(summary_line(cfg.name, summary))
    ini = summary.initiation
    print(f"  peak force {summary.peak_force:.6g} at displacement "
          f"{summary.peak_displacement:.6g}")
    if ini:
        pt = ", ".join(f"{v:.4g}" for v in ini["point"])
        print(f"  {initiation_line(ini)} at ({pt})")
    else:
        print("  no crack initiation")
    if summary.at_break is not None:
        print(f"  {at_break_line(summary.at_break)}")
    if summary.unconverged:
        print(f"  {unconverged_line(summary.unconverged)}")
    print(f"  results: {summary.folder}")
    return exit_status(summary)


#: exit status of a run that ended as asked but accepted steps that did not converge
EXIT_UNCONVERGED = 3


def exit_status(summary: Any) -> int:
    """0: completed or broken with every step converged; EXIT_UNCONVERGED (3): the same,
    but some steps were accepted unconverged (the result past them is doubtful); 1:
    stopped early, interrupted or failed. (2 is the command line's error status.)

    The step that stopped inside its running increment at the break (``at_break``) is not
    an unconverged one: ``stop_when_broken`` asks the run to end at the iterate where the
    break rule first holds, so ending there is the run doing what it was told, not a
    failed solve (``summary.unconverged`` leaves it out; docs/results.md#how-a-run-ends)."""
    if summary.status not in ("completed", "broken"):
        return 1
    return EXIT_UNCONVERGED if summary.unconverged else 0


def initiation_line(ini: dict[str, Any]) -> str:
    """"crack initiation at load factor L, displacement U (located to TOL in load factor
    between steps k-1 and k, N extra increments)" of a manifest's initiation; "(at step
    k)" when it was not located (an older manifest has no displacement: left out)."""
    u = ini.get("displacement")
    at = f"load factor {ini['lam']:.6g}" + (f", displacement {u:.6g}" if u is not None
                                             else "")
    if ini.get("located") == "cut back":
        how = (f"located to {ini['lam_tolerance']:.2g} in load factor between steps "
               f"{ini['step'] - 1} and {ini['step']}, {ini.get('probes', 0)} extra "
               f"increments")
    elif ini.get("located") == "interpolated":
        how = (f"interpolated in step {ini['step']}'s increment of "
               f"{ini['lam_tolerance']:.2g} in load factor")
    else:
        how = f"at step {ini['step']}"
    return f"crack initiation at {at} ({how})"


def summary_line(name: str, summary: Any) -> str:
    """``NAME: <how it ended>; <steps> steps in <time>`` with the reason said once (the
    reason of a break already starts with "broken"), the whole run's time across resumes
    and, after a resume, this session's."""
    reason, status = summary.reason.strip(), summary.status
    how = reason if reason.startswith(status) else (f"{status}: {reason}" if reason else status)
    total = summary.wall_total if summary.wall_total == summary.wall_total else summary.wall
    took = _duration(total)
    if total > summary.wall * (1 + 1e-9) + 1e-6:
        took += f" (this session {_duration(summary.wall)})"
    return f"{name}: {how}; {summary.steps} steps in {took}"


def at_break_line(step: int) -> str:
    """The note that the last state is the iterate at the break, not an equilibrium."""
    return (f"the last state (step {step}) is the iterate at which the break was found "
            f"inside the running increment, not an equilibrium (history.csv: converged = "
            f"0, at_break = 1)")


def unconverged_line(steps: Sequence[int]) -> str:
    """The warning about steps accepted without converging."""
    shown = ", ".join(str(s) for s in steps[:8]) + (", ..." if len(steps) > 8 else "")
    return (f"NOT CONVERGED: {len(steps)} step{'s' if len(steps) > 1 else ''} ({shown}) "
            f"ended without meeting the tolerances (history.csv: converged = 0); the "
            f"results from step {steps[0]} on are doubtful")


def _duration(t: float) -> str:
    from ..run import _hms

    return f"{t:.1f} s" if t < 120 else _hms(t)
