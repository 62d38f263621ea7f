"""ParaView time series: :class:`TimeSeriesWriter` writes ``<stem>.pvd`` and its step files,
:func:`read_series` lists the (time, step file) pairs of an existing .pvd.
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from types import TracebackType

from .._atomic import atomic_write
from ..mesh import SurfaceMesh
from ._common import FieldData, MeshFormatError, PathLike, _check_fields, _meshio_output
from .vtk import _write_vtu

log = logging.getLogger(__name__)


class TimeSeriesWriter:
    """A ParaView time series: ``<stem>_00000.vtu``, ... next to ``<stem>.pvd``.

    Each :meth:`write` writes one step file and then rewrites the .pvd, both atomically, so
    that after a crash the .pvd names only complete step files. Times must increase strictly
    (ParaView shows one frame per time value). ``append=True`` continues an existing series
    (after a restart) instead of starting a new one; step files of an older, longer series
    that the new .pvd does not name are left alone. ``sets=False`` leaves the named sets and
    part ids out of the step files (geometry and fields only).
    """

    def __init__(self, path_pvd: PathLike, *, append: bool = False, sets: bool = True) -> None:
        self.path = Path(path_pvd)
        if self.path.suffix.lower() != ".pvd":
            raise ValueError(f"{self.path}: a time series needs a .pvd file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.sets = sets
        self._steps: list[tuple[float, str]] = []
        self._closed = False
        if append and self.path.exists():
            self._steps = self._load()
        self._next = len(self._steps)
        if self._steps:
            self._next = 1 + max(int(f.rsplit("_", 1)[1].split(".")[0]) for _, f in self._steps)
        self._write_pvd()

    def _load(self) -> list[tuple[float, str]]:
        try:
            root = ET.parse(self.path).getroot()
        except ET.ParseError as exc:
            raise MeshFormatError(f"{self.path}: not a readable .pvd ({exc})") from exc
        steps = []
        pattern = re.compile(re.escape(self.path.stem) + r"_\d+\.vtu\Z")
        for ds in root.iter("DataSet"):
            t, f = float(ds.get("timestep", "nan")), ds.get("file", "")
            if not pattern.match(f) or not (self.path.parent / f).exists():
                log.warning("%s: dropped step %r (missing or not of this series)", self.path, f)
                continue
            steps.append((t, f))
        return steps

    @property
    def steps(self) -> list[tuple[float, Path]]:
        """(time, step file) of every step written so far."""
        return [(t, self.path.parent / f) for t, f in self._steps]

    def write(self, time: float, mesh: SurfaceMesh, point_data: FieldData | None = None,
              cell_data: FieldData | None = None) -> Path:
        """Write one step (fields as in :func:`write_mesh`); returns the step file."""
        if self._closed:
            raise ValueError(f"{self.path}: the time series is closed")
        t = float(time)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {time!r}")
        if self._steps and t <= self._steps[-1][0]:
            raise ValueError(f"time {t!r} does not increase (last step at "
                             f"{self._steps[-1][0]!r})")
        pd, cd = _check_fields(mesh, point_data, cell_data)
        name = f"{self.path.stem}_{self._next:05d}.vtu"
        step = self.path.parent / name
        with _meshio_output(step):
            atomic_write(step, lambda tmp: _write_vtu(tmp, mesh, pd, cd, sets=self.sets))
        self._steps.append((t, name))
        self._next += 1
        self._write_pvd()
        return step

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1",
                          byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for t, f in self._steps:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0", file=f)
        ET.indent(root)
        text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"

        def write(tmp: Path) -> None:
            tmp.write_text(text, encoding="utf-8")

        atomic_write(self.path, write)

    def close(self) -> None:
        """Finish the series (the .pvd is already complete after every step)."""
        self._closed = True

    def __enter__(self) -> "TimeSeriesWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def read_series(path_pvd: PathLike) -> list[tuple[float, Path]]:
    """(time, step file) of every step of a ParaView series whose file exists, in file order.

    Tolerant, for readers after the fact (pictures of a finished or interrupted run): a
    missing or unparsable .pvd gives ``[]``, and so are skipped the entries whose file is
    missing or whose time is not a number.
    """
    pvd = Path(path_pvd)
    if not pvd.is_file():
        return []
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError:
        log.info("%s: not a readable .pvd; no series", pvd)
        return []
    out: list[tuple[float, Path]] = []
    for ds in root.iter("DataSet"):
        f = pvd.parent / ds.get("file", "")
        try:
            t = float(ds.get("timestep", "nan"))
        except ValueError:
            log.info("%s: step %r has no numeric time; skipped", pvd, ds.get("file", ""))
            continue
        if f.is_file():
            out.append((t, f))
    return out
