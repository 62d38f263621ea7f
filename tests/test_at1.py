"""The AT1 phase field (docs/phasefield.md#6-at1-an-elastic-threshold): the
bound-constrained solve (gelshell.boxqp), AT1's closed forms (uniform field, broken-line
profile, homogeneous tension), its bounds in fracture runs, AT2 unchanged beside it, and
the configuration key."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from gelshell.boxqp import box_qp, kkt_residual
from gelshell.materials import Hydrogel, uniaxial_tension_hydrogel
from gelshell.phasefield import (PhaseField, PhaseFieldParams, at1_threshold,
                                 critical_stress, homogeneous_phase_field,
                                 homogeneous_uniaxial_tension, hydrogel_split_modulus,
                                 length_from_strength)
from gelshell.shell.model import Section
from gelshell.verify.fracture_cases import (at1_profile, homogeneous_tension_at1,
                                            phasefield_profile_at1)
from test_phasefield import bumpy_sphere, flat_triangle_mesh, strip_mesh
from fdcheck import central_jacobian


# ----------------------------------------------------------------------------- box QP
def _m_matrix(n: int, seed: int) -> sp.csr_matrix:
    """A random sparse SPD M-matrix: a weighted path-plus-random-edges Laplacian plus a
    positive diagonal on some rows."""
    rng = np.random.default_rng(seed)
    i = np.concatenate([np.arange(n - 1), rng.integers(0, n, 2 * n)])
    j = np.concatenate([np.arange(1, n), rng.integers(0, n, 2 * n)])
    keep = i != j
    i, j = i[keep], j[keep]
    w = rng.uniform(0.1, 2.0, len(i))
    W = sp.coo_matrix((w, (i, j)), shape=(n, n))
    W = W + W.T
    L = sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    return (L + sp.diags(rng.uniform(0, 1, n) * (rng.uniform(size=n) < 0.3) + 1e-3)).tocsr()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_qp_satisfies_kkt_and_minimises(seed: int) -> None:
    """The active-set result is a KKT point (feasible, multiplier signs, exact bounds)
    and no feasible perturbation lowers the energy; the projected Gauss-Seidel fallback
    (forced by max_iter=1) reaches the same minimiser."""
    n = 200
    A = _m_matrix(n, seed)
    rng = np.random.default_rng(seed + 10)
    b = rng.normal(size=n)
    lo = np.where(rng.uniform(size=n) < 0.8, -0.3, -np.inf)
    up = np.where(rng.uniform(size=n) < 0.8, rng.uniform(0.0, 0.5, n), np.inf)
    res = box_qp(A, b, lo, up)
    x, mu = res.x, res.mu
    assert res.sweeps == 0 and res.iterations < 30
    assert np.all(x >= lo) and np.all(x <= up)
    at_up, at_lo = x == up, x == lo
    assert at_up.any() and at_lo.any()  # both bounds active somewhere
    inside = ~(at_up | at_lo)
    assert np.all(mu[at_up] >= 0) and np.all(mu[at_lo] <= 0)
    assert np.abs(mu[inside]).max() < 1e-10
    assert kkt_residual(A, b, lo, up, x) < 1e-10
    E = lambda z: 0.5 * z @ (A @ z) - b @ z  # noqa: E731
    for _ in range(20):
        z = np.clip(x + 1e-3 * rng.normal(size=n), lo, up)
        assert E(z) >= E(x) - 1e-14
    fb = box_qp(A, b, lo, up, max_iter=1, tol=1e-11)
    assert fb.sweeps > 0
    assert np.abs(fb.x - x).max() < 1e-8


def test_box_qp_rejects_an_empty_box() -> None:
    with pytest.raises(ValueError, match="lower bound exceeds"):
        box_qp(sp.identity(3, format="csr"), np.ones(3), np.ones(3), np.zeros(3))


# ----------------------------------------------------------------------------- closed forms
def test_uniform_history_on_closed_surface() -> None:
    """Uniform H on a closed bumpy sphere: p = min(1, H_c / H) to round-off, p = 1
    exactly below the threshold (the bound is active, not approached)."""
    mesh = bumpy_sphere(3, seed=2)
    Gc, l, K = 0.3, 0.1, 1e-3
    Hc = at1_threshold(Gc, l, K)
    assert Hc == pytest.approx(3 * Gc / (16 * 2 * l * (1 - K)))  # 3 Gc/(16 ell), ell = 2 l
    for kind in ("intrinsic", "cotangent"):
        pf = PhaseField(mesh, Gc, l, K, 0.02, laplacian=kind, model="AT1")
        for H in (0.0, 0.5 * Hc, Hc, 1.7 * Hc, 40 * Hc):
            p = pf.solve(np.full(mesh.n_vertices, H))
            ref = float(homogeneous_phase_field(H, Gc, l, K, model="AT1"))
            if H < Hc:
                assert np.all(p == 1.0)
            assert np.abs(p - ref).max() < 1e-12


@pytest.mark.parametrize("jitter", [0.0, 0.25])
def test_profile_across_a_broken_line(jitter: float) -> None:
    """AT1 across a fully broken line: 1 - p = (1 - |x|/D)^2, D = 4 l, p = 1 beyond. On
    the structured mesh the discrete solution is the closed form at the vertices to
    round-off (the quadratic is reproduced by the graph Laplacian and the lumped linear
    term); jittered at h = l/4 within 1 %, the support's edge within one mesh size,
    the crack energy Gc w t within 2 %."""
    l, Gc, t, w = 0.1, 1.3, 0.05, 0.5
    h = l / 4
    mesh = strip_mesh(h, 20 * l, w, jitter=jitter, seed=7)
    pf = PhaseField(mesh, Gc, l, 1e-3, t, precrack=mesh.vertex_sets["crack"], model="AT1")
    p = pf.solve(np.zeros(mesh.n_vertices))
    x = np.abs(mesh.points[:, 0])
    err = np.abs(p - at1_profile(x, l)).max()
    assert err < (1e-12 if jitter == 0 else 0.01)
    edge = x[p < 1.0].max()
    hmax = h * (1 + jitter) * (1 + 1e-9)  # the largest spacing across x (round-off)
    assert abs(edge - 4 * l) <= hmax
    assert np.all(p[x > 4 * l + hmax] == 1.0)
    assert abs(pf.crack_energy(p) / (Gc * w * t) - 1) < 0.02
    assert 0.0 <= p.min() and p.max() <= 1.0


def test_verify_case_profile() -> None:
    checks = phasefield_profile_at1()
    assert all(c.passed for c in checks), checks


def test_critical_stress_and_length() -> None:
    """sigma_c = sqrt(3 Gc E_eff / (8 ell)) is the small-strain limit of the exact
    elastic limit of the split hydrogel (W+ = H_c), and length_from_strength inverts it;
    E_eff = E / (W+/W) measured from the uniaxial solution."""
    mu, chi, K = 1.0, 2.17, 0.0
    eps = 1e-5
    ref = uniaxial_tension_hydrogel(1 + eps, 1.0, np.array([mu, chi, K]))
    E = ref["P11"] / eps
    assert hydrogel_split_modulus(mu, chi) == pytest.approx(E / (ref["Wplus"] / ref["W"]),
                                                            rel=1e-4)
    Eeff = hydrogel_split_modulus(mu, chi)
    # a large l puts the elastic limit at a small strain: the formula becomes exact
    from scipy.optimize import brentq

    Gc, l = 1e-6, 0.1
    prm = np.array([mu, chi, K])
    Hc = at1_threshold(Gc, l, K)
    s_c = brentq(lambda s: float(homogeneous_uniaxial_tension(s, prm, Gc, l, model="AT1")
                                 ["Wplus"]) - Hc, 1.0 + 1e-12, 1.01)
    assert s_c - 1 < 1.5e-3  # small strain
    hom = homogeneous_uniaxial_tension(np.linspace(1.0, 1.003, 601), prm, Gc, l,
                                       model="AT1")
    at_c = homogeneous_uniaxial_tension(s_c, prm, Gc, l, model="AT1")
    # the peak is the elastic limit (p = 1 there, to brentq's tolerance on s_c)
    assert at_c["p"] > 1 - 1e-9 and hom["P11"].max() <= at_c["P11"] * (1 + 1e-9)
    assert at_c["P11"] == pytest.approx(critical_stress(Gc, l, Eeff, "AT1"), rel=2e-3)
    assert np.all(hom["p"][hom["Wplus"] > Hc] < 1.0)  # beyond the limit: damaged
    hom2 = homogeneous_uniaxial_tension(np.linspace(1.0, 1.003, 601), prm, Gc, l)
    # AT2 peaks at p = 3/4, where the split (only W+ degraded) has changed the lateral
    # contraction: the linear formula with the undamaged E_eff is 5.9 % low (measured)
    ratio = hom2["P11"].max() / critical_stress(Gc, l, Eeff, "AT2")
    assert 1.05 < ratio < 1.07
    for model in ("AT1", "AT2"):
        s = critical_stress(0.3, 0.07, Eeff, model)
        assert length_from_strength(0.3, s, Eeff, model) == pytest.approx(0.07, rel=1e-12)


# ----------------------------------------------------------------------------- bounds
def test_bounds_and_irreversibility_on_an_obtuse_mesh() -> None:
    """With the cotangent Laplacian on flat obtuse triangles (no M-matrix, no maximum
    principle) AT1's bounds still hold exactly: 0 <= p <= 1 and p <= p_prev when H grows
    and when it does not."""
    mesh, idx = flat_triangle_mesh(16, 40, ratio=0.1)
    H1 = np.zeros(mesh.n_vertices)
    H1[idx[:, 3]] = 5.0
    H2 = H1.copy()
    H2[idx[:, 3:5].ravel()] += 40.0
    for kind in ("intrinsic", "cotangent"):
        pf = PhaseField(mesh, 1.0, 0.5, 1e-3, 1.0, laplacian=kind, precrack=idx[:, 8],
                        model="AT1")
        p0 = pf.solve(np.zeros(mesh.n_vertices))
        p1 = pf.solve(H1, p0)
        p2 = pf.solve(H2, p1)
        p3 = pf.solve(H1, p2)  # H lower than before: the bound keeps the damage
        for a, b in ((p0, None), (p1, p0), (p2, p1), (p3, p2)):
            assert a.min() >= 0.0 and a.max() <= 1.0
            if b is not None:
                assert np.all(a <= b)
        assert np.array_equal(p3, p2)
        assert (p2 < p1).any() and (p1 < p0).any()  # the bounds are not all active
        assert pf.last_box.sweeps == 0  # the active set method alone (no fallback)


def test_at2_unchanged_and_mixed_parts() -> None:
    """AT2 is the default and its solve does not depend on p_prev (bit-identical); in a
    two-part strip (AT2 left, AT1 right) under the same uniform H each part has its own
    uniform solution away from the interface."""
    mesh = strip_mesh(0.05, 2.0, 0.3, jitter=0.2, seed=4)
    H = np.full(mesh.n_vertices, 3.0)
    pf = PhaseField(mesh, 0.3, 0.1, 1e-3, 0.05)
    assert not pf.has_bounds and not pf.e.any()
    p = pf.solve(H)
    assert np.array_equal(p, pf.solve(H, np.zeros(mesh.n_vertices)))
    cent = mesh.points[mesh.triangles].mean(axis=1)
    kinds = np.where(cent[:, 0] < 0, "AT2", "AT1")
    pm = PhaseField(mesh, 0.3, 0.1, 1e-3, 0.05, model=kinds).solve(H)
    x = mesh.points[:, 0]
    far_l, far_r = x < -1.5, x > 1.5  # 7.5 decay lengths 2 l from the interface
    assert np.abs(pm[far_l] - homogeneous_phase_field(3.0, 0.3, 0.1, 1e-3)).max() < 1e-4
    assert np.abs(pm[far_r] - homogeneous_phase_field(3.0, 0.3, 0.1, 1e-3, "AT1")).max() \
        < 1e-4


def test_params_and_parts() -> None:
    with pytest.raises(ValueError, match="model must be one of"):
        PhaseFieldParams(1.0, 0.1, "AT3")
    mesh = strip_mesh(0.1, 1.0, 0.3)
    secs = {0: Section(0.05, Hydrogel())}
    pf = PhaseField.for_parts(mesh, secs, {0: PhaseFieldParams(0.3, 0.1, "AT1")})
    assert pf.at1.all() and not pf.d.any()


# ----------------------------------------------------------------------------- coupled
def test_homogeneous_tension() -> None:
    """The verify case: p = 1 exactly up to the elastic limit, then the semi-analytic
    homogeneous solution (1e-6 of the peak), sampled peak within 1 %, bounds exact."""
    checks = homogeneous_tension_at1()
    assert all(c.passed for c in checks), checks


def test_homogeneous_tension_monolithic() -> None:
    """The same by the monolithic scheme: the bounds enter its Newton as an active set
    (the semismooth form of the primal-dual active set method) and every increment is
    solved by it (no staggered fallback)."""
    checks = homogeneous_tension_at1(scheme="monolithic")
    assert all(c.passed for c in checks), checks


def test_irreversibility_bound_drives_at1_by_the_current_energy() -> None:
    """irreversibility "bound": AT1 vertices take the current spread W+ (below an older,
    larger history too), AT2 vertices of the same mesh keep max(H_n, W+); "history" keeps
    the max everywhere; a bad value is a one-line error."""
    mesh, _ = flat_triangle_mesh(6, 6, 0.8)
    m = mesh.n_triangles
    model = np.where(np.arange(m) < m // 2, "AT1", "AT2")
    rng = np.random.default_rng(1)
    w = rng.uniform(0.5, 1.5, m)
    Hn = np.full(mesh.n_vertices, 2.0)  # above every spread value
    for kind in ("history", "bound"):
        pf = PhaseField(mesh, 1.0, 0.1, 0.0, 1.0, model=model, irreversibility=kind)
        S = pf.nodal_driving(w)
        H = pf.update_history(Hn, w)
        bound = pf.at1 & (kind == "bound")
        assert pf.at1.any() and (~pf.at1 & pf.active).any()
        assert np.array_equal(H[bound], S[bound])
        assert np.array_equal(H[~bound], np.maximum(Hn, S)[~bound])
    with pytest.raises(ValueError, match="irreversibility must be one of"):
        PhaseField(mesh, 1.0, 0.1, 0.0, 1.0, irreversibility="max")


# ----------------------------------------------------------------------------- configuration
def test_config_model_keys() -> None:
    """[phasefield] model sets every fracturing part, a part's phasefield_model overrides
    it; the named AT1 configs build AT1 models; bad values are one-line errors."""
    from gelshell.config import ConfigError, apply_overrides, load_config, parse_config, read_toml
    from gelshell.examples import example_path
    from gelshell.run import build_mesh, build_model

    raw = read_toml(example_path("notched-plate-at1"))
    cfg = parse_config(apply_overrides(raw, ["geometry.params.size=0.2",
                                             "geometry.params.refine_size=0.1"]))
    assert cfg.phasefield.model == "AT1"
    model = build_model(cfg, build_mesh(cfg))
    assert model.phasefield.at1[model.phasefield.free].all()
    assert model.phasefield.irreversibility == "history"
    cfg3 = parse_config(apply_overrides(raw, ["phasefield.irreversibility=bound",
                                              "geometry.params.size=0.2",
                                              "geometry.params.refine_size=0.1"]))
    assert build_model(cfg3, build_mesh(cfg3)).phasefield.current_driving.any()
    with pytest.raises(ConfigError, match="phasefield.irreversibility = 'max': must be one"):
        parse_config(apply_overrides(raw, ["phasefield.irreversibility=max"]))
    cfg2 = parse_config(apply_overrides(raw, ["phasefield.model=AT2",
                                              "parts[0].phasefield_model=AT1"]))
    assert cfg2.parts[0].phasefield_model == "AT1"
    assert cfg2.parts[0].to_config()["phasefield_model"] == "AT1"
    bio = load_config(example_path("biosensor-gc0.6-at1"))
    assert [p.phasefield_model for p in bio.parts] == [None, None, None, "AT1"]
    with pytest.raises(ConfigError, match="phasefield.model = 'AT3': must be one of"):
        parse_config(apply_overrides(raw, ["phasefield.model=AT3"]))
    bad = apply_overrides(read_toml(example_path("biosensor-gc0.6")),
                          ["parts[0].phasefield_model=AT1"])
    with pytest.raises(ConfigError, match=r"parts\[0\].phasefield_model: only for a part"):
        parse_config(bad)


# ----------------------------------------------------------------------------- notched plate
@pytest.mark.parametrize("width_in_l", [0.0, 8.0])
def test_tip_cap_of_a_crack_through_the_ligament(width_in_l: float) -> None:
    """The crack energy of a given crack (p = 0 on the ligament from the notch's tip to the
    far edge, H = 0) of the notched plate at b/l = 10, h = l/4: at least Gc t b (every
    cross-section of the ligament carries the 1D minimum, Gc per length) and at most Gc t
    (b + cap), cap the radial profile's closed form behind the start (an admissible field):
    pi l / 2 behind a slit's tip, 0.2025 l behind the root of a U-notch of width 2 D = 8 l.
    The U-notch is what lets the notched plate's total meet Gc t b within 10 %."""
    from gelshell.geometry.plate import notched_plate
    from gelshell.verify.fracture_cases import NOTCH, at1_tip_cap

    Gc, l, t, a, W = NOTCH["Gc"], NOTCH["l"], NOTCH["t"], NOTCH["a"], NOTCH["width"]
    R = 0.5 * width_in_l * l
    mesh = notched_plate(W, NOTCH["height"], a, size=2 * l, refine_size=l / 4,
                         refine_width=5 * l, notch_width=2 * R)
    pf = PhaseField(mesh, Gc, l, 1e-3, t, precrack=mesh.vertex_sets["ligament"], model="AT1")
    gamma = pf.crack_energy(pf.solve(np.zeros(mesh.n_vertices))) / (Gc * t)
    b, cap = W - a, at1_tip_cap(l, R)
    assert b < gamma < (b + cap) * (1 + 1e-3), (gamma - b, cap)  # 1e-3: the mesh (6.6)
    if R > 0:
        assert cap / b < 0.03  # the U-notch's cap: 2 % of Gc t b, the slit's 16 %
    else:
        assert cap == pytest.approx(np.pi * l / 2, rel=1e-12)


def test_notched_plate_coarse() -> None:
    """The notched plate with AT1 at b/l = 10, h = l/2 (the verify case, irreversibility by
    the bound): the crack starts at the notch and runs straight through the ligament, no
    diffuse bulk damage, the dissipated energy within 10 % of Gc t b, and the bounds hold
    exactly in every step. (Three meshes: docs/phasefield.md 6.9.)"""
    from gelshell.verify.fracture_cases import notched_plate_at1

    checks = notched_plate_at1()
    assert len(checks) == 6
    assert all(c.passed for c in checks), checks


# ----------------------------------------------------------------------------- slow versions
@pytest.mark.slow
def test_fine_versions() -> None:
    """The verify cases at their --fine sizes: profile at h = l/8, the homogeneous strip
    on a 16 x 4 mesh (both schemes), the notched plate at h = l/4 (~2 min alone; the
    three-mesh table is in docs/phasefield.md 6.6)."""
    from gelshell.verify.fracture_cases import notched_plate_at1

    checks = (phasefield_profile_at1(fine=True) + homogeneous_tension_at1(fine=True)
              + homogeneous_tension_at1(fine=True, scheme="monolithic")
              + notched_plate_at1(fine=True))
    assert all(c.passed for c in checks), [c for c in checks if not c.passed]


@pytest.mark.parametrize("irreversibility", ["history", "bound"])
def test_monolithic_at1_jacobian_equals_central_differences(irreversibility: str) -> None:
    """The AT1 coupled residual (R_p replaced by 2 D (q - bound) on the unknowns that the
    bounds hold) has the assembled Jacobian as its derivative: central differences at a
    damaged, perturbed state with held and free unknowns, active and inactive history
    (away from the kinks of the clip and of the max); with irreversibility "bound" every
    AT1 vertex is driven by the current S whatever H_n."""
    from test_monolithic import plate

    from gelshell.fracture.monolithic import CoupledSystem

    mesh_model = plate()
    model = type(mesh_model)(mesh_model.mesh, mesh_model.shell.sections,
                             PhaseFieldParams(0.15, 0.1, "AT1"), mesh_model._bcs,
                             irreversibility=irreversibility)
    amap, mesh, pf = model.amap, model.mesh, model.phasefield
    rng = np.random.default_rng(0)
    lam = 1.0
    X = mesh.points
    u0 = np.zeros(model.shell.n_dof)
    u0[:3 * len(X)] = np.column_stack([0.25 * X[:, 0], -0.05 * X[:, 1],
                                       np.zeros(len(X))]).ravel()
    y = u0[amap.free] + 3e-3 * rng.standard_normal(amap.n_free)
    p = rng.uniform(0.4, 0.9, mesh.n_vertices)
    cs = CoupledSystem(model)
    assert cs.bounded
    q = cs.q_of(p)
    S = pf.nodal_driving(model.shell.driving_energy(amap.expand(y, lam), pf.element_field(p)))
    Hn = S * np.where(rng.random(len(S)) < 0.5, 0.6, 1.4)
    cs.set_bounds(None)
    free_pt = cs.point(Hn, lam, y, q)
    step = free_pt.Rp / (2 * free_pt.diag)  # q - step is the unclipped update
    held = step < -0.05                    # pushed up: held at p_prev = p
    inside = (q - step > 0.05) & (q - step < 0.95)
    assert held.sum() >= 3 and (inside & ~held).sum() >= 3
    keep = held | inside
    p_prev = np.ones(mesh.n_vertices)
    p_prev[pf.free] = np.where(held, p[pf.free], 1.0)
    cs.set_bounds(p_prev)
    pt = cs.point(Hn, lam, y, q)
    assert np.array_equal(pt.at_bound, held)
    J = cs.jacobian(pt).toarray()
    ny = len(y)
    Jfd = central_jacobian(lambda x: cs.point(Hn, lam, x[:ny], x[ny:]).residual(),
                           np.concatenate([y, q]), 1e-6)
    rows = np.concatenate([np.arange(ny), ny + np.nonzero(keep)[0]])
    err = np.abs(J[rows] - Jfd[rows]).max() / np.abs(Jfd[rows]).max()
    assert err < 1e-6, err
    hr = ny + np.nonzero(held)[0]
    assert np.allclose(J[hr][:, :ny], 0.0)  # held rows: no coupling to u
    assert np.allclose(np.diag(J[hr][:, hr]), 2 * pt.diag[held])


def test_tied_pairs_take_one_value_and_one_bound() -> None:
    """Tied vertex pairs (a half-turn cut) are one unknown with the tighter of their two
    bounds: with data symmetric under x -> -x, tying each vertex to its mirror image does
    not change the bound-constrained minimiser."""
    l = 0.1
    mesh = strip_mesh(l / 4, 10 * l, 0.5)  # structured, symmetric under x -> -x
    x = mesh.points
    key = {tuple(np.round(v, 9)): i for i, v in enumerate(x)}
    pairs = np.array([(i, key[(round(-v[0], 9), round(v[1], 9), 0.0)])
                      for i, v in enumerate(x) if v[0] > 1e-9])
    H = 40.0 * np.exp(-((np.abs(x[:, 0]) - 0.3) ** 2 + (x[:, 1] - 0.25) ** 2) / 0.01)
    free = PhaseField(mesh, 1.0, l, 1e-3, 0.05, model="AT1")
    tied = PhaseField(mesh, 1.0, l, 1e-3, 0.05, model="AT1", tied=pairs)
    p_prev = free.solve(0.5 * H)
    assert (p_prev < 1).any() and (p_prev == 1).any()
    pf, pt = free.solve(H, p_prev), tied.solve(H, p_prev)
    assert np.abs(pf - pt).max() < 1e-12
    assert np.array_equal(pt[pairs[:, 0]], pt[pairs[:, 1]])
    assert np.all(pt <= p_prev)
