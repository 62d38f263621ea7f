"""A results folder per run, written as the run goes and never left corrupt.

Layout of a folder::

    manifest.json      config, versions, mesh statistics, timings, convergence, initiation
    history.csv        one row per converged step (columns fixed by the first row)
    checkpoint.npz     the solver state needed to resume (written at every checkpoint)
    fields.pvd         ParaView time series (fields_00000.vtu, ...), see gelshell.io
    *.png              pictures

Every file is written to a temporary file in the same folder and moved over the old one
with ``os.replace`` (:mod:`gelshell._atomic`, which also flushes file and folder to disk): a
crash or Ctrl-C at any moment leaves either the previous or the new version, never a
half-written file. The history is rewritten whole at each step (a few hundred rows: cheap),
so it always matches the checkpoint that goes with it. Every JSON file gelshell writes goes
through :func:`to_json` (strict JSON: NaN and inf as ``null``); history.csv keeps ``nan``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._atomic import atomic_write_bytes, atomic_write_text

__all__ = ["atomic_write_bytes", "atomic_write_text", "jsonable", "to_json", "ResultsFolder",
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


@dataclass
class ResultsFolder:
    """Writes one run's results into ``path`` (created if needed).

    ``resume=False`` refuses a folder that already holds a run (no results are lost by
    overwriting); ``resume=True`` opens it to continue from its checkpoint.
    """

    path: Path
    resume: bool = False
    manifest: dict[str, Any] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        existing = (self.path / "manifest.json").exists()
        if existing and not self.resume:
            raise FileExistsError(f"{self.path} already holds a run; choose another folder "
                                  f"or resume it (--resume)")
        if self.resume and not existing:
            raise FileNotFoundError(f"{self.path}: nothing to resume (no manifest.json)")
        self.path.mkdir(parents=True, exist_ok=True)
        if self.resume:
            self.manifest = json.loads((self.path / "manifest.json").read_text())
            self.rows = read_history(self.path / "history.csv")

    # ------------------------------------------------------------- manifest
    def update_manifest(self, **entries: Any) -> None:
        """Merge entries into the manifest and rewrite it atomically."""
        self.manifest.update(jsonable(entries))
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        atomic_write_text(self.path / "manifest.json", to_json(self.manifest, sort_keys=True))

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
        atomic_write_text(self.path / "history.csv", buf.getvalue())

    # ----------------------------------------------------------- checkpoint
    def save_checkpoint(self, **arrays: Any) -> None:
        """Save the solver state (arrays and scalars) atomically to checkpoint.npz."""
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        atomic_write_bytes(self.path / "checkpoint.npz", buf.getvalue())

    def load_checkpoint(self) -> dict[str, np.ndarray]:
        f = self.path / "checkpoint.npz"
        if not f.exists():
            raise FileNotFoundError(f"{self.path}: no checkpoint to resume from")
        with np.load(f) as data:
            return {k: data[k] for k in data.files}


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
