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
_VTK_TYPES = (rb"bit|unsigned_char|char|unsigned_short|short|unsigned_int|int|unsigned_long|"
              rb"long|float|double|vtktypeint64|vtktypeuint64|vtkidtype|int64|uint64|int8|"
              rb"uint8|int16|uint16|int32|uint32|float32|float64")
#: a FIELD array: name, components, tuples, type (allocated as components x tuples)
_VTK_FIELD = re.compile(rb"^[ \t]*\S+[ \t]+(\d+)[ \t]+(\d+)[ \t]+(" + _VTK_TYPES +
                        rb")[ \t]*\r?$", re.MULTILINE | re.IGNORECASE)
_VTK_TABLE = re.compile(rb"^[ \t]*(LOOKUP_TABLE|COLOR_SCALARS)[ \t]+\S+[ \t]+(\d+)",
                        re.MULTILINE)
_VTU_COUNTS = re.compile(rb"Number(?:Of)?(Points|Cells|Tuples)=\"\s*(\d+)\s*\"")
_PLY_COUNTS = re.compile(rb"^element[ \t]+(\S+)[ \t]+(\d+)", re.MULTILINE)
_GENERATE = re.compile(r"^\s*(-?\d+)\s*,\s*(-?\d+)\s*(?:,\s*(-?\d+))?\s*,?\s*$")


def _msh_counts(path: Path, size: int) -> None:
    """gmsh (text): the counts after $Nodes / $Elements (MSH 2: one number; MSH 4: the
    second of the section header, and each block's node count), and the node tags (meshio
    indexes arrays by them: a tag of 2e9 in a 1-kB file allocated 16 GB). Binary MSH data
    is checked by the file size alone."""
    limit = max_entities()
    version = 2
    section: bytes | None = None
    first = False
    with open(path, "rb") as fh:
        for line in fh:
            if line.startswith(b"$"):
                name = line.strip()
                section = name[1:] if not name.startswith(b"$End") else None
                first = True
                continue
            if section == b"MeshFormat" and first:
                version = int(line[:1]) if line[:1].isdigit() else version
            if section not in (b"Nodes", b"Elements"):
                first = False
                continue
            words = line.split()
            ints = [w for w in words if w.lstrip(b"-").isdigit()]
            if first:
                first = False
                if words and len(ints) == len(words):
                    n = int(ints[1]) if version >= 4 and len(ints) >= 2 else int(ints[0])
                    _check(path, f"{section.decode()} entries", n, size, 0.5)
                continue
            if section == b"Nodes" and ints and words and words[0] == ints[0]:
                tag = int(ints[0])
                if tag > limit:
                    raise MeshFormatError(f"{path}: node tag {tag} is above the limit of "
                                          f"{limit} (set GELSHELL_MAX_MESH_ENTITIES to allow "
                                          f"more)")
                if version >= 4 and len(words) == 4 and len(ints) == 4:  # a block header
                    _check(path, "nodes in a block", int(ints[3]), size, 0.5)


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
        lines = _head_and_all_lines(path)
        for m in _VTK_COUNTS.finditer(lines):
            _check(path, f"{m.group(1).decode().lower()} entries", int(m.group(2)), size, 0.5)
        for m in _VTK_FIELD.finditer(lines):
            _check(path, "field-data values", int(m.group(1)) * int(m.group(2)), size, 0.5)
        for m in _VTK_TABLE.finditer(lines):
            _check(path, "lookup-table entries", int(m.group(2)), size, 0.5)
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
            if _VTK_COUNTS.match(line) or _VTK_FIELD.match(line) or _VTK_TABLE.match(line):
                keep.append(line[:200].rstrip(b"\r\n"))
    return b"\n".join(keep)
