"""When a fracture run is broken (docs/phasefield.md#definitions): the default separation of
the monitored set from the sets that hold the structure, and the residual-stiffness share of
the force, against the closed form of a homogeneously damaged strip."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, FractureState, run_fracture
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel
from gelshell.newton import NewtonOptions, newton
from gelshell.phasefield import PhaseFieldParams
from gelshell.shell.model import Section

from test_fracture import weak_band_strip

L, W, T = 2.0, 0.5, 0.05


def _strip(K: float, stretch: float, chi: float = 0.0, nx: int = 8) -> FractureModel:
    mesh = rectangle(nx, 2, L, W)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"),
           Displacement.prescribed("right", x=(stretch - 1.0) * L)]
    return FractureModel(mesh, Section(T, Hydrogel(1.0, chi, K)),
                         PhaseFieldParams(0.15, 0.1), bcs)


def _equilibrium(model: FractureModel, p: np.ndarray, lam: float = 1.0) -> np.ndarray:
    pr = model.problem.with_phase(model.phasefield.element_field(p))
    res = newton(pr, model.amap, np.zeros(model.amap.n_free), lam,
                 NewtonOptions(rtol=1e-12, max_iter=60))
    assert res.converged, res.reason
    return model.amap.expand(res.y, lam)


@pytest.mark.parametrize("p0", [0.0, 0.3, 0.8, 1.0])
def test_residual_share_of_a_homogeneously_damaged_strip_is_the_closed_form(p0: float):
    """Uniform p: every element has g = (1 - K) p^2 + K and (chi = 0: no lateral
    contraction, lambda_2 = lambda_3 = 1 whatever g) the force is g times the intact one at
    the same stretch, so s = (K / F) dF/dK = K (1 - p^2) / g exactly, at finite strain."""
    K = 0.01
    model = _strip(K, 1.3)
    p = np.full(model.mesh.n_vertices, p0)
    u = _equilibrium(model, p)
    g = (1 - K) * p0 ** 2 + K
    assert model.residual_share(u, p, 1.0) == pytest.approx(K * (1 - p0 ** 2) / g,
                                                              rel=1e-6, abs=1e-9)


def test_residual_share_keeps_its_solver_and_stays_the_closed_form():
    """One model, four damage states in turn: the share's solver (its pattern analysed
    once, then only refactorised) is kept across the calls and each share is still the
    closed form of the state it was asked for, not of an earlier factorisation."""
    K = 0.01
    model = _strip(K, 1.3)
    solvers = []
    for p0 in (1.0, 0.3, 0.8, 0.0):
        p = np.full(model.mesh.n_vertices, p0)
        u = _equilibrium(model, p)
        g = (1 - K) * p0 ** 2 + K
        assert model.residual_share(u, p, 1.0) == pytest.approx(K * (1 - p0 ** 2) / g,
                                                                  rel=1e-6, abs=1e-9)
        solvers.append(model._share_solver)
    assert all(s is solvers[0] for s in solvers)


def test_force_criterion_counts_the_residual_stiffness_not_a_fraction_of_the_peak():
    """K = 0.1 and p = 0 everywhere: the force is 10 % of the intact one, above the 5 %
    fraction, yet all of it is K's (s = 1): broken. The same strip cracked at one vertex
    only carries its force through intact material (s ~ 0): not broken."""
    model = _strip(0.1, 1.2)
    model._separate_vertices = None  # p = 0 everywhere also separates: test the force alone
    n = model.mesh.n_vertices
    opts = FractureOptions()
    u1 = _equilibrium(model, np.ones(n))
    _, r1, _ = model.forces(u1, np.ones(n), 1.0)
    peak = model.monitored_force(r1)
    st = FractureState(lam=1.0, u=u1, p=np.ones(n), H=np.zeros(n), peak_force=peak,
                       peak_lam=1.0)
    p0 = np.zeros(n)
    u0 = _equilibrium(model, p0)
    _, r0, _ = model.forces(u0, p0, 1.0)
    F0 = model.monitored_force(r0)
    assert F0 == pytest.approx(0.1 * peak, rel=1e-6) and F0 > opts.broken_fraction * peak
    assert not model.is_broken(p0, F0, st, 1.0, opts)  # the fraction alone: not broken
    assert model.residual_share(u0, p0, 1.0) == pytest.approx(1.0, rel=1e-6)
    assert model.is_broken(p0, F0, st, 1.0, opts, u=u0)
    assert model.broken_by(p0, F0, st, 1.0, opts, u=u0) == \
        "the residual stiffness K carries 100% of the force"
    assert model.broken_by(p0, 0.04 * peak, st, 1.0, opts) == "force below 0.05 of its peak"
    pc = np.ones(n)
    pc[model.mesh.vertex_sets["top"][4]] = 0.0  # one cracked vertex on the free edge
    uc = _equilibrium(model, pc)
    _, rc, _ = model.forces(uc, pc, 1.0)
    Fc = model.monitored_force(rc)
    assert Fc < peak and model.residual_share(uc, pc, 1.0) < 0.1
    assert not model.is_broken(pc, Fc, st, 1.0, opts, u=uc)


def test_default_separation_is_the_monitor_against_the_holding_sets():
    """Without ``separate`` the monitor set (right) is tested against the displacement
    sets that hold the strip and share no vertex with it (left, corner; not "all", which
    holds z everywhere): the run stops where the crack cuts the strip, exactly as with the
    explicit pair, and not before: every earlier recorded state is still connected."""
    opts = FractureOptions(dlam_max=0.05, dlam_min=1e-3)
    model = weak_band_strip(None)
    assert model.holders == ["left", "corner"]
    res = run_fracture(model, 1.0, n_steps=10, options=opts)
    assert res.broken and "broken" in res.reason
    # the summary names the rule: the separation of the monitor from the holding sets
    assert "separated: no uncracked path joins right and left + corner" in res.reason
    assert model.separated(res.state.p, opts.crack_threshold)
    assert not any(model.separated(s.p, opts.crack_threshold) for s in res.states[:-1])
    # stopped at the iterate of the break inside the running increment: recorded as such
    # (not converged, at_break), the only such step
    assert res.history[-1].at_break and not res.history[-1].converged
    assert not any(r.at_break for r in res.history[:-1])
    # every cutback is one rejected attempt, whose work is counted (the probes that
    # locate the initiation are not cutbacks)
    assert res.rejected["attempts"] == sum(r.cutbacks for r in res.history) > 0
    assert res.rejected["stagger"] >= res.rejected["attempts"] and res.rejected["newton"] > 0
    ref = run_fracture(weak_band_strip(("left", "right")), 1.0, n_steps=10, options=opts)
    assert [r.lam for r in res.history] == [r.lam for r in ref.history]
    assert res.history[-1].force == pytest.approx(ref.history[-1].force, rel=1e-12)
    # the post-break path on request: the run goes on past the separation
    full = run_fracture(model, 1.0, n_steps=10,
                        options=FractureOptions(dlam_max=0.05, dlam_min=1e-3,
                                                stop_when_broken=False))
    assert full.history[-1].lam == pytest.approx(1.0)
    k = next(i for i, s in enumerate(full.states) if model.separated(s.p, 0.05))
    assert abs(full.history[k].lam - res.history[-1].lam) <= 3e-3  # within a few dlam_min
