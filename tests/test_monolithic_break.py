"""The monolithic scheme's break test (issue 14 point 7, docs/phasefield.md#acceptance-cutbacks-fallback):
an increment whose crack ran is flagged ``running`` whichever of its solves it ran in, so
that :meth:`FractureModel.unstable_drop` (the break of a device that does not come apart)
sees it as in the staggered scheme."""

from __future__ import annotations

import pytest

from gelshell.fracture import FractureOptions, Monolithic
from gelshell.fracture.staggered import Attempt


def _capsule(size: float = 0.14, extra: tuple[str, ...] = ()):
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.run import _options, build_mesh, build_model

    cfg = load_config(example_path("capsule-compression"),
                      [f"geometry.params.size={size}", "solver.scheme=monolithic", *extra])
    model = build_model(cfg, build_mesh(cfg))
    return cfg, model, _options(cfg)


def test_running_crack_of_the_first_uzawa_solve_is_the_increments(monkeypatch) -> None:
    """With obstacles an increment is several monolithic solves with Uzawa updates between
    them (Monolithic._with_contact); the crack runs in the first (on the coarse sheared
    capsule: 110 pseudo-time steps) and the later ones start from its p. Measured before
    the fix: the attempt handed to the stepping was the last solve's (0 steps, running
    False), so the break rule never fired and the monolithic capsule-shear followed the
    post-break path to lam 0.927 (docs/seed_devices.md). Here the first solve of a real
    increment (coarse capsule-compression, h = 0.14 R, the plate pressing from lam = 0;
    > 1 solves) is marked as a running crack with a first cracked vertex: the increment's
    attempt must carry both (~1 s after the compilation)."""
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache

    cfg, model, opts = _capsule()
    st = model.initial_state()
    st.contact = model.contact.initial_state()
    y = model.amap.reduce(st.u)
    calls: list[Attempt] = []
    newton = Monolithic._newton

    def first_runs(self, *args, **kw):
        out = newton(self, *args, **kw)
        if not calls:
            out.running, out.first_crack = True, (7, 0.01, 3)
        calls.append(out)
        return out

    monkeypatch.setattr(Monolithic, "_newton", first_runs)
    tan = TangentCache(make_solver(opts.newton.linear_solver))
    att = Monolithic(opts)(model, st, 0.025, y, None, opts, tan, 1.0, True)
    assert att.status == "converged" and len(calls) > 1, (att.reason, len(calls))
    assert att.running and att.first_crack == (7, 0.01, 3)


@pytest.mark.parametrize("can_cut", [False, True])
def test_converged_increment_that_moved_p_beyond_dp_cut_is_running_at_the_smallest(
        monkeypatch, can_cut: bool) -> None:
    """A converged monolithic increment at the smallest increment (can_cut False) in which
    p moved by more than dp_cut is a running crack, as the staggered iteration flags it;
    above the smallest increment such a change is cut back before it converges, so a
    converged one is not flagged (the solve is replaced by one that returns a converged
    attempt with dp = 1.5 dp_cut and dp = 0.5 dp_cut)."""
    from gelshell.fracture.monolithic import CoupledSystem
    from gelshell.linsolve import make_solver
    from gelshell.newton import TangentCache
    from gelshell.verify.fracture_cases import notched_plate_model

    model, _ = notched_plate_model(h_ratio=1.0, l=0.1)
    opts = FractureOptions(scheme="monolithic", stable_only=False)
    st = model.initial_state()
    y = model.amap.reduce(st.u)
    for dp, expect in ((1.5 * opts.dp_cut, not can_cut), (0.5 * opts.dp_cut, False)):
        def converged(self, *args, dp=dp, **kw):
            return Attempt("converged", y=y, u=st.u, p=st.p, H=st.H, dp=dp)

        monkeypatch.setattr(Monolithic, "_newton", converged)
        mono = Monolithic(opts)
        mono.system = CoupledSystem(model)
        att = mono(model, st, 0.01, y, None, opts, TangentCache(make_solver("auto")), 1.0,
                   can_cut)
        assert att.status == "converged" and att.running is expect, (dp, can_cut)

