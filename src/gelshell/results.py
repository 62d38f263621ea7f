"""A results folder per run, written as the run goes and never left corrupt.

Layout of a folder (docs/results.md)::

    manifest.json      config (the TOML's keys), versions, mesh statistics, status, timings
    history.csv        one row per accepted step (columns fixed by the first row)
    checkpoint.npz     the last commit point: the state to resume from
    fields.pvd         ParaView time series (fields_00000.vtu, ...), see gelshell.io
    *.png              pictures
    .lock              the lock of the run writing into it (gelshell._lock)

Every file is written to a temporary file in the same folder and moved over the old one
with ``os.replace`` (:mod:`gelshell._atomic`, which also flushes file and folder to disk): a
crash or Ctrl-C at any moment leaves either the previous or the new version, never a
half-written file. The checkpoint is the folder's commit point: it records how many history
rows belong to it, and :class:`ResultsFolder` brings a folder opened for a resume back to
it (the run's writer, :mod:`gelshell.run`, does the same for its ParaView series). The
history is rewritten whole at each step (a few hundred rows: cheap). Every JSON file
gelshell writes goes through :func:`to_json` (strict JSON: NaN and inf as ``null``);
history.csv keeps ``nan``.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import logging
import math
import platform
import re
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._atomic import atomic_write_bytes, atomic_write_text
from ._lock import LOCK_NAME

log = logging.getLogger(__name__)

__all__ = ["atomic_write_bytes", "atomic_write_text", "jsonable", "to_json", "ResultsFolder",
           "mesh_fingerprint", "changed_keys", "read_history",
           "versions"]


def versions() -> dict[str, str]:
    """Versions of gelshell, Python and the numerical stack, for the manifest."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    import importlib.metadata as md

    for name in ("gelshell", "numpy", "scipy", "jax", "jaxlib", "gmsh", "meshio",
                 "pypardiso", "robust-laplacian", "matplotlib"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON values: dicts (keys as strings), lists, str, int, float, bool, None.

    numpy arrays become lists, numpy scalars Python scalars, paths strings, dataclasses dicts;
    a non-finite float (NaN, +-inf) becomes None (JSON ``null``): JSON has no NaN, and null is
    what strict parsers (``json.loads`` elsewhere, JavaScript, jq) accept.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    if hasattr(x, "__dataclass_fields__"):
        from dataclasses import asdict

        return jsonable(asdict(x))
    return x


def to_json(obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of ``obj`` (through :func:`jsonable`: NaN and inf as ``null``), with
    a final newline: the one encoder of every JSON file gelshell writes."""
    return json.dumps(jsonable(obj), indent=indent, sort_keys=sort_keys, allow_nan=False) + "\n"


def _cell(x: Any) -> Any:
    """A history.csv cell: as :func:`jsonable`, but a non-finite float is written as ``nan``
    / ``inf`` / ``-inf``, which :func:`read_history` (``float``) reads back (CSV has no null)."""
    if isinstance(x, (np.floating, float)) and not math.isfinite(float(x)):
        return str(float(x))
    return jsonable(x)


CHECKPOINT = "checkpoint.npz"
MANIFEST = "manifest.json"
HISTORY = "history.csv"


@dataclass
class ResultsFolder:
    """Writes one run's results into ``path``.

    ``resume=False`` refuses a folder that already holds a run, i.e. a checkpoint (no
    results are lost by overwriting); a folder whose run never reached its first
    checkpoint (killed or failed at the start) holds nothing and is started again.
    ``resume=True`` opens a folder to continue from its checkpoint (:attr:`committed`), or
    from the start when it has none.

    Opening (:meth:`open`; at construction unless ``deferred``) creates the folder, takes
    its lock (``lock=True``: :mod:`gelshell._lock`), removes the temporary files of
    interrupted writes and brings the folder back to its last commit point: the history is
    cut to the checkpoint's rows, the manifest's initiation dropped if it is later (a run
    without a checkpoint starts with an empty history). The run's files past the commit
    point (ParaView steps) are the run's to drop (:mod:`gelshell.run`).
    """

    path: Path
    resume: bool = False
    lock: bool = False
    deferred: bool = False
    manifest: dict[str, Any] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    committed: dict[str, np.ndarray] | None = None  # the checkpoint resumed from

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self._lock: Any = None
        self._check()
        if not self.deferred:
            self.open()

    def _check(self) -> None:
        """Refuse what cannot be run into (no side effects)."""
        if self.path.exists() and not self.path.is_dir():
            raise NotADirectoryError(f"{self.path}: not a folder; the results of a run go "
                                     f"into a folder")
        committed = (self.path / CHECKPOINT).is_file()
        if committed and not self.resume:
            raise FileExistsError(f"{self.path} already holds a run; choose another folder "
                                  f"or resume it (--resume)")
        # a folder whose run was killed before its manifest still has that run's lock file
        started = (self.path / MANIFEST).is_file() or (self.path / LOCK_NAME).is_file()
        if self.resume and not committed and not started:
            raise FileNotFoundError(f"{self.path}: nothing to resume (no {MANIFEST})")

    def open(self) -> None:
        """Create, lock, clean and roll back the folder (see the class docstring)."""
        from ._atomic import stale_temporaries

        self.path.mkdir(parents=True, exist_ok=True)
        if self.lock and self._lock is None:
            from ._lock import FolderLock

            self._lock = FolderLock(self.path)
            self._lock.acquire()
        try:
            self._check()  # again, under the lock: another run may have committed meanwhile
            for f in stale_temporaries(self.path):
                log.info("%s: removed %s (an interrupted write)", self.path, f.name)
                f.unlink()
            self.committed = self.load_checkpoint() if (self.path / CHECKPOINT).is_file() \
                else None
            if self.committed is None:
                # never committed: nothing of it is kept (a new run writes a new manifest)
                self.manifest, self.rows = {}, []
                with contextlib.suppress(FileNotFoundError):
                    (self.path / HISTORY).unlink()
                if (self.path / MANIFEST).is_file():
                    log.warning("%s: the run here never reached its first step; starting "
                                "it again", self.path)
                return
            self.manifest = _read_manifest(self.path / MANIFEST)
            n = int(self.committed["rows"]) if "rows" in self.committed else None
            self.rows = read_history(self.path / HISTORY)[:n]
            self.write_history()
            ini = self.manifest.get("initiation")
            step = int(self.committed["step"]) if "step" in self.committed else None
            if isinstance(ini, dict) and step is not None and ini.get("step", -1) > step:
                self.update_manifest(initiation=None)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the folder's lock (idempotent)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    # ------------------------------------------------------------- manifest
    def update_manifest(self, **entries: Any) -> None:
        """Merge entries into the manifest and rewrite it atomically."""
        self.manifest.update(jsonable(entries))
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        atomic_write_text(self.path / MANIFEST, to_json(self.manifest, sort_keys=True))

    # -------------------------------------------------------------- history
    def add_row(self, row: Mapping[str, Any]) -> None:
        """Append one step's record and rewrite history.csv atomically."""
        self.rows.append({k: _cell(v) for k, v in row.items()})
        self.write_history()

    def truncate_history(self, n_rows: int) -> None:
        """Keep the first ``n_rows`` rows (to match a checkpoint on resume)."""
        self.rows = self.rows[:n_rows]
        self.write_history()

    def write_history(self) -> None:
        if not self.rows:
            return
        cols: list[str] = []
        for r in self.rows:
            cols.extend(k for k in r if k not in cols)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: r.get(k, "") for k in cols})
        atomic_write_text(self.path / HISTORY, buf.getvalue())

    # ----------------------------------------------------------- checkpoint
    def save_checkpoint(self, **arrays: Any) -> None:
        """Save the solver state (arrays and scalars) atomically to checkpoint.npz: the
        folder's commit point (what is written after it belongs to the next step)."""
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        atomic_write_bytes(self.path / CHECKPOINT, buf.getvalue())

    def load_checkpoint(self) -> dict[str, np.ndarray]:
        f = self.path / CHECKPOINT
        if not f.exists():
            raise FileNotFoundError(f"{self.path}: no checkpoint to resume from")
        try:
            with np.load(f, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise ValueError(f"{f}: not a readable checkpoint ({exc})") from None


def _read_manifest(path: Path) -> dict[str, Any]:
    try:
        man = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable manifest ({exc})") from None
    if not isinstance(man, dict):
        raise ValueError(f"{path}: not a readable manifest (not a JSON object)")
    return man


def read_history(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a history.csv as dicts of numbers: a cell written as an integer is read as
    an int, any other number as a float (non-numeric cells kept as strings). Both read back
    to the same text (floats are written as ``repr``), so a resumed run rewrites the rows
    of the interrupted one digit for digit."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            rows.append({k: _parse_cell(v) for k, v in r.items()})
    return rows


def _parse_cell(v: Any) -> Any:
    """A history.csv cell as int, float or (not a number) the text itself."""
    if not isinstance(v, str):
        return v
    if _INT.fullmatch(v):
        return int(v)
    try:
        return float(v)
    except ValueError:
        return v


_INT = re.compile(r"[+-]?\d+")


def mesh_fingerprint(mesh: Any) -> str:
    """SHA-256 (hex) of a :class:`~gelshell.mesh.SurfaceMesh`'s arrays: points, triangles,
    part ids and every named set (by name). Stored with a checkpoint, so that a resume on
    another mesh is refused (a changed mesh file, a changed device parameter)."""
    h = hashlib.sha256()

    def add(tag: str, a: Any) -> None:
        a = np.ascontiguousarray(a)
        h.update(f"{tag}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())

    add("points", np.asarray(mesh.points, "<f8"))
    add("triangles", np.asarray(mesh.triangles, "<i8"))
    add("part", np.asarray(mesh.part, "<i8"))
    for kind in ("vertex_sets", "edge_sets", "triangle_sets"):
        for name, idx in sorted(getattr(mesh, kind).items()):
            add(f"{kind}/{name}", np.asarray(idx, "<i8"))
    return h.hexdigest()


def changed_keys(old: Any, new: Any, prefix: str = "") -> list[str]:
    """The keys (``solver.tol_p``, ``parts[0].Gc``, ...) where two plain nested values
    differ: a key present in one only counts as changed."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new), key=str):
            path = f"{prefix}.{k}" if prefix else str(k)
            if k not in old or k not in new:
                out.append(path)
            else:
                out.extend(changed_keys(old[k], new[k], path))
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        out = []
        for i, (a, b) in enumerate(zip(old, new)):
            out.extend(changed_keys(a, b, f"{prefix}[{i}]"))
        return out
    return [] if old == new and type(old) is type(new) else [prefix or "(all)"]
