"""The pictures of a run, drawn from its results folder alone (``gelshell plot RESULTS_DIR``,
and at the end of ``gelshell run``).

:func:`draw_pictures` reads what the run wrote (:mod:`gelshell.run`): ``manifest.json``,
``history.csv`` and the ParaView series ``fields.pvd`` with its ``.vtu`` files; it needs
no model and no configuration object, so the pictures of a finished (or interrupted) run
can be drawn again, e.g. at other contour levels. The PNGs (as the seed's figures):

* ``force_displacement.png``: the monitored force against the monitored displacement
  (for a radial displacement, e.g. the heart's vessel wall: the total radial reaction
  against the mean radial displacement; the manifest's ``monitor`` entry says which), with
  crack initiation marked; a run without a monitored force plots the strain energy against
  the load factor;
* ``stress_<tag>.png``, ``phase_<tag>.png``: contours of the effective stress / mu (cell
  data ``von_mises_over_mu``, each part divided by its own mu) and of the phase field
  (point data ``p``) on the deformed surface, for tag ``at_<level>`` at each contour level,
  ``initiation`` at crack initiation and ``final`` at the last step of the series.

The contour levels are values of the curve's abscissa (default: the run's
``output.contour_levels``): each picture shows the first recorded step at or beyond the
level (levels beyond the run, or steps not in the series because of ``output.every``, are
skipped with a log message). Only the fracturing parts (the manifest's
``fracturing_parts``) are drawn when the mesh also has parts without a phase field (the
sensor, not the heart), seen along their mean outward normal.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .mesh import SurfaceMesh

log = logging.getLogger(__name__)

__all__ = ["draw_pictures", "NotAResultsFolder"]


class NotAResultsFolder(FileNotFoundError):
    """A folder without the manifest and history a run writes."""


def draw_pictures(folder: Path, levels: Sequence[float] | None = None) -> list[Path]:
    """Draw the pictures of the results folder ``folder`` (module docstring) into it and
    return the files written; ``levels`` replaces the run's ``output.contour_levels``.
    :class:`NotAResultsFolder` when ``folder`` holds no run."""
    from .plots import plot_curves

    folder = Path(folder)
    manifest, rows = _read_results(folder)
    name = str(manifest.get("name") or folder.name)
    if levels is None:
        levels = (manifest.get("config") or {}).get("output", {}).get("contour_levels") or ()
    x, y, xlabel, ylabel = _curve(rows, manifest.get("monitor"))
    steps = np.array([int(float(r["step"])) for r in rows])
    initiation = manifest.get("initiation")
    marks = []
    k_ini = None
    if initiation:
        k_ini = int(initiation["step"])
        sel = np.nonzero(steps == k_ini)[0]
        if len(sel):
            marks.append(("crack initiation", x[sel[0]], y[sel[0]]))
    written = [plot_curves([(name, x, y)], folder / "force_displacement.png", xlabel=xlabel,
                           ylabel=ylabel, title=name, marks=marks)]
    series = _series_files(folder / "fields.pvd", rows)
    if not series:
        log.info("pictures: %s has no ParaView series (output.vtu = false): no contours",
                 folder)
        return written
    wanted = _wanted(levels, x, steps, xlabel, k_ini)
    last = max(series)
    at_last = np.nonzero(steps == last)[0]
    wanted.append(("final", last, f"last state, {xlabel} = {x[at_last[0]]:.4g}"
                   if len(at_last) else "last state"))
    from .io import read_mesh_with_data

    mesh = read_mesh_with_data(series[last])[0]
    sel_tri = _picture_triangles(mesh, manifest.get("fracturing_parts"))
    view = _picture_view(mesh, sel_tri)
    for tag, step, what in wanted:
        f = series.get(step)
        if f is None:
            log.info("pictures: step %d (%s) is not in the ParaView series", step, tag)
            continue
        _, point, cell = read_mesh_with_data(f)
        written += _contours(name, mesh, point["displacement"], point["p"],
                             cell["von_mises_over_mu"], sel_tri, view, folder, tag, what)
    return written


def _read_results(folder: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(manifest, history rows) of a results folder; NotAResultsFolder otherwise."""
    from .results import read_history

    man, hist = folder / "manifest.json", folder / "history.csv"
    if not folder.is_dir():
        raise NotAResultsFolder(f"{folder} is not a results folder (no such folder)")
    if not man.is_file() or not hist.is_file():
        missing = " and ".join(f.name for f in (man, hist) if not f.is_file())
        raise NotAResultsFolder(f"{folder} is not a results folder (no {missing})")
    try:
        manifest = json.loads(man.read_text())
    except json.JSONDecodeError as exc:
        raise NotAResultsFolder(f"{folder} is not a results folder ({man.name}: {exc})") \
            from None
    rows = read_history(hist)
    if not isinstance(manifest, dict) or not rows or "step" not in rows[0]:
        raise NotAResultsFolder(f"{folder} is not a results folder (no steps in "
                                f"{hist.name})")
    return manifest, rows


def _curve(rows: list[dict[str, Any]], monitor: Any = None
           ) -> tuple[np.ndarray, np.ndarray, str, str]:
    """(x (k,), y (k,), x label, y label) of the run's load curve; ``monitor`` is the
    manifest's entry ({"set", "kind": "radial" | "direction", ...}, or None / absent:
    labelled as a displacement and a force)."""
    def col(name: str) -> np.ndarray:
        return np.array([_number(r.get(name)) for r in rows], float)

    f, d = col("force"), col("displacement")
    if np.isfinite(f).any() and np.isfinite(d).any():
        if isinstance(monitor, dict) and monitor.get("kind") == "radial":
            return d, f, f"radial displacement of {monitor.get('set')}", "radial reaction"
        return d, f, "displacement", "force"
    return col("lam"), col("strain_energy"), "load factor", "strain energy"


def _number(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _wanted(levels: Sequence[float], x: np.ndarray, steps: np.ndarray, xlabel: str,
            k_ini: int | None) -> list[tuple[str, int, str]]:
    """(tag, step, what) of the contour pictures at the levels and at crack initiation."""
    wanted: list[tuple[str, int, str]] = []
    for level in levels:
        level = float(level)
        hit = np.nonzero(np.abs(x) >= level * (1 - 1e-9))[0]
        if not len(hit):
            log.info("pictures: contour level %g not reached (largest %g)", level,
                     float(np.nanmax(np.abs(x))) if len(x) else float("nan"))
            continue
        wanted.append((f"at_{level:g}", int(steps[hit[0]]), f"{xlabel} = {x[hit[0]]:.4g}"))
    if k_ini is not None:
        wanted.append(("initiation", k_ini, f"crack initiation, {xlabel} = "
                       f"{x[steps == k_ini][0]:.4g}" if (steps == k_ini).any() else
                       "crack initiation"))
    return wanted


def _picture_triangles(mesh: SurfaceMesh, fracturing_parts: Any = None) -> np.ndarray:
    """(m,) bool: the triangles drawn in contour pictures: those of the fracturing parts
    (a list of part ids), or all when there is none or the list is absent."""
    if fracturing_parts is None:
        return np.ones(mesh.n_triangles, bool)
    sel = np.isin(mesh.part, np.asarray(list(fracturing_parts), np.int64))
    return sel if sel.any() else np.ones(mesh.n_triangles, bool)


def _picture_view(mesh: SurfaceMesh, sel: np.ndarray) -> tuple[float, float]:
    """(elevation, azimuth) in degrees looking along the area-weighted mean outward normal
    of the selected triangles; the plot default for closed or symmetric surfaces. The
    elevation is capped at 60 degrees so that a flat sheet is seen in relief."""
    av = 0.5 * np.cross(*(mesh.points[mesh.triangles[sel]][:, k] -
                          mesh.points[mesh.triangles[sel]][:, 0] for k in (1, 2)))
    n = av.sum(axis=0)
    total = float(np.linalg.norm(av, axis=1).sum()) or 1.0
    if np.linalg.norm(n) < 0.2 * total:
        return (25.0, -60.0)
    n = n / np.linalg.norm(n)
    elev = float(np.degrees(np.arcsin(np.clip(n[2], -1.0, 1.0))))
    horiz = float(np.hypot(n[0], n[1]))
    azim = float(np.degrees(np.arctan2(n[1], n[0]))) if horiz > 1e-3 else -90.0
    return (float(np.clip(elev, -60.0, 60.0)), azim)


def _series_files(pvd: Path, rows: Sequence[dict[str, Any]] = ()) -> dict[int, Path]:
    """step -> .vtu file of a ParaView series written by the run (empty if none): the
    run writes |load factor| as the series time (docs/results.md), found in the history
    ``rows``; in a folder of an older gelshell the time is the step number."""
    from .io import read_series

    series = read_series(pvd)
    step_of = {abs(float(r["lam"])): int(float(r["step"])) for r in rows
               if "lam" in r and "step" in r}
    if series and all(t in step_of for t, _ in series):
        return {step_of[t]: f for t, f in series}
    return {int(round(t)): f for t, f in series}


def _contours(name: str, mesh: SurfaceMesh, disp: np.ndarray, p: np.ndarray,
              stress: np.ndarray, sel: np.ndarray, view: tuple[float, float], folder: Path,
              tag: str, what: str) -> list[Path]:
    """stress_<tag>.png and phase_<tag>.png on the deformed selected triangles: disp
    (n, 3), p (n,), stress (m,) per triangle."""
    from .plots import plot_field

    tri = mesh.triangles[sel]
    used = np.unique(tri)
    new = np.full(mesh.n_vertices, -1, np.int64)
    new[used] = np.arange(len(used))
    x = (mesh.points + np.asarray(disp))[used]
    return [plot_field(x, new[tri], np.asarray(stress)[sel], folder / f"stress_{tag}.png",
                       title=f"{name}: effective stress / mu\n{what}", label="sigma_vm / mu",
                       cmap="viridis", view=view),
            plot_field(x, new[tri], np.asarray(p)[used], folder / f"phase_{tag}.png",
                       title=f"{name}: phase field p\n{what}", label="p", clim=(0.0, 1.0),
                       cmap="inferno", view=view)]
