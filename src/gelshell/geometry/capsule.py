"""The drug capsule: a sphere of radius R perforated by uniform circular holes.

Geometry
--------
The membrane is the sphere |x| = R with ``n_holes`` circular holes. A hole is a spherical
cap removed by a cylinder of radius r = ``hole_radius`` * R whose axis passes through the
centre, so its rim is the circle of (Euclidean) radius r at angular radius
alpha = asin(r / R) around the hole direction d_k.

Hole layout (``n_holes``)
    The hole directions are the vertices of a vertex-transitive polyhedron with the full
    octahedral symmetry O_h, none of which lies on a coordinate plane:

    * 8  -- cube, (+-1, +-1, +-1): one hole per octant, neighbours 70.5 deg apart;
    * 24 -- small rhombicuboctahedron, all permutations of (+-1, +-1, +-(1 + sqrt 2)):
      three holes per octant, every hole has four nearest neighbours 41.9 deg away
      (two in its octant, two across the coordinate planes) -- the **default**;
    * 48 -- great rhombicuboctahedron, permutations of (+-1, +-(1 + sqrt 2), +-(1 + 2 sqrt 2)):
      six holes per octant, neighbours 24.9 deg apart.

    Each layout is invariant under x -> -x, y -> -y, z -> -z (and under the permutations
    of the axes), and every hole lies strictly inside an octant (at least 12.5 deg from
    every coordinate plane for 48 holes, 20.9 deg for 24, 35.3 deg for 8), so no hole is
    cut by a symmetry plane. The holes are numbered octant by octant in the order of
    :data:`OCTANT_SIGNS`; the first ``n_holes / 8`` are those of the positive octant.

Construction (exact symmetry)
    gmsh/OpenCASCADE builds and meshes only the patch in the positive octant (sphere face
    intersected with the box [0, 2R]^3, minus the hole cylinders), with a size field that
    refines towards the hole rims (the OCC sphere is turned first so that its parametric
    poles and seam lie outside the patch: no degenerate triangles at the north pole). The
    reduced and full models are assembled from reflected copies of this one patch, merging
    the nodes on the shared planes (snapped exactly onto them). Hence the quarter and the
    full sphere are *exactly* (node for node) symmetric, the quarter's z = 0 vertices come
    in pairs (x, y, 0), (-x, y, 0), and the eighth is an exact part of the full model at
    the same size. The price: in the full model the three coordinate great circles are
    mesh lines. Default sizes differ per model (see :data:`DEFAULT_SIZE`), as in the seed.

Models, cut planes and boundary conditions
    * ``"eighth"`` -- compression model, x, y, z >= 0. Two rigid plates along z squeeze the
      capsule; by symmetry only the top plate remains, acting on the polar region ``top``
      (u_z prescribed, e.g. -u). Edge sets ``sym_x``, ``sym_y``, ``sym_z`` lie on x = 0,
      y = 0, z = 0; each gets the symmetry condition (normal displacement zero, mid-edge
      normal in the plane). ``sym_z`` is the equator and stands for the bottom plate.
    * ``"quarter"`` -- shear model, y >= 0, z >= 0 (the eighth and its mirror x -> -x). The
      top plate moves by (u, 0, 0), the bottom plate by (-u, 0, 0). ``sym_y`` (y = 0, the
      half great circle over the pole) is a mirror plane: symmetry condition. ``sym_z``
      (z = 0, the half equator) is *not* a mirror plane for shear: the exact (nonlinear)
      condition is the 180-degree rotation Q = diag(-1, 1, -1) about the y axis, which
      maps the model onto the lower quarter; it couples the vertex at (x, y, 0) with the
      one at (-x, y, 0), phi(Q X) = Q phi(X). :func:`shear_pairs` returns these vertex pairs
      (the mesh is built so that they exist exactly); the boundary condition
      :class:`gelshell.bcs.HalfTurn` on ``sym_z`` applies it (vertex pairs, edge angles and
      the element across the cut). Only the top cap is in the model: the bottom cap is
      its image under Q.
    * ``"full"`` -- the whole sphere; ``top`` / ``bottom`` are the two polar load regions.

Named sets (vertex sets for every edge set of the same name)
    ``sym_x`` / ``sym_y`` / ``sym_z`` cut planes (those that are boundaries of the model);
    ``equator`` (full model only; an interior mesh line on z = 0);
    ``holes`` all hole rims and ``hole_k`` per hole, k the index in :func:`hole_centres`;
    ``pole_top`` (and ``pole_bottom`` in the full model) the single vertex at (0, 0, +-R);
    ``top`` (``bottom``) vertex sets: the polar caps within polar angle ``load_cap`` where
    the plates act.
"""

from __future__ import annotations

import logging
import time
from typing import Literal, Sequence

import numpy as np

from ..mesh import MeshError, SurfaceMesh
from ._gmsh import extract_surface_mesh, gmsh_session

__all__ = ["capsule", "hole_centres", "shear_pairs", "DEFAULT_SIZE", "OCTANT_SIGNS",
           "MODEL_SIGNS"]

log = logging.getLogger(__name__)

Model = Literal["full", "quarter", "eighth"]

#: Default global element size / R per model, chosen so that the default meshes (24 holes,
#: hole_size = size / 2) match the seed counts: eighth ~11,108 triangles / 5,700 nodes,
#: quarter ~12,456 / 6,428. The full sphere uses the quarter's size.
DEFAULT_SIZE: dict[str, float] = {"eighth": 0.0208, "quarter": 0.0280, "full": 0.0280}

#: The eight octants as sign triples, in the order used to number holes and copies.
#: Lexicographic with +1 before -1, so reflecting a sign to +1 never moves later.
OCTANT_SIGNS: tuple[tuple[int, int, int], ...] = tuple(
    (sx, sy, sz) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1))

#: The reflected copies of the positive-octant patch that make up each model.
MODEL_SIGNS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "eighth": ((1, 1, 1),),
    "quarter": ((1, 1, 1), (-1, 1, 1)),
    "full": OCTANT_SIGNS,
}

_SQ2 = float(np.sqrt(2.0))
_OCTANT_LAYOUTS: dict[int, list[tuple[float, float, float]]] = {
    8: [(1.0, 1.0, 1.0)],
    24: [(1.0, 1.0, 1.0 + _SQ2), (1.0, 1.0 + _SQ2, 1.0), (1.0 + _SQ2, 1.0, 1.0)],
    48: [(1.0, 1.0 + _SQ2, 1.0 + 2 * _SQ2), (1.0, 1.0 + 2 * _SQ2, 1.0 + _SQ2),
         (1.0 + _SQ2, 1.0, 1.0 + 2 * _SQ2), (1.0 + _SQ2, 1.0 + 2 * _SQ2, 1.0),
         (1.0 + 2 * _SQ2, 1.0, 1.0 + _SQ2), (1.0 + 2 * _SQ2, 1.0 + _SQ2, 1.0)],
}


def _axis_angle(m: np.ndarray) -> tuple[tuple[float, float, float], float]:
    """Axis and angle of the rotation matrix ``m`` (3, 3) (angle in (0, pi))."""
    angle = float(np.arccos(np.clip((np.trace(m) - 1.0) / 2.0, -1.0, 1.0)))
    w = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    w /= np.linalg.norm(w)
    return (float(w[0]), float(w[1]), float(w[2])), angle


# columns: images of e_x (seam), e_y, e_z (pole axis) of OCC's sphere
_SPHERE_TURN_AXIS, _SPHERE_TURN_ANGLE = _axis_angle(np.column_stack(
    [[0.0, 0.0, -1.0], [0.5 * _SQ2, 0.5 * _SQ2, 0.0], [0.5 * _SQ2, -0.5 * _SQ2, 0.0]]))


def hole_centres(n_holes: int = 24) -> np.ndarray:
    """(n_holes, 3) unit hole directions, octant by octant in the order of OCTANT_SIGNS."""
    if n_holes not in _OCTANT_LAYOUTS:
        raise ValueError(f"n_holes must be one of {sorted(_OCTANT_LAYOUTS)}, got {n_holes}")
    d = np.array(_OCTANT_LAYOUTS[n_holes], float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.concatenate([d * np.array(s, float) for s in OCTANT_SIGNS])


def _octant_patch(radius: float, hole_radius: float, n_holes: int, size: float,
                  hole_size: float, refine_distance: float) -> SurfaceMesh:
    """Mesh the positive-octant patch with gmsh/OCC.

    Returns a mesh with edge/vertex sets sym_x, sym_y, sym_z (plane vertices snapped
    exactly onto their planes), hole_j (j = 0..n_holes/8 - 1) and pole_top, with
    triangles oriented outwards.
    """
    R = radius
    r = hole_radius * R
    dirs = hole_centres(n_holes)[: n_holes // 8]  # (m, 3) holes of the positive octant
    with gmsh_session("capsule") as gmsh:
        occ = gmsh.model.occ
        ball = occ.addSphere(0.0, 0.0, 0.0, R)
        # OCC's sphere has poles on its z axis and a seam through +x; turn them away from
        # the positive octant (poles to +-(1, -1, 0)/sqrt 2, seam through (0, 0, -R)) so the
        # patch has no parametric singularity (which would leave a poor triangle there).
        occ.rotate([(3, ball)], 0.0, 0.0, 0.0, *_SPHERE_TURN_AXIS, _SPHERE_TURN_ANGLE)
        occ.synchronize()
        sphere = gmsh.model.getBoundary([(3, ball)], oriented=False)
        occ.remove([(3, ball)])
        box = occ.addBox(0.0, 0.0, 0.0, 2 * R, 2 * R, 2 * R)
        face, _ = occ.intersect(sphere, [(3, box)])
        # cylinders from half-way inside to beyond the surface: each removes one cap
        tools = [(3, occ.addCylinder(*(0.5 * R * d), *(R * d), r)) for d in dirs]
        face, _ = occ.cut(face, tools)
        occ.synchronize()
        if len(face) != 1 or face[0][0] != 2:
            raise RuntimeError(f"capsule patch: expected one face, got {face}")

        tol = 1e-6 * R
        groups: dict[str, list[int]] = {"sym_x": [], "sym_y": [], "sym_z": []}
        rims: dict[int, list[int]] = {}
        for _, c in gmsh.model.getEntities(1):
            lo = np.array(gmsh.model.getBoundingBox(1, c)[:3])
            hi = np.array(gmsh.model.getBoundingBox(1, c)[3:])
            ext = hi - lo
            if np.all(ext < tol):  # the degenerate edge OCC keeps at the sphere's pole
                continue
            flat = np.nonzero((ext < tol) & (np.abs(lo) < tol))[0]
            if len(flat) == 1:
                groups["sym_" + "xyz"[flat[0]]].append(c)
                continue
            centre = 0.5 * (lo + hi)
            j = int(np.argmax(dirs @ (centre / np.linalg.norm(centre))))
            rims.setdefault(j, []).append(c)
        if sorted(rims) != list(range(len(dirs))) or not all(groups.values()):
            raise RuntimeError(f"capsule patch: unexpected curves {groups}, rims {rims}")
        for name, curves in groups.items():
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, curves), name)
        for j in range(len(dirs)):
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, rims[j]), f"hole_{j}")

        # size field: hole_size within refine_distance of a rim, graded to size over 2 r
        rim_curves = [c for j in range(len(dirs)) for c in rims[j]]
        f = gmsh.model.mesh.field
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", rim_curves)
        f.setNumber(dist, "Sampling", 200)
        thr = f.add("Threshold")
        f.setNumber(thr, "InField", dist)
        f.setNumber(thr, "SizeMin", hole_size)
        f.setNumber(thr, "SizeMax", size)
        f.setNumber(thr, "DistMin", refine_distance)
        f.setNumber(thr, "DistMax", refine_distance + 2 * r)
        f.setAsBackgroundMesh(thr)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
        gmsh.model.mesh.generate(2)
        patch = extract_surface_mesh(gmsh, part_groups=False)

    pts = np.array(patch.points)
    for axis, name in enumerate("xyz"):
        pts[patch.vertex_sets["sym_" + name], axis] = 0.0
    tri = np.array(patch.triangles)
    outward = np.einsum("ij,ij->i", patch.triangle_normals, pts[tri].mean(axis=1)) > 0
    if not outward.any():
        tri = tri[:, ::-1]
    elif not outward.all():
        raise RuntimeError("capsule patch: gmsh returned inconsistently oriented triangles")
    pole = np.intersect1d(patch.vertex_sets["sym_x"], patch.vertex_sets["sym_y"])
    if len(pole) != 1:
        raise RuntimeError(f"capsule patch: {len(pole)} vertices at the pole")
    vsets = dict(patch.vertex_sets)
    vsets["pole_top"] = pole
    return patch.replace(points=pts, triangles=tri, vertex_sets=vsets)


def _reflect(patch: SurfaceMesh, signs: Sequence[tuple[int, int, int]],
             holes_per_octant: int) -> SurfaceMesh:
    """Union of reflected copies of the octant patch, merging nodes on shared planes.

    A node with coordinate x = 0 is the same node in copies that differ only in the sign of
    x (likewise y, z). Copies with an odd number of reflections get reversed triangles so
    that all normals stay outward. Edge sets are mapped copy by copy; the patch's hole_j in
    the copy of octant o (index in OCTANT_SIGNS) becomes hole_{o * holes_per_octant + j}.
    """
    n = patch.n_vertices
    on_plane = patch.points == 0.0  # (n, 3) exact: plane vertices were snapped
    index = {s: i for i, s in enumerate(OCTANT_SIGNS)}
    gid = np.full((len(OCTANT_SIGNS), n), -1, np.int64)  # global id of (octant, node)
    points, triangles, count = [], [], 0
    maps: list[np.ndarray] = []
    for s in signs:
        sv = np.array(s)
        canon = np.where(on_plane, 1, sv[None, :])  # (n, 3) the copy that owns the node
        cidx = np.array([index[tuple(c)] for c in canon.tolist()])
        own = gid[cidx, np.arange(n)]
        new = own < 0
        own[new] = count + np.arange(int(new.sum()))
        gid[cidx[new], np.nonzero(new)[0]] = own[new]
        count += int(new.sum())
        points.append(patch.points[new] * sv)
        t = own[patch.triangles]
        triangles.append(t[:, ::-1] if np.prod(sv) < 0 else t)
        maps.append(own)
    # points were appended in global-id order
    pts = np.concatenate(points)
    tri = np.concatenate(triangles)

    edge_sets: dict[str, list[np.ndarray]] = {}
    vertex_sets: dict[str, list[np.ndarray]] = {}
    for s, own in zip(signs, maps):
        octant = index[tuple(s)]
        for name, pairs in patch.edge_sets.items():
            key = name
            if name.startswith("hole_"):
                key = f"hole_{octant * holes_per_octant + int(name[5:])}"
            edge_sets.setdefault(key, []).append(own[pairs])
            if key.startswith("hole_"):
                edge_sets.setdefault("holes", []).append(own[pairs])
        pole = "pole_top" if s[2] > 0 else "pole_bottom"
        vertex_sets.setdefault(pole, []).append(own[patch.vertex_sets["pole_top"]])
    es = {k: np.concatenate(v) for k, v in edge_sets.items()}
    vs = {k: np.unique(np.concatenate(v)) for k, v in vertex_sets.items()}
    return SurfaceMesh(pts, tri, vertex_sets=vs, edge_sets=es)


def capsule(model: Model = "eighth", radius: float = 1.0, hole_radius: float = 0.05,
            n_holes: int = 24, size: float | None = None, hole_size: float | None = None,
            refine_distance: float | None = None, load_cap: float = 0.1) -> SurfaceMesh:
    """Mesh of the perforated capsule membrane (full sphere, shear quarter or compression
    eighth); see the module docstring for layout, planes, sets and boundary conditions.

    Parameters
    ----------
    model : "eighth" (x, y, z >= 0), "quarter" (y, z >= 0) or "full".
    radius : sphere radius R.
    hole_radius : rim radius r of each hole as the ratio r / R (seed: 0.05); below 0.2
        so that holes neither touch each other nor a cut plane (48 holes: < 0.215).
    n_holes : holes on the full sphere: 8, 24 (default) or 48.
    size : global element size (absolute); default ``DEFAULT_SIZE[model] * R``.
    hole_size : element size at the hole rims, where cracks start; default ``size / 2``.
    refine_distance : distance from a rim within which ``hole_size`` holds (then graded
        to ``size`` over 2 r); default r.
    load_cap : polar angle (rad) of the ``top`` / ``bottom`` regions where plates act.

    Returns
    -------
    SurfaceMesh with outward normals, all vertices on |x| = R.
    """
    if model not in MODEL_SIGNS:
        raise ValueError(f"model must be 'full', 'quarter' or 'eighth', got {model!r}")
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    if not 0 < hole_radius < 0.2:
        raise ValueError(f"hole_radius (r/R) must lie in (0, 0.2), got {hole_radius}")
    size = DEFAULT_SIZE[model] * radius if size is None else float(size)
    hole_size = 0.5 * size if hole_size is None else float(hole_size)
    refine_distance = hole_radius * radius if refine_distance is None else float(refine_distance)
    if not (size > 0 and hole_size > 0 and refine_distance >= 0):
        raise ValueError("size and hole_size must be positive, refine_distance >= 0")
    t0 = time.perf_counter()
    patch = _octant_patch(radius, hole_radius, n_holes, size, hole_size, refine_distance)
    mesh = _reflect(patch, MODEL_SIGNS[model], n_holes // 8)

    es = dict(mesh.edge_sets)
    # cut planes that are interior lines of this model are not boundaries: drop them
    present = {"eighth": ("sym_x", "sym_y", "sym_z"), "quarter": ("sym_y", "sym_z"),
               "full": ()}[model]
    if model == "full":
        es["equator"] = es["sym_z"]
    for name in ("sym_x", "sym_y", "sym_z"):
        if name not in present:
            es.pop(name)
    vs = {k: np.unique(v) for k, v in es.items()}
    polar = mesh.points[:, 2] / radius
    cos_cap = np.cos(load_cap)
    for name in ("pole_top", "pole_bottom"):
        if name in mesh.vertex_sets:
            vs[name] = mesh.vertex_sets[name]
    vs["top"] = np.nonzero(polar >= cos_cap)[0]
    if model == "full":
        vs["bottom"] = np.nonzero(polar <= -cos_cap)[0]
    mesh = mesh.replace(vertex_sets=vs, edge_sets=es)
    log.info("capsule %s: %d holes, size %.4g, hole_size %.4g: %d vertices, %d triangles "
             "in %.2f s", model, n_holes, size, hole_size, mesh.n_vertices, mesh.n_triangles,
             time.perf_counter() - t0)
    return mesh


def shear_pairs(mesh: SurfaceMesh, tol: float = 1e-9) -> np.ndarray:
    """(k, 2) vertex pairs (i, j) on the quarter model's z = 0 cut, p_j = Q p_i with
    Q = diag(-1, 1, -1) (180-degree rotation about y): the exact shear condition
    phi(p_j) = Q phi(p_i). Each pair appears once with i <= j; the vertex at x = 0 pairs
    with itself. ``tol`` is relative to the largest coordinate.
    """
    from ..symmetry import half_turn_partners

    if "sym_z" not in mesh.vertex_sets:
        raise MeshError("shear_pairs needs a mesh with the vertex set 'sym_z'")
    v = mesh.vertex_sets["sym_z"]
    scale = float(np.abs(mesh.points).max())
    try:
        partner = half_turn_partners(mesh.points, v, np.array([0.0, 1.0, 0.0]), np.zeros(3),
                                     tol * scale)
    except ValueError as exc:
        raise MeshError(str(exc)) from None
    pairs = np.sort(np.column_stack([v, partner]), axis=1)
    return np.unique(pairs, axis=0)
