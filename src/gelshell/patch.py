"""Patches (a sensor, a film) placed on any host surface: meshed, mapped onto the host,
joined to it, with the host triangles under them as the tie's master set.

A ``[[patch]]`` table of a configuration (:class:`PatchConfig`) gives the patch's shape (a
rectangle, possibly with rounded corners, an ellipse, or a user's patch mesh file), where
it goes (a point, or the centroid of a named set) and how it is turned (``angle`` about the
host's normal there, counted from ``reference``), its element size and its part id.
:func:`place_patches` (called by :func:`gelshell.run.build_mesh`) builds it:

1. **Flat patch.** A rectangle or ellipse is meshed by gmsh in its own plane
   (:func:`flat_patch`, at its own element size; the built-in heart's biosensor
   is meshed by the same function); a patch file's vertices are taken in their own
   principal axes of area (the two largest are the patch's plane; its part ids become
   ``part``).
2. **Frame.** The centre is projected onto the host (closest point; a centre farther from
   the host than both the patch's diameter and a tenth of the host's size is an error, a
   typo rather than a placement); the normal there is the barycentric interpolation of
   the host's vertex normals
   (:func:`gelshell.selectors.vertex_normals`; smooth across facets). The first tangent
   axis is ``reference`` projected onto the tangent plane (so it counts from a direction
   the user can name, e.g. the heart's long axis; default the global x axis, or y where x
   is nearly normal), turned by ``angle`` (radians, right-hand
   rule about the normal): the patch's length runs along it.
3. **Mapping.** Each flat point (s, t) is carried onto the host by a discrete geodesic walk
   from the centre: straight in the tangent plane in steps of at most half the host's
   median edge, each step projected back onto the host and the direction re-projected on
   the new tangent plane (a discrete exponential map; Schmidt, Grimm and Wyvill,
   *Interactive decal compositing with discrete exponential maps*, SIGGRAPH 2006). Why not
   a plain projection from the tangent plane: that shortens the patch by the chord-arc
   difference (R atan(s / R) instead of s) and folds it on strongly curved hosts; the walk
   keeps the distance from the centre along the surface, so a patch of length 6 is 6 long
   on the host. The patch's triangles are oriented along the host's normal.
4. **Host refinement** (``refine``, optional): host triangles within ``refine_margin``
   of the mapped patch are split (red-green: a triangle with all three edges marked in
   four, one with a single marked edge in two, repeated until every edge there is at
   most ``refine`` long), new vertices at the edge midpoints. Why midpoints on the facets
   and not a remesh: a user's host is only known as its triangles, so the refined host
   is the same surface; the tie then has master triangles of about the patch's size, and
   the patch's strain is not limited by coarse host facets (the seed's heart is refined
   to the sensor site's size for the same reason). A new vertex joins a vertex set when
   both ends of its edge are in it, a split edge's halves stay in its edge set, children
   inherit their triangle's sets and part.
5. **Join.** Host and patch are one mesh (:func:`gelshell.parts.join_meshes`; the host's
   sets keep their names, its part ids stay), the patch's vertices snapped onto the host
   facets (:func:`gelshell.projection.snap_to_master`: zero gap, so a tie with a tight
   tolerance holds). Sets of the patch: ``NAME`` (vertex and triangle set), ``NAME/edge``,
   ``NAME/corners`` (a rectangle's), a patch file's own sets as ``NAME/...``, and
   ``NAME/site``: the host triangles holding the patch's vertices, the master set of the
   tie ``[[bc]] type = "tie", slave = "NAME", master = "NAME/site"`` the configuration
   gives (written out, not implied, so the configuration says what holds the patch).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .mesh import MeshError, SurfaceMesh
from .schema import (ConfigError, _keys, _num, _str, _table, _unique_names, _vec3,
                     config_relative)

__all__ = ["PatchConfig", "patches_from_config", "flat_patch", "place_patches",
           "refine_near"]

log = logging.getLogger(__name__)

SHAPES = ("rectangle", "ellipse", "file")


@dataclass(frozen=True)
class PatchConfig:
    """One [[patch]] table (module docstring)."""

    name: str
    shape: str = "rectangle"
    length: float | None = None   # along the first tangent axis (rectangle, ellipse)
    width: float | None = None    # along the second
    corner_radius: float = 0.0    # rounded rectangle corners
    file: str | None = None       # shape = "file": the patch mesh
    centre: tuple[float, float, float] | None = None
    centre_set: str | None = None  # or the centroid of this set's vertices
    angle: float = 0.0
    reference: tuple[float, float, float] | None = None  # None: x (y where x is normal)
    size: float | None = None     # element size of a generated patch
    part: int | None = None       # None: the host's largest part id + 1
    refine: float | None = None   # host edge length under the patch (None: as it is)
    refine_margin: float = 0.0    # how far beyond the patch the host is refined
    snap_tol: float = 1e-3        # largest patch-host gap closed, relative to host size

    @classmethod
    def from_config(cls, i: int, raw: Any) -> "PatchConfig":
        path = f"patch[{i}]"
        t = _table(path, raw)
        _keys(path, t, {f for f in cls.__dataclass_fields__}, {"name"})
        kw: dict[str, Any] = {"name": _str(f"{path}.name", t["name"])}
        if "/" in kw["name"]:
            raise ConfigError(f"{path}.name = {kw['name']!r}: must not contain '/' (it "
                              f"prefixes the patch's sets)")
        kw["shape"] = _str(f"{path}.shape", t.get("shape", "rectangle"), SHAPES)
        for k in ("length", "width", "size", "refine", "snap_tol"):
            if k in t:
                kw[k] = _num(f"{path}.{k}", t[k], gt=0)
        for k in ("corner_radius", "refine_margin"):
            if k in t:
                kw[k] = _num(f"{path}.{k}", t[k], ge=0)
        if "angle" in t:
            kw["angle"] = _num(f"{path}.angle", t["angle"])
            # radians, while a [[set]] normal cone's angle is in degrees: a turn beyond a
            # full one is never needed, so it is the other unit
            if abs(kw["angle"]) > 2 * math.pi:
                raise ConfigError(f"{path}.angle = {t['angle']}: in radians, at most 2 pi "
                                  f"(if degrees were meant: {math.radians(kw['angle']):.6g})")
        if "part" in t:
            kw["part"] = _num(f"{path}.part", t["part"], ge=0, integer=True)
        for k in ("centre", "reference"):
            if k in t:
                kw[k] = _vec3(f"{path}.{k}", t[k])
        if kw.get("reference") == (0.0, 0.0, 0.0):
            raise ConfigError(f"{path}.reference = [0, 0, 0]: must be non-zero")
        for k in ("file", "centre_set"):
            if k in t:
                kw[k] = _str(f"{path}.{k}", t[k])
        if ("centre" in kw) == ("centre_set" in kw):
            raise ConfigError(f"[{path}] needs exactly one of 'centre' (a point) or "
                              f"'centre_set' (a set whose centroid is the centre)")
        if kw["shape"] == "file":
            if "file" not in kw:
                raise ConfigError(f"[{path}] shape = \"file\" needs 'file' (the patch mesh)")
            extra = sorted(set(kw) & {"length", "width", "size", "corner_radius"})
            if extra:
                raise ConfigError(f"{path}.{extra[0]}: not for a patch file (its mesh says)")
        else:
            for k in ("length", "width", "size"):
                if k not in kw:
                    raise ConfigError(f"[{path}] a {kw['shape']} needs {k!r}")
            if "file" in kw:
                raise ConfigError(f"{path}.file: only for shape = \"file\"")
            if kw.get("corner_radius", 0.0) and kw["shape"] != "rectangle":
                raise ConfigError(f"{path}.corner_radius: only for a rectangle")
            if kw.get("corner_radius", 0.0) >= 0.5 * min(kw["length"], kw["width"]):
                half = 0.5 * min(kw["length"], kw["width"])
                raise ConfigError(f"{path}.corner_radius = {kw['corner_radius']}: must be < "
                                  f"half the shorter side ({half})")
        if "refine_margin" in kw and "refine" not in kw:
            raise ConfigError(f"{path}.refine_margin: only with 'refine'")
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        """Its [[patch]] table (None entries left out)."""
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        return {k: v for k, v in out.items() if v is not None}

    def relative_to(self, folder: str | Path) -> "PatchConfig":
        """The patch with a relative ``file`` made absolute, relative to ``folder`` (the
        configuration's; :func:`gelshell.schema.config_relative`)."""
        if self.file is None:
            return self
        return replace(self, file=config_relative(self.file, folder))


def patches_from_config(raw: Any, source: str | None = None) -> tuple[PatchConfig, ...]:
    """The [[patch]] tables; ConfigError for a bad table or a repeated name."""
    if not isinstance(raw, list):
        raise ConfigError("patch: must be a list of tables ([[patch]])")
    out = tuple(PatchConfig.from_config(i, p) for i, p in enumerate(raw))
    _unique_names("patch", [p.name for p in out])
    if source is not None:
        out = tuple(p.relative_to(Path(source).parent) for p in out)
    return out


# ------------------------------------------------------------------ the flat patch
def flat_patch(shape: str, length: float, width: float, size: float,
               corner_radius: float = 0.0) -> SurfaceMesh:
    """A rectangle (``length`` along x, ``width`` along y, centred at 0, corners rounded by
    ``corner_radius``) or an ellipse (axes ``length``, ``width``) in the plane z = 0,
    meshed by gmsh at element size ``size`` (Frontal-Delaunay), triangles counter-clockwise
    seen from +z. Sets: ``edge`` (edge and vertex set of the boundary), ``corners`` (a
    rectangle's: the 4 corner vertices, or the 4 arcs' edges and vertices when rounded)."""
    from .geometry._gmsh import extract_surface_mesh, gmsh_session

    if shape not in ("rectangle", "ellipse"):
        raise ValueError(f"flat patch shape {shape!r}: must be rectangle or ellipse")
    if not (size > 0 and length > 0 and width > 0):
        raise ValueError(f"patch length, width and size must be > 0, got {length}, {width}, "
                         f"{size}")
    with gmsh_session("patch") as gmsh:
        occ = gmsh.model.occ
        if shape == "rectangle":
            surf = occ.addRectangle(-length / 2, -width / 2, 0, length, width,
                                    roundedRadius=float(corner_radius))
        else:  # gmsh wants rx >= ry: turn a tall ellipse by 90 degrees
            surf = occ.addDisk(0, 0, 0, max(length, width) / 2, min(length, width) / 2)
            if width > length:
                occ.rotate([(2, surf)], 0, 0, 0, 0, 0, 1, math.pi / 2)
        occ.synchronize()
        model = gmsh.model
        curves = [t for _, t in model.getBoundary([(2, surf)], oriented=False)]
        model.addPhysicalGroup(1, curves, 1, name="edge")
        if shape == "rectangle" and corner_radius > 0:
            arcs = [t for t in curves if model.getType(1, t) in ("Circle", "Ellipse")]
            if len(arcs) != 4:
                raise RuntimeError(f"rounded rectangle has {len(arcs)} arcs, not 4")
            model.addPhysicalGroup(1, arcs, 2, name="corners")
        elif shape == "rectangle":
            corners = [t for _, t in model.getBoundary([(2, surf)], recursive=True)]
            model.addPhysicalGroup(0, corners, 3, name="corners")
        gmsh.option.setNumber("Mesh.MeshSizeMin", size)
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        model.mesh.generate(2)
        flat = extract_surface_mesh(gmsh, part_groups=False)
    return _counter_clockwise(flat)


def _counter_clockwise(mesh: SurfaceMesh) -> SurfaceMesh:
    """Triangles of a mesh in z = 0 turned counter-clockwise seen from +z."""
    if not (mesh.triangle_normals[:, 2] < 0).any():
        return mesh
    tri = np.array(mesh.triangles, copy=True)
    down = mesh.triangle_normals[:, 2] < 0
    tri[down] = tri[down][:, ::-1]
    return mesh.replace(triangles=tri)


def _patch_file(path: str) -> SurfaceMesh:
    """A user's patch mesh in its principal axes of area: its area centroid at 0, the two
    largest axes x and y (the patch's plane; its extent along z, if curved, is dropped by
    the mapping), with its triangles counter-clockwise seen from +z."""
    from .io import read_mesh
    from .validate import validate

    mesh, _ = validate(read_mesh(path))
    assert mesh is not None
    # the area's own centroid and second moments (exact for the patch's polygon, so a
    # rectangle's axes are its sides whatever its vertex distribution):
    # int_T x x^T dA = A / 12 (sum_i v_i v_i^T + s s^T), s = sum_i v_i
    v = mesh.points[mesh.triangles]
    area = mesh.triangle_areas
    centre = (area[:, None] * v.mean(axis=1)).sum(axis=0) / area.sum()
    v = v - centre
    ssum = v.sum(axis=1)
    M = np.einsum("k,kij,kil->jl", area / 12, v, v) + np.einsum("k,kj,kl->jl", area / 12,
                                                               ssum, ssum)
    _, axes = np.linalg.eigh(M)  # ascending: the smallest moment is the normal
    vt = axes[:, ::-1].T
    if np.linalg.det(vt) < 0:
        vt[2] *= -1
    q = (mesh.points - centre) @ vt.T
    flat = mesh.replace(points=np.column_stack([q[:, 0], q[:, 1], np.zeros(len(q))]))
    if (flat.triangle_areas <= 0).any():
        raise MeshError(f"{path}: the patch folds over its own plane (a triangle is "
                        f"degenerate in its principal plane); give a patch that is a "
                        f"height field over its plane")
    return _counter_clockwise(flat)


# ------------------------------------------------------------------ host geometry
def _on_host(host: SurfaceMesh, normals: np.ndarray, x: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(foot (k, 3), unit normal there (k, 3), triangle (k,)) of points x (k, 3)."""
    from .projection import project_points

    tri, w, foot, _ = project_points(x, host.points, host.triangles)
    n = np.einsum("kj,kjc->kc", w, normals[host.triangles[tri]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return foot, n, tri


def _frame(normal: np.ndarray, reference: Sequence[float] | None, angle: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """(a1, a2): the patch's tangent axes at a point with unit ``normal`` (module
    docstring, step 2)."""
    if reference is None:
        reference = (1.0, 0.0, 0.0) if abs(normal[0]) < 0.9 else (0.0, 1.0, 0.0)
    r = np.asarray(reference, float)
    e1 = r - (r @ normal) * normal
    if np.linalg.norm(e1) < 1e-6 * np.linalg.norm(r):
        raise MeshError(f"patch: reference direction {list(r)} is normal to the surface at "
                        f"the centre; give another `reference`")
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    a1 = math.cos(angle) * e1 + math.sin(angle) * e2
    return a1, np.cross(normal, a1)


def _walk(host: SurfaceMesh, normals: np.ndarray, c: np.ndarray, n: np.ndarray,
          a1: np.ndarray, a2: np.ndarray, st: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """(points (k, 3) on the host, normals there, host triangles) of the flat points st
    (k, 2) mapped by the geodesic walk from c (module docstring, step 3)."""
    r = np.linalg.norm(st, axis=1)
    h = float(np.median(host.edge_lengths))
    steps = int(min(max(math.ceil(r.max(initial=0.0) / (0.5 * h)), 4), 200))
    d = st[:, :1] * a1 + st[:, 1:] * a2
    d = np.divide(d, r[:, None], out=np.zeros_like(d), where=r[:, None] > 0)
    x = np.tile(c, (len(st), 1))
    nx = np.tile(n, (len(st), 1))
    tri = np.zeros(len(st), np.int64)
    ds = r / steps
    for _ in range(steps):
        foot, nx, tri = _on_host(host, normals, x + ds[:, None] * d)
        step = foot - x
        step -= np.einsum("kc,kc->k", step, nx)[:, None] * nx
        length = np.linalg.norm(step, axis=1, keepdims=True)
        d = np.divide(step, length, out=d, where=length > 1e-14 * h)
        x = foot
    return x, nx, tri


def _centre(host: SurfaceMesh, cfg: PatchConfig) -> np.ndarray:
    if cfg.centre is not None:
        return np.asarray(cfg.centre, float)
    name = cfg.centre_set
    known = host.all_set_names
    if name not in known:
        raise MeshError(f"patch {cfg.name!r}: centre_set {name!r}: the mesh has no set "
                        f"{name!r} (sets: {', '.join(sorted(known)) or 'none'})")
    if name in host.triangle_sets and name not in host.vertex_sets:
        verts = np.unique(host.triangles[host.triangle_sets[name]])
    else:
        verts = host.vertex_set(name)
    return host.points[verts].mean(axis=0)


def _mapped(host: SurfaceMesh, cfg: PatchConfig) -> tuple[SurfaceMesh, np.ndarray]:
    """(the patch on the host, the host triangle under each patch vertex)."""
    if cfg.shape == "file":
        flat = _patch_file(cfg.file)  # type: ignore[arg-type]
    else:
        flat = flat_patch(cfg.shape, cfg.length, cfg.width, cfg.size,  # type: ignore[arg-type]
                          cfg.corner_radius)
    from .selectors import vertex_normals

    normals = vertex_normals(host.points, host.triangles)
    given = _centre(host, cfg)
    c, n, _ = _on_host(host, normals, given[None, :])
    # a centre farther from the surface than the patch is large (and than a tenth of the
    # surface: a centre given on a wall's face, half a thickness from the mid-surface
    # the patch goes on, is fine) is a typo, not a placement: the projection would
    # silently put the patch somewhere else
    diameter = 2.0 * float(np.linalg.norm(flat.points[:, :2], axis=1).max(initial=0.0))
    bound = max(diameter, 0.1 * float(np.linalg.norm(np.ptp(host.points, axis=0))))
    gap = float(np.linalg.norm(c[0] - given))
    if gap > bound:
        key = "centre" if cfg.centre is not None else f"centre_set {cfg.centre_set!r}"
        raise MeshError(f"patch {cfg.name!r}: {key} "
                        f"({', '.join(f'{x:.6g}' for x in given)}) is {gap:.4g} from the "
                        f"surface, more than the patch's diameter {diameter:.4g} and a "
                        f"tenth of the surface's size; give a point on or near the surface")
    a1, a2 = _frame(n[0], cfg.reference, cfg.angle)
    pts, nrm, tri = _walk(host, normals, c[0], n[0], a1, a2, flat.points[:, :2])
    patch = flat.replace(points=pts)
    # flat triangles are counter-clockwise about +z, a1 x a2 = n: the same side as the
    # host's normal unless the map folds
    facing = np.einsum("kc,kc->k", patch._area_vectors, nrm[patch.triangles].mean(axis=1))
    if (facing <= 0).any():
        raise MeshError(f"patch {cfg.name!r}: {int((facing <= 0).sum())} of "
                        f"{patch.n_triangles} triangles fold over when mapped onto the "
                        f"host (the patch is too large for the surface's curvature there)")
    return patch, tri


# ------------------------------------------------------------------ refinement
def refine_near(mesh: SurfaceMesh, points: np.ndarray, size: float, margin: float = 0.0,
                max_rounds: int = 12) -> SurfaceMesh:
    """``mesh`` refined (red-green, module docstring step 4) until every edge of a triangle
    within ``margin`` (plus that triangle's own size) of ``points`` (k, 3) is at most
    ``size`` long. Old vertices keep their indices; new ones are appended."""
    from scipy.spatial import cKDTree

    if not size > 0:
        raise ValueError(f"refine size must be > 0, got {size}")
    tree = cKDTree(np.asarray(points, float))
    for _ in range(max_rounds):
        pt = mesh.points[mesh.triangles]
        cen = pt.mean(axis=1)
        rad = np.linalg.norm(pt - cen[:, None], axis=2).max(axis=1)
        near = tree.query(cen, distance_upper_bound=np.inf)[0] <= margin + rad
        long = mesh.edge_lengths[mesh.triangle_edges] > size  # (m, 3)
        marked = np.zeros(mesh.n_edges, bool)
        marked[mesh.triangle_edges[near][long[near]]] = True
        if not marked.any():
            return mesh
        mesh = _split(mesh, marked)
    log.warning("host refinement stopped after %d rounds", max_rounds)
    return mesh


def _split(mesh: SurfaceMesh, marked: np.ndarray) -> SurfaceMesh:
    """One red-green round: the marked edges split (closure: a triangle with two marked
    edges has its third marked too), each triangle cut into 4 (three marked), 2 (one) or
    kept."""
    te = mesh.triangle_edges
    while True:
        cnt = marked[te].sum(axis=1)
        two = cnt == 2
        if not two.any():
            break
        marked[te[two].reshape(-1)] = True
    n = mesh.n_vertices
    split = np.nonzero(marked)[0]
    mid = np.full(mesh.n_edges, -1, np.int64)
    mid[split] = n + np.arange(len(split))
    e = mesh.edges[split]
    pts = np.vstack([mesh.points, 0.5 * (mesh.points[e[:, 0]] + mesh.points[e[:, 1]])])
    tri = mesh.triangles
    new_tri, parent = [], []
    cnt = marked[te].sum(axis=1)
    keep = np.nonzero(cnt == 0)[0]
    new_tri.append(tri[keep])
    parent.append(keep)
    red = np.nonzero(cnt == 3)[0]
    if len(red):
        a, b, c = tri[red].T
        m0, m1, m2 = mid[te[red, 0]], mid[te[red, 1]], mid[te[red, 2]]  # opposite a, b, c
        for t in ((a, m2, m1), (m2, b, m0), (m1, m0, c), (m0, m1, m2)):
            new_tri.append(np.column_stack(t))
            parent.append(red)
    green = np.nonzero(cnt == 1)[0]
    if len(green):
        k = np.argmax(marked[te[green]], axis=1)  # the split edge, opposite vertex k
        v0 = tri[green, k]
        v1 = tri[green, (k + 1) % 3]
        v2 = tri[green, (k + 2) % 3]
        m = mid[te[green, k]]
        new_tri += [np.column_stack((v0, v1, m)), np.column_stack((v0, m, v2))]
        parent += [green, green]
    triangles = np.vstack(new_tri)
    parent_of = np.concatenate(parent)
    order = np.argsort(parent_of, kind="stable")  # children in their parent's order
    triangles, parent_of = triangles[order], parent_of[order]
    # sets: a midpoint joins a vertex set holding both ends; split edges' halves stay
    vsets = {}
    for name, idx in mesh.vertex_sets.items():
        inset = np.zeros(n, bool)
        inset[idx] = True
        both = inset[e[:, 0]] & inset[e[:, 1]]
        vsets[name] = np.concatenate([idx, mid[split[both]]])
    esets = {}
    for name, pairs in mesh.edge_sets.items():
        pairs = np.sort(np.asarray(pairs, np.int64).reshape(-1, 2), axis=1)
        ei = mesh.edge_indices(pairs, f"edge set {name!r}")
        mm = mid[ei]
        whole = pairs[mm < 0]
        halves = np.vstack([np.column_stack([pairs[mm >= 0, 0], mm[mm >= 0]]),
                            np.column_stack([mm[mm >= 0], pairs[mm >= 0, 1]])])
        esets[name] = np.vstack([whole, halves])
    child_start = np.searchsorted(parent_of, np.arange(mesh.n_triangles))
    child_end = np.searchsorted(parent_of, np.arange(mesh.n_triangles), side="right")
    tsets = {}
    for name, idx in mesh.triangle_sets.items():
        tsets[name] = np.concatenate([np.arange(child_start[t], child_end[t])
                                      for t in np.asarray(idx, np.int64)]
                                     or [np.zeros(0, np.int64)])
    return SurfaceMesh(pts, triangles, vertex_sets=vsets, edge_sets=esets,
                       triangle_sets=tsets, part=mesh.part[parent_of])


# ------------------------------------------------------------------ placing
def place_patches(mesh: SurfaceMesh, patches: Sequence[PatchConfig]) -> SurfaceMesh:
    """``mesh`` (the host) with the patches on it, joined and snapped (module docstring).
    Every patch is mapped onto the host alone (a patch does not sit on another); the host
    is first refined under each patch that asks for it."""
    from .parts import SEPARATOR, join_meshes
    from .projection import snap_to_master

    if not patches:
        return mesh
    taken = mesh.all_set_names
    own = sorted(int(p) for p in np.unique(mesh.part))
    parts: list[int] = []
    for cfg in patches:
        clash = sorted(s for s in taken if s == cfg.name or s.startswith(cfg.name + SEPARATOR))
        if clash:
            raise MeshError(f"patch {cfg.name!r}: the mesh already has a set {clash[0]!r}; "
                            f"give the patch another name")
        part = cfg.part if cfg.part is not None else max(own + parts) + 1
        if part in own or part in parts:
            raise MeshError(f"patch {cfg.name!r}: part {part} is already a part of the "
                            f"mesh (parts: {sorted(own + parts)}); give another `part`")
        parts.append(part)
    host = mesh
    for cfg in patches:
        if cfg.refine is not None:
            before = host.n_triangles
            patch, _ = _mapped(host, cfg)
            host = refine_near(host, patch.points, cfg.refine, cfg.refine_margin)
            log.info("patch %r: host refined under it from %d to %d triangles", cfg.name,
                     before, host.n_triangles)
    pieces: list[tuple[str, SurfaceMesh]] = [("host", host)]
    sites = {}
    for cfg, part in zip(patches, parts):
        patch, tri = _mapped(host, cfg)  # on the refined host: the same surface
        pieces.append((cfg.name, patch.replace(part=np.full(patch.n_triangles, part,
                                                              np.int64))))
        sites[f"{cfg.name}{SEPARATOR}site"] = np.unique(tri)
    joined = join_meshes(pieces, keep_parts=True).mesh
    prefix = "host" + SEPARATOR

    def host_sets(sets: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {(k[len(prefix):] if k.startswith(prefix) else k): v
                for k, v in sets.items() if k != "host"}

    out = SurfaceMesh(joined.points, joined.triangles,
                      vertex_sets=host_sets(joined.vertex_sets),
                      edge_sets=host_sets(joined.edge_sets),
                      triangle_sets={**host_sets(joined.triangle_sets), **sites},
                      part=np.concatenate([p.part for _, p in pieces]))
    for cfg, part in zip(patches, parts):
        out = snap_to_master(out, cfg.name, f"{cfg.name}{SEPARATOR}site", tol=cfg.snap_tol)
        log.info("patch %r: %d triangles (part %d) on %d host triangles", cfg.name,
                 len(out.triangle_sets[cfg.name]), part,
                 len(sites[f"{cfg.name}{SEPARATOR}site"]))
    return out
