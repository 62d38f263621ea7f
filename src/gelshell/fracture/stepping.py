"""Load stepping of a fracture run: :func:`run_fracture` follows the load factor with
adaptive increments, each one solved by the staggered iteration
(:func:`gelshell.fracture.staggered.stagger`) or, with ``FractureOptions.scheme =
"monolithic"``, by Newton on (u, p) (:class:`gelshell.fracture.monolithic.Monolithic`),
cut back when it fails (see :mod:`gelshell.fracture` for the rules)."""

from __future__ import annotations

import logging
import time
from typing import Callable

import numpy as np

from ..contact import ContactState
from ..linsolve import make_solver
from ..newton import TangentCache
from .initiation import locate_initiation
from .model import FractureModel
from .monolithic import Monolithic
from .staggered import Attempt, stagger
from .state import (NO_ITERATIONS, REJECTED_KEYS, FractureOptions, FractureResult,
                    FractureState, Initiation, StepRecord)

log = logging.getLogger(__name__)

__all__ = ["run_fracture"]

Callback = Callable[[StepRecord, FractureState], "bool | None"]


def run_fracture(model: FractureModel, lam_end: float = 1.0, n_steps: int = 20,
                 options: FractureOptions = FractureOptions(),
                 state: FractureState | None = None,
                 callback: Callback | None = None,
                 max_steps: int | None = None) -> FractureResult:
    """Follow the load factor from the state's lam (0 for a new run) to ``lam_end``.

    ``max_steps`` (None: no limit) ends the run, not completed, once the step number
    (counted from the unloaded state, so a resumed run stops where the uninterrupted one
    would) reaches it: the guard against a load path that creeps on at the smallest
    increment.

    ``n_steps`` sets the first increment ((lam_end - lam0) / n_steps) unless the state
    carries one. Returns a :class:`FractureResult` whose first record is the starting
    state (step ``state.step``).

    ``callback(record, state)`` sees every accepted step, and the starting state's record
    (step 0) too when the run starts from the unloaded state (``state=None``); a run
    continued from a given ``state`` does not pass that state again (whoever holds it saw
    it as the last step of the run that produced it, e.g. a resumed run wrote it before it
    was interrupted). Returning True stops the run (at step 0 too).
    """
    t_run = time.perf_counter()
    run = _Stepper(model, lam_end, n_steps, options, state)
    if state is None and callback is not None and callback(run.history[0], run.st):
        run.reason, run.completed = "stopped by the callback at the start", False
    if run.completed:
        run.start()
    while run.completed and run.unfinished():
        att, n_cut, t0 = run.increment()
        if att.status == "failed":
            run.reason = f"stopped at lam = {run.st.lam:.6g}: {att.reason} " \
                         f"(after {options.max_cutbacks} cutbacks)"
            run.completed = False
            break
        rec = run.accept(att, n_cut, t0)
        if callback is not None and callback(rec, run.st):
            run.reason = f"stopped by the callback at lam = {run.st.lam:.6g}"
            run.completed = False
            break
        if run.stop_after(rec, att):
            break
        if max_steps is not None and rec.step >= max_steps and run.unfinished():
            run.reason = (f"stopped at lam = {run.st.lam:.6g}: {max_steps} steps "
                          f"(solver.max_steps)")
            run.completed = False
            break
    h = run.history
    rj = run.rejected
    log.info("fracture run: %s; %d steps, %d staggered and %d Newton iterations in %.1f s; "
             "%d rejected attempts: %d staggered, %d Newton iterations, %d tangents, "
             "%.1f CPU s", run.reason, len(h) - 1, sum(r.stagger_iterations for r in h),
             sum(r.newton_iterations for r in h), time.perf_counter() - t_run,
             rj["attempts"], rj["stagger"], rj["newton"], rj["tangents"], rj["cpu"])
    return FractureResult(h, run.states, run.initiation, run.completed, run.broken,
                          run.reason, dict(rj))


def _increment_solver(opts: FractureOptions) -> Callable[..., Attempt]:
    """A new increment solver of ``opts.scheme`` (both return an Attempt)."""
    return Monolithic(opts) if opts.scheme == "monolithic" else stagger


def _linear_predictor(model: FractureModel, st: FractureState, tan: TangentCache
                      ) -> np.ndarray | None:
    """dy1 (n_free,): the consistent linear predictor per unit load factor at ``st``,
    K0 dy1 = -T^T K0 g1 with the state's tangent K0 (left factorised in ``tan``); None
    without prescribed displacements.

    Why: until the first step is accepted there is no secant predictor, and Newton from
    the state with only the prescribed vertices moved starts from kinks whose second-order
    membrane forces meet only the bending stiffness of a flat shell (the coarse matrix's
    first linear step moved vertices by 34 for a prescribed 0.008 and its first increment
    was cut twice)."""
    amap = model.amap
    problem = model.problem.with_phase(model.phasefield.element_field(st.p))
    _, _, K0 = problem.energy_gradient_hessian(st.u, st.lam)
    y = amap.reduce(st.u)
    fac = tan.factorize(amap, K0, origin=(problem, y, st.lam))
    g1 = amap.expand(y, st.lam + 1.0) - amap.expand(y, st.lam)
    return -fac.solve(amap.reduce_vector(K0 @ g1)) if np.any(g1) else None


def _start_record(model: FractureModel, st: FractureState, opts: FractureOptions
                  ) -> tuple[StepRecord, float]:
    """The record of the starting state (no iterations) and its force level."""
    E, r, level = model.forces(st.u, st.p, st.lam, st.contact)
    rn0 = float(np.linalg.norm(model.amap.reduce_vector(r)))
    return model.record(st.step, st, r, E, rn0, NO_ITERATIONS, opts), level


class _Stepper:
    """The state of one :func:`run_fracture` between increments, and its steps."""

    def __init__(self, model: FractureModel, lam_end: float, n_steps: int,
                 opts: FractureOptions, state: FractureState | None) -> None:
        self.model, self.opts, self.lam_end = model, opts, lam_end
        self.tan = TangentCache(make_solver(opts.newton.linear_solver))
        # the increment solver (FractureOptions.scheme); both return an Attempt
        self.solve = _increment_solver(opts)
        st = model.initial_state() if state is None else state.copy()
        # the stepping's state saved with st: continued only along the same load path (a
        # state taken on to another lam_end, e.g. unloading, starts a new path from it)
        self.restart = st.restart if "lam_end" in st.restart and \
            float(st.restart["lam_end"]) == float(lam_end) else {}
        st.restart = {}
        if model.contact is not None and st.contact is None:
            st.contact = model.contact.initial_state()  # a state saved without contact
        self.dy1: np.ndarray | None = None  # the linear predictor, set by start()
        self.y = model.amap.reduce(st.u)
        # the load path's start: a resumed run keeps the uninterrupted run's, so that its
        # increment bounds and tolerances are the same
        self.lam0 = float(self.restart["lam0"]) if "lam0" in self.restart else st.lam
        self.span = lam_end - self.lam0
        self.sign = 1.0 if self.span >= 0 else -1.0
        self.dmin = opts.dlam_min if opts.dlam_min is not None else 1e-3 * abs(self.span)
        self.dmax = opts.dlam_max if opts.dlam_max is not None else 0.25 * abs(self.span)
        dlam = abs(st.dlam) if st.dlam else abs(self.span) / max(n_steps, 1)
        self.dlam = float(np.clip(dlam, self.dmin, max(self.dmax, self.dmin)))
        self.new_ok = model.can_crack(opts)
        # (lam, min p - threshold over new_ok) of the last two accepted states (None where
        # no vertex may crack): the first initiation probe's estimate uses the older one
        self.g_hist: list[tuple[float, float] | None] = [self._g(st)]
        rec, self.fnorm = _start_record(model, st, opts)
        self.fpeak = self.fnorm  # the largest force level so far (stagger's floor)
        self.st = st
        self.history: list[StepRecord] = [rec]
        self.states: list[FractureState] = [st.copy()]
        self.initiation: Initiation | None = None
        self.prev: tuple[float, np.ndarray] | None = None  # (lam, y) of the step before
        self.prev_smooth = False
        self.cuts = self.stalls = 0
        # the work of the attempts that were cut back (rejected), for the run's log and
        # FractureResult.rejected: what a better stepping could save
        self.rejected: dict[str, float] = dict.fromkeys(REJECTED_KEYS, 0)
        self.reason, self.completed, self.broken = "completed", True, False
        self.broken_by = ""  # the rule that ended the structure, once it is broken
        self.step = 0.0      # the size of the last attempted increment
        self.lam_try = st.lam
        if self.restart:
            self._restore(self.restart, rec)

    def _g(self, st: FractureState) -> tuple[float, float] | None:
        """(lam, min p over the vertices that may crack - the crack threshold) of a state;
        None when no vertex may crack."""
        if not self.new_ok.any():
            return None
        return st.lam, float(np.min(st.p[self.new_ok])) - self.opts.crack_threshold

    def snapshot(self, rec: StepRecord) -> dict[str, np.ndarray]:
        """What the stepping carries from the accepted step ``rec`` to the next increment,
        as plain arrays (kept in ``FractureState.restart``, so in a checkpoint):

        broken_by (the break rule, "" while it holds: a resumed run that had ended
        reports the same reason), lam0 / lam_end (the run's load path; a state continued
        on another path does not use the rest), prev_lam / prev_y (the step before: the secant predictor),
        prev_smooth, fnorm (the force level), fpeak (the largest force level of the path),
        stalls (unconverged steps in a row), g_prev_lam / g_prev (the step before's
        (lam, min p - threshold): a located initiation's first estimate),
        before_force (``rec.force``: the break test compares the next step with it),
        tan_y / tan_lam / tan_pe (where the cached mechanics tangent was assembled, if one
        is cached; with obstacles also tan_contact_* the multipliers it was assembled at:
        the contact blocks of the tangent depend on them, and a tangent rebuilt at other
        multipliers sent the resumed coarse capsule-compression to another branch, force
        3.85e-5 instead of 5.84e-5 one step after the resume) and the monolithic solver's
        ``mono_*`` (its cached Jacobian's point).

        Why: a run continued from a state without these starts with another predictor and
        another tangent, so its Newton iterations and its last digits differ from the
        uninterrupted run's (docs/results.md#exact-resume)."""
        out: dict[str, object] = {"lam0": self.lam0, "lam_end": self.lam_end,
                                  "broken_by": self.broken_by,
                                  "prev_smooth": self.prev_smooth,
                                  "fnorm": self.fnorm, "fpeak": self.fpeak,
                                  "stalls": self.stalls,
                                  "before_force": rec.force}
        if self.prev is not None:
            out["prev_lam"], out["prev_y"] = self.prev
        g_prev = self.g_hist[0] if len(self.g_hist) == 2 else None
        if g_prev is not None:
            out["g_prev_lam"], out["g_prev"] = g_prev
        org = self.tan.origin
        if self.tan.fac is not None and org is not None:
            out["tan_y"], out["tan_lam"] = org[1], org[2]
            pe = getattr(org[0], "p_elem", None)
            if pe is not None:
                out["tan_pe"] = pe
            cs = getattr(org[0], "contact_state", None)
            if cs is not None and getattr(org[0], "contact", None) is not None:
                out.update(cs.to_arrays("tan_"))
        if isinstance(self.solve, Monolithic):
            out.update(self.solve.snapshot())
        # references, not copies: none of these arrays is changed in place later
        return {k: np.asarray(v) for k, v in out.items()}

    def _restore(self, r: dict[str, np.ndarray], rec: StepRecord) -> None:
        """The inverse of :meth:`snapshot` (the cached tangents are rebuilt by start())."""
        if "prev_y" in r:
            self.prev = (float(r["prev_lam"]), np.array(r["prev_y"], float))
        self.prev_smooth = bool(r["prev_smooth"])
        self.fnorm = float(r["fnorm"])
        # a state saved before fpeak was kept: its own force level is the largest known
        self.fpeak = float(r["fpeak"]) if "fpeak" in r else self.fnorm
        self.stalls = int(r["stalls"])
        if "g_prev_lam" in r:
            self.g_hist = [(float(r["g_prev_lam"]), float(r["g_prev"])), self.g_hist[-1]]
        # the record of the starting state stands for the step it was saved at
        rec.force = float(r["before_force"])

    def _restore_tangents(self) -> None:
        """Re-assemble and factorise the cached tangents where the interrupted run had
        them (the assembly is deterministic: the same factors)."""
        r, model = self.restart, self.model
        if "tan_y" in r:
            pe = np.array(r["tan_pe"], float) if "tan_pe" in r else None
            problem = model.problem.with_phase(pe)
            cs = ContactState.from_arrays(r, "tan_")
            if cs is not None:  # the multipliers the tangent was assembled at
                problem = problem.with_contact(cs)
            y, lam = np.array(r["tan_y"], float), float(r["tan_lam"])
            _, _, K = problem.energy_gradient_hessian(model.amap.expand(y, lam), lam)
            self.tan.factorize(model.amap, K, origin=(problem, y, lam))
        if isinstance(self.solve, Monolithic):
            self.solve.restore(model, self.opts, r)

    def start(self) -> None:
        """Assemble and factorise the starting tangent for the linear predictor: after
        step 0 has been handed to the callback, so a run's first row is written before
        the first (and, on a new mesh, compiling) Hessian assembly. A resumed run instead
        rebuilds the tangents it had cached when it was saved."""
        if self.restart:
            self._restore_tangents()
            return
        self.dy1 = _linear_predictor(self.model, self.st, self.tan)

    def unfinished(self) -> bool:
        return self.sign * (self.lam_end - self.st.lam) > 1e-12 * max(abs(self.span), 1.0)

    def _guess(self, lam_try: float) -> tuple[np.ndarray, np.ndarray | None]:
        """(start, fallback start) of the increment's first mechanics solve: the secant
        predictor after a smooth step, the linear predictor before the first one, else the
        last solution."""
        st, y, prev = self.st, self.y, self.prev
        if prev is not None and self.prev_smooth and prev[0] != st.lam:
            return y + (y - prev[1]) * ((lam_try - st.lam) / (st.lam - prev[0])), y
        if prev is None and self.dy1 is not None and st.lam == self.lam0:
            return y + (lam_try - self.lam0) * self.dy1, y
        return y, None

    def increment(self) -> tuple[Attempt, int, float]:
        """One increment with its cutbacks: (the last attempt, the number of cutbacks, the
        start time); the attempt's status is "failed" after too many Newton failures."""
        opts, st = self.opts, self.st
        t0 = time.perf_counter()
        n_cut = stuck = 0
        while True:
            remaining = self.sign * (self.lam_end - st.lam)
            step = min(self.dlam, remaining)
            snap = remaining - step <= 1e-12 * max(abs(self.span), 1.0)
            lam_try = self.lam_end if snap else st.lam + self.sign * step
            can_cut = step > self.dmin * (1.0 + 1e-9)
            guess, fallback = self._guess(lam_try)
            watch = None if (self.initiation is not None or st.initiated) else self.new_ok
            t_att = time.process_time()
            att = self.solve(self.model, st, lam_try, guess, fallback, opts, self.tan,
                             self.fnorm, can_cut, watch, peak_level=self.fpeak)
            self.step, self.lam_try = step, lam_try
            if att.status in ("converged", "broken", "stalled"):
                return att, n_cut, t0
            self._tally(att, time.process_time() - t_att)
            n_cut += 1
            log.info("cutback at lam = %.6g (dlam = %.3g): %s", lam_try, step, att.reason)
            if att.status == "failed":
                self.cuts += 1
                if self.cuts > opts.max_cutbacks:
                    return att, n_cut, t0
                self.dlam = 0.5 * step
            else:
                stuck += att.stuck
                # A staggered iteration that does not contract at two increment sizes
                # within one increment is an unstable crack ahead (the equilibrium branch
                # ends within the increment): halving on costs 10-30 iterations per level
                # (docs/phasefield.md#2-the-staggered-scheme) and ends
                # at the smallest increment anyway, so go there at once; also when half
                # would be < 2 dmin.
                jump = stuck >= opts.stuck_jump > 0 or 0.5 * step < 2.0 * self.dmin
                self.dlam = self.dmin if jump else max(0.5 * step, self.dmin)

    def _tally(self, att: Attempt, cpu: float) -> None:
        """Add a rejected attempt's work to :attr:`rejected` (``cpu``: its process time)."""
        r = self.rejected
        r["attempts"] += 1
        r["newton"] += att.newton
        r["tangents"] += att.tangents
        r["stagger"] += att.stagger
        r["cpu"] += cpu

    def accept(self, att: Attempt, n_cut: int, t0: float) -> StepRecord:
        """Make the attempt the new state; its record (initiation and broken included),
        and the next increment size."""
        model, opts, old = self.model, self.opts, self.st
        # the uncracked end of a located initiation
        fnorm_old, fpeak_old, y_old = self.fnorm, self.fpeak, self.y
        self.cuts = 0
        self.prev = (old.lam, self.y)
        self.prev_smooth = not att.running and att.dp <= opts.dp_target * 2
        self.y = att.y  # type: ignore[assignment]
        st = att.state(self.lam_try, step=old.step + 1, initiated=old.initiated,
                       peak_force=old.peak_force, peak_lam=old.peak_lam)
        info = dict(newton_iterations=att.newton, tangents=att.tangents,
                    stagger_iterations=att.stagger,
                    cutbacks=n_cut, dp=att.dp, running=att.running,
                    converged=att.status == "converged", broken=False,
                    wall=time.perf_counter() - t0, at_break=att.status == "broken")
        rec = model.record(st.step, st, att.r, att.E, att.rn, info, opts)  # type: ignore[arg-type]
        self.fnorm = max(att.force_level, 1e-300)
        self.fpeak = max(self.fpeak, att.force_level)
        if np.isfinite(rec.force) and rec.force > st.peak_force:
            st.peak_force, st.peak_lam = rec.force, st.lam
        # the rule that ended the structure (FractureModel.breaks_at; "" if it holds)
        self.broken_by = att.reason if att.status == "broken" else \
            model.breaks_at(rec, self.history[-1], st, opts, u=att.u)
        rec.broken = bool(self.broken_by)
        if self.initiation is None and not st.initiated and att.first_crack is not None:
            self._initiate(st, rec, att, (old, y_old, fnorm_old, fpeak_old))
        self.g_hist = [self.g_hist[-1], self._g(st)]
        st.dlam = self.sign * self._next_size(att)
        # unconverged steps in a row (stop_after ends the run after max_unconverged)
        self.stalls = 0 if rec.broken or att.status != "stalled" else self.stalls + 1
        st.restart = self.snapshot(rec)
        self.st = st
        self.history.append(rec)
        if opts.keep_states:
            # only the last state is continued from: the earlier ones need no restart
            # entries (they would hold a few extra vectors per step)
            self.states[-1].restart = {}
            self.states.append(st.copy())
        else:
            self.states[-1:] = [st.copy()]
        log.info("step %d: lam = %.6g, force = %.6g, min p = %.4f, Gamma = %.6g, %d stagger, "
                 "%d Newton%s", rec.step, rec.lam, rec.force, rec.min_p, rec.crack_energy,
                 rec.stagger_iterations, rec.newton_iterations,
                 " (crack running)" if rec.running else "")
        return rec

    def _initiate(self, st: FractureState, rec: StepRecord, att: Attempt,
                  below: tuple[FractureState, np.ndarray, float, float]) -> None:
        """Crack initiation at this step: where the first vertex cracked, and where H
        peaks; its load and monitored displacement located between the step before
        (``below``: its state, y, force level and the largest force level of the path up
        to it) and this one to ``initiation_rtol`` of
        the load path (:func:`~gelshell.fracture.initiation.locate_initiation`; its time is
        added to the step's wall, its iterations are not the step's)."""
        assert att.first_crack is not None
        v, pv, _ = att.first_crack
        pts = self.model.mesh.points
        hv = int(np.argmax(np.where(self.new_ok, st.H, -np.inf)))
        lam, disp, how, width, probes = st.lam, rec.displacement_monitor, "step", \
            float("nan"), 0
        tol = self.opts.initiation_rtol * abs(self.span)
        if tol > 0.0:
            old, y_old, fnorm_old, fpeak_old = below
            # the step before ``old``, for the first probe's estimate (kept by the stepper,
            # not read from the kept states: the same with keep_states off and after a
            # resume)
            before = self.g_hist[0] if len(self.g_hist) == 2 else None
            loc = locate_initiation(
                self.model, self.opts, _increment_solver(self.opts), old, y_old,
                self.history[-1].displacement_monitor, fnorm_old, st.lam, att,
                rec.displacement_monitor, self.new_ok, tol, before, peak_level=fpeak_old)
            # no probe: the step's increment was already within the tolerance
            lam, disp = loc.lam, loc.displacement
            how = "cut back" if loc.probes else "interpolated"
            width, probes = abs(loc.lam_above - loc.lam_below), loc.probes
            if loc.vertex is not None:
                v, pv = loc.vertex, loc.p
            rec.wall += loc.wall
        self.initiation = Initiation(st.step, lam, v, pts[v].copy(), pv, hv,
                                     pts[hv].copy(), float(st.H[hv]), displacement=disp,
                                     located=how, lam_tolerance=width, step_lam=st.lam,
                                     step_displacement=rec.displacement_monitor,
                                     probes=probes)
        st.initiated = True
        rec.initiation = self.initiation
        log.info("crack initiation at step %d, lam = %.6g (step lam %.6g), vertex %d at %s",
                 st.step, lam, st.lam, v, np.round(self.initiation.point, 6).tolist())

    def _next_size(self, att: Attempt) -> float:
        """The next increment (> 0): from how fast p changed and how hard Newton worked."""
        opts = self.opts
        factor = opts.dp_target / max(att.dp, 1e-12)
        factor = min(max(factor, 0.5), opts.grow)
        if att.newton > opts.easy_newton * max(att.stagger, 1) or att.running:
            factor = min(factor, 1.0)
        self.dlam = float(np.clip(self.step * factor, self.dmin, max(self.dmax, self.dmin)))
        return self.dlam

    def stop_after(self, rec: StepRecord, att: Attempt) -> bool:
        """Whether the run ends after this accepted step (broken, or too many unconverged
        steps in a row); sets the reason."""
        opts = self.opts
        if not rec.broken and att.status == "stalled":
            # the crack is still moving after max_stagger_running iterations at a fixed
            # load: keep the state (recorded as not converged) and load on, but give up
            # after max_unconverged such steps in a row (counted by accept)
            log.warning("step %d not converged: %s", rec.step, att.reason)
            if self.stalls >= opts.max_unconverged:
                self.reason = f"{att.reason}; {self.stalls} unconverged steps in a row"
                self.completed = False
                return True
        if rec.broken:
            self.broken = True
            if opts.stop_when_broken:
                self.reason = (f"broken at step {rec.step} (lam = {self.st.lam:.6g}): "
                               f"{self.broken_by}")
                self.completed = False
                return True
        return False
