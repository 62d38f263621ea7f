"""The half-turn cut (bcs.HalfTurn, ROTATION stencil slots, tied phase-field vertices).

The capsule's shear quarter (y, z >= 0) is cut at z = 0, where the shear is symmetric under
the half-turn Q = diag(-1, 1, -1) about the y axis, not under a mirror. The quarter's mesh is
node for node the upper half of the half model (both are mirrored copies of one octant
patch), so the reduced problem must reproduce the half model's solution exactly (to the
solver tolerance): displacements, edge angles, energy, reaction and phase field."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gelshell.bcs import Displacement, HalfTurn, Symmetry, build_constraints, tied_vertices
from gelshell.geometry import generate
from gelshell.materials import Hydrogel
from gelshell.mesh import MeshError
from gelshell.shell.model import Section

SIZE, U = 0.14, 0.03
SECTION = Section(0.03, Hydrogel(1.0, 2.17, 1e-3))
AXIS = (0.0, 1.0, 0.0)


@pytest.fixture(scope="module")
def meshes():
    q = generate("capsule-quarter", size=SIZE, load_cap=0.45)
    h = generate("capsule-half", size=SIZE, load_cap=0.45)
    d, to_half = cKDTree(h.points).query(q.points)
    assert d.max() == 0.0  # the quarter's vertices are the half's z >= 0 vertices
    return q, h, to_half


def _quarter_bcs():
    return [Symmetry("sym_y", (0, 1, 0)), HalfTurn("sym_z", AXIS),
            Displacement.prescribed("top", x=U, z=0.0)]


def _half_bcs():
    return [Symmetry("sym_y", (0, 1, 0)), Displacement.prescribed("top", x=U, z=0.0),
            Displacement.prescribed("bottom", x=-U, z=0.0)]


def _edge_index(mesh):
    return {tuple(e): k for k, e in enumerate(mesh.edges.tolist())}


@pytest.fixture(scope="module")
def solutions(meshes):
    from gelshell.problem import solve_static

    q, h, _ = meshes
    return (solve_static(q, SECTION, _quarter_bcs(), lam_end=1.0, n_steps=2),
            solve_static(h, SECTION, _half_bcs(), lam_end=1.0, n_steps=2))


def test_quarter_with_half_turn_cut_is_the_half_model(meshes, solutions):
    q, h, to_half = meshes
    sq, sh = solutions
    # displacements of the shared vertices
    uq, uh = sq.displacements(), sh.displacements()
    scale = np.abs(uh).max()
    assert scale > 0.5 * U
    np.testing.assert_allclose(uq, uh[to_half], rtol=0, atol=1e-8 * scale)
    # edge angles: the same edge may be numbered the other way round in the half
    # (phi enters as sign * phi with sign from the vertex order), so compare sign * phi
    nq, nh = 3 * q.n_vertices, 3 * h.n_vertices
    eh = _edge_index(h)
    a, b = to_half[q.edges[:, 0]], to_half[q.edges[:, 1]]
    idx = np.array([eh[(min(i, j), max(i, j))] for i, j in zip(a.tolist(), b.tolist())])
    flip = np.where(a < b, 1.0, -1.0)
    phi_q, phi_h = sq.u()[nq:], sh.u()[nh:][idx] * flip
    cut = q.edge_set_indices("sym_z")
    assert np.abs(phi_h[cut]).max() > 1e-6  # the cut's directors do tilt
    np.testing.assert_allclose(phi_q, phi_h, rtol=0, atol=1e-8 * np.abs(phi_h).max())
    # energy: the half is the quarter and its half-turn image
    assert sh.strain_energy() == pytest.approx(2.0 * sq.strain_energy(), rel=1e-10)
    # the top cap lies wholly in the quarter, so the reactions are equal; the edge-angle
    # ties with the wrong sign change the reaction by ~1e-7 relative on this mesh
    rq, rh = sq.reaction("top")[0], sh.reaction("top")[0]
    assert rq > 0
    assert rq == pytest.approx(rh, rel=1e-10)


def test_half_turn_constraints(meshes):
    q, _, _ = meshes
    slots, amap = build_constraints(q, _quarter_bcs())
    edges, _, axes, partners = slots
    cut = q.edge_set_indices("sym_z")
    on_cut = np.isin(edges, cut)
    assert on_cut.sum() == len(cut) and (partners[on_cut] >= 0).all()
    assert (partners[~on_cut] == -1).all()  # sym_y stays a mirror
    np.testing.assert_allclose(axes[on_cut], np.tile(AXIS, (len(cut), 1)))
    # a random reduced state satisfies u_w = Q u_v on every pair of the cut
    y = np.random.default_rng(0).normal(size=amap.n_free)
    u = amap.expand(y, 0.7).reshape(-1)[:3 * q.n_vertices].reshape(-1, 3)
    pairs = tied_vertices(q, _quarter_bcs())
    assert len(pairs) == (len(np.unique(q.edges[cut])) - 1) // 2  # one vertex on the axis
    R = np.diag([-1.0, 1.0, -1.0])
    np.testing.assert_allclose(u[pairs[:, 1]], u[pairs[:, 0]] @ R.T, atol=1e-12)
    on_axis = np.setdiff1d(np.unique(q.edges[cut]), pairs.ravel())
    np.testing.assert_array_equal(u[on_axis][:, [0, 2]], 0.0)
    # the vertices on both cuts keep sym_y's u_y = 0 (the redundant relation is dropped)
    both = np.intersect1d(q.vertex_sets["sym_y"], q.vertex_sets["sym_z"])
    assert len(both) == 2
    np.testing.assert_array_equal(u[both, 1], 0.0)


def test_half_turn_needs_a_partner_for_every_cut_vertex(meshes):
    q, _, _ = meshes
    v = int(q.vertex_sets["sym_z"][3])
    pts = q.points.copy()
    pts[v, 0] += 1e-3
    bad = q.replace(points=pts)
    with pytest.raises(MeshError, match=f"vertex {v} .*no partner"):
        build_constraints(bad, _quarter_bcs())
    with pytest.raises(MeshError, match="needs an edge set"):
        build_constraints(q, [HalfTurn("top", AXIS)])


def test_tied_phase_field_is_the_half_models(meshes):
    """p of the quarter with its cut pairs tied equals the half's for a half-turn symmetric
    driving energy; untied (natural boundary on the cut) it does not."""
    from gelshell.phasefield import PhaseField

    q, h, to_half = meshes

    def driving(mesh):  # invariant under (x, y, z) -> (-x, y, -z), not under z -> -z
        c = mesh.points[mesh.triangles].mean(axis=1)
        return 0.02 * np.exp(-((c[:, 0] * c[:, 2] - 0.05) ** 2) / 0.01) * (1 + c[:, 1])

    def solve(mesh, tied):
        pf = PhaseField(mesh, 3e-4, 0.06, 1e-3, 0.03, tied=tied)
        H = pf.nodal_driving(driving(mesh))
        return pf, pf.solve(H), H

    pf_h, p_h, H_h = solve(h, None)
    pf_q, p_q, H_q = solve(q, tied_vertices(q, _quarter_bcs()))
    assert p_h.min() < 0.5  # the driving energy does damage
    err = np.abs(p_q - p_h[to_half]).max()
    assert err < 1e-9
    np.testing.assert_allclose(H_q, H_h[to_half], rtol=1e-12, atol=1e-15)
    assert pf_h.crack_energy(p_h) == pytest.approx(2 * pf_q.crack_energy(p_q), rel=1e-9)
    _, p_free, _ = solve(q, None)
    assert np.abs(p_free - p_h[to_half]).max() > 1e3 * max(err, 1e-12)


def test_tied_pairs_are_checked(meshes):
    from gelshell.phasefield import PhaseField

    q, _, _ = meshes
    with pytest.raises(ValueError, match="disjoint pairs"):
        PhaseField(q, 3e-4, 0.06, 1e-3, 0.03, tied=np.array([[0, 1], [1, 2]]))
    with pytest.raises(MeshError, match="out of range"):
        PhaseField(q, 3e-4, 0.06, 1e-3, 0.03, tied=np.array([[0, q.n_vertices]]))


def test_rotation_slot_ghost_is_the_half_turn_image():
    from gelshell._jax import jax_x64
    from gelshell.shell import kinematics as kin

    jax_x64()
    rng = np.random.default_rng(1)
    q = rng.normal(size=(6, 3))
    a = np.array([1.0, 2.0, 2.0]) / 3.0
    c = np.array([0.5, -1.0, 0.2])
    kind = np.array([3, 0, 3])
    opp = np.asarray(kin.opposite_positions(q, kind, np.tile(c, (3, 1)), np.tile(a, (3, 1))))
    for i in (0, 2):
        x, y = q[3 + i], opp[i]
        # a half-turn about the axis (c, a), checked by its defining properties: the
        # chord x -> Qx is normal to the axis and bisected by it, lengths from c are kept
        assert abs((y - x) @ a) < 1e-13
        mid = 0.5 * (x + y) - c
        np.testing.assert_allclose(mid, (mid @ a) * a, atol=1e-13)  # midpoint on the axis
        np.testing.assert_allclose(np.linalg.norm(y - c), np.linalg.norm(x - c), rtol=1e-13)
        assert np.linalg.norm(y - x) > 1e-3  # not the identity (x is off the axis)
    # twice is the identity
    q2 = q.copy()
    q2[3:] = opp
    back = np.asarray(kin.opposite_positions(q2, kind, np.tile(c, (3, 1)), np.tile(a, (3, 1))))
    np.testing.assert_allclose(back[[0, 2]], q[[3, 5]], atol=1e-13)
    np.testing.assert_allclose(opp[1], q[4])


def test_rotation_slot_neighbour_is_the_half_models_neighbour(meshes):
    """Across each cut edge the quarter's element sees Q X_m; in the half model, where the
    edge is interior, the neighbour's far vertex is at exactly that point."""
    from gelshell.shell.stencil import ROTATION, build_stencils, half_turn

    q, h, to_half = meshes
    slots, _ = build_constraints(q, _quarter_bcs())
    st = build_stencils(q.triangles, q.n_vertices).with_rotation(
        *(a[slots[3] >= 0] for a in (slots[0], slots[3], slots[1], slots[2])))
    cut = q.edge_set_indices("sym_z")
    f, i = st.edge_faces[cut, 0], st.edge_slots[cut, 0]
    assert (st.slot_kind[f, i] == ROTATION).all()
    ghost = half_turn(q.points[st.opposite[f, i]], np.array(AXIS), np.zeros(3))
    sth = build_stencils(h.triangles, h.n_vertices)
    eh = _edge_index(h)
    for k, e in enumerate(cut.tolist()):
        a, b = sorted(to_half[q.edges[e]].tolist())
        he = eh[(a, b)]
        far = [sth.triangles[sth.edge_faces[he, s], sth.edge_slots[he, s]] for s in (0, 1)]
        mine = to_half[q.triangles[f[k], i[k]]]
        other = far[1] if far[0] == mine else far[0]
        np.testing.assert_allclose(ghost[k], h.points[other], atol=1e-12)
    with pytest.raises(ValueError, match="boundary edges"):
        st.with_rotation(np.nonzero(st.edge_faces[:, 1] >= 0)[0][:1], [0], [0, 0, 0], AXIS)


def test_halfturn_config_tolerance_reaches_the_condition(tmp_path):
    """`tol` of a halfturn table is the pairing tolerance (relative to the mesh size): a
    cut vertex moved by 1e-4 fails at the default and passes at 1e-3."""
    from gelshell.config import parse_config

    raw = {"geometry": {"device": "capsule-quarter"}, "parts": [{"thickness": 0.03}],
           "bc": [{"type": "halfturn", "set": "sym_z", "axis": [0, 1, 0], "tol": 1e-3}]}
    cfg = parse_config(raw)
    q = generate("capsule-quarter", size=SIZE, load_cap=0.45)
    pts = q.points.copy()
    pts[int(q.vertex_sets["sym_z"][3]), 0] += 1e-4
    moved = q.replace(points=pts)
    bc = cfg.bcs[0]
    assert bc.tol == 1e-3
    build_constraints(moved, [bc])  # within 1e-3 of the mesh size (2)
    with pytest.raises(MeshError, match="no partner"):
        build_constraints(moved, [HalfTurn("sym_z", AXIS)])
