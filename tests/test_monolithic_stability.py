"""The monolithic scheme's stability test (docs/phasefield.md#which-equilibrium): the rate
of :meth:`CoupledSystem.staggered_rate` against a finite-difference linearisation of the
staggered map itself, and a softening strip that the test makes localise where Newton on
(R_u, R_p) alone follows the unstable diffuse branch; AT2 and AT1."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.fracture.monolithic import STABLE_RATE, CoupledSystem
from gelshell.geometry.simple import rectangle
from gelshell.linsolve import make_solver
from gelshell.materials import Hydrogel
from gelshell.phasefield import PhaseFieldParams
from gelshell.shell.model import Section


@pytest.fixture(scope="module", params=["AT2", "AT1"])
def strip(request):
    """A 6 x 2 jittered membrane strip pulled to a stretch of 1.6, AT2 or AT1 (its damage
    softens nearly homogeneously and localises in a bifurcation; AT1 stays elastic, every
    unknown at its bound p = 1, up to its threshold)."""
    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "yz"),
           Displacement.prescribed("right", x=0.6 * 2.0), Displacement.fixed("all", "z")]
    return FractureModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)),
                         PhaseFieldParams(0.15, 0.1, model=request.param), bcs)


def _staggered_map(model, cs: CoupledSystem, y0: np.ndarray, lam: float, Hn: np.ndarray,
                   p_prev: np.ndarray):
    """q -> G(q): the mechanics at frozen p(q) solved by plain Newton from y0, the
    history max(H_n, S(u)), the phase field solved at that history: one staggered
    iteration, written out here independently of gelshell.fracture.staggered."""
    amap, pf = model.amap, model.phasefield

    def G(q: np.ndarray) -> np.ndarray:
        prob = model.problem.with_phase(pf.element_field(cs.p_of(q)))
        y = y0.copy()
        for _ in range(30):
            _, g, K = prob.energy_gradient_hessian(amap.expand(y, lam), lam)
            r = amap.reduce_vector(g)
            if np.linalg.norm(r) < 1e-13:
                break
            y = y - spla.spsolve(amap.reduce_matrix(K).tocsc(), r)
        else:
            raise AssertionError("mechanics Newton did not converge")
        u = amap.expand(y, lam)
        H = pf.update_history(Hn, model.shell.driving_energy(u, pf.element_field(cs.p_of(q))))
        return cs.q_of(pf.solve(H, p_prev))

    return G


def test_staggered_rate_is_the_spectral_radius_of_the_staggered_map(strip) -> None:
    """On the diffuse branch past the bifurcation (Newton on (R_u, R_p) without the test)
    the rate equals the largest real eigenvalue of the central-difference Jacobian of the
    staggered map G(q) (relative 1e-4: ARPACK's tolerance is 1e-3 on a well separated
    eigenvalue; measured 1e-6 for AT2, 1e-5 for AT1, whose G is a bound-constrained
    solve), and on that path it crosses STABLE_RATE (below it at the first increment:
    AT1 is still elastic there, mu = 0)."""
    model = strip
    opts = FractureOptions(scheme="monolithic", stable_only=False, stop_when_broken=False,
                           keep_states=True)
    res = run_fracture(model, 0.85, n_steps=1, options=opts)
    assert res.state.p.min() > 0.2  # diffuse: no crack (the threshold is 0.05)
    cs = CoupledSystem(model)
    solver = make_solver("auto")
    rates = []
    for k in (1, len(res.states) - 1):
        s0, s1 = res.states[k - 1], res.states[k]
        y1, q1 = model.amap.reduce(s1.u), cs.q_of(s1.p)
        cs.set_bounds(s0.p)  # AT1: the bounds of the increment from s0
        mu, neg = cs.staggered_rate(cs.point(s0.H, s1.lam, y1, q1), solver)
        rates.append(mu)
        if k == 1:  # below the bifurcation: the rate's sign of stability only
            continue
        G = _staggered_map(model, cs, y1, s1.lam, s0.H, s0.p)
        n, h = cs.n_q, 1e-7
        Phi = np.column_stack([(G(q1 + h * e) - G(q1 - h * e)) / (2 * h) for e in np.eye(n)])
        ref = float(np.max(np.linalg.eigvals(Phi).real))
        assert abs(mu - ref) <= 1e-4 * abs(ref), (s1.lam, mu, ref)
        assert neg in (None, 0)  # the membrane strip's mechanics at frozen p is stable
    assert rates[0] < STABLE_RATE < rates[1], rates


def test_monolithic_localises_the_softening_strip_with_the_test(strip) -> None:
    """With ``stable_only`` (the default) the monolithic run rejects the unstable diffuse
    increments and the strip cracks (a vertex below the crack threshold) by lam 0.85;
    without it Newton follows the diffuse branch (min p > 0.2, measured 0.23 for AT1,
    against the threshold 0.05)."""
    lam_end = 0.85
    out = {}
    for stable in (True, False):
        opts = FractureOptions(scheme="monolithic", stable_only=stable, stop_when_broken=False)
        out[stable] = run_fracture(strip, lam_end, n_steps=1, options=opts).state.p.min()
    assert out[True] < FractureOptions().crack_threshold < 0.2 < out[False], out
