"""Atomic file writes: a failed or interrupted write leaves the previous file as it was.

The new content goes to a temporary file in the same folder (``.<stem>.<random>.tmp<suffix>``:
the suffix is kept because some writers choose the format by it, e.g. :func:`numpy.savez`
appends ``.npz`` otherwise), which is flushed to disk, moved over the target with
:func:`os.replace` (atomic on POSIX and Windows) and followed by a flush of the folder, so
neither a crash of the process nor one of the machine leaves a half-written file under the
target's name. The temporary file is removed whatever happens.

Files are created with the mode ``0o666`` less the user's umask (as any file a program
creates), the same for every file gelshell writes.

A kill between the temporary file and the rename leaves the temporary file behind (no
process can remove it): :func:`stale_temporaries` finds them, and a results folder removes
them when it is opened (:mod:`gelshell.results`).

Test hook (for the crash-consistency tests only, docs/results.md#testing-a-kill): with the
environment variable ``GELSHELL_TEST_KILL_AT`` set, the process kills itself with SIGKILL at
a write event. Each write has three events: ``start``, ``written`` (its temporary file
complete and flushed, not yet renamed) and ``renamed``. ``GELSHELL_TEST_KILL_AT=k`` kills at
the k-th event (1-based) of the process's life, ``GELSHELL_TEST_KILL_AT=NAME:EVENT:n`` at the
n-th ``EVENT`` of a write of the file ``NAME`` (e.g. ``checkpoint.npz:written:3``).
``GELSHELL_TEST_WRITE_LOG=FILE`` appends one line per event (number, event, file name) to
FILE, to count and name a run's events.

A low layer: no gelshell imports. Every writer of result or mesh files goes through here.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import uuid
from pathlib import Path
from typing import Callable

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "stale_temporaries"]

_TMP = re.compile(r"\..*\.[0-9a-f]{12}\.tmp(\.[^.]*)?")
_events: dict[str, int] = {}  # write events of this process (the test hook), by kind


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")


def stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """The temporary files of interrupted atomic writes in ``folder`` (not recursive)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if _TMP.fullmatch(p.name) and p.is_file())


def _event(what: str, path: Path) -> None:
    """The test hook of the module docstring (two environment lookups when unused)."""
    kill_at = os.environ.get("GELSHELL_TEST_KILL_AT")
    log = os.environ.get("GELSHELL_TEST_WRITE_LOG")
    if not kill_at and not log:
        return
    kind = f"{path.name}:{what}"
    n = _events[""] = _events.get("", 0) + 1
    _events[kind] = _events.get(kind, 0) + 1
    if log:
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(f"{n} {what} {path.name}\n")
    if kill_at and (kill_at == str(n) or kill_at == f"{kind}:{_events[kind]}"):
        os.kill(os.getpid(), signal.SIGKILL)


def _fsync_folder(folder: Path) -> None:
    """Flush a folder's entries (the rename) to disk, where the platform allows it."""
    with contextlib.suppress(OSError):  # not possible on every platform / file system
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], None]) -> None:
    """Write ``path`` atomically through ``write(tmp)``, which must create the file ``tmp``.

    ``tmp`` is in the folder of ``path`` and has its suffix. The file is flushed to disk
    before the rename and the folder after it.
    """
    path = Path(path)
    tmp = _temporary_name(path)
    _event("start", path)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        _event("written", path)
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is None or str(exc.filename) == str(tmp):
            # name the file the user knows ("File too large" alone names none)
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _fsync_folder(path.parent)
    _event("renamed", path)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "xb") as fh:
            fh.write(data)

    atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically, UTF-8 encoded (newlines as given)."""
    atomic_write_bytes(path, text.encode("utf-8"))
