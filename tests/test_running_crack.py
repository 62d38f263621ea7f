"""The increment of a running crack in the staggered scheme
(docs/phasefield.md#the-running-crack-in-the-staggered-scheme-measured): the default
over-relaxation (``relax_running`` 1.9) reaches the same fixed point as the previous
default 1.5, in fewer iterations than that one needs. Counts are deterministic, so the
bound is exact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gelshell.fracture import FractureOptions, run_fracture
from gelshell.fracture.staggered import stagger
from gelshell.linsolve import make_solver
from gelshell.newton import TangentCache
from gelshell.verify.fracture_cases import notched_plate_model

#: the previous default over-relaxation of a running crack
OLD_RELAX = 1.5


@pytest.fixture(scope="module")
def before_the_run():
    """A coarse notched plate (l = 0.1, 200 triangles; the case of
    tests/test_monolithic.py's continuation test) at lam = 1.1, just below the load at
    which its crack runs, and its options (no break test: the fixed point is compared)."""
    model, _ = notched_plate_model(h_ratio=1.0, l=0.1)
    opts = FractureOptions(dlam_max=0.2, stop_when_broken=False)
    pre = run_fracture(model, 1.1, n_steps=6, options=opts)
    assert pre.completed
    return model, opts, pre.state


def _running(model, opts, st):
    """The staggered iteration of the running increment 1.1 -> 1.105 (smallest increment:
    no cutback, ``max_stagger_running``)."""
    y0 = model.amap.reduce(st.u)
    return stagger(model, st, 1.105, y0, None, opts, TangentCache(make_solver("auto")), 1.0,
                   False)


def test_default_over_relaxation_reaches_the_same_crack_in_fewer_iterations(before_the_run):
    model, opts, st = before_the_run
    assert opts.relax_running > OLD_RELAX
    new = _running(model, opts, st)
    old = _running(model, dataclasses.replace(opts, relax_running=OLD_RELAX), st)
    assert new.status == old.status == "converged", (new.reason, old.reason)
    assert new.running and old.running
    # the same fixed point: the same cracked vertices, p within 10 tol_p (both stop at
    # max |G(p) - p| <= tol_p), crack energy and force
    cracked_new, cracked_old = new.p < opts.crack_threshold, old.p < opts.crack_threshold
    assert cracked_old.sum() > 0 and np.array_equal(cracked_new, cracked_old)
    assert np.abs(new.p - old.p).max() < 10 * opts.tol_p
    pf = model.phasefield
    assert pf.crack_energy(new.p) == pytest.approx(pf.crack_energy(old.p), rel=1e-4)
    assert model.monitored_force(new.r) == pytest.approx(model.monitored_force(old.r),
                                                         rel=1e-3)
    # fewer iterations: a bound the old default does not meet (measured 91 and 118)
    assert new.stagger <= 100 < old.stagger
    assert new.newton < old.newton
