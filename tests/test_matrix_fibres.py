"""Which longitudinal fibres of the fibred matrix a crack cuts (geometry.matrix.broken_fibres)
and the crack-topology test behind it (phasefield.cracked_apart)."""

from __future__ import annotations

import numpy as np

from gelshell.geometry.matrix import broken_fibres, fibred_matrix
from gelshell.graph import cracked_apart


def test_cracked_apart_on_a_path_graph():
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    p = np.ones(4)
    assert not cracked_apart(edges, p, 0.05, np.array([0]), np.array([3]))
    p[2] = 0.01
    assert cracked_apart(edges, p, 0.05, np.array([0]), np.array([3]))
    assert not cracked_apart(edges, p, 0.05, np.array([0]), np.array([1]))


def test_broken_fibres_counts_each_fibre_on_its_own():
    mesh = fibred_matrix(n_fibres_y=8, size=0.05)
    x, y = mesh.points[:, 0], mesh.points[:, 1]
    p = np.ones(mesh.n_vertices)
    assert broken_fibres(mesh, p) == []
    # a cut across the central fibre 1 (y in [0.3, 0.4]) in an opening's span, x ~ 1.0:
    # the sheet still holds together through the cross fibres, fibre 1 alone is cut
    cut = (np.abs(x - 1.0) < 0.03) & (y > 0.29) & (y < 0.41)
    p[cut] = 0.0
    assert broken_fibres(mesh, p) == [1]
    # a cut across the whole width at the same x cuts all four
    p[np.abs(x - 1.0) < 0.03] = 0.0
    assert broken_fibres(mesh, p) == [0, 1, 2, 3]
