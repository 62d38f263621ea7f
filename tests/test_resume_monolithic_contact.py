"""Exact resume of a monolithic run with a rigid obstacle: the cached coupled Jacobian is
rebuilt at the contact multipliers it was assembled at (restart ``mono_contact_*``,
docs/results.md#exact-resume)."""

from __future__ import annotations

import numpy as np


def test_monolithic_capsule_plates_run_continued_from_its_last_state_is_bit_for_bit():
    """capsule-compression (frictionless plate) on a coarse eighth (h = 0.14 R), monolithic:
    a run stopped by max_steps after step 3 and continued from its last state's arrays
    (as a checkpoint holds them) takes the uninterrupted run's step 4 bit for bit. Step 3's
    cached Jacobian was assembled at multipliers whose contact set (lam_n - rho g > 0)
    is not that of the initial (zero) multipliers; rebuilt at the initial ones (the old
    restore) the resumed step 4 cut back to lam = 0.0404 instead of reaching 0.0457
    (~30 s CPU in all, most of it the first compilation)."""
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.fracture import FractureState, run_fracture
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path("capsule-compression"),
                      ["geometry.params.size=0.14", "solver.lam_end=0.05625",
                       "solver.steps=3", "solver.dlam_max=0.01875",
                       "solver.scheme=monolithic"])
    model = build_model(cfg, build_mesh(cfg))
    opts = _options(cfg)
    full = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, max_steps=4)
    cut = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, max_steps=3)
    ck = {k: np.asarray(v) for k, v in cut.state.to_arrays().items()}
    assert "restart.mono_y" in ck and "restart.mono_contact_lam_n" in ck  # a cached Jacobian
    assert cut.state.contact.lam_n.any()  # the plate presses at the cut
    more = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, opts, max_steps=4,
                        state=FractureState.from_arrays(ck))
    assert [r.step for r in more.history] == [3, 4]
    np.testing.assert_array_equal(more.column("lam"), full.column("lam")[3:])
    np.testing.assert_array_equal(more.column("force"), full.column("force")[3:])
    np.testing.assert_array_equal(more.state.u, full.state.u)
    np.testing.assert_array_equal(more.state.contact.lam_n, full.state.contact.lam_n)
