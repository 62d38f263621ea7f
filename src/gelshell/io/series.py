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
from typing import Mapping, Sequence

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
    that the new .pvd does not name are left alone. ``steps`` = the (time, file name) list
    of a series to continue exactly (a results folder's last commit point,
    :mod:`gelshell.run`): the .pvd is rewritten to name only those, and this series' step
    files that it does not name (written after the commit point) are removed.
    ``sets=False`` leaves the named sets and part ids out of the step files (geometry and
    fields only).
    """

    def __init__(self, path_pvd: PathLike, *, append: bool = False, sets: bool = True,
                 steps: Sequence[tuple[float, str]] | None = None) -> None:
        self.path = Path(path_pvd)
        if self.path.suffix.lower() != ".pvd":
            raise ValueError(f"{self.path}: a time series needs a .pvd file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.sets = sets
        self._steps: list[tuple[float, str]] = []
        self._closed = False
        if steps is not None:
            self._steps = [(float(t), str(f)) for t, f in steps]
            self._prune()
        elif append and self.path.exists():
            self._steps = self._load()
        self._next = len(self._steps)
        if self._steps:
            self._next = 1 + max(int(f.rsplit("_", 1)[1].split(".")[0]) for _, f in self._steps)
        self._write_pvd()

    def _pattern(self) -> re.Pattern[str]:
        return re.compile(re.escape(self.path.stem) + r"_\d+\.vtu\Z")

    def _prune(self) -> None:
        """Remove this series' step files that the steps do not name."""
        keep = {f for _, f in self._steps}
        pattern = self._pattern()
        for f in self.path.parent.iterdir():
            if pattern.match(f.name) and f.name not in keep:
                log.info("%s: removed %s (written after the last commit point)", self.path,
                         f.name)
                f.unlink()

    @property
    def entries(self) -> list[tuple[float, str]]:
        """(time, file name) of every step written so far (what ``steps`` takes)."""
        return list(self._steps)

    def _load(self) -> list[tuple[float, str]]:
        try:
            root = ET.parse(self.path).getroot()
        except ET.ParseError as exc:
            raise MeshFormatError(f"{self.path}: not a readable .pvd ({exc})") from exc
        steps = []
        pattern = self._pattern()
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
              cell_data: FieldData | None = None, *,
              field_data: Mapping[str, float] | None = None, publish: bool = True) -> Path:
        """Write one step (fields as in :func:`write_mesh`, ``field_data`` one number per
        name for the whole step); returns the step file. ``publish=False`` leaves the .pvd
        as it was until :meth:`publish` (a caller's commit point between the two)."""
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
            atomic_write(step, lambda tmp: _write_vtu(tmp, mesh, pd, cd, sets=self.sets,
                                                      field_data=field_data))
        self._steps.append((t, name))
        self._next += 1
        if publish:
            self._write_pvd()
        return step

    def publish(self) -> None:
        """Rewrite the .pvd to name every step written so far."""
        self._write_pvd()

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
