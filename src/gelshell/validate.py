"""Validation and explicit repair of untrusted triangle surface meshes.

:func:`validate_mesh` turns raw arrays (from a file, a user, a generator) into a
:class:`~gelshell.mesh.SurfaceMesh` and a :class:`ValidationReport` that lists every problem
found. Nothing is changed silently: every repair is a :class:`Finding` with a count and the
first offending entities; whatever cannot be repaired is an error.

Checks, in order (a stage runs only when the data it needs is sane; skipped stages are
reported as a warning):

1. input: array shapes, non-integer or out-of-range triangle indices, NaN/inf coordinates,
   malformed or out-of-range named sets and part ids, empty mesh            -> errors
2. vertices: triangles that repeat a vertex index                           -> error
   duplicate vertices within ``merge_tol`` merged (cKDTree); triangles that
   collapse by the merge removed                                            -> repaired
   unreferenced vertices dropped                                            -> repaired
3. triangles and topology: zero-area and needle/sliver triangles (quality
   ``4 sqrt(3) A / (l0^2 + l1^2 + l2^2)`` below ``min_quality``; 1 for equilateral),
   duplicate triangles (same three vertices, either orientation),
   non-manifold edges (> 2 triangles), non-manifold vertices (the triangles
   around a vertex form more than one edge-connected fan: a bow-tie),
   edge-set pairs that are not mesh edges                                   -> errors
4. orientation, per connected component (edge adjacency): triangles are flipped to agree with
   the *majority* of their component (on a tie, with the component's lowest-numbered
   triangle); a closed component is then oriented outward (positive signed volume). A
   non-orientable component (Moebius strip) is an error.                    -> repaired / error

With ``repair=False`` every repair becomes an error and the data are left as they are.

Numbering guarantees: triangles are never reordered, and removed only when the merge
collapses them (a raw scan's seam: two of their vertices are one; the rest keep their order,
``part`` and triangle sets follow); otherwise ``part`` and triangle sets pass through
unchanged, and only flipped triangles change, by swapping their vertices 1 and 2;
surviving vertices keep their relative order, a merged cluster keeps its lowest-numbered
vertex and that vertex's coordinates (no averaging). Every message and every ``entities``
tuple uses the *input* numbering, so the user can find the entity in the file.

Merging is transitive (clusters are connected components of the "closer than merge_tol"
graph), so a chain of points each within the tolerance of the next is merged as one cluster.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal, Mapping, Sequence

import numpy as np

from .mesh import MeshError, SurfaceMesh

__all__ = ["Finding", "ValidationReport", "validate_mesh", "validate", "triangle_quality"]

log = logging.getLogger(__name__)

#: the largest coordinate magnitude accepted: squared triangle areas (|e1 x e2|^2 ~ x^4)
#: stay finite below ~1e77; far beyond any physical size in any unit
COORDINATE_MAX = 1e60

Severity = Literal["error", "repaired", "warning"]

#: where the one-line error points for the whole report, FILE the mesh file (a caller
#: that knows it passes its path: gelshell.run.read_checked)
REPORT_HINT = "`gelshell info {file}`"

#: Quality at or below which a triangle counts as having zero area (rather than as a needle):
#: the floating-point noise of the area of collinear points is O(eps * l^2).
ZERO_AREA_QUALITY = 1e-12
#: Number of entities whose coordinates are stored in a Finding and shown by ``format``.
N_SHOWN = 5


# --------------------------------------------------------------------------- report types
@dataclass(frozen=True, eq=False)
class Finding:
    """One kind of problem found in a mesh.

    kind : short identifier, e.g. ``"zero_area"``, ``"duplicate_vertices"``.
    severity : ``"error"`` (mesh unusable), ``"repaired"`` (fixed, reported) or ``"warning"``.
    message : one line naming the first offending entity with its index and coordinates.
    entities : every offending entity in the *input* numbering; what they number is
        ``entity`` ("vertex", "triangle", "edge": flattened vertex pairs (a0, b0, a1, b1, ...),
        "component": the lowest triangle index of each component, "set": none).
    coordinates : (x, y, z) of the first ``N_SHOWN`` entities (edge midpoint, triangle centroid).
    """

    kind: str
    severity: Severity
    message: str
    entities: tuple[int, ...] = ()
    coordinates: tuple[tuple[float, float, float], ...] = ()
    entity: str = "triangle"

    @property
    def count(self) -> int:
        """Number of offending entities (pairs for edges)."""
        return len(self.entities) // 2 if self.entity == "edge" else len(self.entities)


@dataclass(frozen=True, eq=False)
class ValidationReport:
    """Everything :func:`validate_mesh` found, in check order, with before/after counts."""

    findings: tuple[Finding, ...]
    n_vertices_in: int = 0
    n_triangles_in: int = 0
    n_vertices_out: int | None = None
    n_triangles_out: int | None = None
    merge_tol: float | None = None
    min_quality: float = 1e-3
    repair: bool = True
    stats: Mapping[str, float] = field(default_factory=dict)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "error"]

    @property
    def repairs(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "repaired"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    @property
    def ok(self) -> bool:
        """True when the mesh is usable (no errors; repairs and warnings are allowed)."""
        return not self.errors

    def kinds(self, severity: Severity | None = None) -> list[str]:
        """The kinds of the findings (of one severity)."""
        return [f.kind for f in self.findings if severity is None or f.severity == severity]

    def first_error_line(self, file: str = "FILE") -> str | None:
        """One line: the first error's message, plus how many further problems exist and
        the command that shows them (:data:`REPORT_HINT` for the mesh file ``file``)."""
        errs = self.errors
        if not errs:
            return None
        more = len(errs) - 1
        hint = REPORT_HINT.format(file=file)
        return errs[0].message + (f" (and {more} more error{'s' * (more > 1)}; "
                                  f"{hint} shows the full validation report)"
                                  if more else "")

    def raise_if_error(self, file: str = "FILE") -> None:
        """Raise MeshError with one line naming the first offending entity, if any error
        (``file``: the mesh file, for the hint of :meth:`first_error_line`)."""
        line = self.first_error_line(file)
        if line is not None:
            exc = MeshError(line)
            exc.report = self  # type: ignore[attr-defined]
            raise exc

    def format(self) -> str:
        """A readable multi-line report with counts (what ``gelshell info`` prints)."""
        out = [f"mesh validation: {self.n_vertices_in:,} vertices, "
               f"{self.n_triangles_in:,} triangles in"]
        if self.n_vertices_out is not None:
            out[0] += (f" -> {self.n_vertices_out:,} vertices, "
                       f"{self.n_triangles_out:,} triangles out")
        opts = [f"repair={'on' if self.repair else 'off'}", f"min_quality={self.min_quality:g}"]
        if self.merge_tol is not None:
            opts.insert(1, f"merge_tol={self.merge_tol:.3g}")
        out.append("  " + ", ".join(opts))
        if "quality_min" in self.stats:
            out.append(f"  triangle quality: min {self.stats['quality_min']:.4g}, "
                       f"mean {self.stats['quality_mean']:.4g} (1 = equilateral)")
        ne, nr, nw = len(self.errors), len(self.repairs), len(self.warnings)
        out.append(f"  {ne} error{'s' * (ne != 1)}, {nr} repair{'s' * (nr != 1)}, "
                   f"{nw} warning{'s' * (nw != 1)}")
        for f in self.findings:
            out.append(f"  {f.severity.upper():8s} {f.kind} [{f.count}]: {f.message}")
            shown = _shown_entities(f)
            if len(shown) > 1:
                pts = "; ".join(f"{e} at {_xyz(c)}" for e, c in zip(shown, f.coordinates))
                extra = f" ... (+{f.count - len(shown)})" if f.count > len(shown) else ""
                out.append(f"           first: {pts}{extra}")
        out.append("  result: " + ("mesh is usable" if self.ok else "mesh is NOT usable"))
        return "\n".join(out)


def _shown_entities(f: Finding) -> list[str]:
    e = f.entities
    if f.entity == "edge":
        return [f"({e[2 * i]}, {e[2 * i + 1]})" for i in range(min(len(f.coordinates),
                                                                    len(e) // 2))]
    if f.entity == "set":
        return []
    return [f"{f.entity} {i}" for i in e[:len(f.coordinates)]]


def _xyz(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(x):.6g}" for x in p) + ")"


def _plural(n: int, word: str) -> str:
    if n == 1:
        return f"{n:,} {word}"
    return f"{n:,} " + (word[:-2] + "ices" if word.endswith("ex") else word + "s")


# ------------------------------------------------------------------------------- quality
def triangle_quality(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(m,) shape quality 4 sqrt(3) A / (l0^2 + l1^2 + l2^2): 1 equilateral, 0 degenerate.

    points (n, 3), triangles (m, 3). Scale invariant; small for needles and for slivers
    (flat obtuse triangles) alike.
    """
    p = np.asarray(points, float)[np.asarray(triangles)]
    e0, e1, e2 = p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]
    area2 = np.linalg.norm(np.cross(e2, -e1), axis=1)  # 2 A
    s = (e0 * e0).sum(1) + (e1 * e1).sum(1) + (e2 * e2).sum(1)
    return np.divide(2.0 * np.sqrt(3.0) * area2, s, out=np.zeros(len(p)), where=s > 0)


# ------------------------------------------------------------------------------ collector
class _Findings:
    """Collects findings; knows the input arrays to name entities with coordinates."""

    def __init__(self, repair: bool) -> None:
        self.repair = repair
        self.items: list[Finding] = []
        self.p0: np.ndarray | None = None  # (n, 3) input points
        self.t0: np.ndarray | None = None  # (m, 3) input triangles (those still checked)
        # input ids of the rows of t0 once collapsed triangles are removed (None: all)
        self.tids: np.ndarray | None = None

    def ids(self, t: object) -> object:
        """Input triangle id(s) of checked triangle(s) ``t`` (an int or an array)."""
        if self.tids is None:
            return t
        out = self.tids[np.asarray(t, np.int64)]
        return int(out) if np.ndim(out) == 0 else out

    @property
    def has_errors(self) -> bool:
        return any(f.severity == "error" for f in self.items)

    def add(self, kind: str, severity: Severity, message: str, entities: object = (),
            coordinates: np.ndarray | None = None, entity: str = "triangle") -> None:
        ent_arr = np.asarray(entities, np.int64).reshape(-1)
        if entity in ("triangle", "component") and self.tids is not None and ent_arr.size:
            ent_arr = self.tids[ent_arr]
        ent = tuple(int(i) for i in ent_arr)
        coords: tuple[tuple[float, float, float], ...] = ()
        if coordinates is not None and len(coordinates):
            c = np.asarray(coordinates, float).reshape(-1, 3)[:N_SHOWN]
            coords = tuple((float(a), float(b), float(d)) for a, b, d in c)
        self.items.append(Finding(kind, severity, message, ent, coords, entity))
        # repairs change the data: INFO; errors and warnings are returned/raised anyway
        log.log(logging.INFO if severity == "repaired" else logging.DEBUG,
                "%s %s: %s", severity, kind, message)

    def fixable(self, kind: str, message_fixed: str, message_unfixed: str, *args: object,
                **kw: object) -> None:
        """A repairable problem: reported as repaired, or as an error with repair=False."""
        if self.repair:
            self.add(kind, "repaired", message_fixed, *args, **kw)  # type: ignore[arg-type]
        else:
            self.add(kind, "error", message_unfixed + " (repair is off)",
                     *args, **kw)  # type: ignore[arg-type]

    # naming helpers (input numbering)
    def tri_name(self, t: int) -> str:
        assert self.t0 is not None
        return f"triangle {self.ids(t)} {self.t0[t].tolist()}"

    def centroids(self, tids: np.ndarray) -> np.ndarray:
        assert self.p0 is not None and self.t0 is not None
        return self.p0[self.t0[np.asarray(tids[:N_SHOWN], np.int64)]].mean(axis=1)

    def vtx(self, v: int) -> str:
        assert self.p0 is not None
        return f"vertex {v} at {_xyz(self.p0[v])}"


def _more(k: int) -> str:
    return f" (and {k - 1:,} more)" if k > 1 else ""


# --------------------------------------------------------------------------- entry points
def validate_mesh(
    points: object,
    triangles: object,
    *,
    vertex_sets: Mapping[str, object] | None = None,
    edge_sets: Mapping[str, object] | None = None,
    triangle_sets: Mapping[str, object] | None = None,
    part: object | None = None,
    merge_tol: float | None = None,
    min_quality: float = 1e-3,
    repair: bool = True,
    raise_on_error: bool = True,
    merge: bool = True,
) -> tuple[SurfaceMesh | None, ValidationReport]:
    """Check raw mesh data, repair what can be repaired, and report everything.

    Parameters
    ----------
    points : (n, 3) (or (n, 2), then z = 0) coordinates.
    triangles : (m, 3) vertex indices (integer valued).
    vertex_sets, edge_sets, triangle_sets : named sets (vertex indices; (k, 2) vertex pairs;
        triangle indices), remapped through every repair.
    part : (m,) part id per triangle (default 0).
    merge_tol : distance below which vertices are duplicates; default 1e-9 x the bounding-box
        diagonal; 0 merges exactly coincident points only.
    merge : if False, coincident vertices are kept apart (a mesh with a real slit, such as the
        notched plate, has coincident vertices on the two crack faces by design).
    min_quality : triangles with quality (see :func:`triangle_quality`) below it are errors.
    repair : if False, every repairable problem is an error and nothing is changed.
    raise_on_error : raise MeshError (one line, the first error) instead of returning.

    Returns
    -------
    (mesh, report) : mesh is None when the report has errors (and raise_on_error is False).
    """
    if merge_tol is not None and not merge_tol >= 0:
        raise ValueError(f"merge_tol must be >= 0, got {merge_tol}")
    if not 0 <= min_quality < 1:
        raise ValueError(f"min_quality must be in [0, 1), got {min_quality}")
    fx = _Findings(repair)
    state = _check_input(fx, points, triangles, vertex_sets, edge_sets, triangle_sets, part)
    n_in = 0 if fx.p0 is None else len(fx.p0)
    m_in = 0 if fx.t0 is None else len(fx.t0)
    mesh: SurfaceMesh | None = None
    tol_used: float | None = None
    stats: dict[str, float] = {}
    if state is None:
        _skipped(fx, "vertex, triangle, topology and orientation checks")
    else:
        p0, t0, vsets, esets, tsets, part_arr = state
        if merge_tol is None:
            diag = float(np.linalg.norm(p0.max(0) - p0.min(0))) if len(p0) else 0.0
            tol_used = 1e-9 * diag
        else:
            tol_used = float(merge_tol)
        p1, t1, old2new, new2old, bad, collapsed = _check_vertices(
            fx, p0, t0, tol_used if merge else None)
        if collapsed.any():
            t1, bad, part_arr, tsets = _drop_collapsed(fx, collapsed, t1, bad, part_arr,
                                                       tsets)
        vsets, emapped = _remap_sets(fx, vsets, esets, old2new)
        t_out = _check_topology(fx, p1, t1, new2old, bad, emapped, min_quality, stats)
        if not fx.has_errors:
            assert t_out is not None
            mesh = SurfaceMesh(p1, t_out, vertex_sets=vsets,
                               edge_sets={k: v[0] for k, v in emapped.items()},
                               triangle_sets=tsets, part=part_arr)
    report = ValidationReport(
        findings=tuple(fx.items), n_vertices_in=n_in, n_triangles_in=m_in,
        n_vertices_out=None if mesh is None else mesh.n_vertices,
        n_triangles_out=None if mesh is None else mesh.n_triangles,
        merge_tol=tol_used, min_quality=min_quality, repair=repair, stats=stats)
    if raise_on_error:
        report.raise_if_error()
    return mesh, report


def validate(mesh: SurfaceMesh, **kw: object) -> tuple[SurfaceMesh | None, ValidationReport]:
    """:func:`validate_mesh` applied to an existing SurfaceMesh (its sets and parts)."""
    return validate_mesh(mesh.points, mesh.triangles, vertex_sets=mesh.vertex_sets,
                         edge_sets=mesh.edge_sets, triangle_sets=mesh.triangle_sets,
                         part=mesh.part, **kw)  # type: ignore[arg-type]


def _skipped(fx: _Findings, what: str) -> None:
    fx.add("skipped", "warning", f"{what} not run because of the errors above", entity="set")


# ------------------------------------------------------------------------ stage 1: input
_Sets = dict[str, np.ndarray]


def _int_array(values: object) -> np.ndarray | None:
    """Integer-valued array from ints or integral floats; None if not integer valued."""
    a = np.asarray(values)
    if a.size == 0:
        return a.astype(np.int64)
    if np.issubdtype(a.dtype, np.integer):
        return a.astype(np.int64)
    if np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) \
            and np.all(np.mod(a, 1) == 0):
        return a.astype(np.int64)
    return None


def _check_input(fx: _Findings, points: object, triangles: object,
                 vertex_sets: Mapping[str, object] | None,
                 edge_sets: Mapping[str, object] | None,
                 triangle_sets: Mapping[str, object] | None,
                 part: object | None,
                 ) -> tuple[np.ndarray, np.ndarray, _Sets, _Sets, _Sets, np.ndarray] | None:
    """Shapes, index range, finiteness, sets. Returns clean arrays or None on error."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        fx.add("shape", "error", f"points are not a numeric (n, 3) array: {exc}", entity="set")
        return None
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        fx.add("shape", "error", f"points must have shape (n, 3), got {p.shape}", entity="set")
        return None
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    fx.p0 = p
    traw = np.asarray(triangles)
    if traw.size == 0:
        traw = traw.reshape(0, 3)
    if traw.ndim != 2 or traw.shape[1] != 3:
        fx.add("shape", "error", f"triangles must have shape (m, 3), got {traw.shape}",
               entity="set")
        return None
    if not (np.issubdtype(traw.dtype, np.integer) or np.issubdtype(traw.dtype, np.floating)):
        fx.add("shape", "error", f"triangle indices must be integers, got dtype {traw.dtype}",
               entity="set")
        return None
    n, m = len(p), len(traw)
    if m == 0:
        fx.add("empty", "error", f"the mesh has no triangles ({n} vertices)", entity="set")
        return None
    if np.issubdtype(traw.dtype, np.floating):
        nonint = ~(np.isfinite(traw) & (np.mod(np.nan_to_num(traw), 1) == 0)).all(1)
        if nonint.any():
            t = np.nonzero(nonint)[0]
            fx.add("non_integer_index", "error",
                   f"triangle {t[0]} {traw[t[0]].tolist()} has a non-integer vertex index"
                   + _more(len(t)), t)
            return None
    tri = traw.astype(np.int64)
    bad_p = ~np.isfinite(p).all(axis=1)
    if bad_p.any():
        v = np.nonzero(bad_p)[0]
        fx.add("non_finite", "error",
               f"vertex {v[0]} has non-finite coordinates {_xyz(p[v[0]])}" + _more(len(v)),
               v, p[v], entity="vertex")
    with np.errstate(invalid="ignore"):
        huge = np.isfinite(p).all(axis=1) & (np.abs(p) >= COORDINATE_MAX).any(axis=1)
    if huge.any():  # squared areas and distances of such points overflow
        v = np.nonzero(huge)[0]
        fx.add("out_of_range", "error",
               f"vertex {v[0]} has coordinates out of range {_xyz(p[v[0]])}; each must be "
               f"below {COORDINATE_MAX:.0e} in magnitude" + _more(len(v)),
               v, p[v], entity="vertex")
    oor = ((tri < 0) | (tri >= n)).any(axis=1)
    if oor.any():
        t = np.nonzero(oor)[0]
        ok = (tri[t[0]] >= 0) & (tri[t[0]] < n)
        where = f" at {_xyz(p[tri[t[0]][ok]].mean(0))}" if ok.any() and not bad_p.any() else ""
        fx.add("index_out_of_range", "error",
               f"triangle {t[0]} {tri[t[0]].tolist()}{where} has a vertex index outside "
               f"0..{n - 1}" + _more(len(t)), t)
    else:
        fx.t0 = tri

    def index_sets(sets: Mapping[str, object] | None, upper: int, what: str) -> _Sets:
        out: _Sets = {}
        for name, vals in dict(sets or {}).items():
            a = _int_array(vals)
            if a is None:
                fx.add("bad_set", "error", f"{what} set {name!r} has non-integer entries",
                       entity="set")
                continue
            a = a.reshape(-1)
            bad = a[(a < 0) | (a >= upper)]
            if bad.size:
                fx.add("set_out_of_range", "error",
                       f"{what} set {name!r} refers to {what} {bad[0]}, but there are only "
                       f"{_plural(upper, what)}" + _more(len(bad)), bad, entity="set")
                continue
            out[name] = np.unique(a)
        return out

    vsets = index_sets(vertex_sets, n, "vertex")
    tsets = index_sets(triangle_sets, m, "triangle")
    esets: _Sets = {}
    for name, vals in dict(edge_sets or {}).items():
        a = _int_array(vals)
        if a is None or a.size % 2:
            fx.add("bad_set", "error", f"edge set {name!r} is not a (k, 2) array of vertex "
                   "indices", entity="set")
            continue
        a = a.reshape(-1, 2)
        bad = ((a < 0) | (a >= n)).any(1)
        if bad.any():
            fx.add("set_out_of_range", "error",
                   f"edge set {name!r} pair {a[bad][0].tolist()} refers to a vertex outside "
                   f"0..{n - 1}" + _more(int(bad.sum())), a[bad], entity="edge")
            continue
        esets[name] = np.sort(a, axis=1)
    if part is None:
        part_arr = np.zeros(m, np.int64)
    else:
        pa = _int_array(part)
        if pa is None or pa.shape != (m,):
            fx.add("bad_part", "error", f"part must be an integer array of shape ({m},), got "
                   f"{np.shape(part)}", entity="set")
            part_arr = np.zeros(m, np.int64)
        else:
            part_arr = pa
    if fx.has_errors:
        return None
    return p, tri, vsets, esets, tsets, part_arr


# --------------------------------------------------------------------- stage 2: vertices
def _check_vertices(fx: _Findings, p0: np.ndarray, t0: np.ndarray, tol: float | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               np.ndarray]:
    """Repeated indices, duplicate vertices (merge), collapse, unreferenced vertices.

    Returns p1 (n1, 3), t1 (m, 3) renumbered, old2new (n,) (-1 = dropped), new2old (n1,),
    bad (m,) triangles with a repeated vertex in the input (excluded from later checks) and
    collapsed (m,) the triangles the merge collapsed, to be removed (none with repair off:
    nothing is merged then).
    """
    n = len(p0)
    rep_in = _repeats(t0)
    if rep_in.any():
        t = np.nonzero(rep_in)[0]
        fx.add("repeated_vertex", "error",
               f"{fx.tri_name(t[0])} at {_xyz(fx.centroids(t)[0])} uses a vertex twice"
               + _more(len(t)), t, fx.centroids(t))

    rep = np.arange(n)
    if n > 1 and tol is not None:
        from scipy.spatial import cKDTree

        pairs = cKDTree(p0).query_pairs(tol, output_type="ndarray")
        if len(pairs):
            from scipy.sparse import coo_matrix
            from scipy.sparse.csgraph import connected_components

            g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
            _, lab = connected_components(g, directed=False)
            low = np.full(lab.max() + 1, n, np.int64)
            np.minimum.at(low, lab, np.arange(n))
            cand = low[lab]
            gone = np.nonzero(cand != np.arange(n))[0]
            first = int(gone[0])
            fx.fixable(
                "duplicate_vertices",
                f"merged {_plural(len(gone), 'duplicate vertex')} within {tol:.3g} onto "
                f"{len(np.unique(cand[gone])):,} kept, e.g. {fx.vtx(first)} onto vertex "
                f"{cand[first]}",
                f"{_plural(len(gone), 'vertex')} duplicate another within {tol:.3g}, e.g. "
                f"{fx.vtx(first)} duplicates vertex {cand[first]}",
                gone, p0[gone], entity="vertex")
            if fx.repair:
                rep = cand
    t_rep = rep[t0]
    collapsed = _repeats(t_rep) & ~rep_in
    if collapsed.any():
        t = np.nonzero(collapsed)[0]
        a = t0[t[0]]
        same = [int(v) for v in a if (rep[a] == rep[v]).sum() > 1]
        # only a merge collapses a triangle, and merging is a repair: removing is too
        fx.add("collapsed_triangle", "repaired",
               f"removed {_plural(len(t), 'triangle')} that collapse when duplicate vertices "
               f"are merged, e.g. {fx.tri_name(t[0])} at {_xyz(fx.centroids(t)[0])} "
               f"(vertices {', '.join(map(str, same))} are within {tol:.3g})",
               t, fx.centroids(t))

    used = np.zeros(n, bool)
    used[t_rep[~collapsed].reshape(-1)] = True
    unref = np.nonzero(~used & (rep == np.arange(n)))[0]
    if unref.size:
        fx.fixable("unreferenced_vertices",
                   f"dropped {_plural(len(unref), 'unreferenced vertex')}, e.g. "
                   f"{fx.vtx(unref[0])}",
                   f"{_plural(len(unref), 'vertex')} used by no triangle, e.g. "
                   f"{fx.vtx(unref[0])}",
                   unref, p0[unref], entity="vertex")
    keep = rep == np.arange(n)
    if fx.repair:
        keep &= used
    new_index = np.cumsum(keep) - 1
    old2new = np.where(keep[rep], new_index[rep], -1)
    new2old = np.nonzero(keep)[0]
    # bad: repeated in the input (a repeat there stays one after merging)
    return p0[new2old], old2new[t0], old2new, new2old, rep_in, collapsed


def _drop_collapsed(fx: _Findings, collapsed: np.ndarray, t1: np.ndarray, bad: np.ndarray,
                    part: np.ndarray, tsets: _Sets
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Sets]:
    """The triangles, bad flags, part ids and triangle sets without the ``collapsed``
    (m,) triangles; the findings then name the rest by their input ids (``fx.tids``)."""
    keep = ~collapsed
    assert fx.t0 is not None
    fx.tids = np.nonzero(keep)[0]
    fx.t0 = fx.t0[keep]
    new = np.cumsum(keep) - 1
    out: _Sets = {}
    for name, idx in tsets.items():
        gone = idx[collapsed[idx]]
        if gone.size:
            fx.add("set_members_lost", "repaired",
                   f"triangle set {name!r} lost {_plural(len(gone), 'collapsed triangle')}, "
                   f"e.g. triangle {gone[0]}", gone, entity="set")
        out[name] = new[idx[keep[idx]]]
    return t1[keep], bad[keep], part[keep], out


def _repeats(t: np.ndarray) -> np.ndarray:
    return (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])


def _remap_sets(fx: _Findings, vsets: _Sets, esets: _Sets, old2new: np.ndarray
                ) -> tuple[_Sets, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Map vertex and edge sets through old2new, reporting members lost or merged.

    Edge sets come back as name -> (new pairs (k, 2), input pairs (k, 2)), row-aligned.
    """
    assert fx.p0 is not None
    out_v: _Sets = {}
    for name, idx in vsets.items():
        new = old2new[idx]
        lost = idx[new < 0]
        kept = np.unique(new[new >= 0])
        if lost.size:
            fx.add("set_members_dropped", "repaired",
                   f"vertex set {name!r} lost {lost.size:,} of its {idx.size:,} members "
                   f"(unreferenced), e.g. {fx.vtx(lost[0])}"
                   + ("; the set is now empty" if kept.size == 0 else ""),
                   lost, fx.p0[lost], entity="vertex")
        if kept.size < idx.size - lost.size:
            fx.add("set_members_merged", "repaired",
                   f"vertex set {name!r} has {kept.size:,} members instead of "
                   f"{idx.size - lost.size:,} after merging duplicate vertices", entity="set")
        out_v[name] = kept
    out_e: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, pairs in esets.items():
        # aligned with the input pairs so that the edge check can name them; a pair that
        # lost a vertex maps to -1, a pair whose ends merged to (a, a)
        new = np.sort(old2new[pairs], axis=1) if len(pairs) else pairs
        if len(new):
            n_in, n_out = len(np.unique(pairs, axis=0)), len(np.unique(new, axis=0))
            if n_out < n_in:
                fx.add("set_members_merged", "repaired",
                       f"edge set {name!r} has {n_out:,} edges instead of {n_in:,} after "
                       "merging duplicate vertices", entity="set")
        out_e[name] = (new, pairs)
    return out_v, out_e


# --------------------------------------------------------------------- stage 3: topology
def _check_topology(fx: _Findings, p1: np.ndarray, t1: np.ndarray, new2old: np.ndarray,
                    bad: np.ndarray, esets: dict[str, tuple[np.ndarray, np.ndarray]],
                    min_quality: float,
                    stats: dict[str, float]) -> np.ndarray | None:
    """Quality, duplicates, manifoldness, edge sets, orientation. Returns the (m, 3)
    consistently oriented triangles, or None if orientation could not be checked."""
    assert fx.p0 is not None
    n1 = len(p1)
    good = np.nonzero(~bad)[0]  # input triangle ids (triangles are never renumbered)

    q = triangle_quality(p1, t1[good])
    if q.size:
        stats["quality_min"] = float(q.min())
        stats["quality_mean"] = float(q.mean())
    zero = good[q <= ZERO_AREA_QUALITY]
    if zero.size:
        fx.add("zero_area", "error",
               f"{fx.tri_name(zero[0])} at {_xyz(fx.centroids(zero)[0])} has zero area"
               + _more(len(zero)), zero, fx.centroids(zero))
    needle_mask = (q > ZERO_AREA_QUALITY) & (q < min_quality)
    needle = good[needle_mask]
    if needle.size:
        fx.add("needle", "error",
               f"{fx.tri_name(needle[0])} at {_xyz(fx.centroids(needle)[0])} is a needle or "
               f"sliver: quality {q[needle_mask][0]:.3g} < min_quality {min_quality:g}"
               + _more(len(needle)), needle, fx.centroids(needle))

    # duplicate triangles (same vertex triple in either orientation); keep the first
    srt = np.sort(t1[good], axis=1)
    _, first, inv = np.unique(srt, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    dup_local = np.nonzero(first[inv] != np.arange(len(good)))[0]
    if dup_local.size:
        d = good[dup_local]
        orig = good[first[inv[dup_local[0]]]]
        fx.add("duplicate_triangle", "error",
               f"{fx.tri_name(d[0])} at {_xyz(fx.centroids(d)[0])} duplicates "
               f"{fx.tri_name(orig)}" + _more(len(d)), d, fx.centroids(d))
        good = np.delete(good, dup_local)

    # edges of the good triangles: entry (j, k) is edge k (opposite vertex k) of good[j]
    tg = t1[good]
    mg = len(tg)
    d0 = np.stack([tg[:, [1, 2]], tg[:, [2, 0]], tg[:, [0, 1]]], axis=1).reshape(-1, 2)
    lo, hi = np.minimum(d0[:, 0], d0[:, 1]), np.maximum(d0[:, 0], d0[:, 1])
    keys, inv, counts = np.unique(lo * n1 + hi, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    ent_tri = np.repeat(np.arange(mg), 3)

    nm = np.nonzero(counts > 2)[0]
    nm_vertices = np.zeros(n1, bool)
    if nm.size:
        ek = np.stack([keys[nm] // n1, keys[nm] % n1], axis=1)  # new numbering
        nm_vertices[ek.reshape(-1)] = True
        e_old = new2old[ek]
        t_on = good[ent_tri[inv == nm[0]]]
        fx.add("non_manifold_edge", "error",
               f"edge ({e_old[0, 0]}, {e_old[0, 1]}) at {_xyz(p1[ek[0]].mean(0))} is shared "
               f"by {counts[nm[0]]} triangles "
               f"({', '.join(map(str, np.asarray(fx.ids(t_on)).tolist()))}); a "
               f"manifold edge has at most 2" + _more(len(nm)),
               e_old, p1[ek[:N_SHOWN]].mean(1), entity="edge")

    # pairing of the two entries of every interior edge
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    two = np.nonzero(counts == 2)[0]
    ea, eb = order[starts[two]], order[starts[two] + 1]  # entry ids (3 j + k)

    _check_vertex_fans(fx, p1, tg, d0, ea, eb, nm_vertices, new2old)

    # edge-set pairs that are not edges of the mesh (named in the input numbering)
    for name, (pairs, orig) in esets.items():
        if not len(pairs):
            continue
        valid = (pairs >= 0).all(1) & (pairs[:, 0] != pairs[:, 1])
        q_keys = np.where(valid, pairs[:, 0] * n1 + pairs[:, 1], -1)
        if len(keys):
            pos = np.clip(np.searchsorted(keys, q_keys), 0, len(keys) - 1)
            missing = ~valid | (keys[pos] != q_keys)
        else:
            missing = np.ones(len(pairs), bool)
        if missing.any():
            bo = orig[missing]
            fx.add("edge_set_not_edge", "error",
                   f"edge set {name!r}: ({bo[0, 0]}, {bo[0, 1]}) at "
                   f"{_xyz(fx.p0[bo[0]].mean(0))} is not an edge of the mesh"
                   + _more(int(missing.sum())), bo, fx.p0[bo[:N_SHOWN]].mean(1), entity="edge")

    if bad.any() or dup_local.size or nm.size:
        _skipped(fx, "orientation check")
        return None
    s_entry = d0[:, 0] < d0[:, 1]  # entry runs its edge from low to high vertex
    return _orient(fx, p1, t1, ea, eb, s_entry, counts, inv)


def _check_vertex_fans(fx: _Findings, p1: np.ndarray, tg: np.ndarray, d0: np.ndarray,
                       ea: np.ndarray, eb: np.ndarray, skip: np.ndarray,
                       new2old: np.ndarray) -> None:
    """Non-manifold vertices: corners (triangle, vertex) linked across interior edges;
    more than one linked group (fan) at a vertex is a bow-tie."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    mg, n1 = len(tg), len(p1)
    if mg == 0:
        return
    corner_of = lambda entry, pos: 3 * (entry // 3) + (entry % 3 + pos) % 3  # noqa: E731
    # entry e = 3 j + k is edge k of triangle j: its start vertex is local (k+1)%3, end (k+2)%3
    a_start, a_end = corner_of(ea, 1), corner_of(ea, 2)
    b_start, b_end = corner_of(eb, 1), corner_of(eb, 2)
    same_dir = d0[ea, 0] == d0[eb, 0]
    # link corner of the same vertex in the two triangles
    rows = np.concatenate([a_start, a_end])
    cols = np.concatenate([np.where(same_dir, b_start, b_end),
                           np.where(same_dir, b_end, b_start)])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * mg, 3 * mg))
    nlab, lab = connected_components(g, directed=False)
    vert = tg.reshape(-1)
    fans = np.bincount(vert[np.unique(vert.astype(np.int64) * nlab + lab, return_index=True)[1]],
                       minlength=n1)
    badv = np.nonzero((fans > 1) & ~skip)[0]
    if badv.size:
        old = new2old[badv]
        fx.add("non_manifold_vertex", "error",
               f"{fx.vtx(old[0])} is non-manifold: its triangles form {fans[badv[0]]} "
               "separate fans (a bow-tie)" + _more(len(badv)),
               old, p1[badv], entity="vertex")


# ------------------------------------------------------------------- stage 4: orientation
def _orient(fx: _Findings, p1: np.ndarray, t1: np.ndarray, ea: np.ndarray, eb: np.ndarray,
            s_entry: np.ndarray, counts: np.ndarray, inv: np.ndarray) -> np.ndarray | None:
    """Consistent orientation per component (majority), closed components outward.

    The triangles are the nodes of a graph with an edge per interior mesh edge, labelled
    1 when the two triangles run the edge in the same direction (one must flip). A BFS tree
    from a virtual root joined to each component's lowest triangle gives every triangle's
    flip parity relative to that triangle (XOR along the tree path, by pointer jumping); a
    graph edge whose label disagrees with its ends' parities proves the component
    non-orientable.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    m = len(t1)
    ta, tb = ea // 3, eb // 3
    need = (s_entry[ea] == s_entry[eb]).astype(np.int8)  # 1: relative flip needed
    g = coo_matrix((np.ones(len(ta)), (ta, tb)), shape=(m, m))
    ncomp, lab = connected_components(g, directed=False)
    seeds = np.unique(lab, return_index=True)[1]  # lowest triangle of each component
    root = m
    rows = np.concatenate([ta, np.full(ncomp, root)])
    cols = np.concatenate([tb, seeds])
    gr = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(m + 1, m + 1)).tocsr()
    _, pred = breadth_first_order(gr, root, directed=False, return_predecessors=True)
    pred = pred.astype(np.int64)
    pred[root] = root
    # parity of each tree edge (t, pred[t]) from the sorted graph-edge keys
    ekey = np.minimum(ta, tb) * (m + 1) + np.maximum(ta, tb)
    sorter = np.argsort(ekey)
    ekey_s, need_s = ekey[sorter], need[sorter]
    tt = np.arange(m)
    qk = np.minimum(tt, pred[:m]) * (m + 1) + np.maximum(tt, pred[:m])
    par = np.zeros(m + 1, np.int8)
    inner = pred[:m] != root
    if ekey_s.size:
        pos = np.searchsorted(ekey_s, qk[inner])
        par[:m][inner] = need_s[pos]
    ptr = pred.copy()
    while np.any(ptr != root):
        par = par ^ par[ptr]
        ptr = ptr[ptr]
    par = par[:m]

    violated = np.nonzero((par[ta] ^ par[tb]) != need)[0]
    if violated.size:
        comps = np.unique(lab[ta[violated]])
        i = violated[0]
        a, b = ta[i], tb[i]
        shared = sorted(set(t1[a].tolist()) & set(t1[b].tolist()))
        assert fx.t0 is not None
        shared_old = sorted(set(fx.t0[a].tolist()) & set(fx.t0[b].tolist()))
        size = int((lab == lab[a]).sum())
        fx.add("non_orientable", "error",
               f"triangles {fx.ids(a)} and {fx.ids(b)}, across edge "
               f"({', '.join(map(str, shared_old))}) at "
               f"{_xyz(p1[shared].mean(0))}, cannot be oriented consistently: their component "
               f"({size:,} triangles, lowest {fx.ids(seeds[lab[a]])}) is non-orientable, like a "
               f"Moebius strip" + (f" (and {len(comps) - 1} more components)"
                                   if len(comps) > 1 else ""),
               seeds[comps], fx.centroids(seeds[comps]), entity="component")
        return None

    size = np.bincount(lab, minlength=ncomp)
    n_par = np.bincount(lab, weights=par, minlength=ncomp)
    majority = (n_par > size - n_par).astype(np.int8)  # tie -> the seed's orientation (0)
    flip = par ^ majority[lab]  # (m,) 1 = flip to agree with the majority

    # closed components (no boundary edge) must enclose a positive signed volume
    tri_entry = np.repeat(np.arange(m), 3)
    closed = np.ones(ncomp, bool)
    closed[lab[tri_entry[counts[inv] == 1]]] = False
    pt = p1[np.where(flip[:, None] == 1, t1[:, [0, 2, 1]], t1)]  # (m, 3, 3)
    centre = (np.stack([np.bincount(lab, weights=pt[:, :, k].mean(1), minlength=ncomp)
                        for k in range(3)], axis=1) / size[:, None])[lab]
    a0, a1, a2 = pt[:, 0] - centre, pt[:, 1] - centre, pt[:, 2] - centre
    vol = np.bincount(lab, weights=np.einsum("ij,ij->i", a0, np.cross(a1, a2)) / 6.0,
                      minlength=ncomp)
    turn = closed & (vol < 0)
    flip = flip ^ turn[lab].astype(np.int8)
    vol = np.where(turn, -vol, vol)

    # report: whole consistent components turned over, and triangles that disagreed
    n_flip = np.bincount(lab, weights=flip, minlength=ncomp)
    whole = np.nonzero(n_flip == size)[0]  # only closed components can be turned whole
    part_flip = np.nonzero((flip == 1) & (n_flip[lab] < size[lab]))[0]
    if part_flip.size:
        ncf = len(np.unique(lab[part_flip]))
        t = part_flip
        fx.fixable(
            "inconsistent_orientation",
            f"flipped {_plural(len(t), 'triangle')} in {_plural(ncf, 'component')} to make "
            f"the orientation consistent (with the majority of an open component, outward on "
            f"a closed one), e.g. {fx.tri_name(t[0])} at {_xyz(fx.centroids(t)[0])}",
            f"{_plural(len(t), 'triangle')} in {_plural(ncf, 'component')} are oriented "
            f"inconsistently with their neighbours, e.g. {fx.tri_name(t[0])} at "
            f"{_xyz(fx.centroids(t)[0])}",
            t, fx.centroids(t))
    if whole.size:
        c = int(whole[0])
        fx.fixable(
            "inward_orientation",
            f"turned {_plural(len(whole), 'closed component')} over to point outward, e.g. "
            f"the component of triangle {fx.ids(seeds[c])} ({size[c]:,} triangles, enclosed "
            f"volume {vol[c]:.4g})",
            f"{_plural(len(whole), 'closed component')} point inward, e.g. the component "
            f"of triangle {fx.ids(seeds[c])} ({size[c]:,} triangles, enclosed volume "
            f"{vol[c]:.4g})",
            seeds[whole], fx.centroids(seeds[whole]), entity="component")
    if not fx.repair:
        return t1.copy()
    return np.where(flip[:, None] == 1, t1[:, [0, 2, 1]], t1)
