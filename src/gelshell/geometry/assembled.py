"""Seed devices assembled from the basic generators: the heart with its sensor as one mesh,
and the half capsule of the shear run.

* :func:`heart_sensor` -- the heart (Ogden tissue, parts 0-2) and the hydrogel biosensor
  (part 3) as one :class:`SurfaceMesh` (:func:`gelshell.parts.join_meshes`, sets prefixed
  ``heart/`` and ``sensor/``), the sensor's vertices snapped onto the heart's facets
  (:func:`gelshell.projection.snap_to_master`) so that a tie with a tight tolerance holds and the
  tied sensor follows a rigid motion of the heart exactly.
* :func:`capsule_half` -- the capsule's half y >= 0 for shear: plates moving by (+-u, 0, 0)
  keep the mirror symmetry y -> -y, so ``sym_y`` is an exact symmetry plane. It needs only
  mirror conditions; the shipped shear run uses the quarter (cut at z = 0 with the
  half-turn condition :class:`gelshell.bcs.HalfTurn`), which it reproduces node for node
  (tests/test_half_turn.py), so the half serves as its check.
"""

from __future__ import annotations

import inspect
import logging
from typing import Any, Mapping, Sequence

import numpy as np

from ..mesh import MeshError, SurfaceMesh

__all__ = ["heart_sensor", "heart_sensor_coordinates", "capsule_half", "HEART_SENSOR_TIE"]

log = logging.getLogger(__name__)

#: (slave, master) of the heart-sensor tie: the sensor's vertices on the heart's triangles
#: under the footprint.
HEART_SENSOR_TIE = ("sensor", "heart/sensor_site")


def heart_sensor(heart_size: float | None = None, sensor_site_size: float | None = None,
                 sensor_size: float = 0.1, length: float = 6.0, width: float = 3.75,
                 corner_radius: float = 0.0, polar: float | None = None,
                 azimuth: float = 0.0, rotation: float = 0.0, *,
                 surface: str | Sequence[float] = "midwall",
                 vessel_radius: float | None = None, vessel_length: float | None = None,
                 margin: float = 1.0, clearance: float = 1.0,
                 snap_tol: float = 1e-3) -> SurfaceMesh:
    """The heart and the sensor patch glued on it, as one mesh (see the module docstring).

    Parameters are those of :func:`gelshell.geometry.heart.heart_with_sensor`; the default
    surface is the **mid-wall** (Land et al. 8.5 / 18.5): the shell model integrates the
    section symmetrically about its reference surface (no offset), so the heart's reference
    surface must be the mid-wall for a wall of thickness 3 (the heart module's docstring),
    and the sensor then lies on that surface. ``snap_tol`` (relative to the heart's size)
    bounds the chordal gap the snap closes.

    Sets: the heart's prefixed ``heart/...`` (``heart/fixed``, ``heart/vessel_wall``,
    ``heart/sensor_site``, ...), the sensor's ``sensor/edge``, ``sensor/corners``; ``heart``
    and ``sensor`` (vertex and triangle sets of each piece). Parts: 0 ventricle, 1 base,
    2 vessel wall (the heart's), 3 the sensor.
    """
    from ..parts import join_meshes
    from ..projection import snap_to_master
    from .heart import heart_with_sensor

    h, s = heart_with_sensor(heart_size, sensor_site_size, length, width, corner_radius,
                             polar, azimuth, sensor_size, surface=surface,
                             vessel_radius=vessel_radius, vessel_length=vessel_length,
                             margin=margin, clearance=clearance, rotation=rotation)
    joined = join_meshes({"heart": h, "sensor": s}).mesh
    return snap_to_master(joined, *HEART_SENSOR_TIE, tol=snap_tol)


def heart_sensor_coordinates(points: np.ndarray, params: Mapping[str, Any] | None = None
                             ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(u, v, length, width) of :func:`heart_sensor` built with ``params`` (its keyword
    arguments, e.g. a config's ``geometry.params``; missing ones take its defaults): the
    sensor's own coordinates (u, v), each (n,), of points (n, 3), |u| <= length / 2,
    |v| <= width / 2, v = width / 2 the base-side edge (``gelshell.geometry.heart``)."""
    from .heart import heart_surface

    defaults = {k: q.default for k, q in inspect.signature(heart_sensor).parameters.items()}
    prm = {**defaults, **dict(params or {})}
    geo = heart_surface(prm["surface"], prm["vessel_radius"], prm["vessel_length"])
    u, v = geo.footprint_coordinates(np.asarray(points, float),
                                     geo.footprint_centre(prm["polar"]),
                                     float(prm["azimuth"]), float(prm["rotation"]))
    return u, v, float(prm["length"]), float(prm["width"])


def capsule_half(radius: float = 1.0, hole_radius: float = 0.05, n_holes: int = 24,
                 size: float | None = None, hole_size: float | None = None,
                 refine_distance: float | None = None, load_cap: float = 0.1) -> SurfaceMesh:
    """The capsule's half y >= 0 (shear model, see the module docstring).

    Parameters as for :func:`gelshell.geometry.capsule.capsule`; ``size`` defaults to the
    quarter's default times sqrt(2), so the half has about the seed quarter's element
    count (12,456 triangles) with elements still below l = 0.06 R.

    It is the full model (mirrored copies of one octant patch, exact symmetry) with the
    triangles of y < 0 removed. Sets: edge + vertex set ``sym_y`` (the cut, y = 0: the
    only boundary besides the holes), ``holes`` and ``hole_k`` (k as in the full model,
    only holes with y > 0), ``equator`` (interior line z = 0), ``pole_top``,
    ``pole_bottom``, vertex sets ``top`` / ``bottom`` (the plates' polar caps).
    """
    from .capsule import DEFAULT_SIZE, capsule

    if size is None:
        size = DEFAULT_SIZE["quarter"] * float(np.sqrt(2.0)) * radius
    full = capsule("full", radius, hole_radius, n_holes, size, hole_size, refine_distance,
                   load_cap)
    keep_tri = full.points[full.triangles].mean(axis=1)[:, 1] > 0.0
    tri = full.triangles[keep_tri]
    used = np.unique(tri)
    new = np.full(full.n_vertices, -1, np.int64)
    new[used] = np.arange(len(used))
    pts = full.points[used]
    vsets = {}
    for name, idx in full.vertex_sets.items():
        kept = new[idx]
        kept = kept[kept >= 0]
        if len(kept):
            vsets[name] = np.sort(kept)
    esets = {}
    for name, pairs in full.edge_sets.items():
        e = new[pairs]
        e = e[(e >= 0).all(axis=1)]
        if len(e):
            esets[name] = e
    vsets = {k: v for k, v in vsets.items() if not k.startswith("hole") or k in esets}
    mesh = SurfaceMesh(pts, new[tri], vertex_sets=vsets, edge_sets=esets)
    # the cut: boundary edges with both ends on y = 0 (snapped exactly by the generator)
    be = mesh.edges[mesh.boundary_edges]
    on = (mesh.points[be][:, :, 1] == 0.0).all(axis=1)
    cut = be[on]
    if not len(cut):
        raise MeshError("capsule_half: no boundary edges on y = 0")
    vsets = dict(mesh.vertex_sets)
    esets = dict(mesh.edge_sets)
    esets["sym_y"] = cut
    vsets["sym_y"] = np.unique(cut)
    mesh = mesh.replace(vertex_sets=vsets, edge_sets=esets)
    log.info("capsule half: %d vertices, %d triangles (size %.4g)", mesh.n_vertices,
             mesh.n_triangles, size)
    return mesh
