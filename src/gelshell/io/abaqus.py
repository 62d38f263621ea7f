"""Abaqus .inp: read NSET / ELSET (through meshio, with fixes), write S3 triangles.

Written files hold S3 triangles, T3D2 lines for the edge sets, NSET / ELSET, and the part ids
as ELSETs.

Abaqus .inp (read, through meshio with fixes for what meshio 5.3.5 gets wrong): NSET ->
vertex sets (also ``*NODE, NSET=``, ``*NSET, ELSET``, references to other sets); ELSET ->
triangle sets (quads: both halves) and, for line elements, edge sets (no vertex set is added);
``*ELEMENT, ELSET=`` is assigned to the right block (meshio puts it on the wrong one).
Constructs meshio would read wrongly are errors: several ``*NODE`` blocks, ``*INCLUDE``, a
set defined twice, positioned or repeated ``*INSTANCE``. Written files mark which ELSETs
are triangle sets, edge sets or part sets (``GELSHELL_PART_K``, ``_M3`` for -3; ready for
section assignments) in ``** gelshell ...`` comments, so they read back exactly; a file
without such comments reads part 0 everywhere.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..mesh import SurfaceMesh
from ._common import MeshFormatError, _meshio, _no_fields, _Read, _sort_cells, _surface
from ._registry import Format, register_format

log = logging.getLogger(__name__)


@dataclass
class _InpSet:
    name: str
    refs: list[str]  # names of other sets it includes
    has_numbers: bool  # has numeric data lines (or GENERATE)
    from_element: bool = False  # defined by ``*ELEMENT, ELSET=``
    of_elsets: bool = False  # ``*NSET, ELSET``: refs are element sets, take their nodes


@dataclass
class _InpScan:
    element_elsets: list[str | None]  # per *ELEMENT block, its ELSET= (or None)
    nsets: dict[str, _InpSet]  # upper-case name -> definition, in file order
    elsets: dict[str, _InpSet]
    node_nset: str | None  # *NODE, NSET=
    marks: dict[str, set[str]]  # gelshell comments: kind ("edge-set", ...) -> names
    part_marks: dict[str, int]  # '** gelshell part-set: NAME = K' comments


_MARK = re.compile(r"\*\*\s*gelshell (edge-set|triangle-set):\s*(.+?)\s*\Z")
_PART_MARK = re.compile(r"\*\*\s*gelshell part-set:\s*(.+?)\s*=\s*(-?\d+)\s*\Z")


def _inp_params(line: str) -> tuple[str, dict[str, str | None]]:
    words = line.lstrip("*").split(",")
    params: dict[str, str | None] = {}
    for w in words[1:]:
        k, eq, v = w.partition("=")
        params[k.strip().upper()] = v.strip() if eq else None
    return words[0].strip().upper(), params


def _scan_inp(path: Path) -> _InpScan:
    """Read the keyword structure of an .inp file, to fix and check what meshio misreads."""
    scan = _InpScan([], {}, {}, None, {"edge-set": set(), "triangle-set": set()}, {})
    n_node = n_instance = 0
    current: _InpSet | None = None
    in_instance = False

    def twice(kind: str, name: str, lineno: int) -> MeshFormatError:
        return MeshFormatError(f"{path}:{lineno}: {kind} {name!r} is defined twice; meshio "
                               "5.3.5 would keep only one definition")

    with open(path, encoding="utf-8", errors="strict") as fh:
        for lineno, raw in enumerate(fh, 1):
            s = raw.strip()
            mark = _MARK.match(s)
            if mark:
                scan.marks[mark.group(1)].add(mark.group(2))
                continue
            mark = _PART_MARK.match(s)
            if mark:
                scan.part_marks[mark.group(1)] = int(mark.group(2))
                continue
            if not s or s.startswith("**"):
                continue
            if s.startswith("*"):
                kw, params = _inp_params(s)
                current = None
                in_instance = kw == "INSTANCE"
                if kw == "NODE":
                    n_node += 1
                    if n_node > 1:
                        raise MeshFormatError(
                            f"{path}:{lineno}: a second *NODE block; meshio 5.3.5 keeps only "
                            "the last one (merge the node blocks into one)")
                    scan.node_nset = params.get("NSET")
                elif kw == "ELEMENT":
                    name = params.get("ELSET")
                    scan.element_elsets.append(name)
                    if name:
                        d = scan.elsets.setdefault(name.upper(),
                                                   _InpSet(name, [], True, from_element=True))
                        if not d.from_element:
                            raise twice("ELSET", name, lineno)
                elif kw in ("NSET", "ELSET"):
                    name = params.get(kw)
                    if not name:
                        raise MeshFormatError(f"{path}:{lineno}: *{kw} without {kw}=")
                    table = scan.nsets if kw == "NSET" else scan.elsets
                    if name.upper() in table:
                        raise twice(kw, name, lineno)
                    current = table[name.upper()] = _InpSet(name, [], "GENERATE" in params)
                    if kw == "NSET" and "ELSET" in params:
                        current.of_elsets = True
                        if params["ELSET"]:  # tolerate ELSET=name as well as the data lines
                            current.refs.append(params["ELSET"])
                elif kw == "INCLUDE":
                    raise MeshFormatError(f"{path}:{lineno}: *INCLUDE is not supported "
                                          "(meshio 5.3.5 drops the sets of included files); "
                                          "inline the included file")
                elif kw == "INSTANCE":
                    n_instance += 1
                    if n_instance > 1:
                        raise MeshFormatError(f"{path}:{lineno}: a second *INSTANCE; only "
                                              "single-instance models can be read")
                continue
            if in_instance:
                raise MeshFormatError(f"{path}:{lineno}: a positioned *INSTANCE (translation "
                                      "or rotation data) is not supported")
            if current is not None:
                tokens = [t.strip() for t in s.split(",") if t.strip()]
                if tokens and not tokens[0].lstrip("-").isdigit():
                    current.refs.extend(tokens)
                else:
                    current.has_numbers = True
    return scan


def _read_inp(path: Path) -> _Read:
    scan = _scan_inp(path)
    mm = _meshio().abaqus.read(str(path))
    c = _sort_cells(path, mm)
    ncell = int(c.offsets[-1])
    nb = len(c.block_type)
    n = len(mm.points)

    # element sets as flat cell masks, in definition order (references must come earlier)
    emask: dict[str, np.ndarray] = {}
    for key, d in scan.elsets.items():
        m = np.zeros(ncell, bool)
        if d.from_element:  # the whole block(s); meshio 5.3.5 puts it on the wrong block
            for b, name in enumerate(scan.element_elsets):
                if name and name.upper() == key:
                    m[c.offsets[b]:c.offsets[b + 1]] = True
        else:
            got = mm.cell_sets.get(d.name)
            if d.has_numbers and got is not None:
                if len(got) != nb:
                    raise MeshFormatError(f"{path}: meshio returned a malformed ELSET "
                                          f"{d.name!r}")
                for b, local in enumerate(got):
                    m[c.offsets[b] + np.asarray(local, np.int64).reshape(-1)] = True
            for r in d.refs:
                if r.upper() not in emask:
                    raise MeshFormatError(f"{path}: ELSET {d.name!r} refers to {r!r}, which "
                                          "is not an element set defined before it")
                m |= emask[r.upper()]
        emask[key] = m

    vsets: dict[str, np.ndarray] = {}
    vkeys: dict[str, str] = {}  # upper-case name -> name
    if scan.node_nset:
        vsets[scan.node_nset] = np.arange(n)
        vkeys[scan.node_nset.upper()] = scan.node_nset
    cells_nodes = [np.asarray(b.data, np.int64) for b in mm.cells]
    for key, d in scan.nsets.items():
        members = []
        if d.has_numbers and not d.of_elsets:
            members.append(np.asarray(mm.point_sets.get(d.name, []), np.int64).reshape(-1))
        for r in d.refs:
            if d.of_elsets:  # all nodes of the elements of element set r
                em = emask.get(r.upper())
                if em is None:
                    raise MeshFormatError(f"{path}: NSET {d.name!r} uses ELSET {r!r}, which "
                                          "is not defined")
                for b in range(nb):
                    local = np.nonzero(em[c.offsets[b]:c.offsets[b + 1]])[0]
                    members.append(cells_nodes[b][local].reshape(-1))
            elif r.upper() in vkeys:
                members.append(vsets[vkeys[r.upper()]])
            else:
                raise MeshFormatError(f"{path}: NSET {d.name!r} refers to {r!r}, which is "
                                      "not a node set defined before it")
        if key in vkeys:
            raise MeshFormatError(f"{path}: NSET {d.name!r} is defined twice")
        vsets[d.name] = np.unique(np.concatenate(members)) if members else np.zeros(0, np.int64)
        vkeys[key] = d.name

    tsets: dict[str, np.ndarray] = {}
    esets: dict[str, np.ndarray] = {}
    part = np.zeros(len(c.triangles), np.int64)
    marked = bool(scan.marks["edge-set"] or scan.marks["triangle-set"] or scan.part_marks)
    for key, d in scan.elsets.items():
        m = emask[key]
        on_tri, on_line = m[c.tri_src], m[c.line_src]
        if d.name in scan.part_marks:  # written by gelshell: the part ids
            part[on_tri] = scan.part_marks[d.name]
            continue
        if marked:  # written by gelshell: the marks say which kinds of set the name holds
            is_tri = d.name in scan.marks["triangle-set"]
            is_edge = d.name in scan.marks["edge-set"]
        else:  # lines -> edge set; triangles (or nothing at all) -> triangle set
            is_edge = bool(on_line.any())
            is_tri = bool(on_tri.any()) or not m.any()
        if is_edge:
            esets[d.name] = c.lines[on_line]
        if is_tri:
            tsets[d.name] = np.nonzero(on_tri)[0]
        if m.any() and not (on_tri.any() or on_line.any()):
            log.info("%s: ELSET %r holds no triangles, quads or lines; ignored", path, d.name)
    mesh = _surface(path, mm.points, c.triangles, vertex_sets=vsets, edge_sets=esets,
                    triangle_sets=tsets, part=part)
    return _Read(mesh, {}, {})


_INP_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_.\-]*\Z")


def _inp_lines(ids: np.ndarray, per_line: int = 16) -> Iterator[str]:
    ids = np.asarray(ids).reshape(-1)
    for i in range(0, len(ids), per_line):
        yield ", ".join(str(int(j)) for j in ids[i:i + per_line]) + "\n"


def _inp_part_sets(mesh: SurfaceMesh) -> dict[str, tuple[int, np.ndarray]]:
    """ELSETs that carry the part ids (none when all are 0): name -> (part id, triangles)."""
    if not np.any(mesh.part):
        return {}
    return {f"GELSHELL_PART_{'M' if k < 0 else ''}{abs(int(k))}":
            (int(k), np.nonzero(mesh.part == k)[0]) for k in np.unique(mesh.part)}


def _check_inp(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    """Abaqus names: valid and distinct without regard to case."""
    _no_fields(".inp", pd, cd)
    elset_names = list(dict.fromkeys([*mesh.triangle_sets, *mesh.edge_sets,
                                      *_inp_part_sets(mesh)]))
    for kind, names in (("element", elset_names), ("node", list(mesh.vertex_sets))):
        seen: dict[str, str] = {}
        for name in names:
            if not _INP_NAME.match(name) or len(name) > 80:
                raise MeshFormatError(f"{path}: set name {name!r} is not a valid Abaqus name "
                                      "(a letter, then letters, digits, '_', '-', '.'; at most "
                                      "80 characters)")
            if name.upper() in seen:
                raise MeshFormatError(f"{path}: {kind} sets {seen[name.upper()]!r} and "
                                      f"{name!r} are the same name in Abaqus (case-insensitive)")
            seen[name.upper()] = name


def _write_inp(path: Path, mesh: SurfaceMesh, pd: dict[str, np.ndarray],
               cd: dict[str, np.ndarray]) -> None:
    from .. import __version__

    elset_names = list(dict.fromkeys([*mesh.triangle_sets, *mesh.edge_sets]))
    part_sets = _inp_part_sets(mesh)
    m = mesh.n_triangles
    allp = [p for p in mesh.edge_sets.values() if len(p)]
    pairs = np.unique(np.concatenate(allp), axis=0) if allp else np.zeros((0, 2), np.int64)
    key = pairs[:, 0] * mesh.n_vertices + pairs[:, 1]
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("*HEADING\n")
        fh.write(f"gelshell {__version__} triangle surface mesh (S3 shells; T3D2 line "
                 "elements only carry edge sets)\n")
        for name in mesh.triangle_sets:
            fh.write(f"** gelshell triangle-set: {name}\n")
        for name in mesh.edge_sets:
            fh.write(f"** gelshell edge-set: {name}\n")
        for name, (k, _) in part_sets.items():
            fh.write(f"** gelshell part-set: {name} = {k}\n")
        fh.write("*NODE\n")
        for i, p in enumerate(np.asarray(mesh.points, np.float64).tolist()):
            fh.write(f"{i + 1}, {p[0]!r}, {p[1]!r}, {p[2]!r}\n")
        fh.write("*ELEMENT, TYPE=S3\n")
        for i, t in enumerate((np.asarray(mesh.triangles) + 1).tolist()):
            fh.write(f"{i + 1}, {t[0]}, {t[1]}, {t[2]}\n")
        if len(pairs):
            fh.write("*ELEMENT, TYPE=T3D2\n")
            for i, e in enumerate((pairs + 1).tolist()):
                fh.write(f"{m + i + 1}, {e[0]}, {e[1]}\n")
        for name in elset_names:
            ids = []
            if name in mesh.triangle_sets:
                ids.append(np.asarray(mesh.triangle_sets[name]) + 1)
            if name in mesh.edge_sets and len(mesh.edge_sets[name]):
                p = mesh.edge_sets[name]
                ids.append(np.sort(np.searchsorted(key, p[:, 0] * mesh.n_vertices + p[:, 1]))
                           + m + 1)
            fh.write(f"*ELSET, ELSET={name}\n")
            fh.writelines(_inp_lines(np.concatenate(ids) if ids else np.zeros(0, np.int64)))
        for name, (_, idx) in part_sets.items():
            fh.write(f"*ELSET, ELSET={name}\n")
            fh.writelines(_inp_lines(idx + 1))
        for name, v in mesh.vertex_sets.items():
            fh.write(f"*NSET, NSET={name}\n")
            fh.writelines(_inp_lines(np.asarray(v) + 1))


register_format(".inp", Format("Abaqus input", _read_inp, _write_inp, _check_inp, True,
                                 False))
