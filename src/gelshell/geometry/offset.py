"""Shell offset: the mid-surface of a wall given by one of its faces.

gelshell integrates the shell about its reference surface (docs/theory.md#shell-kinematics),
which is the mid-surface of the wall. A scanned epicardium or a CAD face is the *outer* or
*inner* face of the wall instead; used as it is, the shell would lie half a wall thickness
outside (or inside) the body, with the radius, area and stiffness of the wrong surface.
``geometry.offset`` says which face the mesh is:

* ``"mid"`` (default): the mesh is the mid-surface;
* ``"outer"``: the mesh is the face on the side the triangle normals point to (for a
  closed surface validated by gelshell, outward; for an open surface, the side its
  triangles' counter-clockwise order faces - ``gelshell info`` pictures show it); the
  mid-surface lies ``t/2`` behind it;
* ``"inner"``: the other face; the mid-surface lies ``t/2`` in front of it;
* a number ``d``: the mesh lies at the signed distance ``d`` (a length) from the
  mid-surface along the normals ("outer" is ``d = t/2``, "inner" ``d = -t/2``).

Each vertex moves by ``-d`` along its angle-weighted vertex normal
(:func:`gelshell.selectors.vertex_normals`), ``t`` being the area-weighted mean thickness
of the parts around it (one part's thickness inside a part). Why vertex normals and not
per-triangle offsets: the offset surface must stay one conforming mesh. Why angle weights
(not the area weights of a plain average): they do not depend on how a facet is cut into
triangles, so every vertex of a faceted cylinder moves exactly radially and the offset of
a cylinder is the cylinder of radius R -/+ t/2 (tests/test_offset.py; area weights tilt
the end rings of a tube with diagonals by 0.2 degrees). Why one offset for the whole mesh
(``[geometry]``) and not per part: the mesh is one surface given by one face; a vertex
shared by two parts must move once. The offset is applied after the [[set]] selectors,
which therefore select on the mesh as given (the coordinates the user sees in the file).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..mesh import MeshError, SurfaceMesh

__all__ = ["OFFSETS", "offset_distance", "offset_points", "offset_mesh"]

#: the named offsets: the face the mesh is, as a multiple of t/2 along the normals
OFFSETS = {"mid": 0.0, "outer": 1.0, "inner": -1.0}


def offset_distance(offset: str | float, thickness: np.ndarray) -> np.ndarray:
    """(n,) signed distance of the given face from the mid-surface along the normals, from
    ``offset`` (a name of :data:`OFFSETS` or a length) and the vertex thicknesses (n,)."""
    if isinstance(offset, str):
        if offset not in OFFSETS:
            raise ValueError(f"offset must be one of {', '.join(OFFSETS)} or a number, "
                             f"got {offset!r}")
        return OFFSETS[offset] * 0.5 * np.asarray(thickness, float)
    return np.full(len(thickness), float(offset))


def offset_points(points: np.ndarray, triangles: np.ndarray, distance: np.ndarray
                  ) -> np.ndarray:
    """(n, 3) mid-surface points: ``points`` (n, 3) moved by ``-distance`` (n,) along the
    angle-weighted vertex normals of ``triangles`` (m, 3)."""
    from ..selectors import vertex_normals

    n = vertex_normals(points, triangles)
    return points - np.asarray(distance, float)[:, None] * n


def vertex_thickness(mesh: SurfaceMesh, thickness: Mapping[int, float]) -> np.ndarray:
    """(n,) area-weighted mean thickness of the triangles around each vertex, from the
    thickness of each part id (parts without one are left out; a vertex of none gets 0)."""
    t_tri = np.array([thickness.get(int(p), np.nan) for p in mesh.part], float)
    w = np.where(np.isfinite(t_tri), mesh.triangle_areas, 0.0)
    corners = mesh.triangles.reshape(-1)  # each triangle's weight to its three corners
    num = np.bincount(corners, weights=np.repeat(w * np.nan_to_num(t_tri), 3),
                      minlength=mesh.n_vertices)
    den = np.bincount(corners, weights=np.repeat(w, 3), minlength=mesh.n_vertices)
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def offset_mesh(mesh: SurfaceMesh, offset: str | float, thickness: Mapping[int, float]
                ) -> SurfaceMesh:
    """``mesh`` (a face of the wall) moved to the mid-surface (see the module docstring);
    MeshError when a triangle turns over (an offset larger than the local radius of
    curvature: the face's inside folds)."""
    d = offset_distance(offset, vertex_thickness(mesh, thickness))
    if not np.any(d):
        return mesh
    moved = offset_points(mesh.points, mesh.triangles, d)
    p = moved[mesh.triangles]
    av = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flipped = np.einsum("ij,ij->i", av, mesh.triangle_normals) <= 0
    if flipped.any():
        t = int(np.argmax(flipped))
        raise MeshError(f"offset {offset!r} turns triangle {t} at "
                        f"{mesh.points[mesh.triangles[t]].mean(0).round(6).tolist()} over: "
                        f"the offset exceeds the local radius of curvature there")
    return mesh.replace(points=moved)
