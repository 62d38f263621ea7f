"""Cached-pattern assembly equals naive COO assembly; the affine constraint map."""

import numpy as np
import pytest
import scipy.sparse as sp

from gelshell.assembly import SparsePattern, assemble_vector, product_map
from gelshell.constraints import ConstraintBuilder, ConstraintError


def test_pattern_assembly_matches_coo():
    rng = np.random.default_rng(0)
    n, m, k = 40, 25, 6
    dofs = np.array([rng.choice(n, k, replace=False) for _ in range(m)])
    dofs[3, 1] = dofs[3, 0]  # repeated DOF inside one element must add up too
    ke = rng.normal(size=(m, k, k))
    pat = SparsePattern.from_dofs(dofs, n)
    rows = np.repeat(dofs, k, axis=1).ravel()
    cols = np.tile(dofs, (1, k)).ravel()
    ref = sp.coo_matrix((ke.ravel(), (rows, cols)), shape=(n, n)).toarray()
    np.testing.assert_allclose(pat.matrix(ke).toarray(), ref, atol=1e-13)
    A = pat.matrix(ke)
    assert A.has_sorted_indices or (np.diff(A.indices[A.indptr[0]:A.indptr[1]]) > 0).all()
    fe = rng.normal(size=(m, k))
    ref_v = np.zeros(n)
    np.add.at(ref_v, dofs.ravel(), fe.ravel())
    np.testing.assert_allclose(assemble_vector(dofs, fe, n), ref_v, atol=1e-13)


def test_product_map_gives_the_sparse_product_for_any_values():
    """product_map's M @ v equals SciPy's L V R for random values of a fixed structure
    with repeated positions (summed), and keeps entries whose values are 0."""
    rng = np.random.default_rng(2)
    L = sp.random(7, 9, 0.3, random_state=1, format="csr")
    R = sp.random(6, 5, 0.4, random_state=2, format="csr")
    rows, cols = rng.integers(0, 9, 25), rng.integers(0, 6, 25)
    rows[1], cols[1] = rows[0], cols[0]  # a repeated position
    r, c, M = product_map(L, rows, cols, R)
    assert np.all(np.diff(r * 5 + c) > 0)  # unique, row-major
    for v in (rng.normal(size=25), np.zeros(25)):
        out = np.zeros((7, 5))
        out[r, c] = M @ v
        ref = (L @ sp.csr_matrix((v, (rows, cols)), shape=(9, 6)) @ R).toarray()
        assert np.abs(out - ref).max() <= 1e-14 * max(np.abs(ref).max(), 1.0)
    # the structure: every position any values could reach
    ones = (abs(L) @ sp.csr_matrix((np.ones(25), (rows, cols)), shape=(9, 6)) @ abs(R))
    assert len(r) == ones.nnz


def test_affine_map_fix_relate_and_chain():
    b = ConstraintBuilder(6)
    b.fix([0], value=1.0, scaled=2.0)          # u0 = 1 + 2 lam
    b.relate(1, [2, 3], [0.5, 0.5])            # u1 = (u2 + u3)/2
    b.relate(4, [1, 0], [2.0, 1.0])            # u4 = 2 u1 + u0 (chain through u1 and u0)
    amap = b.build()
    np.testing.assert_array_equal(amap.free, [2, 3, 5])
    y = np.array([1.0, 3.0, 7.0])
    u = amap.expand(y, lam=0.5)
    np.testing.assert_allclose(u, [2.0, 2.0, 1.0, 3.0, 6.0, 7.0])
    # reduced energy gradient: d/dy (1/2 u.u) = T^T u
    np.testing.assert_allclose(amap.reduce_vector(u), amap.T.T @ u)
    K = sp.identity(6, format="csr")
    np.testing.assert_allclose(amap.reduce_matrix(K).toarray(), (amap.T.T @ amap.T).toarray())
    assert not amap.is_selection


def test_conflicts_and_cycles_are_errors():
    b = ConstraintBuilder(3)
    b.fix([0], 0.0, what="left edge")
    b.fix([0], 0.0, what="bottom edge")        # same value twice: harmless
    with pytest.raises(ConstraintError, match="DOF 0 is constrained twice.*left edge"):
        b.fix([0], 1.0, what="top")
    c = ConstraintBuilder(3)
    c.relate(0, [1], [1.0])
    c.relate(1, [0], [1.0])
    with pytest.raises(ConstraintError, match="circular"):
        c.build()
    with pytest.raises(ConstraintError, match="out of range"):
        ConstraintBuilder(2).fix([5])


def test_relation_between_prescribed_dofs_is_kept_only_when_they_satisfy_it():
    b = ConstraintBuilder(4)
    b.fix([0, 1], 0.0, scaled=[2.0, -2.0], what="plates")
    b.relate(1, [0], [-1.0], what="half-turn")  # u1 = -u0 holds at every lam: dropped
    amap = b.build()
    np.testing.assert_allclose(amap.expand(np.zeros(amap.n_free), 0.5)[:2], [1.0, -1.0])
    with pytest.raises(ConstraintError, match="DOF 1 is constrained twice.*plates"):
        b.relate(1, [0], [1.0], what="half-turn")  # u1 = u0 contradicts them
    with pytest.raises(ConstraintError, match="DOF 2 is constrained twice"):
        b.relate(2, [3], [1.0])
        b.relate(2, [0], [1.0])  # a relation on a DOF with a relation is not merged


def test_reactions_pass_dependent_forces_to_fixed_masters():
    # u2 = 0.5 u0 + 0.5 u1 (a tied slave between two masters), u0 fixed, u3 = u2 (chain)
    b = ConstraintBuilder(5)
    b.fix([0])
    b.relate(2, [0, 1], [0.5, 0.5])
    b.relate(3, [2], [1.0])
    amap = b.build()
    r = np.array([0.0, 0.0, 2.0, 4.0, 0.0])
    out = amap.reactions(r)
    # u3's force goes to u2, then u2's total (6) splits onto u0 and u1
    np.testing.assert_allclose(out, [3.0, 3.0, 0.0, 0.0, 0.0])
    # virtual work is preserved: r . T dy == out[free] . dy
    dy = np.array([0.7, -1.3])
    assert r @ (amap.T @ dy) == pytest.approx(out[amap.free] @ dy)
