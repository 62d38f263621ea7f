"""Vertex pairing under a half-turn (180-degree rotation about an axis): the geometry of the
exact shear cut of the capsule's quarter model (:func:`gelshell.geometry.capsule.shear_pairs`)
and of the shell's rotation-partner stencils (:func:`gelshell.shell.stencil.rotation_partners`).
Plain numpy on positions; depends on nothing else in gelshell.
"""

from __future__ import annotations

import numpy as np

__all__ = ["half_turn", "half_turn_partners"]


def half_turn(x: np.ndarray, axis: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Q x (..., 3): the 180-degree rotation about the axis through ``point`` along the unit
    ``axis``, Q x = c + (2 a a^T - I)(x - c)."""
    d = np.asarray(x, float) - point
    return point + 2.0 * (d @ axis)[..., None] * axis - d


def half_turn_partners(positions: np.ndarray, verts: np.ndarray, axis: np.ndarray,
                       point: np.ndarray, tol: float) -> np.ndarray:
    """(k,) for each of the vertices ``verts`` (k,) the one of them at its half-turn image
    (within the absolute distance ``tol``; a vertex on the axis is its own partner).
    positions (n, 3). ValueError naming the first vertex without a partner."""
    x = np.asarray(positions, float)[verts]
    img = half_turn(x, axis, point)
    d = np.linalg.norm(x[None, :, :] - img[:, None, :], axis=2)  # (k, k) |x_b - Q x_a|
    near = np.argmin(d, axis=1)
    bad = d[np.arange(len(verts)), near] > tol
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"vertex {int(verts[k])} at {x[k].tolist()} on the cut has no "
                         f"partner at its half-turn image {img[k].tolist()}")
    return np.asarray(verts)[near]
