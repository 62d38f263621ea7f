"""Simple structured meshes built without gmsh: the flat rectangle of the verification
cases, the calibration strip and the tests."""

from __future__ import annotations

import numpy as np

from ..mesh import SurfaceMesh

__all__ = ["rectangle"]


def rectangle(nx: int, ny: int, lx: float, ly: float, jitter: float = 0.0,
              seed: int = 0) -> SurfaceMesh:
    """Structured triangulation of [0, lx] x [0, ly] (z = 0) with edge sets left/right/
    bottom/top (and vertex sets of the same names), optional interior jitter."""
    x, y = np.meshgrid(np.linspace(0, lx, nx + 1), np.linspace(0, ly, ny + 1), indexing="ij")
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    if jitter:
        rng = np.random.default_rng(seed)
        inner = ((x > 0) & (x < lx) & (y > 0) & (y < ly)).ravel()
        p[inner, :2] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) * [lx / nx, ly / ny]
    idx = np.arange(p.shape[0]).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])

    def chain(v: np.ndarray) -> np.ndarray:
        return np.column_stack([v[:-1], v[1:]])

    edges = {"left": chain(idx[0, :]), "right": chain(idx[-1, :]),
             "bottom": chain(idx[:, 0]), "top": chain(idx[:, -1])}
    verts = {k: np.unique(v) for k, v in edges.items()}
    verts["all"] = np.arange(p.shape[0])
    verts["corner"] = np.array([idx[0, 0]])
    return SurfaceMesh(p, tri, vertex_sets=verts, edge_sets=edges)
