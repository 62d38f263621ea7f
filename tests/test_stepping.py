"""The stepping's rule against wasted attempts (issue 14,
docs/phasefield.md#increments-that-overshoot-measured): an increment whose staggered
iteration diverges is cut at once, not after early_cut_check iterations."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.fracture import FractureOptions
from gelshell.fracture.staggered import DIVERGING, Attempt, _diverging, _verdict

OPTS = FractureOptions()


def _attempt() -> Attempt:
    return Attempt("stalled", p=np.ones(3), u=np.zeros(3), r=np.zeros(3))


def _verdict_of(hist: list[float], opts: FractureOptions, can_cut: bool,
                out: Attempt) -> str | None:
    """The verdict at the start of the staggered iteration after ``hist`` (far from
    converged: the residual test cannot pass)."""
    limit = opts.max_stagger if can_cut else opts.max_stagger_running
    return _verdict(None, None, 1.0, opts, out, len(hist) + 1, hist[-1], 1.0, 1e-12,  # type: ignore[arg-type]
                    hist, limit, can_cut)[0]


@pytest.mark.parametrize("hist,cut", [
    ([0.04, 0.03, 0.02, 0.022, 0.024, 0.026], True),     # grew in each of the last three
    ([0.04, 0.03, 0.02, 0.022, 0.021, 0.026], False),    # not in a row
    ([0.04, 0.03, 0.02, 0.01, 0.005, 0.002], False),     # contracting
    ([0.01, 0.02, 0.03], False),                         # too few to tell
])
def test_a_diverging_staggered_iteration_is_cut_at_once(hist, cut):
    """Cut (halved, not "stuck": no jump to dlam_min for it) as soon as max |dp| grew
    in DIVERGING iterations in a row, before the contraction test after early_cut_check
    iterations; not while it contracts; never at the smallest increment (can_cut False:
    there the crack runs) nor with early_cut_check = 0 (no early cuts)."""
    assert DIVERGING == 3
    assert _diverging(hist) is cut
    out = _attempt()
    assert (_verdict_of(hist, OPTS, True, out) == "return") is cut
    if cut:
        assert out.status == "cut" and not out.stuck  # halved, no jump to dlam_min
        assert out.reason.startswith("staggered iteration diverging")
    else:
        assert out.status == "stalled"
    assert _verdict_of(hist, OPTS, False, _attempt()) is None
    assert _verdict_of(hist, FractureOptions(early_cut_check=0), True, _attempt()) is None
