"""Multi-part models: several surface meshes joined into one, with named pieces and parts.

A device made of several bodies (the heart and the biosensor glued on it,
docs/theory.md#seed-devices) is
analysed as one :class:`~gelshell.mesh.SurfaceMesh` whose pieces share no vertex: the
pieces are coupled only through constraints (a tie, :mod:`gelshell.tie`), never by merging
nodes, so a sensor mesh need not match the heart mesh it sits on.

:func:`join_meshes` takes the pieces by name and returns a :class:`JoinedMesh`:

* vertices and triangles are concatenated in the order given: piece ``k``'s vertex ``i`` is
  vertex ``vertex_offset_k + i`` of the joined mesh (contiguous ranges), the same for
  triangles; edges are renumbered by the joined mesh (lexicographic vertex pairs), and since
  pieces share no vertex an edge belongs to exactly one piece;
* every named set of a piece is kept with the piece's name as prefix: ``"heart/fixed"``,
  ``"sensor/corners"``; a vertex set and a triangle set named by the piece alone
  (``"sensor"``) hold all of its vertices and triangles;
* part ids: with ``keep_parts=True`` (default) each piece keeps its own part ids, offset so
  that they stay distinct (heart parts 0, 1, 2 -> 0, 1, 2; sensor part 0 -> 3), so a piece
  can still carry several materials; with ``keep_parts=False`` piece ``k`` is part ``k``.

Per-part properties (shell section, fracture parameters Gc and l) are given per piece name
and turned into the ``part id -> value`` mappings that :class:`~gelshell.shell.model.
ShellModel` and :class:`~gelshell.phasefield.PhaseField` take by :meth:`JoinedMesh.per_part`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from .mesh import MeshError, SurfaceMesh

__all__ = ["Piece", "JoinedMesh", "join_meshes", "SEPARATOR"]

#: Separator between a piece name and the name of one of its sets.
SEPARATOR = "/"

@dataclass(frozen=True)
class Piece:
    """Where one source mesh lives in the joined mesh.

    ``parts`` maps the source mesh's own part ids to part ids of the joined mesh.
    """

    name: str
    index: int
    vertex_offset: int
    n_vertices: int
    triangle_offset: int
    n_triangles: int
    parts: Mapping[int, int]

    @property
    def vertices(self) -> np.ndarray:
        """(n_vertices,) indices of the piece's vertices in the joined mesh."""
        return np.arange(self.vertex_offset, self.vertex_offset + self.n_vertices)

    @property
    def triangles(self) -> np.ndarray:
        """(n_triangles,) indices of the piece's triangles in the joined mesh."""
        return np.arange(self.triangle_offset, self.triangle_offset + self.n_triangles)

    @property
    def vertex_slice(self) -> slice:
        return slice(self.vertex_offset, self.vertex_offset + self.n_vertices)

    @property
    def triangle_slice(self) -> slice:
        return slice(self.triangle_offset, self.triangle_offset + self.n_triangles)


@dataclass(frozen=True, eq=False)
class JoinedMesh:
    """A joined :class:`SurfaceMesh` and the pieces it was made of (in order)."""

    mesh: SurfaceMesh
    pieces: Mapping[str, Piece]

    def piece(self, name: str) -> Piece:
        if name not in self.pieces:
            raise KeyError(f"no piece named {name!r}; pieces: {', '.join(self.pieces)}")
        return self.pieces[name]

    def part_ids(self, name: str) -> list[int]:
        """Part ids (in the joined mesh) of the piece ``name``."""
        return sorted(set(self.piece(name).parts.values()))

    def part_id(self, name: str, own_part: int = 0) -> int:
        """Joined part id of part ``own_part`` of the piece ``name``."""
        pc = self.piece(name)
        if int(own_part) not in pc.parts:
            raise KeyError(f"piece {name!r} has no part {own_part}; "
                           f"its parts: {sorted(pc.parts)}")
        return pc.parts[int(own_part)]

    def locate_vertex(self, v: int) -> tuple[str, int]:
        """(piece name, index in the piece's own mesh) of joined vertex ``v``."""
        for pc in self.pieces.values():
            if pc.vertex_offset <= v < pc.vertex_offset + pc.n_vertices:
                return pc.name, int(v - pc.vertex_offset)
        raise IndexError(f"vertex {v} is not in the joined mesh ({self.mesh.n_vertices})")

    def per_part(self, values: Mapping[str, Any], required: bool = True) -> dict[int, Any]:
        """``part id -> value`` from ``piece name -> value``.

        A value is either one object for all parts of the piece (a Section, fracture
        parameters, None) or a mapping ``own part id -> object`` for a piece with several
        parts. With ``required`` every part must get a value (KeyError naming it).
        """
        unknown = [k for k in values if k not in self.pieces]
        if unknown:
            raise KeyError(f"no piece named {unknown[0]!r}; pieces: {', '.join(self.pieces)}")
        out: dict[int, Any] = {}
        for name, pc in self.pieces.items():
            if name not in values:
                if required:
                    raise KeyError(f"no value given for piece {name!r} "
                                   f"(parts {sorted(pc.parts.values())})")
                continue
            val = values[name]
            if isinstance(val, Mapping):
                bad = [k for k in val if int(k) not in pc.parts]
                if bad:
                    raise KeyError(f"piece {name!r} has no part {bad[0]}; "
                                   f"its parts: {sorted(pc.parts)}")
                for own, pid in pc.parts.items():
                    if own in val:
                        out[pid] = val[own]
                    elif required:
                        raise KeyError(f"no value given for part {own} of piece {name!r}")
            else:
                for pid in pc.parts.values():
                    out[pid] = val
        return out

    def split(self, field: np.ndarray, name: str, on: str = "vertices") -> np.ndarray:
        """The rows of a joined per-vertex (n, ...) or per-triangle (m, ...) field that
        belong to piece ``name``, in the piece's own numbering."""
        if on not in ("vertices", "triangles"):
            raise ValueError(f"on must be 'vertices' or 'triangles', got {on!r}")
        pc = self.piece(name)
        sl = pc.vertex_slice if on == "vertices" else pc.triangle_slice
        return np.asarray(field)[sl]


def _pairs(meshes: Mapping[str, SurfaceMesh] | Iterable[tuple[str, SurfaceMesh]]
           ) -> list[tuple[str, SurfaceMesh]]:
    items = list(meshes.items()) if isinstance(meshes, Mapping) else list(meshes)
    if not items:
        raise ValueError("join_meshes needs at least one mesh")
    seen: set[str] = set()
    for name, m in items:
        if not isinstance(name, str) or not name or SEPARATOR in name:
            raise ValueError(f"piece name must be a non-empty string without "
                             f"{SEPARATOR!r}, got {name!r}")
        if name in seen:
            raise ValueError(f"piece name {name!r} is given twice")
        if not isinstance(m, SurfaceMesh):
            raise TypeError(f"piece {name!r}: expected a SurfaceMesh, got {type(m).__name__}")
        seen.add(name)
    return items


def join_meshes(meshes: Mapping[str, SurfaceMesh] | Iterable[tuple[str, SurfaceMesh]],
                keep_parts: bool = True) -> JoinedMesh:
    """Join named meshes into one mesh with disjoint vertex numbering (see module doc).

    Parameters
    ----------
    meshes : ``name -> SurfaceMesh`` (order kept) or ``(name, mesh)`` pairs.
    keep_parts : keep each mesh's part ids (offset to stay distinct) or one part per mesh.
    """
    items = _pairs(meshes)
    pts, tris, parts = [], [], []
    vsets: dict[str, np.ndarray] = {}
    esets: dict[str, np.ndarray] = {}
    tsets: dict[str, np.ndarray] = {}
    pieces: dict[str, Piece] = {}
    v_off = t_off = p_off = 0
    for k, (name, m) in enumerate(items):
        own = sorted(int(p) for p in np.unique(m.part))
        if own and own[0] < 0:
            raise MeshError(f"piece {name!r} has a negative part id {own[0]}")
        if keep_parts:
            pmap = {p: p_off + p for p in own}
            new_part = m.part + p_off
            p_off += (max(own) + 1) if own else 0
        else:
            pmap = {p: k for p in own}
            new_part = np.full(m.n_triangles, k, np.int64)
        pts.append(m.points)
        tris.append(m.triangles + v_off)
        parts.append(new_part)
        vsets[name] = np.arange(v_off, v_off + m.n_vertices)
        tsets[name] = np.arange(t_off, t_off + m.n_triangles)
        for s, idx in m.vertex_sets.items():
            vsets[f"{name}{SEPARATOR}{s}"] = idx + v_off
        for s, pairs in m.edge_sets.items():
            esets[f"{name}{SEPARATOR}{s}"] = pairs + v_off
        for s, idx in m.triangle_sets.items():
            tsets[f"{name}{SEPARATOR}{s}"] = idx + t_off
        pieces[name] = Piece(name, k, v_off, m.n_vertices, t_off, m.n_triangles, pmap)
        v_off += m.n_vertices
        t_off += m.n_triangles
    mesh = SurfaceMesh(np.concatenate(pts), np.concatenate(tris), vertex_sets=vsets,
                       edge_sets=esets, triangle_sets=tsets, part=np.concatenate(parts))
    return JoinedMesh(mesh, pieces)
