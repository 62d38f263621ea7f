"""The fibred cell-culture matrix (seed device 4): a 4.0 x 1.0 sheet of fibres.

Seed device: docs/theory.md#seed-devices.

Geometry
--------
The sheet lies in the plane z = 0 on [0, length] x [0, width] (the thickness, 0.1 in the
seed, is a section property of the shell, not geometry). It is a regular lattice of straight
fibres around rectangular openings (corners optionally rounded):

* ``n_fibres_x`` *longitudinal* fibres run along x from the fixed left edge to the fixed
  right edge, centred at ``y_k = fw/2 + k (width - fw) / (n_fibres_x - 1)``; the first and
  last lie along the free edges y = 0 and y = width.
* ``n_fibres_y`` *cross* fibres run along y, centred at
  ``x_j = cw/2 + j (length - cw) / (n_fibres_y - 1)``; the first and last form the fixed
  edges x = 0 and x = length.

So the sheet is a rectangle with ``(n_fibres_x - 1) (n_fibres_y - 1)`` interior openings and
Euler characteristic ``1 - n_openings``.

Load path and the "central fibres"
----------------------------------
The seed fixes the left and right edges and imposes a z-displacement "at the middle"; at
higher Gc "only the two central fibres break". The defaults are chosen so that these notions
are unambiguous:

* ``n_fibres_y`` odd (default 9): a cross fibre is centred on x = length/2. The "middle" set
  is the straight line x = length/2 through the material (the centre line of that middle
  cross fibre, embedded in the mesh as a line of edges). The imposed z-displacement is thus
  applied to a solid, straight line across the width, not to a point in an opening.
* The load goes from the middle cross fibre to the fixed ends only through the longitudinal
  fibres (bending, and stretching once the deflection is large), so they are the fibres that
  break; the cross fibres only tie them together.
* ``n_fibres_x`` even (default 4): there is an opening row on the centre line y = width/2,
  and the two longitudinal fibres next to it, ``fibre_x_{n/2-1}`` and ``fibre_x_{n/2}``,
  are the *central fibres*; the outer two lie along the free edges. With ``middle_width``
  the imposed displacement can be restricted to the central part of the middle line
  (|y - width/2| <= middle_width/2), which loads the central fibres first.

Named sets
----------
* ``"left"``, ``"right"``: edge set and vertex set on x = 0 and x = length.
* ``"middle"``: edge set and vertex set on the line x = length/2 inside the material
  (only the parts with |y - width/2| <= middle_width/2 if ``middle_width`` is given).
* ``"fibre_x_k"`` (k = 0 .. n_fibres_x-1, from y = 0 up) and ``"fibre_y_j"``
  (j = 0 .. n_fibres_y-1, from x = 0 on): triangle sets of each fibre, including the
  junctions it passes through (a junction belongs to both of its fibres), so a
  post-processor can count broken fibres. For square corners the mesh conforms to the
  junction boundaries and the sets are exact; for rounded corners the corner fillets count
  as part of the junction (a triangle belongs to a fibre if its centroid lies within
  ``fibre_width/2 + corner_radius`` of the fibre's centre line).

Meshing
-------
gmsh / OpenCASCADE, Frontal-Delaunay, one thread, fixed seed: the same arguments give the
same mesh. The element size is a background field: ``size`` everywhere, ``refine_size`` in
bands |x - x_r| <= ``refine_distance`` around the positions ``refine_at`` (default the middle,
where the displacement is imposed and cracks are expected), with a linear transition of
width ``refine_distance``. Triangles are oriented counter-clockwise seen from +z.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..mesh import MeshError, SurfaceMesh
from ._gmsh import extract_surface_mesh, gmsh_session

__all__ = ["MatrixLayout", "matrix_layout", "fibred_matrix", "broken_fibres", "DEFAULT_SIZE"]

log = logging.getLogger(__name__)

#: Default element size: gives 10,484 triangles / 6,040 nodes (seed: 10,330 / 6,032)
#: for the default lattice (4 x 9 fibres of width 0.1 on 4.0 x 1.0).
DEFAULT_SIZE = 0.0245


@dataclass(frozen=True)
class MatrixLayout:
    """The lattice of a fibred matrix: fibre centre lines and openings (pure geometry).

    Attributes
    ----------
    length, width : sheet extent in x and y.
    fibre_width : width of the longitudinal (x) fibres.
    cross_fibre_width : width of the cross (y) fibres.
    corner_radius : fillet radius of the openings' corners (0 = sharp).
    y_fibres : (n_fibres_x,) y of the longitudinal fibres' centre lines.
    x_fibres : (n_fibres_y,) x of the cross fibres' centre lines.
    openings : (n_openings, 4) rectangles [x0, y0, x1, y1], row by row from (0, 0).
    """

    length: float
    width: float
    fibre_width: float
    cross_fibre_width: float
    corner_radius: float
    y_fibres: np.ndarray
    x_fibres: np.ndarray
    openings: np.ndarray

    @property
    def n_openings(self) -> int:
        return int(len(self.openings))

    @property
    def opening_size(self) -> tuple[float, float]:
        """(dx, dy) of every opening (all are equal)."""
        o = self.openings[0]
        return float(o[2] - o[0]), float(o[3] - o[1])

    @property
    def opening_area(self) -> float:
        """Area of one opening, with its rounded corners."""
        dx, dy = self.opening_size
        return dx * dy - (4.0 - np.pi) * self.corner_radius ** 2

    @property
    def material_area(self) -> float:
        """Area of the sheet minus its openings (exact, closed form)."""
        return self.length * self.width - self.n_openings * self.opening_area

    @property
    def euler_characteristic(self) -> int:
        """1 - number of openings: a disc with that many holes."""
        return 1 - self.n_openings

    @property
    def central_fibres(self) -> tuple[int, ...]:
        """Indices k of the longitudinal fibres closest to y = width/2 (two if even)."""
        d = np.abs(self.y_fibres - 0.5 * self.width)
        return tuple(int(k) for k in np.nonzero(np.isclose(d, d.min()))[0])


def matrix_layout(length: float = 4.0, width: float = 1.0, n_fibres_x: int = 4,
                  n_fibres_y: int = 9, fibre_width: float = 0.1,
                  cross_fibre_width: float | None = None,
                  corner_radius: float = 0.0) -> MatrixLayout:
    """Fibre centre lines and openings of a regular lattice (see the module docstring).

    Raises ValueError if the fibres do not leave room for openings.
    """
    cw = fibre_width if cross_fibre_width is None else float(cross_fibre_width)
    fw = float(fibre_width)
    if not (length > 0 and width > 0 and fw > 0 and cw > 0):
        raise ValueError("length, width and fibre widths must be positive")
    if n_fibres_x < 2 or n_fibres_y < 2:
        raise ValueError("need at least 2 fibres in each direction (the sheet's border)")
    y = fw / 2 + np.arange(n_fibres_x) * (width - fw) / (n_fibres_x - 1)
    x = cw / 2 + np.arange(n_fibres_y) * (length - cw) / (n_fibres_y - 1)
    dx = (length - cw) / (n_fibres_y - 1) - cw
    dy = (width - fw) / (n_fibres_x - 1) - fw
    if dx <= 0 or dy <= 0:
        raise ValueError(f"fibres too wide for the sheet: openings would be {dx:g} x {dy:g}")
    r = float(corner_radius)
    if r < 0 or 2 * r >= min(dx, dy):
        raise ValueError(f"corner_radius {r:g} must be in [0, {min(dx, dy) / 2:g})")
    x0 = x[:-1] + cw / 2
    y0 = y[:-1] + fw / 2
    yy, xx = np.meshgrid(y0, x0, indexing="ij")
    openings = np.column_stack([xx.ravel(), yy.ravel(), xx.ravel() + dx, yy.ravel() + dy])
    for a in (x, y, openings):
        a.setflags(write=False)
    return MatrixLayout(float(length), float(width), fw, cw, r, y, x, openings)


def fibred_matrix(length: float = 4.0, width: float = 1.0, n_fibres_x: int = 4,
                  n_fibres_y: int = 9, fibre_width: float = 0.1,
                  size: float | None = None, refine_size: float | None = None, *,
                  cross_fibre_width: float | None = None, corner_radius: float = 0.0,
                  refine_at: Sequence[float] | None = None,
                  refine_distance: float | None = None,
                  middle_width: float | None = None) -> SurfaceMesh:
    """Mesh the fibred cell-culture matrix (seed device 4) in the plane z = 0.

    Parameters
    ----------
    length, width : sheet extent (seed 4.0 x 1.0; thickness 0.1 is a section property).
    n_fibres_x : longitudinal fibres, running along x between the fixed edges (even by
        default, so that two *central fibres* flank the centre line y = width/2).
    n_fibres_y : cross fibres along y, including the two at the fixed edges (odd by
        default, so that one lies on the middle line x = length/2 where the load acts).
    fibre_width : width of the longitudinal fibres (and of the cross fibres unless
        ``cross_fibre_width`` is given).
    size : target element edge length (default :data:`DEFAULT_SIZE`, the seed's counts).
    refine_size : element size near ``refine_at`` (default: no refinement).
    corner_radius : fillet radius of the openings' corners.
    refine_at : x positions of refinement bands (default ``(length/2,)``).
    refine_distance : half-width of each band, also the width of the size transition
        (default half the cross-fibre pitch).
    middle_width : restrict the ``"middle"`` set to |y - width/2| <= middle_width/2
        (default: the whole line across the width).

    Returns
    -------
    SurfaceMesh with sets "left", "right", "middle" (edge + vertex sets) and
    "fibre_x_k", "fibre_y_j" (triangle sets); part 0 everywhere.
    """
    lay = matrix_layout(length, width, n_fibres_x, n_fibres_y, fibre_width,
                        cross_fibre_width, corner_radius)
    h = DEFAULT_SIZE if size is None else float(size)
    if h <= 0:
        raise ValueError(f"size must be positive, got {h:g}")
    pitch = (lay.length - lay.cross_fibre_width) / (n_fibres_y - 1)
    bands = (0.5 * lay.length,) if refine_at is None else tuple(float(x) for x in refine_at)
    dist = 0.5 * pitch if refine_distance is None else float(refine_distance)
    if refine_size is not None and (refine_size <= 0 or dist <= 0):
        raise ValueError("refine_size and refine_distance must be positive")
    y_mid = (0.0, lay.width)
    if middle_width is not None:
        if not 0 < middle_width <= lay.width:
            raise ValueError(f"middle_width must be in (0, {lay.width:g}]")
        y_mid = (0.5 * (lay.width - middle_width), 0.5 * (lay.width + middle_width))

    t0 = time.perf_counter()
    with gmsh_session("fibred_matrix") as gmsh:
        _build_geometry(gmsh, lay, y_mid)
        _set_size_field(gmsh, h, refine_size, bands, dist, lay)
        gmsh.model.mesh.generate(2)
        mesh = extract_surface_mesh(gmsh, part_groups=False)
    t_mesh = time.perf_counter() - t0

    mesh = _finish(mesh, lay)
    log.info("fibred matrix: %d vertices, %d triangles, %d openings in %.2f s",
             mesh.n_vertices, mesh.n_triangles, lay.n_openings, t_mesh)
    return mesh


def broken_fibres(mesh: SurfaceMesh, p: np.ndarray, threshold: float = 0.05) -> list[int]:
    """Indices k of the longitudinal fibres ``fibre_x_k`` that a crack cuts: no path of
    uncracked vertices (p >= threshold, p (n,) nodal) along the edges of the fibre's own
    triangles joins its vertices on ``left`` to those on ``right``. (A fibre is judged on
    its own: a detour through cross fibres and neighbours does not count.)"""
    from ..graph import cracked_apart

    out = []
    left, right = mesh.vertex_sets["left"], mesh.vertex_sets["right"]
    k = 0
    while f"fibre_x_{k}" in mesh.triangle_sets:
        tri = mesh.triangles[mesh.triangle_sets[f"fibre_x_{k}"]]
        edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        verts = np.unique(tri)
        if cracked_apart(edges, p, threshold, np.intersect1d(left, verts),
                         np.intersect1d(right, verts)):
            out.append(k)
        k += 1
    return out


# ---------------------------------------------------------------------------- internals
def _build_geometry(gmsh: object, lay: MatrixLayout, y_mid: tuple[float, float]) -> None:
    """Create the material surfaces, the embedded middle line and the physical groups."""
    occ = gmsh.model.occ  # type: ignore[attr-defined]
    L, W = lay.length, lay.width
    fw, cw = lay.fibre_width, lay.cross_fibre_width
    if lay.corner_radius == 0.0:
        # Tile the material with junctions and fibre segments so that the mesh conforms to
        # every junction boundary (exact per-fibre sets); fragment makes the tiling conformal.
        xe = np.concatenate([[lay.x_fibres - cw / 2], [lay.x_fibres + cw / 2]]).T.ravel()
        ye = np.concatenate([[lay.y_fibres - fw / 2], [lay.y_fibres + fw / 2]]).T.ravel()
        xe[0], xe[-1], ye[0], ye[-1] = 0.0, L, 0.0, W  # exact sheet edges
        tiles = []
        for i in range(len(xe) - 1):
            for k in range(len(ye) - 1):
                if i % 2 == 1 and k % 2 == 1:
                    continue  # an opening
                tiles.append(occ.addRectangle(xe[i], ye[k], 0.0, xe[i + 1] - xe[i],
                                              ye[k + 1] - ye[k]))
        objects = [(2, t) for t in tiles]
    else:
        plate = occ.addRectangle(0.0, 0.0, 0.0, L, W)
        holes = [occ.addRectangle(x0, y0, 0.0, x1 - x0, y1 - y0,
                                  roundedRadius=lay.corner_radius)
                 for x0, y0, x1, y1 in lay.openings]
        objects, _ = occ.cut([(2, plate)], [(2, t) for t in holes])
    # the middle line, embedded in (or splitting) the surfaces it crosses
    line = occ.addLine(occ.addPoint(0.5 * L, y_mid[0], 0.0),
                       occ.addPoint(0.5 * L, y_mid[1], 0.0))
    occ.fragment(objects, [(1, line)])
    occ.synchronize()
    m = gmsh.model  # type: ignore[attr-defined]
    # pieces of the middle line that fall into openings belong to no surface: drop them
    free = [(1, c) for _, c in m.getEntities(1) if len(m.getAdjacencies(1, c)[0]) == 0]
    if free:
        m.removeEntities(free, recursive=True)

    eps = 1e-6 * max(L, W)  # OCC bounding boxes carry a tolerance of ~1e-7

    def curves_on_line(x: float, ya: float, yb: float) -> list[int]:
        return [c for _, c in m.getEntitiesInBoundingBox(x - eps, ya - eps, -eps,
                                                         x + eps, yb + eps, eps, dim=1)]

    for name, tags in (("left", curves_on_line(0.0, 0.0, W)),
                       ("right", curves_on_line(L, 0.0, W)),
                       ("middle", curves_on_line(0.5 * L, *y_mid))):
        if not tags:
            raise MeshError(f"fibred matrix: no curves found for set {name!r}")
        m.setPhysicalName(1, m.addPhysicalGroup(1, tags), name)


def _set_size_field(gmsh: object, h: float, refine_size: float | None,
                    bands: Sequence[float], dist: float, lay: MatrixLayout) -> None:
    """Background size: h everywhere, refine_size in the bands (linear transition)."""
    opt = gmsh.option  # type: ignore[attr-defined]
    fld = gmsh.model.mesh.field  # type: ignore[attr-defined]
    opt.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay: good quality, deterministic
    opt.setNumber("Mesh.MeshSizeFromPoints", 0)
    opt.setNumber("Mesh.MeshSizeFromCurvature", 0)
    opt.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    base = fld.add("MathEval")
    fld.setString(base, "F", repr(h))
    ids = [base]
    if refine_size is not None:
        for x in bands:
            b = fld.add("Box")
            fld.setNumber(b, "VIn", float(refine_size))
            fld.setNumber(b, "VOut", h)
            fld.setNumber(b, "XMin", x - dist)
            fld.setNumber(b, "XMax", x + dist)
            fld.setNumber(b, "YMin", -lay.width)
            fld.setNumber(b, "YMax", 2 * lay.width)
            fld.setNumber(b, "ZMin", -1.0)
            fld.setNumber(b, "ZMax", 1.0)
            fld.setNumber(b, "Thickness", dist)
            ids.append(b)
    fmin = fld.add("Min")
    fld.setNumbers(fmin, "FieldsList", ids)
    fld.setAsBackgroundMesh(fmin)


def _finish(mesh: SurfaceMesh, lay: MatrixLayout) -> SurfaceMesh:
    """Flatten to z = 0, orient every triangle to +z, add the per-fibre triangle sets."""
    pts = np.array(mesh.points)
    scale = max(lay.length, lay.width)
    if np.abs(pts[:, 2]).max(initial=0.0) > 1e-9 * scale:
        raise MeshError("fibred matrix: gmsh returned points off the plane z = 0")
    pts[:, 2] = 0.0
    tri = np.array(mesh.triangles)
    p = pts[tri]  # (m, 3, 3)
    nz = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
          - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))  # (m,) 2 x signed area
    if (nz == 0).any():
        t = int(np.argmax(nz == 0))
        raise MeshError(f"fibred matrix: triangle {t} {tri[t].tolist()} has zero area")
    flip = nz < 0
    if flip.any():
        log.debug("fibred matrix: flipping %d triangles to face +z", int(flip.sum()))
        tri[flip] = tri[flip][:, [0, 2, 1]]
    c = p.mean(axis=1)  # (m, 3) centroids
    band_x = 0.5 * lay.fibre_width + lay.corner_radius
    band_y = 0.5 * lay.cross_fibre_width + lay.corner_radius
    tsets = dict(mesh.triangle_sets)
    for k, y in enumerate(lay.y_fibres):
        tsets[f"fibre_x_{k}"] = np.nonzero(np.abs(c[:, 1] - y) <= band_x)[0]
    for j, x in enumerate(lay.x_fibres):
        tsets[f"fibre_y_{j}"] = np.nonzero(np.abs(c[:, 0] - x) <= band_y)[0]
    return mesh.replace(points=pts, triangles=tri, triangle_sets=tsets)
