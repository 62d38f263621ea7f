"""Graph queries on mesh connectivity: connected components over an edge list, and whether
a crack separates two vertex groups.

Pure functions of index arrays (numpy and scipy.sparse.csgraph only): the vertices (or
triangles) are the nodes, an (k, 2) array of index pairs the undirected edges. They serve
the mesh's own topology (:attr:`gelshell.mesh.SurfaceMesh.components`), the fracture
model's stop rule and the fibred matrix's broken-fibre count.
"""

from __future__ import annotations

import numpy as np

__all__ = ["component_labels", "cracked_apart"]


def component_labels(n: int, edges: np.ndarray) -> np.ndarray:
    """(n,) connected-component label of each of n nodes joined by ``edges`` (k, 2)
    (undirected; labels 0, 1, ... in the order scipy's ``connected_components`` gives)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.asarray(edges)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    return lab


def cracked_apart(edges: np.ndarray, p: np.ndarray, threshold: float, a: np.ndarray,
                  b: np.ndarray) -> bool:
    """True when no path of uncracked vertices (p >= threshold) along ``edges`` (k, 2)
    joins a vertex of ``a`` to one of ``b`` (index arrays): the crack separates them."""
    ok = np.asarray(p) >= threshold
    e = np.asarray(edges)
    e = e[ok[e[:, 0]] & ok[e[:, 1]]]
    lab = component_labels(len(ok), e)
    a, b = np.asarray(a), np.asarray(b)
    return not (set(lab[a[ok[a]]].tolist()) & set(lab[b[ok[b]]].tolist()))
