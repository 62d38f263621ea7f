"""The monolithic scheme with a rigid obstacle: every Newton solve of an increment is at
frozen contact multipliers (the predictor's fallback too), and an exact resume rebuilds
the cached coupled Jacobian at the multipliers it was assembled at (restart
``mono_contact_*``, docs/results.md#exact-resume)."""

from __future__ import annotations

import numpy as np


def test_monolithic_capsule_plates_run_continued_from_its_last_state_is_bit_for_bit():
    """capsule-compression (frictionless plate) on a coarse eighth (h = 0.14 R), monolithic:
    the arrays of step 3's state (restart entries included), taken as a run's checkpoint
    takes them (in its callback), continue to the uninterrupted run's step 4 bit for bit.
    Step 3's cached Jacobian was assembled at multipliers whose contact set
    (lam_n - rho g > 0) is not that of the initial (zero) multipliers; rebuilt at the
    initial ones (the old restore) the resumed step 4 cut back to lam = 0.0404 instead of
    reaching 0.0457 (session 11; since the monolithic Newton starts from a feasible point,
    session 12, the steps are the four of 0.01875 to lam_end = 0.075; ~2 s after the
    first compilation)."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import FractureState, run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path("capsule-compression"),
                      ["geometry.params.size=0.14", "solver.lam_end=0.075",
                       "solver.steps=4", "solver.dlam_max=0.01875",
                       "solver.scheme=monolithic",
                       # the step sequence below was measured at the library's penalty
                       # (the config's own 10 takes step 4 to lam_end in fewer steps)
                       "obstacle[0].penalty=100"])
    model = build_model(cfg, build_mesh(cfg))
    opts = _options(cfg)
    saved = {}

    def checkpoint(rec, st):
        if rec.step == 3:  # copies: the run goes on
            saved.update({k: np.array(v) for k, v in st.to_arrays().items()})

    full = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, max_steps=4,
                        callback=checkpoint)
    assert "restart.mono_y" in saved and "restart.mono_contact_lam_n" in saved
    assert saved["contact_lam_n"].any()  # the plate presses at step 3
    more = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, max_steps=4,
                        state=FractureState.from_arrays(saved))
    assert [r.step for r in more.history] == [3, 4]
    np.testing.assert_array_equal(more.column("lam"), full.column("lam")[3:])
    np.testing.assert_array_equal(more.column("force"), full.column("force")[3:])
    np.testing.assert_array_equal(more.state.u, full.state.u)
    np.testing.assert_array_equal(more.state.contact.lam_n, full.state.contact.lam_n)


def test_monolithic_fallback_from_the_last_solution_keeps_the_contact_multipliers(
        monkeypatch):
    """When the first solve of an increment fails at once (the predictor led nowhere), the
    monolithic scheme tries again from the last solution: that solve is at the state's
    contact multipliers, with their Uzawa updates, as the first one (capsule-compression,
    coarse eighth, the plate pressing from lam = 0). Measured before: it ran without any
    contact (CoupledSystem.contact_state None), so a converged retry would accept a state
    with no contact forces and no multipliers (att.contact None). The retry's answer is
    the direct solve's from the same start bit for bit (~1 s after the compilation)."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import Monolithic
    from gelshell.fracture.staggered import Attempt
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path("capsule-compression"),
                      ["geometry.params.size=0.14", "solver.scheme=monolithic"])
    model = build_model(cfg, build_mesh(cfg))
    opts = _options(cfg)
    st = model.initial_state()
    st.contact = model.contact.initial_state()
    y = model.amap.reduce(st.u)
    lam = 0.025
    seen = []
    newton = Monolithic._newton

    def first_fails(self, *args, **kw):
        seen.append(self.system.contact_state)
        if len(seen) == 1:
            return Attempt("failed", reason="forced: the predictor led nowhere")
        return newton(self, *args, **kw)

    def step(mono, fallback):
        tan = TangentCache(make_solver(opts.newton.linear_solver))
        return mono(model, st, lam, y, fallback, opts, tan, 1.0, True)

    monkeypatch.setattr(Monolithic, "_newton", first_fails)
    again = step(Monolithic(opts), y)
    assert len(seen) > 2 and all(cs is not None for cs in seen), seen
    monkeypatch.setattr(Monolithic, "_newton", newton)
    direct = step(Monolithic(opts), None)
    assert again.status == direct.status == "converged"
    assert again.contact is not None and again.contact.lam_n.any()  # the plate presses
    np.testing.assert_array_equal(again.contact.lam_n, direct.contact.lam_n)
    np.testing.assert_array_equal(again.u, direct.u)
    t = cfg.parts[0].thickness
    assert model.contact.gaps(again.u, lam).min() > -1e-6 * t
