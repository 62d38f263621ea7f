"""The DOF layout (gelshell.dofs): the one definition of where unknowns sit in u."""

import numpy as np

from gelshell.dofs import DofLayout
from gelshell.shell.stencil import build_stencils


def test_layout_indices_and_views():
    d = DofLayout(n_vertices=4, n_edges=5)
    assert d.n_dof == 17 and d.n_displacement == 12
    assert d.vertex(2, 1) == 7 and d.edge(3) == 15
    np.testing.assert_array_equal(d.vertex(np.array([0, 3])), [[0, 1, 2], [9, 10, 11]])
    u = np.arange(17.0)
    np.testing.assert_array_equal(d.displacements(u)[3], [9, 10, 11])
    np.testing.assert_array_equal(d.angles(u), [12, 13, 14, 15, 16])
    back = d.from_displacements(d.displacements(u), d.angles(u))
    np.testing.assert_array_equal(back, u)


def test_stencil_dof_map_uses_the_layout():
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    st = build_stencils(tri, 4)
    d = st.layout
    dm = st.dof_map()
    np.testing.assert_array_equal(dm[:, :3], d.vertex(st.triangles[:, 0]))
    np.testing.assert_array_equal(dm[:, 18:], d.edge(st.tri_edges))
    assert d.n_dof == 3 * 4 + 5
