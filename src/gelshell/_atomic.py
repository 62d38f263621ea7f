"""Atomic file writes: a failed or interrupted write leaves the previous file as it was.

The new content goes to a temporary file in the same folder (``.<stem>.<random>.tmp<suffix>``:
the suffix is kept because some writers choose the format by it, e.g. :func:`numpy.savez`
appends ``.npz`` otherwise), which is flushed to disk, moved over the target with
:func:`os.replace` (atomic on POSIX and Windows) and followed by a flush of the folder, so
neither a crash of the process nor one of the machine leaves a half-written file under the
target's name. The temporary file is removed whatever happens.

A low layer: no gelshell imports. Every writer of result or mesh files goes through here.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from pathlib import Path
from typing import Callable

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text"]


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")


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
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _fsync_folder(path.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "xb") as fh:
            fh.write(data)

    atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically, UTF-8 encoded (newlines as given)."""
    atomic_write_bytes(path, text.encode("utf-8"))
