"""The monolithic (u, p) Newton (docs/phasefield.md#5-the-monolithic-scheme): its Jacobian
against central differences of the coupled residual, one increment against the staggered
scheme's solution of the same equations, and a notched-plate run with both schemes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.fracture.monolithic import CoupledSystem
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel
from gelshell.newton import NewtonOptions
from gelshell.phasefield import PhaseFieldParams
from gelshell.shell.coupling import coupling_terms
from gelshell.shell.model import Section
from gelshell.verify.fracture_cases import notched_plate_model
from fdcheck import central_jacobian


def plate(nx: int = 6, ny: int = 3, jitter: float = 0.3, stretch: float = 1.25,
          membrane: bool = False, **kw: object) -> FractureModel:
    """A jittered 2 x 0.5 hydrogel strip pulled in x; out-of-plane DOFs free (the bending
    blocks of the shell enter the Jacobian too; a rigid rotation about the x axis is left
    free, harmless for derivatives) or, with ``membrane``, held (a unique solution)."""
    mesh = rectangle(nx, ny, 2.0, 0.5, jitter=jitter, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "yz"),
           Displacement.prescribed("right", x=(stretch - 1.0) * 2.0)]
    if membrane:
        bcs.append(Displacement.fixed("all", "z"))
    return FractureModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)),
                         PhaseFieldParams(0.15, 0.1), bcs, **kw)


def test_coupled_jacobian_equals_central_differences() -> None:
    """Every block of the assembled coupled Jacobian equals a central difference of
    (R_u, R_p) at a damaged, stretched and perturbed state where half of the vertices
    have an active history (S > H_n) and half an inactive one."""
    model = plate()
    amap, mesh, pf = model.amap, model.mesh, model.phasefield
    rng = np.random.default_rng(0)
    lam = 1.0
    X = mesh.points
    u0 = np.zeros(model.shell.n_dof)
    disp = np.column_stack([0.25 * X[:, 0], -0.05 * X[:, 1], np.zeros(len(X))])
    u0[:disp.size] = disp.ravel()
    y = u0[amap.free] + 3e-3 * rng.standard_normal(amap.n_free)
    p = rng.uniform(0.4, 1.0, mesh.n_vertices)
    cs = CoupledSystem(model)
    q = cs.q_of(p)
    u = amap.expand(y, lam)
    pe = pf.element_field(p)
    ct = coupling_terms(model.shell, u, pe)
    assert np.allclose(ct.W, model.shell.driving_energy(u, pe), rtol=1e-13, atol=0)
    S = pf.nodal_driving(ct.W)
    active = rng.random(len(S)) < 0.5
    Hn = S * np.where(active, 0.6, 1.4)  # away from the kink of the max
    pt = cs.point(Hn, lam, y, q)
    n_act = int(np.sum(pt.H[pf.free] > Hn[pf.free]))
    assert 0 < n_act < len(pf.free)
    J = cs.jacobian(pt).toarray()
    ny = len(y)
    Jfd = central_jacobian(lambda x: cs.point(Hn, lam, x[:ny], x[ny:]).residual(),
                           np.concatenate([y, q]), 1e-6)
    blocks = {"uu": (slice(0, ny), slice(0, ny)), "up": (slice(0, ny), slice(ny, None)),
              "pu": (slice(ny, None), slice(0, ny)), "pp": (slice(ny, None), slice(ny, None))}
    for name, (rows, cols) in blocks.items():
        ref = Jfd[rows, cols]
        assert np.abs(ref).max() > 0, name  # every coupling block is really there
        err = np.abs(J[rows, cols] - ref).max() / np.abs(ref).max()
        assert err < 1e-6, (name, err)
    # and it is not symmetric (no energy has (R_u, R_p) as its gradient)
    assert np.abs(J - J.T).max() > 1e-3 * np.abs(J).max()


def _blocks_by_scipy(cs: CoupledSystem, pt, shift: np.ndarray) -> np.ndarray:
    """The coupled Jacobian by SciPy's sparse products of its blocks (the formulas of
    CoupledSystem's docstring), dense: the reference for the layout's filled data."""
    import scipy.sparse as sp

    from gelshell.shell.coupling import element_columns

    model, pf, f = cs.model, cs.pf, cs.free
    shell, T = model.shell, model.amap.T
    _, _, K = model.problem.with_phase(pt.pe).energy_gradient_hessian(pt.u, pt.lam)
    ct = coupling_terms(shell, pt.u, pt.pe)
    w = cs.c * pt.p[f] * pf.history_active(pf.nodal_driving(ct.W), pt.Hn)[f]
    Wd = sp.diags(w) @ cs.A
    Juu = T.T @ K @ T
    Jup = T.T @ (element_columns(shell, ct.dgrad_dpe) @ cs.Mq)
    Jpu = cs.P.T @ (Wd @ (element_columns(shell, ct.dW_dx).T @ T))
    Jpp = (cs.P.T @ ((sp.diags(2.0 * (pf.d[f] + 0.5 * cs.c * pt.H[f])) + 2.0 * cs.Lff) @ cs.P)
           + cs.P.T @ (Wd @ (sp.diags(ct.dW_dpe) @ cs.Mq)) + sp.diags(shift))
    return sp.bmat([[Juu, Jup], [Jpu, Jpp]]).toarray()


def test_jacobian_layout_equals_the_block_products_and_keeps_its_pattern() -> None:
    """The Jacobian filled through the layout's maps equals SciPy's products of the
    blocks to round-off (a pseudo-time shift included), and two Jacobians at different
    states (other active vertices) have one and the same CSR structure (PARDISO keeps
    its analysis)."""
    model = plate()
    amap, mesh, pf = model.amap, model.mesh, model.phasefield
    rng = np.random.default_rng(3)
    cs = CoupledSystem(model)
    structures = []
    for frac in (0.3, 0.8):
        y = 0.05 * rng.standard_normal(amap.n_free)
        p = rng.uniform(0.3, 1.0, mesh.n_vertices)
        u = amap.expand(y, 1.0)
        S = pf.nodal_driving(model.shell.driving_energy(u, pf.element_field(p)))
        Hn = S * np.where(rng.random(len(S)) < frac, 0.5, 1.5)
        pt = cs.point(Hn, 1.0, y, cs.q_of(p))
        shift = rng.uniform(0.0, 1.0, cs.n_q)
        J = cs.jacobian(pt, shift)
        ref = _blocks_by_scipy(cs, pt, shift)
        assert np.abs(J.toarray() - ref).max() <= 1e-12 * np.abs(ref).max()
        structures.append((J.indptr.copy(), J.indices.copy()))
    assert np.array_equal(structures[0][0], structures[1][0])
    assert np.array_equal(structures[0][1], structures[1][1])


def test_one_increment_matches_the_staggered_solution() -> None:
    """From a converged, damaged staggered state, one increment solved by each scheme gives
    the same state: both solve the same equations, and each is accepted by the same test,
    so they agree to the fixed-point error of the staggered iteration (tol_p / (1 - rho))."""
    model = plate(8, 2, stretch=1.4, membrane=True)
    tight = FractureOptions(newton=NewtonOptions(rtol=1e-10), tol_p=1e-6, tol_r=1e-7,
                            dlam_max=1.0)
    first = run_fracture(model, 0.85, n_steps=3, options=tight)
    assert first.completed and first.state.p.min() < 0.9  # damaged
    st = first.state
    st.dlam = 0.05
    res = {}
    for scheme in ("staggered", "monolithic"):
        opts = dataclasses.replace(tight, scheme=scheme)
        r = run_fracture(model, st.lam + 0.05, options=opts, state=st)
        assert r.completed and len(r.history) == 2, (scheme, r.reason)
        res[scheme] = r
    a, b = res["staggered"].state, res["monolithic"].state
    assert res["monolithic"].history[-1].stagger_iterations == 0  # no fallback
    assert np.abs(a.p - b.p).max() < 10 * tight.tol_p
    assert np.abs(a.u - b.u).max() < 1e-4 * np.abs(a.u).max()
    assert np.all(b.H >= st.H) and np.allclose(a.H, b.H, rtol=1e-4, atol=0)
    fa, fb = res["staggered"].history[-1].force, res["monolithic"].history[-1].force
    assert fb == pytest.approx(fa, rel=1e-5)


def test_scheme_is_checked_and_set_from_the_configuration() -> None:
    with pytest.raises(ValueError, match="scheme must be one of staggered [|] monolithic"):
        FractureOptions(scheme="alternate")
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.schema import ConfigError

    path = example_path("notched-plate")
    assert load_config(path).solver.options.scheme == "staggered"
    assert load_config(path, ["solver.scheme=monolithic"]).solver.options.scheme == "monolithic"
    with pytest.raises(ConfigError, match="scheme must be one of"):
        load_config(path, ["solver.scheme=newton"])


def _ligament(model: FractureModel, p: np.ndarray, a: float) -> np.ndarray:
    x = model.mesh.points
    return (p < 0.05) & (x[:, 0] > a)


@pytest.mark.slow
def test_notched_plate_same_answers_with_both_schemes() -> None:
    """A coarse notched plate to the break with both schemes: the peak force within 1 %,
    the displacement at initiation within 2 %, the dissipated energy within 3 %, and the
    same crack (the cracked vertices on the ligament, within one element of each other).
    Slow (14 s); the default suite compares the schemes on one increment
    (test_one_increment_matches_the_staggered_solution), through the AT1 homogeneous
    softening (test_at1) and with contact (test_contact)."""
    out = {}
    for scheme in ("staggered", "monolithic"):
        model, prm = notched_plate_model(h_ratio=1.0)
        opts = FractureOptions(dlam_max=0.1, scheme=scheme)
        res = run_fracture(model, 1.0, n_steps=10, options=opts)
        assert res.broken and res.initiation is not None, (scheme, res.reason)
        init = res.history[res.initiation.step]
        out[scheme] = (model, prm, res, init)
    (m0, prm, r0, i0), (m1, _, r1, i1) = out["staggered"], out["monolithic"]
    assert r1.peak.force == pytest.approx(r0.peak.force, rel=0.01)
    assert i1.displacement_monitor == pytest.approx(i0.displacement_monitor, rel=0.02)
    assert r1.dissipated == pytest.approx(r0.dissipated, rel=0.03)
    c0, c1 = _ligament(m0, r0.state.p, prm["a"]), _ligament(m1, r1.state.p, prm["a"])
    x = m0.mesh.points
    assert np.abs(x[c0, 1] - 0.5).max() <= prm["h"] and np.abs(x[c1, 1] - 0.5).max() <= prm["h"]
    assert x[c0, 0].max() > 1.0 - prm["l"] and x[c1, 0].max() > 1.0 - prm["l"]
    assert np.linalg.norm(i1.min_p_point - i0.min_p_point) <= prm["l"]


def test_running_crack_by_pseudo_transient_continuation_reaches_the_staggered_fixed_point(
        ) -> None:
    """A coarse notched plate (l = 0.1, 200 triangles) just below the load at which its
    crack runs: at the next, fixed load there is no equilibrium near the last state, so
    the monolithic Newton fails; its pseudo-transient continuation (Monolithic._transient)
    must reach the fixed point that the staggered iteration reaches from the same state
    (the same cracked vertices, p within a few tol_p, the crack energy and the force
    within 1e-3), with no staggered fallback and a fraction of the staggered iterations'
    mechanics solves (docs/phasefield.md#the-running-crack-pseudo-transient-continuation)."""
    from gelshell.fracture.monolithic import Monolithic
    from gelshell.fracture.staggered import stagger
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache

    model, _ = notched_plate_model(h_ratio=1.0, l=0.1)
    opts = FractureOptions(dlam_max=0.2, scheme="monolithic", stop_when_broken=False)
    lam0, lam = 1.1, 1.105
    pre = run_fracture(model, lam0, n_steps=6, options=opts)
    ok = model.can_crack(opts)
    assert pre.completed and opts.crack_threshold < pre.state.p[ok].min() < 0.9  # damaged
    st = pre.state
    y0 = model.amap.reduce(st.u)
    mono = Monolithic(opts)
    a = mono(model, st, lam, y0, None, opts, TangentCache(make_solver("auto")), 1.0, False)
    b = stagger(model, st, lam, y0, None, opts, TangentCache(make_solver("auto")), 1.0,
                False)
    assert a.status == b.status == "converged", (a.reason, b.reason)
    assert mono.transients == 1 and mono.fallbacks == 0 and a.stagger == 0
    assert a.running and b.running and b.stagger > 30  # the crack ran at the fixed load
    cracked_a, cracked_b = a.p < opts.crack_threshold, b.p < opts.crack_threshold
    assert cracked_b.sum() > 0 and np.array_equal(cracked_a, cracked_b)
    assert np.abs(a.p - b.p).max() < 10 * opts.tol_p
    pf = model.phasefield
    assert pf.crack_energy(a.p) == pytest.approx(pf.crack_energy(b.p), rel=1e-3)
    fa, fb = model.monitored_force(a.r), model.monitored_force(b.r)
    assert fa == pytest.approx(fb, rel=1e-3)
    assert np.all(a.H >= st.H) and np.all((a.p >= 0) & (a.p <= 1))
    assert a.tangents < b.newton / 4  # coupled Jacobians against mechanics iterations
