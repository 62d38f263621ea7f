"""Limits a mesh file is checked against before any reader allocates for it.

Why: the readers (meshio's and ours) size their arrays from the counts a file declares
("POINTS 2000000000", "element vertex ...", "$Nodes", "GENERATE 1, 2000000000, 1"), so a
100-byte file could make them allocate tens of GiB. Every declared count is checked here,
before the reader runs, against

* the file's size: each entity needs at least a few bytes of the file (a label and a
  separator as text; more as binary; a compressed .vtu is allowed the largest zlib ratio);
* a configurable maximum, ``GELSHELL_MAX_MESH_ENTITIES`` (default 50 million vertices or
  cells, ~10x the largest seed-size device), for what fits the size but not a machine.

A file that is not a regular file (a FIFO, a device such as /dev/zero, a socket) is refused
before it is opened: reading one may never end.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from ._common import MeshFormatError

__all__ = ["max_entities", "check_regular_file", "check_declared_counts"]

DEFAULT_MAX = 50_000_000
#: zlib's largest compression ratio (deflate: 258 bytes per 2-bit code, ~1032:1)
ZLIB_RATIO = 1032
_HEAD = 1 << 20  # bytes read for the headers of the formats that have them up front


def max_entities() -> int:
    """The largest vertex / cell count a file may declare (``GELSHELL_MAX_MESH_ENTITIES``)."""
    raw = os.environ.get("GELSHELL_MAX_MESH_ENTITIES")
    if not raw:
        return DEFAULT_MAX
    try:
        value = int(raw)
    except ValueError:
        raise MeshFormatError(f"GELSHELL_MAX_MESH_ENTITIES = {raw!r}: must be a positive "
                              f"integer") from None
    if value <= 0:
        raise MeshFormatError(f"GELSHELL_MAX_MESH_ENTITIES = {raw!r}: must be a positive "
                              f"integer")
    return value


def check_regular_file(path: Path) -> int:
    """The size of ``path`` in bytes; MeshFormatError unless it is a regular file (links
    followed)."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else
                "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else
                "a character device" if stat.S_ISCHR(st.st_mode) else
                "a block device" if stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise MeshFormatError(f"{path}: is {kind}, not a mesh file; give a regular file")
    return st.st_size


def _check(path: Path, what: str, count: int, size: int, per_byte: float) -> None:
    """One declared count: at most ``per_byte`` entities per byte of the file, and at most
    :func:`max_entities`."""
    limit = max_entities()
    if count < 0:
        raise MeshFormatError(f"{path}: declares {count} {what}; a count must be >= 0")
    if count > limit:
        raise MeshFormatError(f"{path}: declares {count} {what}, more than the limit of "
                              f"{limit} (set GELSHELL_MAX_MESH_ENTITIES to allow more)")
    if count > per_byte * size:
        raise MeshFormatError(f"{path}: declares {count} {what}, more than a file of "
                              f"{size} bytes can hold; the file is truncated or corrupt")


def _head(path: Path, n: int = _HEAD) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(n)


_VTK_COUNTS = re.compile(rb"^[ \t]*(POINTS|CELLS|POLYGONS|TRIANGLE_STRIPS|LINES|VERTICES|"
                         rb"CELL_TYPES|POINT_DATA|CELL_DATA|OFFSETS|CONNECTIVITY)[ \t]+(\d+)",
                         re.MULTILINE)
_VTU_COUNTS = re.compile(rb"Number(?:Of)?(Points|Cells|Tuples)=\"\s*(\d+)\s*\"")
_PLY_COUNTS = re.compile(rb"^element[ \t]+(\S+)[ \t]+(\d+)", re.MULTILINE)
_GENERATE = re.compile(r"^\s*(-?\d+)\s*,\s*(-?\d+)\s*(?:,\s*(-?\d+))?\s*,?\s*$")


def _msh_counts(path: Path, size: int) -> None:
    """gmsh: the counts after $Nodes / $Elements (MSH 2: one number; MSH 4 text: the second
    of the block header; MSH 4 binary headers are size_t, checked by the size alone)."""
    data = _scan_sections(path)
    for section, line in data:
        words = line.split()
        if not words or not all(w.lstrip(b"-").isdigit() for w in words):
            continue
        counts = [int(w) for w in words[:2]]
        n = counts[1] if len(counts) > 1 and len(words) >= 4 else counts[0]
        _check(path, f"{section.decode()} entries", n, size, 0.5)


def _scan_sections(path: Path) -> list[tuple[bytes, bytes]]:
    """(section, its first line) of every $Nodes / $Elements section of a .msh file, read
    line by line (a section's data is skipped without being kept)."""
    out: list[tuple[bytes, bytes]] = []
    with open(path, "rb") as fh:
        want: bytes | None = None
        for line in fh:
            if want is not None:
                out.append((want, line[:200]))
                want = None
            elif line.startswith((b"$Nodes", b"$Elements")):
                want = line.strip()[1:]
    return out


def _inp_counts(path: Path, size: int) -> None:
    """Abaqus: the members a ``GENERATE`` data line names (start, stop, step)."""
    generate = False
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, raw in enumerate(fh, 1):
            s = raw.strip()
            if s.startswith("*") and not s.startswith("**"):
                generate = "GENERATE" in s.upper()
                continue
            if not generate or not s:
                continue
            m = _GENERATE.match(s)
            if not m:
                continue
            a, b = int(m.group(1)), int(m.group(2))
            step = int(m.group(3)) if m.group(3) else 1
            if step <= 0 or b < a:
                raise MeshFormatError(f"{path}:{lineno}: GENERATE {a}, {b}, {step}: needs "
                                      f"start <= stop and step >= 1")
            # every generated label must be a node or element defined in the file
            _check(Path(f"{path}:{lineno}"), "set members (GENERATE)", (b - a) // step + 1,
                   size, 0.5)


def check_declared_counts(path: Path, size: int) -> None:
    """Check every count ``path`` declares (by its extension) against its size and the
    limit; MeshFormatError naming the file and the count."""
    ext = path.suffix.lower()
    if ext == ".vtk":
        for m in _VTK_COUNTS.finditer(_head_and_all_lines(path)):
            _check(path, f"{m.group(1).decode().lower()} entries", int(m.group(2)), size, 0.5)
    elif ext == ".vtu":
        for m in _VTU_COUNTS.finditer(_head(path)):
            _check(path, m.group(1).decode().lower(), int(m.group(2)), size, ZLIB_RATIO)
    elif ext == ".ply":
        head = _head(path)
        end = re.search(rb"^[ \t]*end_header[ \t]*\r?$", head, re.MULTILINE)
        if end is None:  # meshio 5.3.5 reads on past the end of the file for ever
            raise MeshFormatError(f"{path}: a PLY header without 'end_header' (in its first "
                                  f"{_HEAD} bytes); the file is truncated or not PLY")
        for m in _PLY_COUNTS.finditer(head[:end.start()]):
            _check(path, f"{m.group(1).decode(errors='replace')} elements", int(m.group(2)),
                   size, 1.0)
    elif ext == ".stl":
        head = _head(path, 84)
        if len(head) == 84 and not head.lstrip().startswith(b"solid"):
            n = int.from_bytes(head[80:84], "little")
            _check(path, "triangles", n, size, 1 / 50)  # binary STL: 50 bytes each
    elif ext == ".msh":
        _msh_counts(path, size)
    elif ext == ".inp":
        _inp_counts(path, size)


def _head_and_all_lines(path: Path) -> bytes:
    """Legacy VTK: its keyword lines may come anywhere; the lines that start with a
    keyword, read line by line (binary data lines are skipped, not kept)."""
    keep: list[bytes] = []
    with open(path, "rb") as fh:
        for line in fh:
            if _VTK_COUNTS.match(line):
                keep.append(line[:200])
    return b"\n".join(keep)
