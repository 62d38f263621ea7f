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
* ``contact_forces.png`` (runs with rigid obstacles): each obstacle's normal and
  tangential contact force against its travel;
* ``stress_<tag>.png``, ``phase_<tag>.png``: contours of the effective stress / mu (cell
  data ``von_mises_over_mu``: the largest value over the thickness points, i.e. of either
  face, each part divided by its own mu) and of the phase field (point data ``p``; the
  colour bar says 1 = intact, 0 = broken) on the deformed surface, for tag ``at_<level>``
  at each contour level, ``initiation`` at crack initiation and ``final`` at the last
  step of the series. The stress picture of ``initiation`` shows the step *before* it:
  at the initiation step the crack has run and relieved the stress that started it;
* ``phase_path.png``: the phase field from the step before initiation to the last (up to
  six steps of the series) on one sheet with one colour scale, the crack path over time;
* ``phase_assembly_final.png`` (only when some parts have no phase field, e.g. the heart
  under the sensor): the whole assembly at the last step, the other parts in grey.

Axes and units: the load curve's axes name the monitored component and set with the
configuration's units (the manifest's ``units``, from ``[units]``; without it,
docs/config.md: lengths of the mesh, stresses of mu); its legend
holds only the marks (crack initiation, steps that did not converge as red crosses), the
run's name is the title. The 3D pictures have an x/y/z triad and state their view angles.

The contour levels are values of the curve's abscissa (default: the run's
``output.contour_levels``): each picture shows the first recorded step at or beyond the
level (levels beyond the run, or steps not in the series because of ``output.every``, are
skipped with a log message). Only the fracturing parts (the manifest's
``fracturing_parts``) are drawn when the mesh also has parts without a phase field (the
sensor, not the heart). The view looks at the crack initiation point along the surface
normal there, from the side away from the drawn surface's centroid (a tube's hole seen
face-on); without an initiation, along the parts' mean outward normal.

Renderers: the 3D field pictures ``stress_<tag>.png``, ``phase_<tag>.png``,
``phase_assembly_final.png`` and the sheet ``phase_path.png`` are rendered with pyvista
when it is installed (the ``viz`` extra; :mod:`gelshell.render`): two views side by side, the crack
face-on (the camera looks at the lowest-p vertex of the last state along the normal there)
and an overview 45 degrees off it, the other parts of an assembly translucent grey, with
the same titles and colour-bar labels as the matplotlib pictures (the constants below).
Without pyvista, or when rendering fails (no EGL / OSMesa on a headless machine), they
are drawn with matplotlib as described above, after one log warning. Why both: the
matplotlib pictures need nothing beyond the main dependencies and are readable, but they
sort triangles by depth (a curved device's far side can show through, a glued part must
be lifted) and draw one view; VTK's depth buffer and two cameras show the crack and where
it sits. The sheet's panels are each seen face-on at the crack, one camera direction and
field of view for all.

:func:`draw_sets` draws the named sets of a mesh (``gelshell info FILE --config C.toml``):
one ``set_<name>.png`` each, the set's vertices, edges (their vertices) or triangles in
colour on the grey mesh, seen along the mean normal of the triangles it touches, drawn
with matplotlib only (a quick check of a selector should not wait for an offscreen
renderer).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .mesh import SurfaceMesh, outward_normal

log = logging.getLogger(__name__)

__all__ = ["draw_pictures", "draw_sets", "NotAResultsFolder"]


class NotAResultsFolder(FileNotFoundError):
    """A folder without the manifest and history a run writes."""


def draw_pictures(folder: Path, levels: Sequence[float] | None = None,
                  renderer: str = "auto") -> list[Path]:
    """Draw the pictures of the results folder ``folder`` (module docstring) into it and
    return the files written; ``levels`` replaces the run's ``output.contour_levels``;
    ``renderer`` of the 3D field pictures: "auto" (pyvista if it works here, else
    matplotlib), "pyvista" (errors raised) or "matplotlib".
    :class:`NotAResultsFolder` when ``folder`` holds no run."""
    from .plots import plot_curves

    if renderer not in RENDERERS:
        raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")

    folder = Path(folder)
    manifest, rows = _read_results(folder)
    name = str(manifest.get("name") or folder.name)
    if levels is None:
        levels = (manifest.get("config") or {}).get("output", {}).get("contour_levels") or ()
    x, y, xlabel, ylabel = _curve(rows, manifest.get("monitor"), manifest.get("units"))
    steps = np.array([int(float(r["step"])) for r in rows])
    initiation = manifest.get("initiation")
    marks = []
    k_ini = None
    if initiation:
        k_ini = int(initiation["step"])
        sel = np.nonzero(steps == k_ini)[0]
        if len(sel):
            marks.append(("crack initiation", x[sel[0]], y[sel[0]]))
    # the iterate at the break (at_break = 1) stopped by design, not a failed solve
    bad = np.array([_number(r.get("converged", 1)) == 0 and _number(r.get("at_break", 0)) != 1
                    for r in rows], bool)
    if bad.any():  # accepted without converging: the curve is doubtful there
        marks.append((f"not converged ({int(bad.sum())} step{'s' if bad.sum() > 1 else ''})",
                      x[bad], y[bad], "warning"))
    written = [plot_curves([("", x, y)], folder / "force_displacement.png", xlabel=xlabel,
                           ylabel=ylabel, title=name, marks=marks)]
    written += _contact_forces(name, rows, folder, manifest.get("units"))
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

    mesh, last_point, _ = read_mesh_with_data(series[last])
    sel_tri = _picture_triangles(mesh, manifest.get("fracturing_parts"))
    view = _crack_view(mesh, sel_tri, (initiation or {}).get("point"))
    focus = _focus(mesh, sel_tri, last_point)
    for tag, step, what in wanted:
        f = series.get(step)
        if f is None:
            log.info("pictures: step %d (%s) is not in the ParaView series", step, tag)
            continue
        _, point, cell = read_mesh_with_data(f)
        stress, stress_what = cell["von_mises_over_mu"], what
        before = _step_before(series, step) if tag == "initiation" else None
        disp_stress = None
        if before is not None:
            # the stress that started the crack: the last state before it (at the
            # initiation step the crack has already run and relieved it)
            _, point_before, cell_before = read_mesh_with_data(series[before])
            stress = cell_before["von_mises_over_mu"]
            disp_stress = point_before["displacement"]
            stress_what = f"step {before}, just before crack initiation (step {step})"
        written += _contours(name, mesh, point["displacement"], point["p"], stress,
                             sel_tri, view, folder, tag, what, stress_what,
                             disp_stress=disp_stress, renderer=renderer, focus=focus)
    if k_ini is not None:
        path = _crack_path(name, mesh, series, steps, x, xlabel, k_ini, sel_tri, view, folder,
                           renderer=renderer, focus=focus)
        written += [path] if path is not None else []
    if not sel_tri.all():
        written.append(_assembly(name, mesh, series[last], sel_tri, view, folder,
                                 wanted[-1][2], renderer, focus))
    return written


def _crack_path(name: str, mesh: SurfaceMesh, series: dict[int, Path], steps: np.ndarray,
                x: np.ndarray, xlabel: str, k_ini: int, sel: np.ndarray,
                view: tuple[float, float], folder: Path, panels: int = 6,
                renderer: str = "auto", focus: Any = None) -> Path | None:
    """phase_path.png: the phase field at up to ``panels`` steps of the series from the
    step before initiation to the last, on one sheet with one colour scale (the crack
    path over time; rendered, each panel at the crack face-on, or drawn from ``view``:
    :func:`_either`). None if the series has fewer than two such steps."""
    from .io import read_mesh_with_data
    from .plots import plot_fields

    start = _step_before(series, k_ini)
    chosen = sorted(k for k in series if k >= (k_ini if start is None else start))
    if len(chosen) < 2:
        return None
    if len(chosen) > panels:  # evenly spaced, first and last kept
        idx = np.unique(np.round(np.linspace(0, len(chosen) - 1, panels)).astype(int))
        chosen = [chosen[i] for i in idx]
    tri = mesh.triangles[sel]
    used, new = _renumbering(mesh.n_vertices, tri)
    out = []
    for k in chosen:
        _, point, _ = read_mesh_with_data(series[k])
        at = np.nonzero(steps == k)[0]
        sub = f"step {k}" + (f": {x[at[0]]:.4g}" if len(at) else "")
        out.append(((mesh.points + point["displacement"])[used], point["p"][used], sub))
    from . import render

    title = (f"{name}: crack path, phase field p from the step before initiation to the "
             f"last\n(step: {xlabel})")
    path = folder / "phase_path.png"
    if focus is None:
        renderer = "matplotlib"
    return _either(renderer,
                   lambda: render.render_sheet(out, new[tri], path, focus=focus, title=title,
                                               label=P_LABEL, clim=(0.0, 1.0),
                                               cmap="inferno"),
                   lambda: plot_fields(out, new[tri], path, title=title, label=P_LABEL,
                                       clim=(0.0, 1.0), cmap="inferno", view=view))


def _assembly(name: str, mesh: SurfaceMesh, file: Path, sel: np.ndarray,
              view: tuple[float, float], folder: Path, what: str, renderer: str = "auto",
              focus: Any = None) -> Path:
    """phase_assembly_final.png: the whole assembly at the last step, the fracturing
    parts coloured by p and the others (the heart under a sensor) in grey, so that the
    part of interest is seen where it sits."""
    from .io import read_mesh_with_data

    _, point, _ = read_mesh_with_data(file)
    x = mesh.points + point["displacement"]
    tri = mesh.triangles[sel]
    used, new = _renumbering(mesh.n_vertices, tri)
    # for matplotlib lifted towards the viewer by 1 % of the size: a part glued on another
    # is coplanar with it, and matplotlib's depth sort would interleave the two (VTK's
    # depth buffer does not need it: the other parts are drawn translucent)
    e, a = np.radians(view)
    towards = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    lift = 0.01 * float(np.ptp(x, axis=0).max()) * towards
    return _field(renderer, x[used], new[tri], point["p"][used],
                  folder / "phase_assembly_final.png",
                  title=f"{name}: phase field p on the whole assembly (other parts grey)"
                        f"\n{what}", label=P_LABEL, clim=(0.0, 1.0), cmap="inferno",
                  view=view, context=x[mesh.triangles[~sel]], focus=focus, lift=lift)


def _step_before(series: dict[int, Path], step: int) -> int | None:
    """The last step of the series before ``step`` (None if there is none)."""
    earlier = [k for k in series if k < step]
    return max(earlier) if earlier else None


def _crack_view(mesh: SurfaceMesh, sel: np.ndarray, point: Any) -> tuple[float, float]:
    """(elevation, azimuth) of the contour pictures: looking at the crack initiation
    ``point`` (3,) along the surface normal there, from the side away from the mesh's
    centroid (a tube's hole seen face-on, not edge-on); without a point the mean-normal
    view of :func:`_picture_view`. Why the normal at the crack: the mean normal of a
    closed or symmetric part is arbitrary and may hide the crack."""
    if point is None:
        return _picture_view(mesh, sel)
    verts = np.unique(mesh.triangles[sel])
    x = np.asarray(point, float)
    v = int(verts[np.argmin(np.linalg.norm(mesh.points[verts] - x, axis=1))])
    n = outward_normal(mesh.points, mesh.triangles[sel], v, mesh.points[verts].mean(axis=0))
    if n is None:
        return _picture_view(mesh, sel)
    elev = float(np.degrees(np.arcsin(np.clip(n[2], -1.0, 1.0))))
    azim = float(np.degrees(np.arctan2(n[1], n[0]))) if np.hypot(n[0], n[1]) > 1e-3 \
        else -90.0
    return (elev, azim)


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


def _curve(rows: list[dict[str, Any]], monitor: Any = None, units: Any = None
           ) -> tuple[np.ndarray, np.ndarray, str, str]:
    """(x (k,), y (k,), x label, y label) of the run's load curve; ``monitor`` is the
    manifest's entry ({"set", "kind": "radial" | "direction", ...}, or None / absent:
    labelled as a displacement and a force); ``units`` the manifest's (:func:`_units`)."""
    LENGTH, FORCE, ENERGY = _units(units)

    def col(name: str) -> np.ndarray:
        return np.array([_number(r.get(name)) for r in rows], float)

    f, d = col("force"), col("displacement")
    if np.isfinite(f).any() and np.isfinite(d).any():
        if isinstance(monitor, dict) and monitor.get("kind") == "radial":
            return (d, f, f"radial displacement of {monitor.get('set')} {LENGTH}",
                    f"radial reaction {FORCE}")
        if isinstance(monitor, dict) and monitor.get("kind") == "obstacle":
            ob = monitor.get("obstacle")
            return d, f, f"travel of {ob} {LENGTH}", f"contact force of {ob} {FORCE}"
        if isinstance(monitor, dict) and monitor.get("set"):
            sign, along = _direction(monitor.get("direction"))
            return (d, f, f"displacement {sign}u{along} of {monitor['set']} {LENGTH}",
                    f"force {sign}F{along} on {monitor['set']} {FORCE}")
        return d, f, f"displacement {LENGTH}", f"force {FORCE}"
    return col("lam"), col("strain_energy"), "load factor", f"strain energy {ENERGY}"


#: the units of the pictures' axes: the configuration's (docs/config.md: lengths are the
#: mesh's, stresses those of mu; gelshell has no unit system of its own)
LENGTH, FORCE, ENERGY = "[length]", "[mu x length^2]", "[mu x length^3]"


def _units(units: Any) -> tuple[str, str, str]:
    """The axis units [length], [force], [energy]: the manifest's ``units`` entry (a run
    whose configuration has [units]) or the defaults above."""
    if not isinstance(units, dict):
        return LENGTH, FORCE, ENERGY
    return (f"[{units.get('length', 'length')}]", f"[{units.get('force', 'force')}]",
            f"[{units.get('energy', 'energy')}]")
#: the colour-bar label of the phase field: its convention said on the picture (p = 1
#: intact, the opposite of the damage variable d = 1 - p of most papers)
P_LABEL = "phase field p  (1 = intact, 0 = broken; d = 1 - p)"
#: the stress pictures' quantity: the largest value over the thickness points (so either
#: face of the shell, whichever is higher), each part divided by its own mu
STRESS_LABEL = "effective stress / mu  (largest over the thickness: either face)"


def _direction(d: Any) -> tuple[str, str]:
    """(sign, suffix) of a coordinate direction for the curve's labels: ("-", "_z") for
    (0, 0, -1) (the monitor's quantities are components along it, so a plate pushing
    down reads -u_z > 0), ("", "") for any other direction."""
    if isinstance(d, (list, tuple)) and len(d) == 3:
        v = np.asarray(d, float)
        k = int(np.argmax(np.abs(v)))
        if v[k] != 0 and np.isclose(abs(v[k]), np.linalg.norm(v)):
            return ("-" if v[k] < 0 else "", "_" + "xyz"[k])
    return ("", "")


def _contact_forces(name: str, rows: list[dict[str, Any]], folder: Path,
                    units: Any = None) -> list[Path]:
    """``contact_forces.png``: each obstacle's normal and tangential contact force against
    its travel (the obstacle_* columns of history.csv, gelshell.contact); none without
    obstacles."""
    from .plots import plot_curves

    LENGTH, FORCE, _ = _units(units)

    obstacles = sorted(k[len("obstacle_"):-len("_normal")] for k in rows[0]
                       if k.startswith("obstacle_") and k.endswith("_normal"))
    if not obstacles:
        return []
    curves = []
    for ob in obstacles:
        travel = np.array([_number(r.get(f"obstacle_{ob}_travel")) for r in rows])
        for part in ("normal", "tangential"):
            curves.append((f"{ob}: {part}", travel,
                           np.array([_number(r.get(f"obstacle_{ob}_{part}")) for r in rows])))
    return [plot_curves(curves, folder / "contact_forces.png", xlabel=f"travel {LENGTH}",
                        ylabel=f"contact force {FORCE}", title=f"{name}: contact forces")]


def _renumbering(n: int, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(used, new): the vertices the triangles tri (k, 3) use, sorted, and the map (n,)
    of the n vertices to their index in ``used`` (-1 for the others), so that
    ``new[tri]`` are the drawn triangles in the drawn vertices."""
    used = np.unique(tri)
    new = np.full(n, -1, np.int64)
    new[used] = np.arange(len(used))
    return used, new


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
              tag: str, what: str, stress_what: str | None = None,
              disp_stress: np.ndarray | None = None, renderer: str = "auto",
              focus: Any = None) -> list[Path]:
    """stress_<tag>.png and phase_<tag>.png on the deformed selected triangles: disp
    (n, 3), p (n,), stress (m,) per triangle; the stress may belong to another state
    (``stress_what``, drawn on its own displacement ``disp_stress``)."""
    tri = mesh.triangles[sel]
    used, new = _renumbering(mesh.n_vertices, tri)
    x = (mesh.points + np.asarray(disp))[used]
    xs = x if disp_stress is None else (mesh.points + np.asarray(disp_stress))[used]
    return [_field(renderer, xs, new[tri], np.asarray(stress)[sel],
                   folder / f"stress_{tag}.png",
                   title=f"{name}: effective stress / mu\n{stress_what or what}",
                   label=STRESS_LABEL, cmap="viridis", view=view, focus=focus),
            _field(renderer, x, new[tri], np.asarray(p)[used], folder / f"phase_{tag}.png",
                   title=f"{name}: phase field p\n{what}", label=P_LABEL,
                   clim=(0.0, 1.0), cmap="inferno", view=view, focus=focus)]


#: the renderers of the 3D field pictures (:func:`draw_pictures`)
RENDERERS = ("auto", "pyvista", "matplotlib")


def _field(renderer: str, points: np.ndarray, triangles: np.ndarray, values: np.ndarray,
           path: Path, *, title: str, label: str, cmap: str, view: tuple[float, float],
           clim: tuple[float, float] | None = None, context: np.ndarray | None = None,
           focus: Any = None, lift: np.ndarray | None = None) -> Path:
    """One 3D field picture: rendered by :func:`gelshell.render.render_field` (the crack
    face-on and an overview), or drawn by :func:`gelshell.plots.plot_field` from
    ``view`` (``lift`` added to the points there); which one: :func:`_either`."""
    from . import plots, render

    return _either(
        renderer,
        lambda: render.render_field(points, triangles, values, path, title=title,
                                    label=label, clim=clim, cmap=cmap, focus=focus,
                                    context=context),
        lambda: plots.plot_field(points if lift is None else points + lift, triangles,
                                 values, path, title=title, label=label, clim=clim,
                                 cmap=cmap, view=view, context=context))


def _either(renderer: str, rendered: Callable[[], Path], drawn: Callable[[], Path]) -> Path:
    """``rendered()`` (pyvista) when ``renderer`` allows and pyvista works here, else
    ``drawn()`` (matplotlib). "auto" falls back to matplotlib on an import or rendering
    failure, logged once per process by :mod:`gelshell.render`; "pyvista" raises."""
    from . import render

    if renderer == "pyvista" or (renderer == "auto" and render.available()):
        try:
            return rendered()
        except Exception as exc:  # noqa: BLE001 - any VTK/EGL failure: matplotlib instead
            if renderer == "pyvista":
                raise
            render.give_up(exc)
    return drawn()


def _focus(mesh: SurfaceMesh, sel: np.ndarray, point_data: dict[str, np.ndarray]) -> Any:
    """The crack focus of the 3D renderings (:func:`gelshell.render.crack_focus`: the
    lowest-p vertex of the drawn triangles) in the last state of the series, in the
    numbering of the drawn vertices; shared by the run's pictures so that they are seen
    from one camera direction. None without a phase field in the file."""
    if "p" not in point_data:
        return None
    from .render import crack_focus

    tri = mesh.triangles[sel]
    used, new = _renumbering(mesh.n_vertices, tri)
    x = (mesh.points + point_data["displacement"])[used]
    return crack_focus(x, new[tri], np.asarray(point_data["p"])[used])


def draw_sets(mesh: SurfaceMesh, names: Sequence[str], folder: str | Path,
              unit: str = "") -> list[Path]:
    """``folder/set_<name>.png`` for each named set of ``mesh`` (vertex, edge or triangle
    set; a "/" in a joined mesh's set name becomes "_"), coloured per triangle: a
    triangle set's triangles 1, the rest 0; for a vertex or edge set, 1 where all three
    vertices are in the set, 0.5 where some are (a line of edges shows as the band of
    triangles along it), 0 elsewhere. ``unit`` (the
    length unit) goes into the title. Returns the paths written."""
    from .plots import plot_field

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        if name in mesh.triangle_sets and name not in mesh.vertex_sets \
                and name not in mesh.edge_sets:
            tri = np.asarray(mesh.triangle_sets[name])
            values = np.zeros(mesh.n_triangles)
            values[tri] = 1.0
            kind, size = "triangles", len(tri)
        else:
            verts = mesh.vertex_set(name)
            inside = np.zeros(mesh.n_vertices, bool)
            inside[verts] = True
            count = inside[mesh.triangles].sum(1)
            values = np.where(count == 3, 1.0, np.where(count > 0, 0.5, 0.0))
            tri = np.nonzero(count > 0)[0]
            kind = "edges" if name in mesh.edge_sets and name not in mesh.vertex_sets \
                else "vertices"
            size = len(mesh.edge_sets[name]) if kind == "edges" else len(verts)
        sel = np.zeros(mesh.n_triangles, bool)
        sel[tri] = True
        units = f" [{unit}]" if unit else ""
        paths.append(plot_field(mesh.points, mesh.triangles, values,
                                out / f"set_{name.replace('/', '_')}.png",
                                title=f"set {name!r}: {size} {kind}{units}",
                                label="1 in the set, 0.5 touching it", clim=(0.0, 1.0),
                                cmap="viridis",
                                view=_picture_view(mesh, sel)))
    return paths
