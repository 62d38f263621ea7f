"""The notched plate for verification: a rectangle with an edge notch along its mid line.

Geometry: the rectangle [0, W] x [0, H] in the plane z = 0 with a notch from the left edge
along the mid line y = H/2 to the tip (a, H/2), a = ``notch_length``: a zero-width slit,
or (``notch_width`` w > 0) a U-notch, the slot |y - H/2| <= w/2 closed by a semicircular
root of radius w/2 whose apex is the tip (a, H/2). The mid line ahead of
the notch, from the tip to the right edge, is the ``ligament``: the expected crack path of a
plate in tension (mode I), meshed finer (``refine_size`` within ``refine_width`` of it).

Construction: gmsh/OpenCASCADE fragments the rectangle with the two mid-line segments
(notch and ligament), so both are mesh lines and the plate is two faces (lower, upper). The
two modes share one and the same triangulation:

* ``slit=True`` -- a real zero-width slit: after meshing, every notch vertex except the tip
  is duplicated and the triangles above the mid line (y > H/2) are renumbered to the copies.
  The two slit faces are then separate boundary edges, ``notch_lower`` (original vertices)
  and ``notch_upper`` (the copies, appended after the gmsh vertices in the order of the
  notch vertices). The tip vertex stays shared, and so does the ligament. The boundary is
  one loop: bottom, right, top, upper left, the slit's upper face to the tip and its lower
  face back, lower left.
* ``slit=False`` -- the notch is only an embedded mesh line, edge/vertex set ``notch``, for
  a phase-field pre-crack (p = 0 on its vertices); the plate is intact.
* ``notch_width=w > 0`` -- the U-notch is cut out of the rectangle (``slit`` is then
  irrelevant); edge/vertex set ``notch`` is its free surface (both flanks and the root
  arc), ``tip`` the root's apex, where the ligament starts. Why it exists: a phase-field
  crack's damage band of half-width D wraps round the crack's start; behind a slit's tip
  that band lies in material beside the slit and dissipates a "tip cap" (for AT1 pi Gc t
  l / 2, docs/phasefield.md#6-at1-an-elastic-threshold). A root of radius w/2 >= D leaves
  almost no material there, so the dissipation counts the ligament.

Note that a slit's two faces have coincident vertices by design: a duplicate-vertex merge
would close it.

Named sets (edge set and vertex set of the same name): ``bottom`` (y = 0), ``top``
(y = H), ``left`` (x = 0), ``right`` (x = W), ``ligament`` (y = H/2, a <= x <= W), and
``notch_upper`` / ``notch_lower`` (slit) or ``notch`` (pre-crack line, or the U-notch's
surface); vertex set ``tip``.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..mesh import SurfaceMesh
from ._gmsh import extract_surface_mesh, gmsh_session

__all__ = ["notched_plate"]

log = logging.getLogger(__name__)


def _mesh_plate(width: float, height: float, a: float, size: float, refine_size: float,
                refine_width: float, notch_width: float = 0.0) -> SurfaceMesh:
    """gmsh mesh of the plate with the ligament as an embedded mesh line and the notch as
    one too (``notch_width`` 0) or cut out as a U-notch (``notch_width`` > 0)."""
    W, H = width, height
    R = 0.5 * notch_width
    with gmsh_session("notched_plate") as gmsh:
        occ = gmsh.model.occ
        rect = occ.addRectangle(0.0, 0.0, 0.0, W, H)
        if R > 0:
            p_tip = occ.addPoint(a, 0.5 * H, 0.0)
            p_right = occ.addPoint(W, 0.5 * H, 0.0)
            lig = occ.addLine(p_tip, p_right)
            slot = occ.addRectangle(-R, 0.5 * H - R, 0.0, a, 2 * R)  # past x = 0: a clean cut
            root = occ.addDisk(a - R, 0.5 * H, 0.0, R, R)
            cut, _ = occ.cut([(2, rect)], [(2, slot), (2, root)])
            faces, _ = occ.fragment(cut, [(1, lig)])
        else:  # the entities in the order of session 8: the same mesh as before
            p_left = occ.addPoint(0.0, 0.5 * H, 0.0)
            p_tip = occ.addPoint(a, 0.5 * H, 0.0)
            p_right = occ.addPoint(W, 0.5 * H, 0.0)
            notch = occ.addLine(p_left, p_tip)
            lig = occ.addLine(p_tip, p_right)
            faces, _ = occ.fragment([(2, rect)], [(1, notch), (1, lig)])
        occ.synchronize()
        if sum(1 for d, _ in faces if d == 2) != 2:
            raise RuntimeError(f"notched plate: expected two faces, got {faces}")

        tol = 1e-6 * max(W, H)  # OCC pads bounding boxes by 1e-7
        groups: dict[str, list[int]] = {k: [] for k in
                                        ("bottom", "top", "left", "right", "notch", "ligament")}
        for _, c in gmsh.model.getEntities(1):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, c)
            if abs(y1 - y0) < tol:
                y = 0.5 * (y0 + y1)
                if abs(y) < tol:
                    groups["bottom"].append(c)
                elif abs(y - H) < tol:
                    groups["top"].append(c)
                elif 0.5 * (x0 + x1) < a:
                    groups["notch"].append(c)  # the slit, or a U-notch's flank
                else:
                    groups["ligament"].append(c)
            elif abs(x1 - x0) < tol and (abs(x0) < tol or abs(x0 - W) < tol):
                groups["left" if abs(x0) < tol else "right"].append(c)
            else:
                groups["notch"].append(c)  # a U-notch's root arc (two, split at the apex)
        sizes = {k: len(v) for k, v in groups.items()}
        expected = {"bottom": 1, "top": 1, "left": 2, "right": 2,
                    "notch": 4 if R > 0 else 1, "ligament": 1}
        if sizes != expected:
            raise RuntimeError(f"notched plate: unexpected curves {groups}")
        for name, curves in groups.items():
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, curves), name)

        f = gmsh.model.mesh.field
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", groups["ligament"])
        f.setNumber(dist, "Sampling", max(100, int(4 * (W - a) / refine_size)))
        thr = f.add("Threshold")
        f.setNumber(thr, "InField", dist)
        f.setNumber(thr, "SizeMin", refine_size)
        f.setNumber(thr, "SizeMax", size)
        f.setNumber(thr, "DistMin", refine_width)
        # grade over a length that keeps the size gradient near 0.25
        f.setNumber(thr, "DistMax", refine_width + 4.0 * (size - refine_size))
        f.setAsBackgroundMesh(thr)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
        gmsh.model.mesh.generate(2)
        mesh = extract_surface_mesh(gmsh, part_groups=False)
    pts = np.array(mesh.points)
    pts[:, 2] = 0.0
    snap = [("bottom", 1, 0.0), ("top", 1, H), ("left", 0, 0.0), ("right", 0, W),
            ("ligament", 1, 0.5 * H)]
    if R == 0:
        snap.append(("notch", 1, 0.5 * H))
    for name, axis, value in snap:
        pts[mesh.vertex_sets[name], axis] = value  # exact, as the tests and BCs expect
    tri = np.array(mesh.triangles)
    if mesh.triangle_normals[:, 2].min() < 0:  # orient all normals to +z
        flip = mesh.triangle_normals[:, 2] < 0
        tri[flip] = tri[flip][:, ::-1]
    tip = np.intersect1d(mesh.vertex_sets["notch"], mesh.vertex_sets["ligament"])
    vs = dict(mesh.vertex_sets)
    vs["tip"] = tip
    return mesh.replace(points=pts, triangles=tri, vertex_sets=vs)


def _open_slit(mesh: SurfaceMesh, height: float) -> SurfaceMesh:
    """Duplicate the notch vertices (except the tip) for the triangles above the mid line."""
    tip = mesh.vertex_sets["tip"]
    slit = np.setdiff1d(mesh.vertex_sets["notch"], tip)  # (k,)
    n = mesh.n_vertices
    remap = np.arange(n, dtype=np.int64)
    remap[slit] = n + np.arange(len(slit))
    pts = np.concatenate([mesh.points, mesh.points[slit]])
    tri = np.array(mesh.triangles)
    upper = mesh.points[tri].mean(axis=1)[:, 1] > 0.5 * height
    tri[upper] = remap[tri[upper]]

    es: dict[str, np.ndarray] = {}
    for name, pairs in mesh.edge_sets.items():
        if name == "notch":
            es["notch_lower"] = pairs
            es["notch_upper"] = remap[pairs]
            continue
        above = mesh.points[pairs].mean(axis=1)[:, 1] > 0.5 * height
        p = np.array(pairs)
        p[above] = remap[p[above]]
        es[name] = p
    vs = {k: np.unique(v) for k, v in es.items()}
    vs["tip"] = tip
    return SurfaceMesh(pts, tri, vertex_sets=vs, edge_sets=es)


def notched_plate(width: float = 1.0, height: float = 1.0, notch_length: float = 0.5,
                  size: float | None = None, refine_size: float | None = None,
                  refine_width: float | None = None, slit: bool = True,
                  notch_width: float = 0.0) -> SurfaceMesh:
    """Mesh of the single-edge-notched plate (see the module docstring for sets and modes).

    Parameters
    ----------
    width, height : the rectangle W x H (plane z = 0, corner at the origin).
    notch_length : a, the notch runs from (0, H/2) to the tip (a, H/2); 0 < a < W.
    size : global element size; default H / 40.
    refine_size : element size within ``refine_width`` of the ligament (the expected crack
        path ahead of the tip); default size / 4.
    refine_width : half-width of the refined band around the ligament; default H / 20.
    slit : True for a real slit (duplicated vertices), False for an embedded notch line
        (both only for ``notch_width`` 0).
    notch_width : 0 for a slit / notch line; w > 0 for a U-notch of width w with a
        semicircular root of radius w/2 (apex at (a, H/2)); w/2 < a and w < H.

    Returns
    -------
    SurfaceMesh with normals +z.
    """
    if not (width > 0 and height > 0):
        raise ValueError(f"width and height must be positive, got {width}, {height}")
    if not 0 < notch_length < width:
        raise ValueError(f"notch_length must lie in (0, width), got {notch_length}")
    notch_width = float(notch_width)
    if not (0.0 <= notch_width < height and 0.5 * notch_width < notch_length):
        raise ValueError(f"notch_width must lie in [0, height) and below 2 notch_length, "
                         f"got {notch_width}")
    size = height / 40.0 if size is None else float(size)
    refine_size = size / 4.0 if refine_size is None else float(refine_size)
    refine_width = height / 20.0 if refine_width is None else float(refine_width)
    if not (size > 0 and refine_size > 0 and refine_width >= 0):
        raise ValueError("size and refine_size must be positive, refine_width >= 0")
    refine_size = min(refine_size, size)
    t0 = time.perf_counter()
    mesh = _mesh_plate(width, height, notch_length, size, refine_size, refine_width,
                       notch_width)
    if slit and notch_width == 0:
        mesh = _open_slit(mesh, height)
    log.info("notched plate %gx%g, notch %g (width %g), size %.4g/%.4g, slit=%s: %d "
             "vertices, %d triangles in %.2f s", width, height, notch_length, notch_width,
             size, refine_size, slit, mesh.n_vertices, mesh.n_triangles,
             time.perf_counter() - t0)
    return mesh
