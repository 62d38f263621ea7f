"""An advisory lock on a results folder, so that two runs never write into one folder.

The lock is a file (``.lock`` in the folder) that holds the owner's pid, host and start
time as one JSON line, and, where the platform has it, an exclusive :func:`fcntl.flock` on
that file held for as long as the run lives. The kernel releases a flock when its process
dies, however it dies (SIGKILL included), so a lock file whose flock is free is stale: it
is taken over with a warning that names the dead owner. Without fcntl (Windows) the file
alone is the lock, created with ``O_EXCL``; it is stale when its pid is not alive on this
host. A lock held by a live process is refused with a one-line :class:`FolderLocked` that
names the owner.

Why both: the flock is what makes a stale lock certain (a pid may be reused), the pid and
host are what a user needs to find the other run.

A low layer: no gelshell imports.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import time
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger(__name__)

__all__ = ["FolderLock", "FolderLocked", "LOCK_NAME"]

LOCK_NAME = ".lock"


class FolderLocked(RuntimeError):
    """The folder is locked by another live run."""


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _read_owner(path: Path) -> dict[str, Any]:
    try:
        owner = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return owner if isinstance(owner, dict) else {}


def _describe(owner: dict[str, Any]) -> str:
    return f"pid {owner.get('pid', '?')} on {owner.get('host', '?')} " \
           f"(since {owner.get('since', '?')})"


class FolderLock:
    """The lock of one folder: :meth:`acquire` (raises :class:`FolderLocked`), :meth:`release`
    (removes the lock file); also a context manager."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock, or raise :class:`FolderLocked` naming the live owner."""
        if self._fd is not None:
            return
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if fcntl is None:  # pragma: no cover - Windows
            self._acquire_exclusive(me)
            return
        for _ in range(3):  # the file may be removed by its owner between open and flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise FolderLocked(f"{self.folder} is in use by another run: "
                                   f"{_describe(_read_owner(self.path))}; wait for it to "
                                   f"end or choose another folder") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # locked a file its owner had just removed: try again
                os.close(fd)
                continue
            old = _read_owner(self.path)
            if old.get("pid") not in (None, me["pid"]):
                log.warning("%s: taking over the stale lock of %s (that run ended without "
                            "releasing it)", self.folder, _describe(old))
            os.ftruncate(fd, 0)
            os.write(fd, (json.dumps(me) + "\n").encode("utf-8"))
            self._fd = fd
            return
        raise FolderLocked(f"{self.folder}: could not take the lock file {self.path}")

    def _acquire_exclusive(self, me: dict[str, Any]) -> None:  # pragma: no cover - Windows
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                old = _read_owner(self.path)
                if old.get("host") == me["host"] and not _pid_alive(int(old.get("pid", -1))):
                    log.warning("%s: taking over the stale lock of %s", self.folder,
                                _describe(old))
                    with contextlib.suppress(FileNotFoundError):
                        self.path.unlink()
                    continue
                raise FolderLocked(f"{self.folder} is in use by another run: "
                                   f"{_describe(old)}; wait for it to end or choose "
                                   f"another folder") from None
            os.write(fd, (json.dumps(me) + "\n").encode("utf-8"))
            self._fd = fd
            return
        raise FolderLocked(f"{self.folder}: could not take the lock file {self.path}")

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()  # while still holding it: no one can take a removed file
        os.close(self._fd)  # releases the flock
        self._fd = None

    def __enter__(self) -> "FolderLock":
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
