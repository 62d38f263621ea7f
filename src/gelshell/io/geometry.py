"""Geometry-only formats: .stl (ASCII written, exact float64; corners merged where exactly
equal on reading), .obj (Wavefront) and .ply (Stanford, binary written).

They store the triangles alone: named sets and part ids are not written (logged) and point or
cell data are refused.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable

import numpy as np

from ..mesh import SurfaceMesh
from ._common import _meshio, _no_fields, _Read, _sort_cells, _surface
from ._registry import Format, register_format

log = logging.getLogger(__name__)


def _read_geometry(reader_name: str) -> Callable[[Path], _Read]:
    def read(path: Path) -> _Read:
        mm = getattr(_meshio(), reader_name).read(str(path))
        c = _sort_cells(path, mm)
        if len(c.lines) or len(c.vertices):
            log.info("%s: ignored %d line and %d vertex cells", path, len(c.lines),
                     len(c.vertices))
        return _Read(_surface(path, mm.points, c.triangles), {}, {})

    read.__name__ = f"_read_{reader_name}"
    return read


def _check_geometry(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
                    cd: dict[str, np.ndarray]) -> None:
    _no_fields(path.suffix.lower(), pd, cd)
    if mesh.vertex_sets or mesh.edge_sets or mesh.triangle_sets or np.any(mesh.part != 0):
        log.warning("%s: %s stores geometry only; named sets and part ids are not written",
                    path, path.suffix.lower())


def _geometry_only(mesh: SurfaceMesh, **cell_data: np.ndarray) -> object:
    """meshio Mesh of the triangles alone (int32 indices: PLY has no 64-bit integers)."""
    return _meshio().Mesh(np.asarray(mesh.points),
                          [("triangle", np.asarray(mesh.triangles, np.int32))],
                          cell_data={k: [v] for k, v in cell_data.items()})


def _write_stl(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    # own normals: meshio's are NaN on zero-area triangles; ASCII keeps float64 exactly
    mm = _geometry_only(mesh, facet_normals=np.asarray(mesh.triangle_normals))
    _meshio().stl.write(str(path), mm, binary=False)


def _write_obj(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    _meshio().obj.write(str(path), _geometry_only(mesh))


def _write_ply(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    _meshio().ply.write(str(path), _geometry_only(mesh), binary=True)


register_format(".stl", Format("STL", _read_geometry("stl"), _write_stl, _check_geometry,
                                 False, False))
register_format(".obj", Format("Wavefront OBJ", _read_geometry("obj"), _write_obj,
                               _check_geometry, False, False))
register_format(".ply", Format("Stanford PLY", _read_geometry("ply"), _write_ply,
                               _check_geometry, False, False))
