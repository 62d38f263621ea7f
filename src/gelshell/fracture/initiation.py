"""Crack initiation located between two steps: :func:`locate_initiation` narrows the load
interval between the last accepted step without a cracked vertex and the first one with
one, by solving extra increments from the uncracked end, until it is no wider than a stated
tolerance in the load factor (docs/phasefield.md#definitions).

Why a cut-back and not an interpolation between the two steps: the quantity that decides
(the smallest p of the watched vertices) is smooth in lam only while the damage is diffuse;
at the step where the first vertex cracks the crack has often run (an unstable branch ends
within the increment), so the two steps' values say little about where the threshold was
crossed, and an interpolation would still depend on where the steps fell. The cut-back
answers the question the step-based definition asks ("the first load at which a vertex is
cracked") on a grid as fine as the tolerance, whatever the step sizes were, at the price of
a few increments. The probes are placed on g(lam) = min p - threshold: an inverse
quadratic estimate through an earlier uncracked point and the bracket's ends (the step
before, then the previous uncracked probe), else the Illinois-weighted line through the
ends, moved past the estimate away from the end the last probe moved (by tol/2, doubled
per further probe on that side) so that a good estimate closes the bracket at once, but no
further than the point where the outcome the estimate predicts closes it (an estimate
within tol of an end: the probe at tol from that end, :func:`_closing`), and bisection when
three probes did not halve the bracket: a smooth crossing costs two or three probes, a
kinked or running one about a bisection's log2(dlam / tol). The first probe goes
:data:`FIRST_BELOW` tolerances below its estimate, on the uncracked side, because (a) the
first estimate overshoots (the chord of a convex decreasing g does, and the quadratic only
in part: measured 0.45-1.9e-3 of the load path above the located crossing on the coarse
and the seed-size biosensor-gc0.6, both schemes), and (b) an intact probe moves the
uncracked end to itself, so every later probe is a short increment from near the crossing,
whereas after a cracked one the next probe again starts from the step before and crosses
the whole increment (on the seed-size biosensor, staggered, first probe at its estimate:
67 and 56 s wall on a loaded machine for the two probes from the step, 9 s for the one
from an intact probe). A cracked probe's g is the dip below the threshold that made it
cracked when its last iterate lies above the threshold again.

Each probe is an ordinary increment started from the uncracked end of the bracket, solved
by one increment solver of the run's scheme and one tangent cache that all probes of the
location share (new for each location, not the run's), so that (a) the probes follow the
loading path as a run with finer steps would (H = max over the path), and (b) the run's own
steps, its cached tangents and its restart state are exactly those of a run without
locating: history.csv (but for the cracked step's wall, which includes the probes' time)
and the checkpoints do not change, and a resumed run locates the same initiation from the
same states (the first estimate's earlier point is kept by the stepping and saved with it,
not read from the kept states). Shared by the probes, the first probe's tangent (or the
monolithic Jacobian) serves all later ones while it contracts (modified Newton): one
tangent assembly per location on the coarse biosensor-gc0.6 by either scheme and on the
strip of tests/test_initiation_located.py (docs/phasefield.md#locating-the-initiation).
Why not the run's cache: its tangent is the cracked step's (assembled at a damaged state,
so a poor start at the uncracked end), and a factor is valid only until its solver's next
factorisation (:class:`gelshell.linsolve.PardisoSolver`), so a probe that re-assembled in
it would leave the run a tangent other than the one an uninterrupted run without locating
continues with.

The default tolerance (``FractureOptions.initiation_rtol`` = 2e-3 of the load path) is
twice the default smallest increment: an initiation in an increment that the stepping had
already cut to (or just above) its smallest, as at a crack that runs, is not probed again,
since a probe there costs a running crack's iterations (up to ``max_stagger``) to gain one
smallest increment; 2e-3 of the path is 0.2 % of the displacement at an initiation at the
end of the path, well inside the 2 % to which two schemes must agree (issue 14).

A probe counts as cracked when a watched vertex fell below the crack threshold in it, and
also when it did not converge at all ("cut"/"failed"): above the smallest increment that is
the stepping's sign of an equilibrium branch that ends within the increment (a crack about
to run), so the initiation lies below that load.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..linsolve import make_solver
from ..newton import TangentCache
from .model import FractureModel
from .staggered import Attempt
from .state import NO_ITERATIONS, FractureOptions, FractureState

log = logging.getLogger(__name__)

__all__ = ["Located", "locate_initiation"]

#: the probes of one location at most (a bisection from a bracket of the whole load path to
#: 1e-3 of it needs 10)
MAX_PROBES = 16

Solver = Callable[..., Attempt]

#: the first probe lies this many tolerances below its estimate (on the uncracked side):
#: the first estimates overshot the located crossing by 0.23-0.97 tolerances (coarse and
#: seed-size biosensor-gc0.6, both schemes), and at 1.0 the seed-size staggered first probe
#: fell 0.035 tolerances below the crossing, where it was cracked (module docstring)
FIRST_BELOW = 1.5


@dataclass(frozen=True)
class Located:
    """Where the threshold was crossed: load factor ``lam`` and monitored displacement
    ``displacement`` there (both interpolated in the final bracket [lam_below, lam_above]
    on min p), the first cracked vertex and its p in the probe at ``lam_above`` (None: the
    step's own), and the cost of the probes (their Newton and staggered iterations, tangent
    assemblies and wall seconds)."""

    lam: float
    displacement: float
    lam_below: float
    lam_above: float
    vertex: int | None
    p: float
    probes: int
    newton: int
    stagger: int
    wall: float
    tangents: int = 0


@dataclass
class _End:
    """One end of the bracket: its load, g = min watched p - threshold (NaN: unknown),
    monitored displacement, and (uncracked end only) the state and y to continue from."""

    lam: float
    g: float
    disp: float
    state: FractureState | None = None
    y: np.ndarray | None = None
    fnorm: float = 1.0
    vertex: int | None = None
    p: float = float("nan")


def _g(p: np.ndarray | None, watch: np.ndarray, thr: float) -> float:
    return float(np.min(p[watch])) - thr if p is not None and watch.any() else float("nan")


def _quadratic(pp: tuple[float, float] | None, lo: _End, hi: _End) -> float | None:
    """Inverse quadratic interpolation (lam as a quadratic in g, at g = 0) through an
    earlier uncracked point ``pp`` = (lam, g), the uncracked end and the cracked end; None
    unless the three g are finite and ordered as an ascending load makes them (g_pp > g_lo
    > 0 >= g_hi) and the zero lies inside the bracket. Why: min p bends (convex in lam
    for AT2), so the line through the bracket's ends approaches its zero from one side;
    the quadratic through three points follows the bend (Brent's method does the same)."""
    if pp is None:
        return None
    (l0, g0), (l1, g1), (l2, g2) = pp, (lo.lam, lo.g), (hi.lam, hi.g)
    if not all(np.isfinite(v) for v in (g0, g1, g2)) or not g0 > g1 > 0.0 >= g2:
        return None
    x = (l0 * g1 * g2 / ((g0 - g1) * (g0 - g2)) + l1 * g0 * g2 / ((g1 - g0) * (g1 - g2))
         + l2 * g0 * g1 / ((g2 - g0) * (g2 - g1)))
    return x if min(lo.lam, hi.lam) < x < max(lo.lam, hi.lam) else None


#: a closing probe lies this share of the tolerance inside it, so that the bracket it
#: leaves is no wider than the tolerance in spite of round-off
_INSIDE = 1e-9


def _closing(t: float, tz: float, width: float, tol: float) -> float:
    """The probe's distance from the uncracked end along the load: ``t`` (as the offset
    past the estimate placed it) moved towards the estimate ``tz`` (in (0, ``width``), the
    bracket's width > ``tol``) to the nearest point whose expected outcome closes the
    bracket, if that point lies on the same side of the estimate: a probe below the
    estimate (expected intact) leaves [t, width], one above it (expected cracked) [0, t],
    and either is accepted once no wider than ``tol``; a probe at the estimate is not
    moved. Why: the offset past the estimate (tol/2, doubled) guards against an estimate
    that is off, but when the estimate lies within ``tol`` of an end, a probe tol/2 past it
    may leave a bracket just wider than ``tol`` and cost one more probe (the coarse
    biosensor-gc0.6, staggered: its second probe left 2.46e-3 for a tolerance of 2e-3).
    Moving towards the estimate only keeps the probe on the side the offset chose."""
    near = (1.0 - _INSIDE) * tol
    above_ok = tz < tol           # [0, t] closes for any t in [tz, tol)
    below_ok = width - tz < tol   # [t, width] closes for any t in (width - tol, tz]
    if t < tz and below_ok and width - t > tol:
        return width - near
    if t > tz and above_ok and t > tol:
        return near
    return t


def _interp(lo: _End, hi: _End, g_lo: float, g_hi: float) -> float | None:
    """The zero of the line through (lo.lam, g_lo) and (hi.lam, g_hi), None if undefined."""
    if not (np.isfinite(g_lo) and np.isfinite(g_hi)) or g_lo <= 0.0 or g_hi > 0.0 \
            or g_lo == g_hi:
        return None
    return lo.lam + (hi.lam - lo.lam) * g_lo / (g_lo - g_hi)


def locate_initiation(model: FractureModel, opts: FractureOptions, solve: Solver,
                      below: FractureState, y_below: np.ndarray, disp_below: float,
                      fnorm_below: float, above_lam: float, above: Attempt,
                      disp_above: float, watch: np.ndarray, tol: float,
                      before: tuple[float, float] | None = None,
                      peak_level: float = 0.0) -> Located:
    """Narrow [below.lam, above_lam] (the last uncracked step's state, y (n_free,), monitored
    displacement and force level; the first cracked step's load, attempt and displacement)
    to a width <= ``tol`` (> 0) in lam by probe increments of ``solve`` (a fresh increment
    solver of the run's scheme) from the uncracked end; ``watch`` (n,) the vertices that
    count; ``before`` (lam, min watched p - threshold) of the step before ``below`` (None:
    unknown), for the first probe's quadratic estimate; ``peak_level`` the largest force
    level of the load path up to ``below`` (the floor of the probes' tolerances, as the
    run's steps have it). See the module docstring for the rules."""
    t0 = time.perf_counter()
    thr = opts.crack_threshold
    tan = TangentCache(make_solver(opts.newton.linear_solver))
    lo = _End(below.lam, _g(below.p, watch, thr), disp_below, below, y_below, fnorm_below)
    hi = _End(above_lam, _g(above.p, watch, thr), disp_above)
    y_hi = above.y if not above.running else None  # a crack that ran: no guess from it
    lo_prev: _End | None = None
    probes = newton = stagger = tangents = 0
    g_lo, g_hi = lo.g, hi.g  # Illinois-weighted copies of lo.g, hi.g
    side = 0                 # which end the last probe moved: -1 lo, +1 hi
    same = 0                 # probes in a row that moved that end
    widths: list[float] = []  # the bracket's width before each probe
    while abs(hi.lam - lo.lam) > tol and probes < MAX_PROBES:
        width = abs(hi.lam - lo.lam)
        widths.append(width)
        s = 1.0 if hi.lam > lo.lam else -1.0
        pp = (lo_prev.lam, lo_prev.g) if lo_prev is not None else before
        z = _quadratic(pp, lo, hi)
        if z is None:
            z = _interp(lo, hi, g_lo, g_hi)
        x = z
        if z is not None and side != 0:
            # past the estimate, away from the end the last probes moved (by tol/2, doubled
            # for each further probe on that side): an estimate within tol/2 of the zero
            # then closes the bracket with this probe
            x = z - side * s * 0.5 * tol * 2.0 ** (same - 1)
        elif z is not None:
            # the first probe: FIRST_BELOW tolerances below the estimate, so that it is
            # likely intact and the later probes start near the crossing (module docstring)
            x = z - s * FIRST_BELOW * tol
        if x is None or z is None or (len(widths) > 3 and width > 0.5 * widths[-4]):
            # no usable estimate, or three probes did not halve the bracket: bisect
            x = 0.5 * (lo.lam + hi.lam)
        else:
            # no further past the estimate than a probe that closes the bracket if the
            # estimate is right
            x = lo.lam + s * _closing(s * (x - lo.lam), s * (z - lo.lam), width, tol)
        # at least tol/2 inside either end: every probe shrinks the bracket by >= tol/2,
        # and a probe just past an accurate estimate closes it
        x = lo.lam + s * float(np.clip(s * (x - lo.lam), 0.5 * tol, width - 0.5 * tol))
        # the start: secant through the last two uncracked ends, else towards a smooth
        # cracked end, else the uncracked end itself
        assert lo.y is not None and lo.state is not None
        if lo_prev is not None and lo_prev.y is not None and lo_prev.lam != lo.lam:
            guess = lo.y + (lo.y - lo_prev.y) * ((x - lo.lam) / (lo.lam - lo_prev.lam))
        elif y_hi is not None and hi.lam != lo.lam:
            guess = lo.y + (y_hi - lo.y) * ((x - lo.lam) / (hi.lam - lo.lam))
        else:
            guess = lo.y
        att = solve(model, lo.state, x, guess, lo.y, opts, tan, lo.fnorm, True, watch,
                    peak_level=peak_level)
        probes += 1
        newton += att.newton
        stagger += att.stagger
        tangents += att.tangents
        cracked = att.first_crack is not None or att.status != "converged"
        if cracked:
            # an unconverged probe's iterate is no state: no displacement from it (the
            # located value then falls back on the uncracked end's)
            disp = _disp(model, att, x, opts) if att.status == "converged" else float("nan")
            v, pv = (att.first_crack[0], att.first_crack[1]) if att.first_crack else \
                (None, float("nan"))
            # g of a cracked probe: its last iterate's, or the dip below the threshold
            # that made it cracked if the last iterate is above it again (the staggered
            # iterates' p need not decrease: seen on the seed-size biosensor-gc0.6, last
            # iterate 1.5e-5 above the threshold; a g > 0 at the cracked end left no
            # estimate, and five bisection probes followed)
            g_cr = min(_g(att.p, watch, thr), pv - thr) if att.first_crack else float("nan")
            hi = _End(x, g_cr, disp, vertex=v, p=pv)
            y_hi = att.y if att.status == "converged" and not att.running else None
            g_hi = hi.g
            if side == 1:
                g_lo *= 0.5  # Illinois: the other end has not moved twice in a row
            same = same + 1 if side == 1 else 1
            side = 1
        else:
            st = att.state(x)
            lo_prev = lo
            lo = _End(x, _g(att.p, watch, thr), _disp(model, att, x, opts), st, att.y,
                      max(att.force_level, 1e-300))
            g_lo = lo.g
            if side == -1:
                g_hi *= 0.5
            same = same + 1 if side == -1 else 1
            side = -1
        log.debug("initiation probe %d at lam = %.8g: %s (min p - threshold %.3g; %d "
                  "Newton, %d staggered iterations, %d tangents)", probes, x,
                  "cracked" if cracked else "intact", _g(att.p, watch, thr), att.newton,
                  att.stagger, att.tangents)
    x = _interp(lo, hi, lo.g, hi.g)
    if x is None:
        x = hi.lam
    t = (x - lo.lam) / (hi.lam - lo.lam) if hi.lam != lo.lam else 1.0
    disp = lo.disp + t * (hi.disp - lo.disp) if np.isfinite(hi.disp) else lo.disp
    out = Located(float(x), float(disp), lo.lam, hi.lam, hi.vertex, hi.p, probes, newton,
                  stagger, time.perf_counter() - t0, tangents)
    log.info("crack initiation located in [%.8g, %.8g] (lam = %.8g) by %d probe "
             "increments (%d Newton, %d staggered iterations, %d tangents, %.2f s)",
             lo.lam, hi.lam, out.lam, probes, newton, stagger, tangents, out.wall)
    return out


def _disp(model: FractureModel, att: Attempt, lam: float, opts: FractureOptions) -> float:
    """The monitored displacement of an attempt's last iterate (NaN without one)."""
    if att.u is None or att.r is None or att.p is None or att.H is None:
        return float("nan")
    return float(model.record(0, att.state(lam), att.r, att.E, att.rn, NO_ITERATIONS,
                              opts).displacement_monitor)
