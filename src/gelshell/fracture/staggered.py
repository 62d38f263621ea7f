"""The staggered iteration of one load increment (alternate minimisation, see
:mod:`gelshell.fracture`): mechanics at frozen p, history, phase field, repeated until both
fields are consistent; with Anderson acceleration of the fixed point and over-relaxation
while a crack runs."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..newton import ModifiedNewtonResult, TangentCache, modified_newton
from ..problem import ShellProblem
from .model import FractureModel
from .state import FractureOptions, FractureState

log = logging.getLogger(__name__)

__all__ = ["Attempt", "stagger", "LEVEL_FLOOR"]

#: The force level of the staggered tests (and of the inner Newton tolerance) is at least
#: this fraction of the largest force level the load path has seen. Why: the level is the
#: norm of the current forces, reactions included, so where the boundary conditions unload
#: the structure to exactly zero (frames ending at zero, a load factor back at 0) it falls
#: to the residual's round-off, and "tol_r times the level" then lies below what the solve
#: can reach: the staggered iteration ran to its limit (200 iterations) and the increments
#: before it were halved towards the smallest. The path's own force scale is the largest
#: level it reached. Why 1e-6: a loaded or cracked structure keeps levels far above it
#: (the residual stiffness K = 1e-3 alone carries ~1e-3 of the forces), so their
#: tolerances are unchanged, while tol_r 1e-6 of the largest level stays far above the
#: round-off floor of the soft shells modelled here (the strip of tests/test_field_bc.py:
#: floor 3e-15, largest level 6e-2, so a floor needs more than ~5e-10; 1e-9 was measured
#: to fail, 1e-6 and 1e-3 to converge).
LEVEL_FLOOR = 1e-6


#: An increment that can still be cut back is cut as soon as the fixed-point residual
#: max |G(p) - p| has grown in this many staggered iterations in a row (with
#: ``FractureOptions.early_cut_check`` > 0). Why: the Anderson mixing stops at the first
#: growth, so growth after it is the plain iteration moving away from the fixed point,
#: i.e. no stable equilibrium near this load (a crack about to run); such attempts were
#: cut anyway, by dp_cut or by the contraction test after early_cut_check = 10
#: iterations, typically 1-4 iterations later (the coarse notched plate: 4 of its 5
#: rejected attempts, 40 staggered and 255 Newton iterations). The cut is halved like a
#: dp_cut cut, not counted as "stuck" (towards the jump to dlam_min): counted so, it
#: jumped to dlam_min earlier than the contraction test does and the coarse matrix-gc0.2
#: took 40 instead of 36 steps and 14 % more Newton iterations
#: (docs/phasefield.md#increments-that-overshoot-measured).
DIVERGING = 3


def _diverging(hist: list[float]) -> bool:
    """The fixed-point residuals ``hist`` grew in each of the last :data:`DIVERGING`
    iterations."""
    n = DIVERGING
    return len(hist) > n and all(hist[-i] > hist[-i - 1] for i in range(1, n + 1))


def _iterations_left(hist: list[float], tol: float, window: int = 5) -> int | None:
    """Iterations still needed to bring the fixed-point residual below ``tol``, from its
    contraction over the last ``window`` iterations; None if it does not contract."""
    if len(hist) <= window or hist[-1] <= 0:
        return None
    rho = (hist[-1] / hist[-1 - window]) ** (1.0 / window)
    if not rho < 0.98:
        return None
    return max(int(np.ceil(np.log(tol / hist[-1]) / np.log(rho))), 1)


class _Anderson:
    """Anderson acceleration (type II, depth m) of the staggered fixed point p -> G(p).

    Why: near a stress peak and while a crack runs, alternate minimisation contracts slowly
    (ratios 0.8-0.95 per iteration were measured); mixing the last m iterates cuts the
    iteration count (Storvik, Both, Nordbotten & Radu 2021 showed this for phase-field
    fracture). Safeguards: the extrapolated p is clipped to [0, 1]; the first time the
    residual grows, the increment continues with plain staggered iterations (Anderson
    mixing solves G(p) = p and does not descend the energy, so near an instability it can
    converge to an unstable equilibrium; the plain scheme leaves it). It is not used at the
    smallest increment, where cracks run. Depth 0 is the plain scheme. Only the free
    vertices are mixed (pre-crack values are fixed)."""

    def __init__(self, depth: int, free: np.ndarray) -> None:
        self.m = int(depth)
        self.free = free
        self.G: list[np.ndarray] = []
        self.F: list[np.ndarray] = []

    def next(self, g: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Next p from the map value g = G(p_k) (n,) and residual f = g - p_k (n,)."""
        if self.m <= 0:
            return g
        gf, ff = g[self.free], f[self.free]
        if self.F and np.linalg.norm(ff) > np.linalg.norm(self.F[-1]):
            # the residual grew: near an instability Anderson mixing can steer towards an
            # unstable equilibrium (measured on a softening bar); plain iterations from here
            self.m = 0
            return g
        self.G.append(gf)
        self.F.append(ff)
        if len(self.F) > self.m + 1:
            self.G.pop(0)
            self.F.pop(0)
        if len(self.F) < 2:
            return g
        dF = np.column_stack([self.F[i + 1] - self.F[i] for i in range(len(self.F) - 1)])
        dG = np.column_stack([self.G[i + 1] - self.G[i] for i in range(len(self.G) - 1)])
        gamma = np.linalg.lstsq(dF, ff, rcond=1e-10)[0]
        out = g.copy()
        out[self.free] = np.clip(gf - dG @ gamma, 0.0, 1.0)
        return out


@dataclass
class Attempt:
    """The outcome of the staggered iteration of one increment (:func:`stagger`): the last
    iterate (y (n_free,), u (n_dof,), p (n,), H (n,)), its energy E, full residual r
    (n_dof,) and reduced residual norm rn at that p, and the iteration counts."""

    status: str  # converged | cut | failed | broken | stalled
    reason: str = ""
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    p: np.ndarray | None = None
    H: np.ndarray | None = None
    newton: int = 0
    tangents: int = 0
    stagger: int = 0
    stuck: bool = False  # cut because the staggered iteration did not converge/contract
    dp: float = 0.0
    running: bool = False
    E: float = 0.0
    r: np.ndarray | None = None
    rn: float = 0.0
    force_level: float = 0.0
    first_crack: tuple[int, float, int] | None = None  # (vertex, p, staggered iteration)
    contact: object = None  # the contact multipliers (ContactState) of the last iterate
    contact_ok: bool = True  # they are at the Uzawa fixed point (to the tolerance)

    def state(self, lam: float, step: int = 0, initiated: bool = False,
              peak_force: float = 0.0, peak_lam: float = 0.0) -> FractureState:
        """The :class:`FractureState` of the last iterate at load ``lam``: its u, p, H and
        contact multipliers (references, not copies: an attempt's arrays are not changed
        after it returns), with the stepping's bookkeeping ``step``, ``initiated`` and the
        peak force so far (``dlam`` and ``restart`` are set by the stepping). Why one owner:
        the stepping's accepted step and an initiation probe's uncracked end (and its
        monitored displacement) are the same state of an attempt, built once here."""
        if self.u is None or self.p is None or self.H is None:
            raise ValueError(f"Attempt.state: the attempt ({self.status}) has no iterate")
        return FractureState(lam=lam, u=self.u, p=self.p, H=self.H, step=step,
                             initiated=initiated, peak_force=peak_force, peak_lam=peak_lam,
                             contact=self.contact)  # type: ignore[arg-type]


def stagger(model: FractureModel, st: FractureState, lam: float, y0: np.ndarray,
            y_fallback: np.ndarray | None, opts: FractureOptions, tan: TangentCache,
            fscale: float, can_cut: bool, watch: np.ndarray | None = None,
            peak_level: float = 0.0) -> Attempt:
    """The staggered iteration of one increment from the state ``st`` to load ``lam``.

    Iteration k: mechanics at frozen p_k -> u_k; H_k = max(H_n, spread Wbar+(u_k));
    p_k+1 = solve(H_k). Converged when max|p_k+1 - p_k| <= tol_p and the residual at
    (u_k, p_k+1) is <= tol_r times the force level; that residual evaluation is the start
    of the next mechanics solve, so the test costs nothing extra. y0 (n_free,) is the start
    of the first mechanics solve, ``y_fallback`` (n_free,) its second start if that fails.
    ``can_cut``: False at the smallest increment (a running crack: no Anderson mixing, up
    to ``max_stagger_running`` iterations). ``watch`` (n,) bool marks the vertices whose
    first drop below the crack threshold is crack initiation. ``peak_level``: the largest
    force level of the load path so far; the force level of both tolerances is at least
    :data:`LEVEL_FLOOR` times it (why: :data:`LEVEL_FLOOR`).
    """
    pf, amap = model.phasefield, model.amap
    p, y = st.p.copy(), np.array(y0, float)
    out = Attempt("stalled")
    # contact multipliers (gelshell.contact): frozen in each mechanics solve, updated
    # (Uzawa) after it, so the multiplier fixed point is iterated together with the
    # staggered one and the increment converges only when both have; the bonded pairs
    # that press in the accepted state st bond before it (Contact.bond)
    cs = st.contact
    if cs is not None:
        cs = model.contact.bond(st.u, st.lam, cs)  # type: ignore[union-attr]
    out.contact, out.contact_ok = cs, cs is None
    limit = opts.max_stagger if can_cut else opts.max_stagger_running
    dp = np.inf
    accel = _Anderson(opts.anderson if can_cut else 0, pf.free)
    hist: list[float] = []  # fixed-point residuals max|G(p_k) - p_k|
    k = 0
    while True:
        k += 1
        problem = model.problem.with_phase(pf.element_field(p)).with_contact(cs)
        u = amap.expand(y, lam)
        E, r, level = model.forces(u, p, lam, cs)
        level = max(level, LEVEL_FLOOR * peak_level)
        rr = amap.reduce_vector(r)
        rn = float(np.linalg.norm(rr))
        out.E, out.r, out.rn, out.force_level = E, r, rn, level
        if k > 1:
            verdict, limit = _verdict(model, st, lam, opts, out, k, dp, rn, level, hist,
                                      limit, can_cut)
            if verdict == "return":
                return out
            if verdict == "break":
                break
        mech = _mechanics(problem, amap, y, y_fallback, lam, opts, tan, fscale, level, k,
                          dp, can_cut, E, rr, u, out)
        out.stagger = k
        if not mech.converged:
            out.status, out.reason = "failed", f"Newton: {mech.reason}"
            return out
        if k == 1:
            fscale = max(fscale, mech.r0)
        y = mech.y
        u = amap.expand(y, lam)
        if cs is not None:
            cs, rep = model.contact.update(u, lam, cs)  # type: ignore[union-attr]
            out.contact, out.contact_ok = cs, rep.feasible
        H = pf.update_history(st.H, model.shell.driving_energy(u, problem.p_elem))
        p_new = pf.solve(H, st.p)  # G(p): the phase field of the mechanics at frozen p
        f_new = p_new - p    # fixed-point residual
        dp = float(np.max(np.abs(f_new)))
        hist.append(dp)
        out.dp = float(np.max(np.abs(p_new - st.p)))
        out.y, out.u, out.p, out.H = y, u, p_new, H
        if watch is not None and out.first_crack is None:
            _watch(out, watch, p_new, k, opts)
        p = _next_p(p, p_new, f_new, dp, can_cut, accel, opts, pf.precrack)
        if pf.has_bounds:  # AT1: a mixed or over-relaxed iterate stays within its bounds
            p = np.where(pf.at1, np.clip(p, 0.0, st.p), p)
        if can_cut and out.dp > opts.dp_cut:
            out.status = "cut"
            out.reason = f"p changes by {out.dp:.3g} > dp_cut = {opts.dp_cut}"
            return out
        out.running = out.running or (not can_cut and (out.dp > opts.dp_cut
                                                       or k > opts.max_stagger))
        log.debug("stagger %d at lam = %.6g: dp = %.3e, |r| = %.3e, %d Newton, %d tangents",
                  k, lam, dp, rn, mech.iterations, mech.tangents)
    if can_cut:
        out.status, out.stuck = "cut", True
        out.reason = f"staggered iteration not converged in {limit} iterations"
    else:
        out.status = "stalled"
        out.reason = (f"staggered iteration not converged in {limit} iterations at the "
                      f"smallest increment (lam = {lam:.6g})")
    return out


def _verdict(model: FractureModel, st: FractureState, lam: float, opts: FractureOptions,
             out: Attempt, k: int, dp: float, rn: float, level: float, hist: list[float],
             limit: int, can_cut: bool) -> tuple[str | None, int]:
    """The tests at the start of staggered iteration k > 1: ("return", limit) when the
    attempt ends here (``out`` says how), ("break", limit) when the iteration limit is
    reached, (None, limit) to go on; the limit may be extended."""
    # relative to the force level (no units); atol is the user's absolute floor (0 default)
    if dp <= opts.tol_p and rn <= opts.tol_r * level + opts.newton.atol and out.contact_ok:
        out.status = "converged"
        return "return", limit
    if out.running and opts.stop_when_broken:
        # tested, and reported, at the last G(p) (out.p: the phase field of the history H
        # of the reported state), not at the over-relaxed frozen p, which runs ahead of it
        # by (relax_running - 1) (G(p) - p): with relax_running = 1.9 a break reported at
        # the frozen p overstated the AT1 notched plate's dissipated energy by 11 %
        # (docs/phasefield.md#the-running-crack-in-the-staggered-scheme-measured); the
        # force of the force rules is the mechanics' own (at the frozen p)
        rule = model.broken_by(out.p, model.monitored_force(out.r, out.u, lam, out.contact),  # type: ignore[arg-type]
                               st, lam, opts)
        if rule:
            out.status, out.reason = "broken", f"{rule} (while the crack ran)"
            # the reported forces and energies at that p (one more residual evaluation)
            out.E, out.r, _ = model.forces(out.u, out.p, lam, out.contact)  # type: ignore[arg-type]
            out.rn = float(np.linalg.norm(model.amap.reduce_vector(out.r)))
            return "return", limit
    if can_cut and opts.early_cut_check > 0 and _diverging(hist):
        # halved like a dp_cut cut, not "stuck" (see DIVERGING)
        out.status = "cut"
        out.reason = (f"staggered iteration diverging: max |dp| grew in each of the last "
                      f"{DIVERGING} iterations (to {dp:.3g})")
        return "return", limit
    if can_cut and k == opts.early_cut_check + 1:
        # a third of the way to the limit: an iteration that does not contract, or
        # would need far more than the limit, is cut now rather than after
        # max_stagger wasted iterations (near a running crack every attempt but the
        # smallest would otherwise cost the full limit)
        extra = _iterations_left(hist, opts.tol_p)
        if extra is None or k + extra > 2 * opts.max_stagger:
            out.status, out.stuck = "cut", True
            out.reason = (f"staggered iteration not contracting after {k - 1} "
                          f"iterations (max |dp| = {dp:.3g})")
            return "return", limit
    if k > limit:
        # still converging steadily? then finishing is cheaper than a cutback
        extra = _iterations_left(hist, opts.tol_p)
        if can_cut and extra is not None and k + extra <= 2 * opts.max_stagger:
            limit = k + extra + 2
        else:
            return "break", limit
    return None, limit


def _mechanics(problem: ShellProblem, amap: object, y: np.ndarray,
               y_fallback: np.ndarray | None, lam: float, opts: FractureOptions,
               tan: TangentCache, fscale: float, level: float, k: int, dp: float,
               can_cut: bool, E: float, rr: np.ndarray, u: np.ndarray,
               out: Attempt) -> ModifiedNewtonResult:
    """The mechanics solve of staggered iteration k at the frozen p of ``problem``, from y
    (n_free,) where the strain energy is E and the reduced residual rr (n_free,); counts
    its iterations and tangents into ``out``."""
    external = problem.external
    Ew = E - lam * (external.f @ u) if external.is_linear else problem.energy(u, lam)
    if problem.contact is not None and external.is_linear:  # E is the strain energy only
        Ew += problem.contact.energy(u, lam, problem.contact_state)  # type: ignore[arg-type]
    # the inner tolerance must be below the staggered test's: from the second
    # iteration on it is relative to the current force level, not to the first
    # residual of the increment (which, under displacement control of a
    # bending-dominated shell, can be 1e2-1e4 times the equilibrium force level and
    # would let every later mechanics solve stop at once: a deadlock)
    scale = fscale if k == 1 else level
    inexact = opts.running_reduction if (not can_cut and k > 1 and
                                         dp > 10 * opts.tol_p) else 0.0
    # inexact inner solves: the staggered test asks for tol_r at the end, so the mechanics
    # of one staggered iteration needs no more than a tenth of it
    rtol = max(opts.newton.rtol, 0.1 * opts.tol_r)
    mech = modified_newton(problem, amap, y, lam, opts.newton, tan, scale, rtol,  # type: ignore[arg-type]
                           opts.tangent_contraction, start=(Ew, rr), reduction=inexact)
    if not mech.converged and k == 1 and y_fallback is not None:
        out.newton += mech.iterations
        out.tangents += mech.tangents
        mech = modified_newton(problem, amap, y_fallback, lam, opts.newton, tan,  # type: ignore[arg-type]
                               fscale, rtol, opts.tangent_contraction)
    out.newton += mech.iterations
    out.tangents += mech.tangents
    return mech


def _watch(out: Attempt, watch: np.ndarray, p_new: np.ndarray, k: int,
           opts: FractureOptions) -> None:
    """Record in ``out`` the first watched vertex below the crack threshold, if any (the one
    with the smallest p: where the crack starts, though it may run on)."""
    new = watch & (p_new < opts.crack_threshold)
    if new.any():
        idx = np.nonzero(new)[0]
        v = int(idx[np.argmin(p_new[idx])])
        out.first_crack = (v, float(p_new[v]), k)


def _next_p(p: np.ndarray, p_new: np.ndarray, f_new: np.ndarray, dp: float, can_cut: bool,
            accel: _Anderson, opts: FractureOptions, precrack: np.ndarray) -> np.ndarray:
    """The next frozen p (n,) of the staggered iteration from p, G(p) = p_new and the
    fixed-point residual f_new = p_new - p."""
    if dp <= opts.tol_p:
        return p_new
    if can_cut:
        return accel.next(p_new, f_new)
    # a running crack: over-relaxed plain steps (omega >= 1 keeps instabilities)
    p = np.clip(p + opts.relax_running * f_new, 0.0, 1.0)
    p[precrack] = 0.0
    return p
