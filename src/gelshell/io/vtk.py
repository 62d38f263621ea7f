"""VTK formats: .vtu (XML unstructured grid, binary, zlib) and .vtk (legacy VTK 4.2 binary).

Both store everything: all named sets, the part ids and user fields, an exact round trip.

Encoding of sets in .vtu / .vtk (chosen so that ParaView shows every set as a field):

* vertex set ``NAME``   -> point data ``vset:NAME``, uint8 mask (n,);
* triangle set ``NAME`` -> cell data ``tset:NAME``, uint8 mask (1 on member triangles);
* edge set ``NAME``     -> the union of all edge-set pairs is written as extra ``line``
  cells after the triangles, with cell data ``eset:NAME`` (1 on member lines);
* part                  -> cell data ``part`` (int64; -1 on the line cells).
  ``NAME`` is percent-encoded (:func:`urllib.parse.quote`, safe ``-_.~``) because legacy VTK
  forbids spaces in array names. Masks cover every cell, so empty sets survive as well.
  User cell data are written on the triangles and filled (NaN / 0) on the line cells.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable, Mapping
from urllib.parse import unquote
from xml.sax.saxutils import escape

import numpy as np

from ..mesh import SurfaceMesh
from ._common import (ESET, PART, TSET, VSET, MeshFormatError, _enc, _meshio, _native, _Read,
                      _sort_cells, _surface)
from ._registry import Format, register_format

log = logging.getLogger(__name__)


def _read_vtk_family(path: Path, reader: Callable[[str], object]) -> _Read:
    mm = reader(str(path))
    c = _sort_cells(path, mm)
    n = len(mm.points)  # type: ignore[attr-defined]
    vsets: dict[str, np.ndarray] = {}
    tsets: dict[str, np.ndarray] = {}
    esets: dict[str, np.ndarray] = {}
    pdata: dict[str, np.ndarray] = {}
    cdata: dict[str, np.ndarray] = {}
    part = None
    for key, arr in mm.point_data.items():  # type: ignore[attr-defined]
        a = _native(arr)
        if key.startswith(VSET):
            if a.shape != (n,):
                raise MeshFormatError(f"{path}: point data {key!r} has shape {a.shape}, "
                                      f"a vertex-set mask needs ({n},)")
            vsets[unquote(key[len(VSET):])] = np.nonzero(a)[0]
        else:
            pdata[key] = a
    for key, blocks in mm.cell_data.items():  # type: ignore[attr-defined]
        if key.startswith(ESET):
            esets[unquote(key[len(ESET):])] = c.lines[c.take(blocks, c.line_src) != 0]
            continue
        tri_vals = c.take(blocks, c.tri_src)
        if key.startswith(TSET):
            tsets[unquote(key[len(TSET):])] = np.nonzero(tri_vals)[0]
        elif key == PART:
            if tri_vals.ndim != 1 or not np.all(np.isfinite(tri_vals)) or \
                    not np.all(np.mod(tri_vals, 1) == 0):
                log.warning("%s: cell data 'part' is not one integer per cell; ignored", path)
            else:
                part = tri_vals.astype(np.int64)
        else:
            cdata[key] = tri_vals
    if len(c.lines) and not esets:
        log.info("%s: %d line cells carry no edge set and are ignored", path, len(c.lines))
    mesh = _surface(path, mm.points, c.triangles, vertex_sets=vsets,  # type: ignore[attr-defined]
                    edge_sets=esets, triangle_sets=tsets, part=part)
    return _Read(mesh, pdata, cdata)


def _read_vtu(path: Path) -> _Read:
    return _read_vtk_family(path, _meshio().vtu.read)


def _read_vtk(path: Path) -> _Read:
    return _read_vtk_family(path, _meshio().vtk.read)


def _fill(a: np.ndarray, k: int) -> np.ndarray:
    shape = (k,) + a.shape[1:]
    if np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.complexfloating):
        return np.full(shape, np.nan, a.dtype)
    return np.zeros(shape, a.dtype)


def _to_meshio_vtk(mesh: SurfaceMesh, point_data: dict[str, np.ndarray],
                   cell_data: dict[str, np.ndarray], sets: bool = True) -> object:
    """meshio Mesh in the gelshell .vtu/.vtk encoding (module docstring)."""
    meshio = _meshio()
    m = mesh.n_triangles
    pairs = np.zeros((0, 2), np.int64)
    if sets and mesh.edge_sets:
        allp = [p for p in mesh.edge_sets.values() if len(p)]
        if allp:
            pairs = np.unique(np.concatenate(allp), axis=0)
    k = len(pairs)
    cells = [("triangle", np.asarray(mesh.triangles, np.int64))]
    if k:
        cells.append(("line", pairs))

    def per_cell(tri_vals: np.ndarray, line_vals: np.ndarray) -> list[np.ndarray]:
        return [tri_vals, line_vals] if k else [tri_vals]

    pd: dict[str, np.ndarray] = {}
    cd: dict[str, list[np.ndarray]] = {}
    if sets:
        for name, idx in mesh.vertex_sets.items():
            mask = np.zeros(mesh.n_vertices, np.uint8)
            mask[idx] = 1
            pd[VSET + _enc(name)] = mask
        for name, idx in mesh.triangle_sets.items():
            mask = np.zeros(m, np.uint8)
            mask[idx] = 1
            cd[TSET + _enc(name)] = per_cell(mask, np.zeros(k, np.uint8))
        for name, p in mesh.edge_sets.items():
            mask = np.zeros(k, np.uint8)
            if len(p):
                mask[np.searchsorted(pairs[:, 0] * mesh.n_vertices + pairs[:, 1],
                                     p[:, 0] * mesh.n_vertices + p[:, 1])] = 1
            cd[ESET + _enc(name)] = per_cell(np.zeros(m, np.uint8), mask)
        cd[PART] = per_cell(np.asarray(mesh.part, np.int64), np.full(k, -1, np.int64))
    pd.update(point_data)
    for name, a in cell_data.items():
        cd[name] = per_cell(a, _fill(a, k))
    return meshio.Mesh(np.asarray(mesh.points), cells, point_data=pd, cell_data=cd)


def _write_vtu(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray], sets: bool = True,
               field_data: Mapping[str, float] | None = None) -> None:
    """Write a .vtu; ``field_data`` (name -> number) become the file's FieldData (one
    value per name: ParaView shows them in the spreadsheet and over time)."""
    _meshio().vtu.write(str(path), _to_meshio_vtk(mesh, pd, cd, sets=sets), binary=True,
                        compression="zlib")
    if field_data:
        _add_field_data(path, field_data)


def _add_field_data(path: Path, values: Mapping[str, float]) -> None:
    """Insert a VTK XML <FieldData> block (ASCII, ``repr`` digits: exact) into the .vtu
    meshio wrote (its writer has none)."""
    arrays = "".join(
        f'<DataArray type="Float64" Name="{escape(k, {chr(34): "&quot;"})}" '
        f'NumberOfTuples="1" format="ascii">{float(v)!r}</DataArray>\n'
        for k, v in values.items())
    data = path.read_bytes()
    tag = b"<UnstructuredGrid>"
    i = data.find(tag)
    if i < 0:
        raise MeshFormatError(f"{path}: no <UnstructuredGrid> to put field data into")
    i += len(tag)
    path.write_bytes(data[:i] + b"\n<FieldData>\n" + arrays.encode("utf-8")
                     + b"</FieldData>" + data[i:])


def _check_vtk(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    """Legacy VTK array names cannot hold whitespace (set names are percent-encoded)."""
    for k in [*pd, *cd]:
        if any(ch.isspace() for ch in k):
            raise MeshFormatError(f"{path}: field name {k!r} has whitespace, which legacy VTK "
                                  "cannot store; rename it or write .vtu")


def _write_vtk(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    _meshio().vtk.write(str(path), _to_meshio_vtk(mesh, pd, cd), fmt_version="4.2",
                        binary=True)


def _check_fields_stored(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
                         cd: dict[str, np.ndarray]) -> None:
    """Formats that store everything need no check."""


register_format(".vtu", Format("VTK XML unstructured grid", _read_vtu, _write_vtu,
                                 _check_fields_stored, True, True))
register_format(".vtk", Format("legacy VTK", _read_vtk, _write_vtk, _check_vtk, True, True))
