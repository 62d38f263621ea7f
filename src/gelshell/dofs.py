"""The DOF layout of a shell: where each unknown sits in the full DOF vector.

The discrete Kirchhoff-Love shell (docs/shell.md) has three displacement components per
vertex and one rotation angle per edge. The full vector ``u`` (n_dof,) =
(3 n_vertices + n_edges,) holds vertex v's displacement component c (0, 1, 2 = x, y, z) at
``3 v + c`` and the angle of edge e (edge numbering of :class:`gelshell.mesh.SurfaceMesh`)
at ``3 n_vertices + e``. :class:`DofLayout` is the one place that knows this; everything
that indexes ``u``, a residual or a constraint asks it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DofLayout"]


@dataclass(frozen=True)
class DofLayout:
    """Vertex displacements first (3 per vertex, interleaved x, y, z), then edge angles."""

    n_vertices: int
    n_edges: int

    @classmethod
    def of(cls, mesh: Any) -> "DofLayout":
        """The layout of a :class:`~gelshell.mesh.SurfaceMesh` (anything with
        ``n_vertices`` and ``n_edges``)."""
        return cls(int(mesh.n_vertices), int(mesh.n_edges))

    @property
    def n_dof(self) -> int:
        """3 per vertex + 1 per edge."""
        return 3 * self.n_vertices + self.n_edges

    @property
    def n_displacement(self) -> int:
        """Number of displacement DOFs (3 n_vertices): they come first in ``u``."""
        return 3 * self.n_vertices

    @staticmethod
    def vertex(v: Any, c: Any = None) -> Any:
        """DOF index of component c of vertex v (ints or arrays, broadcast); with c None,
        the (..., 3) indices of all three components. (The vertex part does not depend on
        the mesh size, so this is also ``DofLayout.vertex(v, c)``.)"""
        v = np.asarray(v)
        if c is None:
            return 3 * v[..., None] + np.arange(3)
        out = 3 * v + np.asarray(c)
        return int(out) if out.ndim == 0 else out

    def edge(self, e: Any) -> Any:
        """DOF index of the angle of edge e (int or array)."""
        out = 3 * self.n_vertices + np.asarray(e)
        return int(out) if out.ndim == 0 else out

    def displacements(self, u: np.ndarray) -> np.ndarray:
        """(n_vertices, 3) vertex part of a full vector u (n_dof,) (a view)."""
        return np.asarray(u)[:3 * self.n_vertices].reshape(-1, 3)

    def angles(self, u: np.ndarray) -> np.ndarray:
        """(n_edges,) edge-angle part of a full vector u (n_dof,) (a view)."""
        return np.asarray(u)[3 * self.n_vertices:]

    def from_displacements(self, d: np.ndarray, angles: np.ndarray | None = None
                           ) -> np.ndarray:
        """Full vector (n_dof,) from vertex vectors d (n_vertices, 3) and edge angles
        (n_edges,) (zero if None)."""
        out = np.zeros(self.n_dof)
        out[:3 * self.n_vertices] = np.asarray(d, float).reshape(-1)
        if angles is not None:
            out[3 * self.n_vertices:] = angles
        return out
