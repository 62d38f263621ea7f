"""Pictures of a run (matplotlib, no display needed): force-displacement curves, fields on
the deformed surface, sweep summaries.

Surfaces are drawn as a 3D polygon collection coloured per triangle (a vertex field is
averaged to the triangles), seen from a chosen direction, with equal axis scales so that a
curved device keeps its shape. Each function writes one PNG atomically and returns its path.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .results import atomic_write_bytes

__all__ = ["plot_curves", "plot_field", "plot_fields", "plot_sweep"]


def _pyplot():  # noqa: ANN202
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover
        raise ImportError("pictures need matplotlib: pip install matplotlib") from exc
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: object, path: str | Path, dpi: int = 130) -> Path:
    plt = _pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)  # type: ignore[arg-type]
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


#: marker styles of :func:`plot_curves`' marks, by style name
MARK_STYLES = {"point": {"marker": "o", "ms": 6, "mfc": "none"},
               "warning": {"marker": "x", "ms": 7, "mew": 1.8, "color": "red"}}


def plot_curves(curves: Sequence[tuple[str, np.ndarray, np.ndarray]], path: str | Path,
                xlabel: str = "displacement", ylabel: str = "force", title: str = "",
                marks: Sequence[tuple] = ()) -> Path:
    """Line plot of (label, x (k,), y (k,)) curves; ``marks`` (label, x, y[, style]) as
    points, x and y numbers or arrays (one legend entry per mark), style a key of
    :data:`MARK_STYLES` (default "point"; "warning" for e.g. unconverged steps). A curve
    with an empty label gets no legend entry (one curve named in the title needs none)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    for label, x, y in curves:
        ax.plot(np.asarray(x), np.asarray(y), "-", lw=1.6, label=label or None)
    for label, x, y, *style in marks:
        ax.plot(np.atleast_1d(x), np.atleast_1d(y), ls="none", label=label,
                **MARK_STYLES[style[0] if style else "point"])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    if marks or any(label for label, _, _ in curves):
        ax.legend(fontsize=8)
    return _save(fig, path)


def _faces(points: np.ndarray, triangles: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(m,) per-triangle values of a vertex (n,) or triangle (m,) field."""
    values = np.asarray(values, float)
    if values.shape == (len(points),):
        return values[triangles].mean(axis=1)
    if values.shape == (len(triangles),):
        return values
    raise ValueError(f"values must have shape ({len(points)},) or ({len(triangles)},), "
                     f"got {values.shape}")


def _norm(faces: Sequence[np.ndarray], clim: tuple[float, float] | None) -> Any:
    from matplotlib import colors

    lo, hi = clim if clim is not None else (
        float(min(np.nanmin(f) for f in faces)), float(max(np.nanmax(f) for f in faces)))
    return colors.Normalize(lo, hi if hi > lo else lo + 1e-12)


def _surface(ax: Any, points: np.ndarray, triangles: np.ndarray, face: np.ndarray,
             norm: Any, cm: Any, view: tuple[float, float],
             context: np.ndarray | None = None) -> None:
    """One 3D panel: the coloured triangles, ``context`` (k, 3, 3) triangles in light grey
    (the rest of an assembly: in the same collection, so that depth sorting is shared),
    equal axis scales, the view, an x/y/z triad and the view angles."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fc = cm(norm(face))
    polys = points[triangles]
    if context is not None and len(context):
        polys = np.concatenate([np.asarray(context, float), polys])
        fc = np.concatenate([np.tile([0.82, 0.82, 0.82, 1.0], (len(context), 1)), fc])
    # edges drawn in the face colour: antialiased polygons otherwise leave dark seams that
    # dominate the picture of a fine mesh
    ax.add_collection3d(Poly3DCollection(polys, facecolors=fc, edgecolors=fc,
                                         linewidths=0.3))
    every = polys.reshape(-1, 3)
    mins, maxs = every.min(axis=0), every.max(axis=0)
    centre, half = 0.5 * (mins + maxs), 0.5 * float((maxs - mins).max()) or 1.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(*view)
    ax.set_axis_off()
    _triad(ax, mins, 0.2 * half)
    elev, azim = (int(round(v)) + 0 for v in view)
    ax.text2D(0.0, 0.0, f"view: elevation {elev} deg, azimuth {azim} deg",
              transform=ax.transAxes, fontsize=7)


def plot_field(points: np.ndarray, triangles: np.ndarray, values: np.ndarray,
               path: str | Path, title: str = "", label: str = "",
               clim: tuple[float, float] | None = None, cmap: str = "viridis",
               view: tuple[float, float] = (25.0, -60.0),
               context: np.ndarray | None = None) -> Path:
    """A scalar field on a surface: points (n, 3) (deformed positions), triangles (m, 3),
    values (n,) per vertex or (m,) per triangle; ``view`` = (elevation, azimuth) degrees;
    ``context`` (k, 3, 3) triangles drawn in grey around it (e.g. the heart under a
    sensor)."""
    plt = _pyplot()
    points = np.asarray(points, float)
    triangles = np.asarray(triangles)
    face = _faces(points, triangles, values)
    norm = _norm([face], clim)
    cm = plt.get_cmap(cmap)
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    _surface(ax, points, triangles, face, norm, cm, view, context)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cm), ax=ax, shrink=0.7, label=label)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_fields(panels: Sequence[tuple[np.ndarray, np.ndarray, str]], triangles: np.ndarray,
                path: str | Path, title: str = "", label: str = "",
                clim: tuple[float, float] | None = None, cmap: str = "viridis",
                view: tuple[float, float] = (25.0, -60.0), columns: int = 3) -> Path:
    """One sheet of the same surface in several states: ``panels`` of (points (n, 3),
    values (n,) or (m,), subtitle), one colour scale for all (e.g. the phase field at
    several loads: the crack path over time)."""
    plt = _pyplot()
    triangles = np.asarray(triangles)
    faces = [_faces(np.asarray(pts), triangles, v) for pts, v, _ in panels]
    norm = _norm(faces, clim)
    cm = plt.get_cmap(cmap)
    cols = max(1, min(columns, len(panels)))
    rows = -(-len(panels) // cols)
    fig = plt.figure(figsize=(4.0 * cols + 1.0, 3.8 * rows))
    axes = []
    for k, ((pts, _, sub), face) in enumerate(zip(panels, faces)):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        _surface(ax, np.asarray(pts, float), triangles, face, norm, cm, view)
        ax.set_title(sub, fontsize=9)
        axes.append(ax)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cm), ax=axes, shrink=0.6,
                 label=label)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _triad(ax: Any, origin: np.ndarray, length: float) -> None:
    """x, y, z arrows at ``origin`` (the picture's axes are hidden, so the triad says
    which way is which)."""
    for k, (name, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"))):
        d = np.zeros(3)
        d[k] = length
        ax.quiver(*origin, *d, color=colour, lw=1.2, arrow_length_ratio=0.25)
        ax.text(*(origin + 1.25 * d), name, color=colour, fontsize=8)


def plot_sweep(x: np.ndarray, series: dict[str, np.ndarray], path: str | Path,
               xlabel: str = "Gc", title: str = "", missing: dict[str, str] | None = None,
               notes: Sequence[str] | None = None) -> Path:
    """One panel per series against the swept parameter (e.g. initiation displacement and
    peak force against Gc). A value that is NaN (the run did not reach that event) is not
    left out but marked by a cross on the panel's bottom edge, labelled ``missing[name]``
    (default "not reached") or, where ``notes[i]`` says so, e.g. "failed". The x ticks
    are the swept values themselves, written with 3 significant digits (a log axis when
    they are positive and span more than a factor 10), so that no tick reads
    0.000285000290002950."""
    plt = _pyplot()
    from matplotlib import ticker
    from matplotlib.transforms import blended_transform_factory

    x = np.asarray(x, float)
    n = max(len(series), 1)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    log_x = bool(len(x) and (x > 0).all() and x.max() > 10 * x.min())
    notes = list(notes) if notes is not None else [""] * len(x)
    for ax, (name, y) in zip(axes[0], series.items()):
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        ax.plot(x[ok], y[ok], "o-")
        bottom = blended_transform_factory(ax.transData, ax.transAxes)
        for label in dict.fromkeys(notes[i] or (missing or {}).get(name, "not reached")
                                   for i in np.nonzero(~ok)[0]):
            sel = [i for i in np.nonzero(~ok)[0]
                   if (notes[i] or (missing or {}).get(name, "not reached")) == label]
            ax.plot(x[sel], np.full(len(sel), 0.03), ls="none", marker="x", ms=8,
                    mew=1.8, color="red" if label == "failed" else "grey",
                    transform=bottom, clip_on=False, label=label)
        if log_x:
            ax.set_xscale("log")
        ax.set_xticks(x)
        ax.xaxis.set_minor_locator(ticker.NullLocator())
        ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.3g}"))
        if len(x) > 5:
            plt.setp(ax.get_xticklabels(), rotation=45, ha="right")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if (~ok).any():
            ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
