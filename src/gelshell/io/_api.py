"""read_mesh, read_mesh_with_data and write_mesh: the format chosen by the file extension
(:mod:`gelshell.io._registry`), errors turned into one-line :class:`MeshFormatError` s.

Every write is atomic (:func:`gelshell._atomic.atomic_write`): a failed or interrupted write
leaves the previous file as it was.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..mesh import MeshError, SurfaceMesh
from ._common import (FieldData, MeshFileNotFoundError, MeshFormatError, PathLike, _check_fields,
                      _meshio_output, _Read)
from ._limits import check_declared_counts, check_regular_file
from ._registry import _format_of

log = logging.getLogger(__name__)


def _read(path: PathLike) -> _Read:
    p = Path(path)
    fmt = _format_of(p)
    if not p.exists():
        raise MeshFileNotFoundError(p)
    if p.is_dir():
        raise MeshFormatError(f"{p}: is a directory, not a mesh file")
    # before any reader opens it: no FIFO or device (a read may never end), and no count
    # the file declares may make a reader allocate more than the file can hold
    try:
        size = check_regular_file(p)
        check_declared_counts(p, size)
    except OSError as exc:
        raise MeshFormatError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except RecursionError:
        raise MeshFormatError(f"{p}: nested too deeply to read") from None
    except (ValueError, UnicodeError) as exc:  # a header that is not text where it must be
        raise MeshFormatError(f"{p}: cannot read as {fmt.name} (a malformed header: "
                              f"{' '.join(str(exc).split())[:200]})") from None
    try:
        with _meshio_output(p):
            return fmt.reader(p)
    except MeshError:
        raise
    except ImportError:
        raise
    except MemoryError:
        raise MeshFormatError(f"{p}: too large to read as {fmt.name} in the memory of this "
                              f"machine") from None
    except Exception as exc:  # meshio raises anything on a corrupt file: make it one line
        reason = " ".join(str(exc).split())[:200]
        why = f"{type(exc).__name__}: {reason}" if reason else type(exc).__name__
        raise MeshFormatError(f"{p}: cannot read as {fmt.name} ({why})") from exc


def read_mesh(path: PathLike) -> SurfaceMesh:
    """Read a triangle surface mesh with its named sets (raw: validate it before use)."""
    return _read(path).mesh


def read_mesh_with_data(path: PathLike) -> tuple[SurfaceMesh, dict[str, np.ndarray],
                                                  dict[str, np.ndarray]]:
    """Read a mesh and its fields: point data (n, ...) and cell data (m, ...) on the
    triangles (.vtu/.vtk; other formats give empty dicts)."""
    r = _read(path)
    return r.mesh, r.point_data, r.cell_data


def write_mesh(path: PathLike, mesh: SurfaceMesh, point_data: FieldData | None = None,
               cell_data: FieldData | None = None) -> None:
    """Write ``mesh`` (and fields: point data (n, ...), cell data (m, ...) per triangle) in the
    format given by the extension of ``path``, atomically."""
    p = Path(path)
    fmt = _format_of(p)
    if fmt.writer is None:  # pragma: no cover - every registered format writes today
        raise MeshFormatError(f"{p}: writing {fmt.name} is not supported")
    pd, cd = _check_fields(mesh, point_data, cell_data)
    fmt.check(p, mesh, pd, cd)
    writer = fmt.writer
    with _meshio_output(p):
        atomic_write(p, lambda tmp: writer(tmp, mesh, pd, cd))
    log.debug("wrote %s (%d vertices, %d triangles)", p, mesh.n_vertices, mesh.n_triangles)
