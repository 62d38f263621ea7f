"""The registry of mesh-file formats, in the meshio style: extension -> :class:`Format`.

Each format module (``vtk``, ``gmsh``, ``abaqus``, ``geometry``) registers its formats with
:func:`register_format` when :mod:`gelshell.io` imports it; :data:`FORMATS` keeps the order
of registration (the order :func:`supported_extensions` and the error messages list).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..mesh import SurfaceMesh
from ._common import MeshFormatError, _Read

Reader = Callable[[Path], _Read]
#: (path, mesh, point data, cell data) -> None
Writer = Callable[[Path, SurfaceMesh, dict, dict], None]


@dataclass(frozen=True)
class Format:
    """One file format: how to read and write it and what survives the round trip."""

    name: str
    reader: Reader
    writer: Writer | None
    check: Writer  # called with the target path before writing: raises or logs what is lost
    sets: bool  # named sets survive a write + read
    fields: bool  # point / cell data (and part ids) are stored


#: extension (lower case, with the dot) -> Format
FORMATS: dict[str, Format] = {}


def register_format(extension: str, fmt: Format, *, replace: bool = False) -> None:
    """Make ``fmt`` the format of files ending in ``extension`` (lower case, with the dot).

    Registering an extension twice is an error unless ``replace=True``.
    """
    if not extension.startswith(".") or extension != extension.lower():
        raise ValueError(f"extension {extension!r} must be lower case and start with '.'")
    if extension in FORMATS and not replace:
        raise ValueError(f"extension {extension!r} is already registered "
                         f"({FORMATS[extension].name})")
    FORMATS[extension] = fmt


def supported_extensions() -> list[str]:
    """The file extensions :func:`read_mesh` and :func:`write_mesh` understand."""
    return list(FORMATS)


def _format_of(path: Path) -> Format:
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        ext = path.suffix or "(no extension)"
        raise MeshFormatError(f"{path}: unknown mesh format {ext!r}; supported: "
                              f"{', '.join(FORMATS)}")
    return fmt
