"""``type = "field"``: per-vertex displacements read from a data file, scaled by the load
factor (measured motion, e.g. a heart's end-diastole to end-systole displacements).

The values are one displacement vector per vertex of the mesh they are given on:

* ``.npy``: an array (n, 3);
* ``.csv``: n rows of three numbers ``ux, uy, uz`` (a first row that is not numbers, a
  header, is skipped);
* ``.vtu`` / ``.vtk``: the point array ``array`` (default: the file's only (n, 3) point
  array) on the file's own mesh.

Which mesh: a .vtu/.vtk carries its own; for .npy/.csv it is the run's mesh unless ``on``
names a mesh file (any format :func:`gelshell.io.read_mesh` reads) whose vertices the rows
follow (not an .stl: it stores triangle corners, so its vertex order is not the
rows'). When the values' mesh is not the run's mesh (a different vertex count or different
coordinates), each vertex of ``set`` takes the displacement at its closest point on the
values' mesh, interpolated barycentrically on the closest triangle
(:func:`gelshell.projection.project_points`); why closest point and not nearest vertex: a
coarser or differently triangulated mesh of the same surface then gives a field that is
continuous and linear-exact, and a vertex that is also a vertex of the data mesh takes its
value exactly. A vertex farther than ``tol`` (relative to the data mesh's size) from it is an
error naming the vertex: the data are then of another surface.

The prescribed displacement is ``u_v = lam * scale * U_v`` in the components ``components``
(the others free): an affine function of the load factor like every other condition
(:mod:`gelshell.constraints`). A sequence of frames (a cardiac cycle: ``file`` a list of
files, or a .npy of shape (K, n, 3)) with their load factors ``at`` (increasing, > 0) is
followed piecewise linearly in the load factor: 0 at lam = 0, ``scale * U_k`` at
``lam = at[k]``, linear between, the last frame held beyond (the constraint map's
piecewise-linear part, :meth:`gelshell.constraints.ConstraintBuilder.fix_path`). Why in
the load factor and not in a time: the solver follows one load parameter, and every
other condition scales with it; a cycle is then one run from 0 to ``at[-1]``. Relative
file names are relative to the configuration file
(:meth:`DisplacementField.relative_to`, called by :func:`gelshell.config.parse_config`).
The force monitor of a run driven only by fields (:class:`gelshell.fracture.FractureModel`)
is the field's set, along each vertex's own prescribed direction ``U_v / |U_v|``, its
displacement the mean over the vertices that move.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from ..mesh import MeshError, SurfaceMesh
from ..schema import ConfigError, _num, _str, config_relative
from .base import BoundaryCondition, ConstraintContext

__all__ = ["DisplacementField", "read_field", "read_frames", "field_on_vertices"]

log = logging.getLogger(__name__)

#: file extensions that hold a mesh with point data
_MESH_DATA = (".vtu", ".vtk")


def read_field(path: str | Path, array: str | None = None
               ) -> tuple[np.ndarray, SurfaceMesh | None]:
    """(values (n, 3), the mesh they are on or None) of a displacement file (module
    docstring); MeshError (one line, naming the file) for a bad file."""
    p = Path(path)
    ext = p.suffix.lower()
    if not p.is_file():
        raise MeshError(f"{p}: no such displacement file")
    mesh = None
    if ext == ".npy":
        values = _load_npy(p)
    elif ext == ".csv":
        values = _read_csv(p)
    elif ext in _MESH_DATA:
        from ..io import read_mesh_with_data

        mesh, point_data, _ = read_mesh_with_data(p)
        vectors = {k: v for k, v in point_data.items() if np.ndim(v) == 2 and v.shape[1] == 3}
        if array is None:
            if len(vectors) != 1:
                raise MeshError(f"{p}: give `array`, the point array of displacements "
                                f"(the file has (n, 3) arrays: "
                                f"{', '.join(sorted(vectors)) or 'none'})")
            array = next(iter(vectors))
        if array not in vectors:
            raise MeshError(f"{p}: no (n, 3) point array {array!r} (it has: "
                            f"{', '.join(sorted(vectors)) or 'none'})")
        values = vectors[array]
    else:
        raise MeshError(f"{p}: a displacement field must be .npy, .csv, .vtu or .vtk")
    return _checked(p, values), mesh


def read_frames(files: str | Sequence[str], array: str | None = None
                ) -> tuple[np.ndarray, SurfaceMesh | None]:
    """(frames (K, n, 3), the mesh they are on or None) of one file or a list of files
    (module docstring: a .npy (K, n, 3) holds K frames); every frame on the same mesh."""
    names = [files] if isinstance(files, str) else list(files)
    frames, mesh = [], None
    for name in names:
        if Path(name).suffix.lower() == ".npy":  # (n, 3), or (K, n, 3): K frames
            stack = _load_npy(Path(name))
            frames += [_checked(Path(name), f) for f in (stack if stack.ndim == 3 else [stack])]
            continue
        values, m = read_field(name, array)
        if mesh is not None and m is not None and m.n_vertices != mesh.n_vertices:
            raise MeshError(f"{name}: its mesh has {m.n_vertices} vertices, the first "
                            f"frame's {mesh.n_vertices}: every frame must be on one mesh")
        mesh = mesh or m
        frames.append(values)
    lengths = sorted({len(f) for f in frames})
    if len(lengths) > 1:
        raise MeshError(f"{names[0]}: the frames have different numbers of rows "
                        f"({', '.join(map(str, lengths))})")
    return np.stack(frames), mesh


def _load_npy(p: Path) -> np.ndarray:
    """The array of a .npy file; MeshError (one line, naming the file) when it is missing
    or not a plain numeric array (an object array would need pickle, which a data file
    must not run)."""
    if not p.is_file():
        raise MeshError(f"{p}: no such displacement file")
    try:
        return np.load(p, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise MeshError(f"{p}: not a numeric .npy array ({exc})") from None


def _checked(p: Path, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, float)
    if values.ndim != 2 or values.shape[1] != 3:
        raise MeshError(f"{p}: displacements must be an (n, 3) array, got shape "
                        f"{values.shape}")
    if not np.isfinite(values).all():
        row = int(np.nonzero(~np.isfinite(values).all(axis=1))[0][0])
        raise MeshError(f"{p}: row {row} of the displacements is not finite")
    return values


def _read_csv(p: Path) -> np.ndarray:
    lines = [ln for ln in p.read_text().splitlines() if ln.strip()]
    rows = []
    for i, ln in enumerate(lines):
        cells = [c for c in re.split(r"[,;\s]+", ln.strip()) if c]
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            if i == 0:  # a header
                continue
            raise MeshError(f"{p}: line {i + 1} is not three numbers: "
                            f"{ln.strip()!r}") from None
        if len(rows[-1]) != 3:
            raise MeshError(f"{p}: line {i + 1} has {len(rows[-1])} numbers, not 3 "
                            f"(ux, uy, uz)")
    return np.array(rows, float).reshape(-1, 3)


def field_on_vertices(points: np.ndarray, values: np.ndarray, source: SurfaceMesh,
                      tol: float, what: str) -> np.ndarray:
    """(k, d) values at ``points`` (k, 3) of a field ``values`` (n, d) on the vertices of
    ``source``: at each point's closest point on ``source``, barycentric on its triangle
    (module docstring); MeshError naming the point when it is farther than ``tol`` times
    the source's size from the source."""
    from ..projection import project_points

    tri, w, _, dist = project_points(points, source.points, source.triangles)
    size = float(np.ptp(source.points, axis=0).max()) or 1.0
    if len(dist) and dist.max() > tol * size:
        i = int(np.argmax(dist))
        raise MeshError(f"{what}: the point ({', '.join(f'{x:.6g}' for x in points[i])}) is "
                        f"{dist[i]:.3g} from the displacement data's mesh (tolerance "
                        f"{tol * size:.3g} = tol {tol:g} x its size {size:.4g}): is it a "
                        f"mesh of the same surface?")
    return np.einsum("kj,kjc->kc", w, np.asarray(values)[source.triangles[tri]])


def _same_vertices(a: np.ndarray, b: np.ndarray) -> bool:
    scale = float(np.abs(a).max(initial=0.0)) or 1.0
    return a.shape == b.shape and bool(np.abs(a - b).max(initial=0.0) <= 1e-12 * scale)


@dataclass(frozen=True)
class DisplacementField(BoundaryCondition):
    """u_v = lam * scale * U_v on the vertices of ``set`` (components ``components``), U
    read from ``file`` (module docstring). ``on``: the mesh file the rows of a .npy/.csv
    follow (None: the run's mesh); ``array``: the point array of a .vtu/.vtk; ``tol``:
    how far (relative to the data mesh's size) a vertex may lie from the data's surface."""

    config_keys: ClassVar[dict[str, tuple[set[str], set[str]]]] = {
        "field": ({"type", "set", "file", "on", "array", "components", "scale", "tol",
                   "at"}, {"set", "file"})}

    set: str
    file: str | tuple[str, ...]  # one file, or the frames' files
    on: str | None = None
    array: str | None = None
    components: str = "xyz"
    scale: float = 1.0
    tol: float = 1e-3
    at: tuple[float, ...] | None = None  # the frames' load factors (None: u = lam U)
    #: the last (mesh, frames(mesh)): the model build asks for them up to three times
    #: (the constraints, whether it moves, the monitor's directions); no part of the
    #: condition's value (not compared, hashed, printed, copied by ``replace``, pickled
    #: or copied: :meth:`__getstate__`)
    _read: list[tuple[SurfaceMesh, tuple[np.ndarray, np.ndarray]]] = field(
        default_factory=list, init=False, repr=False, compare=False, hash=False)

    def __getstate__(self) -> dict[str, Any]:
        """The condition's value without the cache of :meth:`frames`, for pickle and copy.

        Why: the cache holds the mesh it was read for (keyed by identity) and every frame
        on it. A condition pickled alone (a process pool, a user's script) or deep-copied
        would carry a copy of that mesh, which no caller holds, so the cache could never
        be hit there: dead weight (measured ~1 MB per condition at 10k mesh vertices
        against 181 bytes for the condition itself). Pickled together with its
        mesh (a whole model) the cache would still be valid; without it that side reads
        the files once more, the cost of a fresh condition. A shallow copy would share
        the cache list with the original."""
        return {k: v for k, v in self.__dict__.items() if k != "_read"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_read", [])  # frozen: set as the dataclass's __init__ does

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "DisplacementField":
        kw: dict[str, Any] = {k: _str(f"{path}.{k}", table[k])
                              for k in ("set", "on", "array") if k in table}
        f = table["file"]
        if isinstance(f, list):
            if not f:
                raise ConfigError(f"{path}.file = []: give a file or a list of files")
            kw["file"] = tuple(_str(f"{path}.file[{j}]", x) for j, x in enumerate(f))
        else:
            kw["file"] = _str(f"{path}.file", f)
        if "at" in table:
            at = table["at"]
            if not isinstance(at, list) or not at:
                raise ConfigError(f"{path}.at = {at!r}: must be a list of load factors")
            kw["at"] = tuple(_num(f"{path}.at[{j}]", x, gt=0) for j, x in enumerate(at))
            if any(b <= a for a, b in zip(kw["at"], kw["at"][1:])):
                raise ConfigError(f"{path}.at = {list(kw['at'])}: must increase")
        elif isinstance(kw["file"], tuple) and len(kw["file"]) > 1:
            raise ConfigError(f"{path}: a sequence of frames needs 'at', the load factor "
                              f"of each")
        files = kw["file"] if isinstance(kw["file"], tuple) else (kw["file"],)
        if "components" in table:
            comp = _str(f"{path}.components", table["components"])
            if not re.fullmatch(r"[xyz]{1,3}", comp) or len(set(comp)) != len(comp):
                raise ConfigError(f"{path}.components = {comp!r}: must be letters of 'xyz'")
            kw["components"] = comp
        if "scale" in table:
            kw["scale"] = _num(f"{path}.scale", table["scale"])
        if "tol" in table:
            kw["tol"] = _num(f"{path}.tol", table["tol"], gt=0)
        exts = {Path(x).suffix.lower() for x in files}
        for x in files:
            if Path(x).suffix.lower() not in (".npy", ".csv", *_MESH_DATA):
                raise ConfigError(f"{path}.file = {x!r}: must be a .npy, .csv, .vtu or "
                                  f".vtk file")
        if len(exts) > 1:
            raise ConfigError(f"{path}.file: the frames' files must be of one format")
        ext = exts.pop()
        if ext in _MESH_DATA and "on" in kw:
            raise ConfigError(f"{path}.on: a {ext} file carries its own mesh; `on` is for "
                              f".npy and .csv values")
        if Path(kw.get("on", "")).suffix.lower() == ".stl":
            raise ConfigError(f"{path}.on = {kw['on']!r}: an .stl file does not keep its "
                              f"vertex order (the rows could not be matched); give the mesh "
                              f"as .obj, .ply, .vtu, .msh or .inp")
        if ext not in _MESH_DATA and "array" in kw:
            raise ConfigError(f"{path}.array: only for a .vtu or .vtk file")
        return cls(**kw)

    def to_config(self) -> dict[str, Any]:
        out = {"type": self.type, "set": self.set,
               "file": list(self.file) if isinstance(self.file, tuple) else self.file,
               "on": self.on, "array": self.array, "components": self.components,
               "scale": self.scale, "tol": self.tol,
               "at": list(self.at) if self.at is not None else None}
        return {k: v for k, v in out.items() if v is not None}

    def relative_to(self, folder: str | Path) -> "DisplacementField":
        """The condition with its relative file names made absolute, relative to
        ``folder`` (the configuration file's; :func:`gelshell.schema.config_relative`)."""
        files = tuple(config_relative(x, folder) for x in self.file) \
            if isinstance(self.file, tuple) else config_relative(self.file, folder)
        on = None if self.on is None else config_relative(self.on, folder)
        return replace(self, file=files, on=on)

    def values(self, mesh: SurfaceMesh) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (k,) of ``set``, U (k, 3) there, before ``scale``): the frame of the
        largest displacement (the only one without ``at``)."""
        verts, frames = self.frames(mesh)
        return verts, frames[int(np.argmax(np.abs(frames).reshape(len(frames), -1)
                                           .max(axis=1)))]

    def frames(self, mesh: SurfaceMesh) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (k,) of ``set``, the frames (K, k, 3) there, before ``scale``), both
        read-only. The files are read once per mesh: a second call with the same mesh
        object returns the first call's arrays (why: the model build needs them three
        times, and a field of many frames or on another mesh is costly to read and
        interpolate)."""
        if self._read and self._read[0][0] is mesh:
            return self._read[0][1]
        verts, frames = self._frames(mesh)
        verts, frames = np.array(verts), np.array(frames)  # own copies, made read-only
        verts.flags.writeable = frames.flags.writeable = False
        self._read[:] = [(mesh, (verts, frames))]
        return verts, frames

    def _frames(self, mesh: SurfaceMesh) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`frames`, read from the files."""
        verts = mesh.vertex_set(self.set)
        stack, source = read_frames(self.file, self.array)
        what = f"displacement field {self.file!r} on {self.set!r}"
        if self.at is not None and len(self.at) != len(stack):
            raise MeshError(f"{what}: {len(stack)} frames but {len(self.at)} load factors "
                            f"in 'at'")
        if self.at is None and len(stack) > 1:
            raise MeshError(f"{what}: {len(stack)} frames: give 'at', the load factor of "
                            f"each")
        values = np.moveaxis(stack, 0, 1)  # (n, K, 3): rows follow the vertices
        if source is None and self.on is not None:
            from ..io import read_mesh

            source = read_mesh(self.on)
        if source is None:
            if len(values) != mesh.n_vertices:
                raise MeshError(f"{what}: {len(values)} rows for a mesh of "
                                f"{mesh.n_vertices} vertices (give `on`, the mesh the rows "
                                f"belong to)")
            return verts, np.moveaxis(values[verts], 1, 0)
        if len(values) != source.n_vertices:
            raise MeshError(f"{what}: {len(values)} rows for a data mesh of "
                            f"{source.n_vertices} vertices")
        if _same_vertices(source.points, mesh.points):
            return verts, np.moveaxis(values[verts], 1, 0)
        flat = values.reshape(len(values), -1)  # every frame interpolated at once
        out = field_on_vertices(mesh.points[verts], flat, source, self.tol, what)
        log.info("%s: interpolated from a mesh of %d vertices onto %d vertices", what,
                 source.n_vertices, len(verts))
        return verts, np.moveaxis(out.reshape(len(verts), -1, 3), 1, 0)

    def moves(self, mesh: SurfaceMesh) -> bool:
        """True when it prescribes a non-zero displacement somewhere (a field of zeros
        holds its set, as a fixed condition does)."""
        _, U = self.values(mesh)
        cols = ["xyz".index(c) for c in self.components]
        return bool(self.scale != 0 and np.any(U[:, cols]))

    def apply(self, ctx: ConstraintContext) -> None:
        verts, frames = self.frames(ctx.mesh)
        what = f"displacement field on {self.set!r}"
        for c, name in enumerate("xyz"):
            if name not in self.components:
                continue
            dofs = ctx.dofs.vertex(verts, c)
            if self.at is None:
                ctx.builder.fix(dofs, value=0.0, scaled=self.scale * frames[0, :, c],
                                what=what)
            else:
                ctx.builder.fix_path(dofs, np.asarray(self.at), self.scale * frames[:, :, c],
                                     what=what)
