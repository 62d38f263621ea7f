"""Crack initiation located between steps (gelshell.fracture.initiation,
docs/phasefield.md#locating-the-initiation): on the homogeneous strip, whose AT2 phase field p(stretch)
is known in closed form (gelshell.phasefield.homogeneous_uniaxial_tension), the located
initiation load is the closed form's to the stated tolerance whatever the step count, while
the first cracked step's load is not."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel
from gelshell.newton import NewtonOptions
from gelshell.phasefield import PhaseFieldParams, homogeneous_uniaxial_tension
from gelshell.shell.model import Section

L, W, T = 2.0, 0.5, 0.05
MAT = Hydrogel(1.0, 2.17, 1e-3)
FP = PhaseFieldParams(0.15, 0.1)
SMAX = 1.4
#: the crack threshold of these runs: p = 0.85 is crossed at stretch ~1.25, on the
#: stable rising branch of the homogeneous strip (its stress peaks at p ~ 3/4), so the
#: homogeneous solution is the only one (no localisation) and p(lam) is smooth
THRESHOLD = 0.85
RTOL = 1e-3


def strip() -> FractureModel:
    """The 4 x 1 strip of tests/test_fracture.py pulled to stretch SMAX at lam = 1."""
    mesh = rectangle(4, 1, L, W)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"),
           Displacement.prescribed("right", x=(SMAX - 1.0) * L)]
    return FractureModel(mesh, Section(T, MAT), FP, bcs)


def options(rtol: float, scheme: str = "staggered") -> FractureOptions:
    return FractureOptions(newton=NewtonOptions(rtol=1e-11), tol_p=1e-9, tol_r=1e-9,
                           crack_threshold=THRESHOLD, initiation_rtol=rtol, scheme=scheme)


def closed_form_lam() -> float:
    """The load factor at which the homogeneous AT2 solution has p = THRESHOLD."""
    s = brentq(lambda s: float(homogeneous_uniaxial_tension(
        s, MAT.params(), FP.Gc, FP.l)["p"]) - THRESHOLD, 1.0 + 1e-9, SMAX)
    return (s - 1.0) / (SMAX - 1.0)


@pytest.mark.parametrize("scheme", ["staggered", "monolithic"])
def test_located_initiation_is_the_closed_form_for_any_step_count(scheme: str) -> None:
    """4 and 17 first increments: the step-based initiation loads (the first cracked steps)
    differ from the closed form by ~0.1 and from each other (by 0.007-0.02); the located ones agree with
    the closed form and with each other within the tolerance RTOL |lam_end - lam0|, and
    the monitored displacement at initiation is the prescribed one at that load."""
    model, lam_c = strip(), closed_form_lam()
    located, stepped = [], []
    for n in (4, 17):
        res = run_fracture(model, 1.0, n_steps=n, options=options(RTOL, scheme))
        ini = res.initiation
        assert ini is not None and ini.located == "cut back"
        # the step-based values are kept and are the step's
        rec = res.history[ini.step]
        assert ini.step_lam == rec.lam and ini.step_displacement == rec.displacement_monitor
        assert res.history[ini.step - 1].min_p >= THRESHOLD > rec.min_p
        assert ini.lam_tolerance <= RTOL
        assert abs(ini.lam - lam_c) <= RTOL
        assert abs(ini.displacement - ini.lam * (SMAX - 1.0) * L) <= 1e-9 * L
        located.append(ini.lam)
        stepped.append(ini.step_lam)
    assert abs(located[0] - located[1]) <= RTOL
    # what locating fixes: the steps' own loads are far off (more than 10 tolerances)
    # and differ between the two runs by more than the located ones may
    assert min(abs(s - lam_c) for s in stepped) > 10 * RTOL
    assert abs(stepped[0] - stepped[1]) > 2 * RTOL


def test_initiation_not_located_with_zero_tolerance_and_steps_unchanged() -> None:
    """initiation_rtol = 0: the initiation is the first cracked step's load (the behaviour
    before locating); locating changes no step of the run (its probes are side solves);
    a tolerance wider than the increment needs no probe."""
    model = strip()
    plain = run_fracture(model, 1.0, n_steps=4, options=options(0.0))
    loc = run_fracture(model, 1.0, n_steps=4, options=options(RTOL))
    a, b = plain.initiation, loc.initiation
    assert a is not None and b is not None
    assert a.located == "step" and a.probes == 0 and a.lam == a.step_lam
    assert b.probes > 0 and b.step == a.step and b.step_lam == a.lam
    assert [r.lam for r in plain.history] == [r.lam for r in loc.history]
    for s, t in zip(plain.states, loc.states):
        assert np.array_equal(s.u, t.u) and np.array_equal(s.p, t.p)
    # a tolerance wider than the step's increment: no probe, min p's zero on the line
    # between the two steps (inside the increment, nearer the closed form than the step)
    wide = run_fracture(model, 1.0, n_steps=4, options=options(0.5)).initiation
    assert wide is not None and wide.located == "interpolated" and wide.probes == 0
    below = plain.history[a.step - 1].lam
    assert below < wide.lam < a.lam and wide.lam_tolerance == a.lam - below
    assert abs(wide.lam - closed_form_lam()) < abs(a.lam - closed_form_lam())


def test_summary_line_says_how_the_initiation_was_obtained() -> None:
    """`gelshell run` prints the located load and displacement and the bracket, and a
    manifest written before locating (no displacement, no "located") as before."""
    from gelshell.cli.run import initiation_line

    new = {"step": 5, "lam": 0.630824, "displacement": 0.504659, "located": "cut back",
           "lam_tolerance": 5e-4, "probes": 3}
    line = initiation_line(new)
    assert "load factor 0.630824, displacement 0.504659" in line
    assert "between steps 4 and 5" in line and "3 extra increments" in line
    inside = dict(new, located="interpolated", probes=0)
    assert "interpolated in step 5's increment of 0.0005" in initiation_line(inside)
    old = {"step": 5, "lam": 0.727941}
    assert initiation_line(old) == "crack initiation at load factor 0.727941 (at step 5)"


def test_located_initiation_is_the_same_resumed_and_without_kept_states() -> None:
    """The located load does not depend on what the run keeps: a run with keep_states
    off, and a run stopped by max_steps before the cracked step and continued from its
    last state (restart entries included, as a checkpoint holds them), locate the
    initiation at the uninterrupted run's load bit for bit (the first probe's estimate
    uses the step before the last uncracked one; read from the kept states it was
    missing in both: 0.6308236664 against 0.6308236684)."""
    import dataclasses

    from gelshell.fracture import FractureState

    model, opts = strip(), options(RTOL)
    full = run_fracture(model, 1.0, n_steps=17, options=opts)
    assert full.initiation is not None and full.initiation.probes > 0
    k = full.initiation.step
    lean = run_fracture(model, 1.0, n_steps=17,
                        options=dataclasses.replace(opts, keep_states=False))
    cut = run_fracture(model, 1.0, n_steps=17, options=opts, max_steps=k - 1)
    assert cut.initiation is None
    ck = {key: np.asarray(v) for key, v in cut.state.to_arrays().items()}
    more = run_fracture(model, 1.0, n_steps=17, options=opts,
                        state=FractureState.from_arrays(ck))
    for res in (lean, more):
        assert res.initiation is not None and res.initiation.step == k
        assert res.initiation.lam == full.initiation.lam
        assert res.initiation.displacement == full.initiation.displacement


def test_closing_probe_closes_the_bracket_when_the_estimate_is_right() -> None:
    """The probe placement's last move (initiation._closing), over a grid of brackets,
    estimates and offset probes: the probe only moves towards the estimate (never past
    it), and where the estimate lies within the tolerance of an end, the outcome the
    estimate predicts (intact below it, cracked above it) leaves a bracket no wider than
    the tolerance, so that a right estimate costs no further probe."""
    from gelshell.fracture.initiation import _closing

    tol = 1.0
    checked = 0
    for width in (1.05, 1.4, 1.6, 2.5, 10.0):
        for tz in np.linspace(0.01, width - 0.01, 23):
            for t in (tz - 0.5, tz - 0.25, tz, tz + 0.25, tz + 0.5):
                r = _closing(t, tz, width, tol)
                # the final clip of locate_initiation: at least tol/2 inside either end
                r = float(np.clip(r, 0.5 * tol, width - 0.5 * tol))
                t_c = float(np.clip(t, 0.5 * tol, width - 0.5 * tol))
                if t == tz:  # a probe at the estimate is not moved
                    assert r == t_c
                    continue
                # towards the estimate only, on the side the offset chose
                assert min(t_c, tz) - 1e-12 <= r <= max(t_c, tz) + 1e-12 or r == t_c
                below = t < tz
                left = width - r if below else r  # the bracket the predicted outcome leaves
                if (below and width - tz < tol) or (not below and tz < tol):
                    assert left <= tol, (width, tz, t, r)
                    checked += 1
    assert checked > 50  # the grid reaches the closing cases


def _synthetic_location(dip: float) -> tuple[object, list[float], float, float]:
    """locate_initiation on a synthetic g(lam) = min p - threshold (no mechanics: the
    increment solver is replaced by one that returns p from a closed form), smooth and
    convex decreasing through zero at LAM_C, crossed smoothly as the biosensor's sensor
    crosses it (its cracked step 0.035 past the crossing); ``dip`` > 0: a probe within ``dip`` below LAM_C is cracked by an iterate while its last
    iterate lies above the threshold again, as on the seed-size biosensor-gc0.6.
    Returns (Located, probe loads, LAM_C, tol)."""
    from gelshell.fracture.initiation import locate_initiation
    from gelshell.fracture.staggered import Attempt
    from gelshell.fracture import FractureState

    lam_c, thr, tol = 0.93849, 0.05, 2e-3

    def g(lam: float) -> float:  # convex, decreasing, zero at lam_c
        return 0.02 * (np.exp(-20.0 * (lam - 0.9)) - np.exp(-20.0 * (lam_c - 0.9)))

    loads: list[float] = []

    def solve(model, st, lam, *args, **kw):  # noqa: ANN001, ANN202 - the Solver's call
        loads.append(lam)
        p = np.full(3, thr + g(lam))
        att = Attempt("converged", y=np.zeros(2), u=np.zeros(2), p=p, H=np.zeros(3),
                      newton=1)
        if g(lam) < 0.0:
            att.first_crack = (0, float(p[0]), 1)
        elif lam > lam_c - dip:  # an iterate dipped below the threshold
            att.first_crack = (0, thr - 1e-4, 1)
        return att

    lo_lam, hi_lam = 0.91, 0.97299
    below = FractureState(lam=lo_lam, u=np.zeros(2), p=np.full(3, thr + g(lo_lam)),
                          H=np.zeros(3))
    above = Attempt("converged", y=np.zeros(2), u=np.zeros(2),
                    p=np.full(3, thr + g(hi_lam)), H=np.zeros(3), first_crack=(0, 0.0, 3))
    watch = np.ones(3, bool)
    before = (0.88, g(0.88))
    loc = locate_initiation(None, FractureOptions(), solve, below, np.zeros(2), 0.0, 1.0,
                            hi_lam, above, 0.0, watch, tol, before)
    return loc, loads, lam_c, tol


@pytest.mark.parametrize("dip", [0.0, 1e-3])
def test_probes_survive_a_cracked_probe_whose_last_iterate_is_intact(dip: float) -> None:
    """A bracket of 31 tolerances around a smooth crossing (the step before the crack at
    0.91, the cracked step at 0.973) is narrowed to the tolerance in at most three probes,
    the located load within the tolerance of the crossing, also when probes within half a
    tolerance below the crossing are cracked by an iterate while their last iterate lies
    above the threshold again (fails with that last iterate's g > 0 kept at the cracked
    end: no estimate, bisection, six probes)."""
    loc, loads, lam_c, tol = _synthetic_location(dip)
    assert loc.lam_above - loc.lam_below <= tol
    assert loc.lam_below <= loc.lam <= loc.lam_above
    assert abs(loc.lam - lam_c) <= tol
    assert loc.probes == len(loads) <= 3
