"""What every mesh-file format shares: the errors, meshio access, cells sorted by role,
the construction of the raw SurfaceMesh, and the checks of user fields before a write.

meshio's own console messages and warnings are captured and sent to the logger (through
:func:`contextlib.redirect_stderr`, which is process-wide: other threads' stderr output during
a read or write is captured too).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import warnings
from dataclasses import dataclass
from io import StringIO
from pathlib import Path
from typing import Iterator, Mapping
from urllib.parse import quote

import numpy as np

from ..mesh import MeshError, SurfaceMesh

log = logging.getLogger(__name__)

PathLike = str | os.PathLike[str]
FieldData = Mapping[str, np.ndarray]

#: prefixes of the set encodings in .vtu / .vtk and the name of the part-id cell data
VSET, TSET, ESET, PART = "vset:", "tset:", "eset:", "part"
_RESERVED = (VSET, TSET, ESET)


class MeshFormatError(MeshError):
    """A file that cannot be read or written in its format (the message names the file)."""


class MeshFileNotFoundError(MeshError, FileNotFoundError):
    """The mesh file does not exist (a MeshError and a FileNotFoundError)."""

    def __init__(self, path: PathLike) -> None:
        super().__init__(f"{path}: no such mesh file")
        self.errno, self.strerror, self.filename = errno.ENOENT, "no such mesh file", str(path)

    def __str__(self) -> str:
        return str(self.args[0])


def _meshio():  # noqa: ANN202 - module type
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("mesh files need meshio: pip install 'meshio==5.3.5'") from exc
    return meshio


@contextlib.contextmanager
def _meshio_output(path: Path) -> Iterator[None]:
    """Send meshio's console messages (rich, on stderr) and warnings to the logger."""
    buf = StringIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with contextlib.redirect_stderr(buf):
                yield
        finally:
            text = " ".join(buf.getvalue().split())
            if text:
                log.info("meshio (%s): %s", path.name, text)
            for w in caught:
                log.debug("meshio (%s): %s", path.name, w.message)


def _enc(name: str) -> str:
    return quote(name, safe="-_.~")


def _native(a: object) -> np.ndarray:
    """Array in native byte order (legacy VTK gives big-endian arrays)."""
    arr = np.asarray(a)
    return arr.astype(arr.dtype.newbyteorder("="), copy=False)


@dataclass
class _Cells:
    """The cells of a meshio mesh, sorted by role.

    ``*_src`` are flat cell indices (``offsets[block] + local index``) so that any per-block
    cell array can be gathered with :meth:`take`.
    """

    triangles: np.ndarray  # (m, 3)
    tri_src: np.ndarray  # (m,)
    lines: np.ndarray  # (k, 2)
    line_src: np.ndarray  # (k,)
    vertices: np.ndarray  # (q,)
    vertex_src: np.ndarray  # (q,)
    offsets: np.ndarray  # (n_blocks + 1,)
    block_type: list[str]

    def take(self, per_block: list[np.ndarray], src: np.ndarray) -> np.ndarray:
        flat = np.concatenate([_native(b) for b in per_block]) if per_block else np.zeros(0)
        return flat[src]


def _sort_cells(path: Path, mm: object) -> _Cells:
    """Sort the cell blocks of meshio mesh ``mm`` into triangles, lines and vertices."""
    tris, tsrc, lines, lsrc, verts, vsrc = [], [], [], [], [], []
    offsets = [0]
    types: list[str] = []
    ignored: dict[str, int] = {}
    n_quads = 0
    for block in mm.cells:  # type: ignore[attr-defined]
        data = np.asarray(block.data, dtype=np.int64)
        if data.ndim == 1:
            data = data.reshape(len(data), -1)
        start = offsets[-1]
        idx = start + np.arange(len(data), dtype=np.int64)
        if block.type == "triangle":
            tris.append(data)
            tsrc.append(idx)
        elif block.type == "quad":
            # (v0, v1, v2, v3) -> (v0, v1, v2), (v0, v2, v3): same orientation, same area
            tris.append(np.stack([data[:, [0, 1, 2]], data[:, [0, 2, 3]]], 1).reshape(-1, 3))
            tsrc.append(np.repeat(idx, 2))
            n_quads += len(data)
        elif block.type == "line":
            lines.append(data)
            lsrc.append(idx)
        elif block.type == "vertex":
            verts.append(data.reshape(-1))
            vsrc.append(idx)
        else:
            ignored[block.type] = ignored.get(block.type, 0) + len(data)
        offsets.append(start + len(data))
        types.append(block.type)
    if not tris or sum(len(t) for t in tris) == 0:
        found = ", ".join(f"{t} x {n}" for t, n in ignored.items()) or "no cells at all"
        raise MeshFormatError(f"{path}: no triangles ({found}); gelshell needs a surface "
                              "mesh of linear triangles (or quads)")
    if n_quads:
        log.warning("%s: split %d quads into two triangles each", path, n_quads)
    if ignored:
        log.warning("%s: ignored cells that are not linear triangles, quads, lines or "
                    "vertices: %s", path, ", ".join(f"{t} x {n}" for t, n in ignored.items()))

    def cat(parts: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros(shape, np.int64)

    return _Cells(cat(tris, (0, 3)), cat(tsrc, (0,)), cat(lines, (0, 2)), cat(lsrc, (0,)),
                  cat(verts, (0,)), cat(vsrc, (0,)), np.asarray(offsets, np.int64), types)


def _surface(path: Path, points: np.ndarray, triangles: np.ndarray,
             **sets: object) -> SurfaceMesh:
    """SurfaceMesh from file data; its shape/index errors name the file."""
    try:
        return SurfaceMesh(np.asarray(points, np.float64), triangles,
                           **sets)  # type: ignore[arg-type]
    except MeshError as exc:
        raise MeshFormatError(f"{path}: {exc}") from exc


@dataclass
class _Read:
    mesh: SurfaceMesh
    point_data: dict[str, np.ndarray]
    cell_data: dict[str, np.ndarray]


def _check_fields(mesh: SurfaceMesh, point_data: FieldData | None, cell_data: FieldData | None
                  ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Point data (n, ...) and cell data (m, ...) as arrays, names checked."""
    out: list[dict[str, np.ndarray]] = []
    for what, data, size in (("point", point_data, mesh.n_vertices),
                             ("cell", cell_data, mesh.n_triangles)):
        d: dict[str, np.ndarray] = {}
        for k, v in (data or {}).items():
            if not isinstance(k, str) or not k or k.startswith(_RESERVED) or \
                    (what == "cell" and k == PART):
                raise ValueError(f"{what} data name {k!r} is empty or reserved for sets "
                                 f"({', '.join(_RESERVED)}, {PART!r})")
            a = np.asarray(v)
            if a.dtype == bool:
                a = a.astype(np.uint8)
            if a.ndim == 0 or a.shape[0] != size or a.ndim > 3:
                per = "vertex" if what == "point" else "triangle"
                raise ValueError(f"{what} data {k!r} has shape {a.shape}; it needs "
                                 f"({size}, ...), one row per {per}")
            # (size, 3, 3) tensors as (size, 9) components, as VTK stores them
            d[k] = a.reshape(size, -1) if a.ndim == 3 else a
        out.append(d)
    return out[0], out[1]


def _no_fields(fmt: str, point_data: dict[str, np.ndarray],
               cell_data: dict[str, np.ndarray]) -> None:
    if point_data or cell_data:
        raise MeshFormatError(f"{fmt} files do not store point or cell data here; write "
                              "fields to .vtu (or .vtk)")
