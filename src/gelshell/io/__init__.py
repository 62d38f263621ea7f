"""Mesh files: read any supported surface mesh, write meshes and ParaView time series.

Reading gives a *raw* :class:`~gelshell.mesh.SurfaceMesh` (nothing merged, dropped or
re-oriented); validate it with :func:`gelshell.validate.validate_mesh` before use. Only
linear triangles define the surface: quads are split into two triangles each (logged), line
and vertex cells only carry named sets, every other cell type is ignored (logged). A file
without triangles is a :class:`MeshFormatError` naming the file.

Formats (the registry :data:`FORMATS`, extension -> :class:`Format`, in the meshio style; each
format module registers its formats when this package is imported):

======  ===========================  =========================================================
ext     read                         write
======  ===========================  =========================================================
.vtu    all sets, part, fields       all sets, part, fields (exact round trip; binary, zlib)
.vtk    all sets, part, fields       same, legacy VTK 4.2 binary
.msh    gmsh 2.2 / 4.x, physical     gmsh 2.2 ASCII with physical groups (io.gmsh)
        groups -> named sets
.inp    Abaqus NSET / ELSET          S3 triangles, T3D2 lines for edge sets, NSET / ELSET,
                                     part ids as ELSETs
.stl    geometry (corners merged     geometry (ASCII, exact float64)
        where exactly equal)
.obj    geometry                     geometry
.ply    geometry                     geometry (binary)
======  ===========================  =========================================================

One module per format family, each with the details of its encoding in its docstring:
:mod:`~gelshell.io.vtk` (.vtu, .vtk: how sets and part ids are stored as fields),
:mod:`~gelshell.io.gmsh` (.msh: physical groups), :mod:`~gelshell.io.abaqus` (.inp: NSET /
ELSET) and :mod:`~gelshell.io.geometry` (.stl, .obj, .ply); :mod:`~gelshell.io.series` writes
and reads ParaView time series. A new format is a module that calls :func:`register_format`,
imported below.

Every write is atomic (:mod:`gelshell._atomic`): the file is written to a temporary name in
the same folder and moved into place with :func:`os.replace`, so a failed or interrupted write
leaves the previous file as it was. meshio's own console messages and warnings are captured
and sent to the logger (through :func:`contextlib.redirect_stderr`, which is process-wide:
other threads' stderr output during a read or write is captured too).
"""

from __future__ import annotations

from ._common import MeshFileNotFoundError, MeshFormatError
from ._registry import FORMATS, Format, register_format, supported_extensions
from ._api import read_mesh, read_mesh_with_data, write_mesh
from .series import TimeSeriesWriter, read_series

# the formats, in the order supported_extensions() lists them: importing registers them
from . import vtk, gmsh, abaqus, geometry  # noqa: E402, F401, I001

__all__ = [
    "read_mesh",
    "read_mesh_with_data",
    "write_mesh",
    "TimeSeriesWriter",
    "read_series",
    "Format",
    "FORMATS",
    "register_format",
    "supported_extensions",
    "MeshFormatError",
    "MeshFileNotFoundError",
]
