"""The ``gelshell`` command line: one module per sub-command (meshio style).

Every sub-command module has ``add_parser(subparsers)`` and ``run(args) -> int``. Errors a
user can fix (bad file, bad option, bad mesh) are printed as one line on stderr with exit
status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from typing import Sequence

from .. import __version__
from .._jax import default_jax_cache

SUBCOMMANDS = ["mesh", "info", "verify", "examples", "run", "plot", "calibrate", "tune", "sweep"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gelshell",
        description="Phase-field fracture of thin, curved hydrogel shells.")
    parser.add_argument("--version", action="version", version=f"gelshell {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command ``argv`` (default: the process's own arguments) and return its exit
    status.

    Called as the program (``argv`` None: the ``gelshell`` script, ``python -m
    gelshell``), the process then ends without waiting for a numba compilation still
    running in the background (:func:`gelshell.shell.fastforms.abandon_at_exit`): a run
    that failed at its mesh returns at once, not ~20 s later on a cold machine. A caller
    that passes ``argv`` (a test, a script) keeps its process as it was."""
    status = _main(argv)
    if argv is None:
        fast = sys.modules.get("gelshell.shell.fastforms")  # imported: it may be compiling
        if fast is not None:
            fast.abandon_at_exit(status)
    return status


def _main(argv: Sequence[str] | None) -> int:
    """:func:`main`'s work: parse, set up the logging and the cache, run the command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    # the library never chooses a cache location (no side effects); the command line does
    os.environ.setdefault("GELSHELL_JAX_CACHE", default_jax_cache())  # see gelshell._jax
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("gelshell: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI's one-line error contract
        if args.debug:
            raise
        msg = str(exc) or exc.__class__.__name__
        if isinstance(exc, KeyError) and msg.startswith(("'", '"')):
            msg = msg[1:-1]
        print(f"gelshell {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
