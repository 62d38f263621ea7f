"""3D renderings of a field on a run's deformed surface (pyvista, offscreen).

:func:`render_field` draws one PNG of two views side by side: on the left the crack seen
face-on (the camera looks at the crack vertex along the surface normal there, from the
side away from the drawn surface's centroid, so that a tube's hole or a capsule's far
side does not hide it), on the right an overview of the whole device from an oblique
direction on the same side, with the crack vertex marked; parts that do not fracture
(the heart under a sensor) are drawn translucent grey around it. :func:`crack_focus`
chooses the crack vertex (lowest p; the pictures of one run share it). The colour-bar
label, the title and the colour map are the caller's (:mod:`gelshell.pictures` owns the
labels), so that the renderings read as the matplotlib pictures of :mod:`gelshell.plots`.

Why pyvista is optional (the ``viz`` extra, ``pip install "gelshell[viz]"``): the VTK
wheel is ~570 MB installed (its download ~10 s from a fast mirror, measured; a fresh
virtual environment with pyvista alone took 72 s), and a headless machine without EGL or
OSMesa cannot render at all; the matplotlib pictures are readable
without it. :func:`available` says whether pyvista imports (an import failure is logged
once, naming the extra) and renders here (a probe in a child process: VTK crashes rather
than raises without its OpenGL library); a rendering that raises or comes out blank is
logged once by :func:`give_up` and the caller draws the matplotlib picture instead.

Offscreen: ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` (render on the GPU or
Mesa's EGL without a display) is set when pyvista is first imported here, and only if the
variable is unset, so that a user's own choice (e.g. ``vtkOSOpenGLRenderWindow`` for
OSMesa, ``vtkXOpenGLRenderWindow`` with a display) wins; nothing is set at import time of
this module.
"""

from __future__ import annotations

import io
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .mesh import outward_normal
from .results import atomic_write_bytes

log = logging.getLogger(__name__)

__all__ = ["Focus", "available", "crack_focus", "give_up", "plotter", "render_field",
           "render_sheet"]

#: why the renderer is off for the rest of the process (None: not decided yet, "": on)
_state: dict[str, str | None] = {"off": None}

#: the install hint of the log warning
EXTRA = 'pip install "gelshell[viz]"'

#: window size (pixels) of a rendering: a band for the title and the colour bar over two
#: views; the band's share of the height (row weights BAND : 1)
WINDOW, BAND = (1240, 640), 0.25


def available() -> bool:
    """True when pyvista imports, a probe renders offscreen (:func:`_probe`) and no
    rendering has failed in this process; the first failure is logged once (an import
    failure with the extra to install)."""
    if _state["off"] is None:
        try:
            _pyvista()
        except ImportError as exc:
            _state["off"] = f"pyvista is not installed ({exc})"
            log.warning("pictures: 3D renderings need pyvista (%s); drawing them with "
                        "matplotlib", EXTRA)
            return False
        why = _probe()
        _state["off"] = ""
        if why:
            give_up(RuntimeError(why))
    return not _state["off"]


#: the probe's program: a sphere rendered offscreen; exit status 0 if it has contrast
_PROBE = ("import pyvista as pv, sys; pl = pv.Plotter(off_screen=True, window_size=(48, "
          "48)); pl.add_mesh(pv.Sphere(), color='red'); img = pl.screenshot(return_img="
          "True); sys.exit(0 if img is not None and img.std() > 0 else 3)")


def _probe(timeout: float = 120.0) -> str:
    """"" when a sphere renders offscreen in a child Python with this environment, else
    why not. A child, because VTK does not raise when its OpenGL library is missing: it
    crashes the process (measured: vtkOSOpenGLRenderWindow without libOSMesa, SIGSEGV),
    which would take a finished run's remaining pictures and exit status with it. Costs
    one VTK import (~1-3 s) per process."""
    import subprocess
    import sys

    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True,
                           timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"the offscreen probe did not run ({exc})"
    if r.returncode == 0:
        return ""
    tail = r.stderr.decode(errors="replace").strip().splitlines()[-1:] or [""]
    return (f"the offscreen probe ({os.environ['VTK_DEFAULT_OPENGL_WINDOW']}) exited with "
            f"status {r.returncode}" + (f": {tail[0][:200]}" if tail[0] else ""))


def give_up(exc: BaseException) -> None:
    """Switch the renderer off for the rest of the process after ``exc`` (logged once:
    e.g. no EGL or OSMesa library, so no offscreen window)."""
    if not _state["off"]:
        _state["off"] = f"rendering failed ({exc})"
        log.warning("pictures: 3D rendering with pyvista failed (%s: %s); drawing the "
                    "pictures with matplotlib (set VTK_DEFAULT_OPENGL_WINDOW to a window "
                    "class that works here, e.g. vtkOSOpenGLRenderWindow)",
                    type(exc).__name__, exc)


def _pyvista() -> Any:
    """The pyvista module, with the offscreen window class chosen if the user did not."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista

    return pyvista


@dataclass(frozen=True)
class Focus:
    """Where the crack camera looks: ``vertex`` (index into the drawn points), the unit
    ``normal`` it looks against (pointing at the camera) and the ``radius`` of the
    neighbourhood shown."""

    vertex: int
    normal: np.ndarray
    radius: float


def crack_focus(points: np.ndarray, triangles: np.ndarray, p: np.ndarray) -> Focus:
    """The crack vertex (lowest p of ``p`` (n,); the most damaged point, where a crack is
    or would start), its area-weighted normal turned away from the centroid of
    ``points`` (n, 3), and a radius covering the broken region (p < 0.5) around it, at
    least 20 % and at most 60 % of the device's size."""
    points, triangles, p = np.asarray(points, float), np.asarray(triangles), np.asarray(p)
    v = int(np.argmin(p))
    return Focus(v, _normal(points, triangles, v), _radius(points, p, v))


def _normal(points: np.ndarray, triangles: np.ndarray, v: int) -> np.ndarray:
    """Unit normal at vertex ``v`` pointing away from the centroid of all points (+z if it
    cannot be decided, e.g. an isolated vertex)."""
    n = outward_normal(points, triangles, v, points.mean(axis=0))
    return np.array([0.0, 0.0, 1.0]) if n is None else n


def _size(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0


def _radius(points: np.ndarray, p: np.ndarray, v: int) -> float:
    size = _size(points)
    broken = points[p < 0.5]
    reach = float(np.linalg.norm(broken - points[v], axis=1).max()) if len(broken) else 0.0
    return float(np.clip(1.2 * reach, 0.2 * size, 0.6 * size))


def _up(d: np.ndarray) -> np.ndarray:
    """A view-up vector not parallel to the view direction ``d``: z, or y when looking
    along z."""
    return np.array([0.0, 1.0, 0.0]) if abs(d[2]) > 0.9 else np.array([0.0, 0.0, 1.0])


def _surface(pv: Any, points: np.ndarray, triangles: np.ndarray) -> Any:
    faces = np.hstack([np.full((len(triangles), 1), 3), triangles]).astype(np.int64)
    return pv.PolyData(np.asarray(points, float), faces.ravel())


def plotter(points: np.ndarray, triangles: np.ndarray, values: np.ndarray, *,
            title: str = "", label: str = "", clim: tuple[float, float] | None = None,
            cmap: str = "viridis", focus: Focus | None = None,
            context: np.ndarray | None = None) -> Any:
    """The offscreen pyvista Plotter of :func:`render_field` (not yet rendered; the tests
    read its scalar bars and cameras). ``values`` (n,) per vertex or (m,) per triangle;
    ``context`` (k, 3, 3) triangles of the parts drawn translucent grey; ``focus`` of
    :func:`crack_focus` (default: that of the lowest value of ``values`` when they are
    per vertex, else the vertex nearest the centroid)."""
    pv = _pyvista()
    points, triangles = np.asarray(points, float), np.asarray(triangles)
    values = np.asarray(values, float)
    if values.shape not in ((len(points),), (len(triangles),)):
        raise ValueError(f"values must have shape ({len(points)},) or ({len(triangles)},),"
                         f" got {values.shape}")
    if focus is None:
        focus = crack_focus(points, triangles, values if len(values) == len(points) else
                            np.linalg.norm(points - points.mean(axis=0), axis=1))
    surf = _surface(pv, points, triangles)
    where = "point" if len(values) == len(points) else "cell"
    surf[label or "value"] = values
    grey = None
    if context is not None and len(context):
        ctx = np.asarray(context, float).reshape(-1, 3)
        grey = _surface(pv, ctx, np.arange(len(ctx)).reshape(-1, 3))
    every = points if grey is None else np.vstack([points, grey.points])
    lo, hi = clim if clim is not None else (float(np.nanmin(values)),
                                            float(np.nanmax(values)))
    mesh_kw = dict(scalars=label or "value", preference=where, cmap=cmap,
                   clim=(lo, hi if hi > lo else lo + 1e-12), smooth_shading=False)
    # a title band over the two views (row 0, both columns), the views below it
    pl = pv.Plotter(off_screen=True, window_size=WINDOW, shape=(2, 2), border=False,
                    row_weights=[BAND, 1.0], groups=[(0, np.s_[:])])
    pl.set_background("white")
    pl.subplot(0, 0)
    pl.add_text(title, position="upper_left", font_size=10, color="black")
    crack = points[focus.vertex]
    n = np.asarray(focus.normal, float)
    for col in (0, 1):
        pl.subplot(1, col)
        actor = pl.add_mesh(surf, show_scalar_bar=False, **mesh_kw)
        if grey is not None:
            ga = pl.add_mesh(grey, color="lightgrey", opacity=0.35)
            # pushed back in depth: a part glued on another is coplanar with it, and the
            # two would otherwise fight for the same depth (a speckled sensor)
            ga.mapper.SetResolveCoincidentTopologyToPolygonOffset()
            ga.mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(4.0, 40.0)
        pl.add_axes(color="black", line_width=2)
        if col == 0:  # the crack face-on: look against the normal at the crack vertex
            _crack_camera(pl, crack, n, focus.radius, _size(every))
            what = (f"at the crack, seen along -n, n = ({n[0]:.2f}, {n[1]:.2f}, "
                    f"{n[2]:.2f});\nfield of view {2 * focus.radius:.3g} [length]")
        else:  # overview: the device from 45 degrees off the crack's normal
            u = _up(n)
            side = u - np.dot(u, n) * n
            d = n + side / (np.linalg.norm(side) or 1.0)
            d /= np.linalg.norm(d)
            centre = 0.5 * (every.min(axis=0) + every.max(axis=0))
            pl.camera.focal_point = tuple(centre)
            pl.camera.position = tuple(centre + _size(every) * 2.0 * d)
            pl.camera.up = tuple(_up(d))
            pl.reset_camera()
            pl.add_points(crack[None], color="cyan", point_size=14,
                          render_points_as_spheres=True)
            what = (f"overview, 45 deg off n (cyan: the crack vertex);\nsize "
                    f"{np.ptp(every, axis=0).max():.3g} [length]" +
                    ("; translucent grey: parts without a phase field"
                     if grey is not None else ""))
        pl.add_text(what, position="upper_left", font_size=8, color="black")
    pl.subplot(0, 0)  # the colour bar in the band, right of the title, for both views
    _colour_bar(pl, actor.mapper, label or "value")
    return pl


def _colour_bar(pl: Any, mapper: Any, title: str) -> None:
    """The horizontal colour bar of ``mapper`` in the current view (the title band),
    right of the title, its labels under the bar and the title under them."""
    pl.add_scalar_bar(title=title, mapper=mapper, vertical=False, position_x=0.52,
                      position_y=0.42, width=0.45, height=0.4, title_font_size=13,
                      label_font_size=12, n_labels=5, fmt="%.3g", color="black")
    pl.scalar_bars[title].SetTextPositionToPrecedeScalarBar()


def _crack_camera(pl: Any, crack: np.ndarray, n: np.ndarray, radius: float,
                  size: float) -> None:
    """Point the current view's camera at ``crack`` against the normal ``n``, a field of
    view of 2 ``radius`` (30 degree view angle)."""
    dist = radius / np.tan(np.radians(15.0))
    pl.camera.focal_point = tuple(crack)
    pl.camera.position = tuple(crack + dist * n)
    pl.camera.up = tuple(_up(n))
    pl.camera.view_angle = 30.0
    pl.camera.clipping_range = (1e-3 * dist, dist + 2 * size)


def render_sheet(panels: list[tuple[np.ndarray, np.ndarray, str]], triangles: np.ndarray,
                 path: str | Path, *, focus: Focus, title: str = "", label: str = "",
                 clim: tuple[float, float] | None = None, cmap: str = "viridis",
                 columns: int = 3) -> Path:
    """One sheet of the same surface in several states, each seen face-on at the crack
    (``focus``: one camera direction and field of view for all, so that the panels
    compare): ``panels`` of (points (n, 3), values (n,), subtitle), one colour scale
    (``clim``, default the range of all values). RuntimeError when the image is blank."""
    pv = _pyvista()
    triangles = np.asarray(triangles)
    lo = min(float(np.nanmin(v)) for _, v, _ in panels) if clim is None else clim[0]
    hi = max(float(np.nanmax(v)) for _, v, _ in panels) if clim is None else clim[1]
    cols = max(1, min(columns, len(panels)))
    rows = -(-len(panels) // cols)
    side = max(400, 1200 // cols)  # at least WINDOW's width: room for title and bar
    window = (side * cols, int(side * (rows + BAND)))
    pl = pv.Plotter(off_screen=True, window_size=window, shape=(rows + 1, cols),
                    border=False, row_weights=[BAND] + [1.0] * rows,
                    groups=[(0, np.s_[:])])
    try:
        pl.set_background("white")
        pl.subplot(0, 0)
        n = np.asarray(focus.normal, float)
        pl.add_text(f"{title}\neach panel at the crack, seen along -n, n = ({n[0]:.2f}, "
                    f"{n[1]:.2f}, {n[2]:.2f});\nfield of view {2 * focus.radius:.3g} "
                    "[length]", position="upper_left", font_size=9, color="black")
        actor = None
        for k, (pts, values, sub) in enumerate(panels):
            pl.subplot(1 + k // cols, k % cols)
            surf = _surface(pv, pts, triangles)
            surf[label or "value"] = np.asarray(values, float)
            actor = pl.add_mesh(surf, scalars=label or "value", cmap=cmap,
                                clim=(lo, hi if hi > lo else lo + 1e-12),
                                show_scalar_bar=False)
            _crack_camera(pl, np.asarray(pts, float)[focus.vertex], n, focus.radius,
                          _size(np.asarray(pts, float)))
            pl.add_text(sub, position="upper_left", font_size=9, color="black")
        pl.add_axes(color="black", line_width=2)
        pl.subplot(0, 0)
        _colour_bar(pl, actor.mapper, label or "value")
        img = pl.screenshot(return_img=True)
    finally:
        pl.close()
    return _save_png(img, path)


def render_field(points: np.ndarray, triangles: np.ndarray, values: np.ndarray,
                 path: str | Path, **kw: Any) -> Path:
    """Render the two views of :func:`plotter` (same arguments) into the PNG ``path``
    (written atomically). RuntimeError when the image comes out blank (one colour: no
    working offscreen window)."""
    pl = plotter(points, triangles, values, **kw)
    try:
        img = pl.screenshot(return_img=True)
    finally:
        pl.close()
    return _save_png(img, path)


def _save_png(img: Any, path: str | Path) -> Path:
    """Write the screenshot ``img`` as a PNG atomically; RuntimeError when it is blank
    (one colour: no working offscreen window)."""
    from PIL import Image

    if img is None or not np.asarray(img).std() > 0:
        raise RuntimeError("the offscreen rendering is blank")
    buf = io.BytesIO()
    Image.fromarray(np.asarray(img)).save(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)
