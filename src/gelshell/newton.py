"""Newton-Raphson with an energy line search, and adaptive load stepping.

The mechanics of a hyperelastic shell is the minimisation of one total energy
``Pi(u) = E_int(u) - W_ext(u)`` (docs/theory.md#staggered-scheme; FEniCS' "one
functional" discipline). The solver
therefore only needs, from a problem, the energy, its gradient and its Hessian at a full DOF
vector; constraints enter through the affine map ``u = T y + g(lam)``
(:mod:`gelshell.constraints`).

Convergence (per load level) is declared when the reduced residual satisfies
``|r| <= max(atol + rtol * r_ref, roundoff * r_eps)``, *or* when the energy norm of the
Newton correction ``|r . dy|`` has dropped below ``etol`` times its first value. Every
default is relative to the problem's own scales, so that the same problem written in any
units (forces and moduli scaled together) takes the same iterations to the same
displacements (docs/theory.md#newton-tolerances):

* ``r_ref`` is the residual norm at the start of the increment or the external-force scale
  the caller passes (``force_scale``, e.g. ``lam |f|``), whichever is larger;
* ``r_eps`` (:func:`round_off_floor`) estimates the residual that round-off alone leaves:
  eps times the norm of ``|K| |x|``, the forces that one ulp of every unknown's absolute
  value (``|X + u|`` for a vertex, ``1 + |angle|`` for an edge angle) makes through the
  absolute tangent. Why: the internal forces are sums of element terms that can be many
  orders of magnitude larger than the loads (a thin stiff plate: membrane terms E t of
  ~1e6 against edge loads of ~1), so a tolerance relative to the loads alone can lie below
  what double precision can represent, and Newton stalls at that floor;
* ``atol`` (default 0) is an absolute floor for users who want one, in the units of the
  residual (forces; moments for edge-angle unknowns);
* ``etol`` compares energies of corrections with each other, so it has no units.

Failure is never hidden: a :class:`NewtonResult` with ``converged=False`` carries the
reason.

Line search: along the Newton direction the total energy must decrease (Armijo). Where the
reduced tangent is indefinite and the direction is not a descent direction, the full step is
taken if it reduces the residual, and halved until it does otherwise; with
``NewtonOptions.inertia_correction`` such a tangent is shifted first, so that the direction
descends and the iteration looks for a minimiser (:func:`_shifted_direction`).

Past limit points (snap-through, snap-back) the load factor cannot be prescribed:
:func:`newton_controlled` makes lam an unknown closed by a scalar control equation (volume
control, a displacement component, an arc length) and solves the bordered system;
:func:`solve_arclength` follows a path with the spherical arc-length constraint.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np
import scipy.sparse as sp

from .constraints import AffineMap
from .linsolve import Factorization, LinearSolver, make_solver

log = logging.getLogger(__name__)

__all__ = ["EnergyProblem", "NewtonOptions", "NewtonResult", "newton", "StepInfo",
           "PathResult", "solve_path", "Control", "ControlledResult", "newton_controlled",
           "load_control", "arc_length_control", "load_gradient_derivative",
           "solve_arclength", "TangentCache", "ModifiedNewtonResult", "modified_newton",
           "contact_start",
           "round_off_floor"]


class EnergyProblem(Protocol):
    """What the Newton solver needs from a model: the total energy of the full DOF vector
    ``u`` (n,) at load factor ``lam`` (forces scale with it), its gradient and Hessian."""

    def energy(self, u: np.ndarray, lam: float) -> float: ...

    def energy_gradient(self, u: np.ndarray, lam: float) -> tuple[float, np.ndarray]: ...

    def energy_gradient_hessian(self, u: np.ndarray,
                                lam: float) -> tuple[float, np.ndarray, sp.csr_matrix]: ...


@dataclass(frozen=True)
class NewtonOptions:
    """Newton tolerances and limits (the convergence test: the module docstring).

    ``rtol`` is relative to the larger of the starting residual and the external-force
    scale; ``roundoff`` is the multiple of the estimated round-off floor of the residual
    (:func:`round_off_floor`) that counts as converged (0: no floor); ``atol`` an absolute
    residual floor in force units (default 0: none, so that no default has units); ``etol``
    the energy norm of a full correction relative to the first one's."""

    rtol: float = 1e-8
    atol: float = 0.0
    etol: float = 1e-20
    max_iter: int = 30
    line_search: bool = True
    max_backtracks: int = 12
    armijo: float = 1e-4
    divergence: float = 1e8  # residual growth factor that aborts the iteration
    linear_solver: str = "auto"
    #: shift an indefinite tangent until it is positive definite (a minimiser, not any
    #: stationary point: see :func:`_shifted_direction`); off for path following, where
    #: unstable equilibria are wanted
    inertia_correction: bool = False
    roundoff: float = 1.0
    #: with the inertia correction: fail after this many shifted iterations in a row that
    #: do not lower the smallest residual (0: never; see :func:`_stagnates`)
    stagnation: int = 15


def round_off_floor(problem: EnergyProblem, amap: AffineMap, K: sp.spmatrix,
                    u: np.ndarray) -> float:
    """Estimate of the reduced residual norm that round-off alone leaves at the full DOF
    vector u (n,) with the tangent K (n, n): eps * |abs(T)^T (abs(K) @ m)|, m (n,) the
    magnitudes of the unknowns as the problem computes with them
    (``problem.dof_magnitudes(u)`` if it has that method, else |u|).

    Why this form: an element force is computed from the absolute positions (not from
    displacements), so each unknown carries an error of one ulp of its magnitude, and the
    element stiffness turns that into a force error; summed with absolute values it is an
    upper estimate of the scatter of the assembled residual (measured on the slit annular
    plate of tests/test_units.py, E t = 6.3e5, at lam = 0.004: estimate 1.5e-7, the plain
    Newton stalls at 1.3-2.0e-8, while rtol lam |f| = 6e-11). It has the units of the
    residual, scales with the moduli, and costs one sparse product."""
    mags = getattr(problem, "dof_magnitudes", None)
    m = np.abs(np.asarray(mags(u), float)) if mags is not None else np.abs(u)
    v = abs(sp.csr_matrix(K)) @ m
    return float(np.finfo(float).eps * np.linalg.norm(amap.reduce_abs(v)))


@dataclass
class NewtonResult:
    y: np.ndarray
    converged: bool
    iterations: int
    reason: str
    residuals: list[float] = field(default_factory=list)
    energy: float = math.nan
    inertia: tuple[int, int] | None = None
    time_assembly: float = 0.0
    time_solve: float = 0.0
    tangents: int = 0  # Hessian assemblies
    shifts: int = 0    # iterations whose tangent was shifted (inertia correction)


def newton(problem: EnergyProblem, amap: AffineMap, y0: np.ndarray, lam: float,
           options: NewtonOptions = NewtonOptions(), solver: LinearSolver | None = None,
           force_scale: float = 0.0) -> NewtonResult:
    """Minimise ``problem.energy(amap.expand(y, lam))`` over y, starting at ``y0``.

    The tangent is assembled only where a Newton direction is needed: line-search trials
    and the final, converged state evaluate energy and gradient only (a shell Hessian costs
    ~15 gradients, docs/seed_devices.md#changes-elsewhere-found-by-these-runs), so a
    backtrack or the convergence test costs no Hessian.
    """
    solver = solver or make_solver(options.linear_solver)
    y = np.array(y0, float)
    res = NewtonResult(y=y, converged=False, iterations=0, reason="")
    t0 = time.perf_counter()
    E, g = problem.energy_gradient(amap.expand(y, lam), lam)
    res.time_assembly += time.perf_counter() - t0
    r = amap.reduce_vector(g)
    rn = float(np.linalg.norm(r))
    res.residuals.append(rn)
    r_ref = max(rn, force_scale)
    tol = tol_base = options.atol + options.rtol * r_ref
    e0: float | None = None
    sigma = 0.0  # the last nonzero shift of the inertia correction (the next one's start)
    shifted: list[bool] = []  # per iteration: its tangent was shifted
    if not np.isfinite(rn):
        res.reason = "non-finite residual at the start of the increment"
        return res
    for it in range(1, options.max_iter + 1):
        if rn <= tol:
            res.converged, res.reason = True, "residual"
            break
        t1 = time.perf_counter()
        _, _, K = problem.energy_gradient_hessian(amap.expand(y, lam), lam)
        res.tangents += 1
        if options.roundoff > 0:
            floor = options.roundoff * round_off_floor(problem, amap, K, amap.expand(y, lam))
            tol = max(tol_base, floor)
            if rn <= tol:  # at the round-off floor: no step can reduce the residual
                res.converged, res.reason = True, "round-off"
                res.time_assembly += time.perf_counter() - t1
                break
        t2 = time.perf_counter()
        res.time_assembly += t2 - t1
        Kr = amap.reduce_matrix(K)
        try:
            fac = solver.factorize(Kr)
            dy = -fac.solve(r)
        except Exception as exc:  # noqa: BLE001 - singular tangent, solver failure
            res.reason = f"linear solve failed: {exc}"
            break
        res.inertia = fac.inertia
        shifted.append(False)
        if options.inertia_correction and _indefinite(fac, r, dy):
            try:
                dy, sigma = _shifted_direction(solver, Kr, r, sigma)
                res.shifts += 1
                shifted[-1] = True
                log.debug("newton it %d: indefinite tangent shifted by %.3g |diag K|", it,
                          sigma)
            except Exception as exc:  # noqa: BLE001 - no shift worked: the plain step
                log.debug("newton it %d: no shifted tangent (%s); plain Newton step", it,
                          exc)
        res.time_solve += time.perf_counter() - t2
        if not np.all(np.isfinite(dy)):
            res.reason = "linear solve returned non-finite values (singular tangent?)"
            break
        slope = float(r @ dy)
        e_norm = abs(slope)
        if e0 is None:
            e0 = e_norm
        alpha, y_new, E_new, g_new = _line_search(problem, amap, y, lam, dy, E, slope, rn,
                                                  options, res)
        res.iterations = it
        if y_new is None:
            res.reason = "line search failed: no step along the Newton direction reduces " \
                         "the energy or the residual"
            break
        y, E, g = y_new, E_new, g_new
        r = amap.reduce_vector(g)
        rn = float(np.linalg.norm(r))
        res.residuals.append(rn)
        log.debug("newton it %d: |r| = %.3e, alpha = %.3g, E = %.12e", it, rn, alpha, E)
        if not np.isfinite(rn):
            res.reason = "non-finite residual"
            break
        if rn > options.divergence * max(r_ref, tol):
            res.reason = f"diverged (|r| = {rn:.3e})"
            break
        if rn <= tol:
            res.converged, res.reason = True, "residual"
            break
        if alpha == 1.0 and e_norm <= options.etol * e0 and rn < 1e3 * tol:
            res.converged, res.reason = True, "energy"
            break
        if _stagnates(res, shifted, options.stagnation):
            res.reason = (f"stagnated: {options.stagnation} shifted iterations without a "
                          f"smaller residual (|r| = {rn:.3e}, smallest "
                          f"{min(res.residuals):.3e}, tolerance {tol:.3e})")
            break
    else:
        res.reason = f"no convergence in {options.max_iter} iterations (|r| = {rn:.3e}, " \
                     f"tolerance {tol:.3e})"
    res.y, res.energy = y, float(E)
    return res


def _stagnates(res: NewtonResult, shifted: list[bool], window: int) -> bool:
    """The last ``window`` iterations (> 0) all had a shifted tangent and none of them
    lowered the residual below the smallest one reached before them.

    Why: past the end of an equilibrium branch (a limit point at frozen p: a shell that
    snaps) the shifted Newton descends the energy towards a far minimiser in steps of a
    damped gradient method while the residual grows; on the coarse capsule-compression
    every such solve ran to max_iter (30 iterations, two factorisations each) and failed
    there, its smallest residual reached at iteration 3-7 and never again (docs/
    phasefield.md, "The end of an equilibrium branch"). The window (default 15) must be
    longer than the walks of a shifted Newton that does converge: on the coarse notched
    plate one left its smallest residual for 13 iterations, then converged (quadratically)
    at iteration 22; a window of 5 or 10 cut that increment back and changed its path."""
    if window <= 0 or len(shifted) < window or not all(shifted[-window:]):
        return False
    rs = res.residuals  # [start, after iteration 1, ...]
    return min(rs[len(rs) - window:]) >= min(rs[:len(rs) - window])


def _indefinite(fac: object, r: np.ndarray, dy: np.ndarray) -> bool:
    """The factorised tangent is not positive definite: negative pivots where the solver
    counts them (PARDISO), or a Newton direction dy that does not descend."""
    inertia = getattr(fac, "inertia", None)
    return (inertia is not None and inertia[1] > 0) or not float(r @ dy) < 0


def _shifted_direction(solver: LinearSolver, K: sp.spmatrix, r: np.ndarray,
                       last: float) -> tuple[np.ndarray, float]:
    """Direction -(K + sigma D)^-1 r of the smallest tried shift sigma that makes the
    tangent positive definite; D = |diag K|. Positive definite means no negative pivots
    and a descent direction where the solver counts pivots (PARDISO); with SuperLU, which
    does not, only a descent direction is asked for.

    Why: past a mechanical instability at frozen p (a crack that has just cut through a
    ligament) the tangent is indefinite, the Newton direction is not a descent direction,
    and the energy line search crawls (alpha ~ 0.1) or fails, and each failure throws a
    whole crack run away (docs/phasefield.md#2-the-staggered-scheme).
    A shifted tangent gives a descent direction that is Newton's where
    the tangent is positive definite and a scaled gradient step where it is not: the
    inertia correction of Waechter & Biegler 2006 (IPOPT, sec. 3.1), start from a third of
    the last shift, else 1e-4, and grow it tenfold (IPOPT: eightfold, a shift of the
    identity; here of |diag K|, because the shell's unknowns, displacements and edge
    angles, have different units). The shifted matrix keeps K's sparsity pattern (the
    shift is added to the stored diagonal entries, and an entry that becomes zero stays
    stored), so PARDISO keeps its symbolic analysis and never sees an empty row. Returns
    (dy, sigma); ValueError if no shift up to 1e6 gives a descent direction.
    """
    S, on_diag = _stored_diagonal(K)
    base = S.data[on_diag].copy()
    d = np.abs(base)
    d = np.maximum(d, 1e-12 * max(float(d.max(initial=0.0)), 1e-300))
    sigma = max(last / 3.0, 1e-4)
    while sigma <= 1e6:
        S.data[on_diag] = base + sigma * d
        fac = solver.factorize(S)
        dy = -fac.solve(r)
        if np.all(np.isfinite(dy)) and not _indefinite(fac, r, dy):
            return dy, sigma
        sigma *= 10.0
    raise ValueError("no shift up to 1e6 |diag K| makes the tangent positive definite")


def _stored_diagonal(K: sp.spmatrix) -> tuple[sp.csr_matrix, np.ndarray]:
    """A CSR copy of K (n, n) that stores every diagonal entry (explicit zeros where K has
    none), and the positions (n,) of the diagonal entries in its ``data``."""
    S = sp.csr_matrix(K, copy=True)
    S.sum_duplicates()
    n = S.shape[0]

    def positions(A: sp.csr_matrix) -> np.ndarray:
        rows = np.repeat(np.arange(n), np.diff(A.indptr))
        return np.nonzero(A.indices == rows)[0]

    at = positions(S)
    if len(at) != n:
        have = np.zeros(n, bool)
        have[S.indices[at]] = True
        missing = np.nonzero(~have)[0]
        S = (S + sp.csr_matrix((np.ones(len(missing)), (missing, missing)), shape=(n, n)))
        S = sp.csr_matrix(S)
        at = positions(S)
        S.data[at[missing]] = 0.0  # stored, zero
    return S, at


def _line_search(problem: EnergyProblem, amap: AffineMap, y: np.ndarray, lam: float,
                 dy: np.ndarray, E0: float, slope: float, rn0: float, options: NewtonOptions,
                 res: NewtonResult):  # noqa: ANN202
    """Backtracking along dy; returns (alpha, y, E, g) or (alpha, None, ...) on failure.
    Trials evaluate energy and gradient only (no tangent)."""
    alpha = 1.0
    descent = slope < 0
    for _ in range(options.max_backtracks + 1):
        y_try = y + alpha * dy
        t0 = time.perf_counter()
        E, g = problem.energy_gradient(amap.expand(y_try, lam), lam)
        res.time_assembly += time.perf_counter() - t0
        if np.isfinite(E) and np.all(np.isfinite(g)):
            if not options.line_search:
                return alpha, y_try, E, g
            round_off = 1e-13 * (abs(E0) + abs(E)) + 1e-300
            rn = float(np.linalg.norm(amap.reduce_vector(g)))
            if descent:
                # Below ~1e-10 |E0| (the measured energy round-off of the hydrogel shell at
                # small strain) the predicted decrease cannot be seen in E: judge by |r|.
                if E <= E0 + options.armijo * alpha * slope or \
                        (abs(E - E0) <= round_off and rn < rn0) or \
                        (-slope <= 1e-10 * abs(E0) and rn < rn0):
                    return alpha, y_try, E, g
                # quadratic interpolation of Pi(alpha), safeguarded
                denom = 2.0 * (E - E0 - slope * alpha)
                a_new = -slope * alpha * alpha / denom if denom > 0 else 0.5 * alpha
                alpha = float(min(max(a_new, 0.1 * alpha), 0.5 * alpha))
                continue
            if rn < rn0:
                return alpha, y_try, E, g
        alpha *= 0.5
    return alpha, None, None, None


def _energy_backtrack(problem: EnergyProblem, amap: AffineMap, y: np.ndarray, lam: float,
                      dy: np.ndarray, E0: float, slope: float, options: NewtonOptions,
                      first_gradient: bool = False
                      ) -> tuple[float | None, tuple[float, np.ndarray] | None]:
    """(step length, (E, full gradient) there or None) along the descent direction dy for
    :func:`modified_newton`: the first of 1, 1/2, 1/4, ... (``options.max_backtracks``
    halvings) whose energy satisfies Armijo ``E <= E0 + armijo alpha slope`` or equals E0
    to round-off (1e-13 relative); (None, None) if none does. With ``first_gradient`` the
    full step is tried with the energy and gradient, returned when it is accepted: the
    caller needs the gradient there next, and most full steps are accepted (all but 14 of
    ~790 on the coarse glued capsule), so an accepted one costs one gradient instead of
    an energy and a gradient (docs/seed_devices.md, session 12). The energy from the
    gradient kernel differs from the energy kernel's by round-off (up to 4e-14 per
    element), enough to flip an Armijo test only at a tie.

    Why not :func:`_line_search`: a trial costs one energy evaluation only (no gradient,
    whose residual test :func:`_line_search` needs), and a failed search is cheap to
    recover from: the caller re-assembles a stale tangent or hands over to the full
    :func:`newton`. So plain halving without quadratic interpolation, and no residual-based
    acceptance.
    """
    alpha = 1.0
    for k in range(options.max_backtracks + 1):
        u_try = amap.expand(y + alpha * dy, lam)
        at = problem.energy_gradient(u_try, lam) if k == 0 and first_gradient else None
        E_try = at[0] if at is not None else problem.energy(u_try, lam)
        if np.isfinite(E_try) and (E_try <= E0 + options.armijo * alpha * slope
                                   or abs(E_try - E0) <= 1e-13 * (abs(E0) + abs(E_try))):
            return alpha, at
        alpha *= 0.5
    return None, None


# ----------------------------------------------------------------------------- load path
@dataclass
class StepInfo:
    step: int
    lam: float
    y: np.ndarray
    newton: NewtonResult
    wall: float


@dataclass
class PathResult:
    steps: list[StepInfo]
    completed: bool
    reason: str

    @property
    def lam(self) -> float:
        return self.steps[-1].lam if self.steps else 0.0


def solve_path(problem: EnergyProblem, amap: AffineMap, lam_end: float = 1.0,
               n_steps: int = 10, y0: np.ndarray | None = None, lam0: float = 0.0,
               options: NewtonOptions = NewtonOptions(), max_cutbacks: int = 10,
               grow: float = 1.5, easy_iterations: int = 4, max_increment: float | None = None,
               callback: Callable[[StepInfo], None] | None = None,
               force_scale: Callable[[float], float] | None = None) -> PathResult:
    """Follow the load factor from ``lam0`` to ``lam_end`` with adaptive increments.

    Starts with ``(lam_end - lam0)/n_steps``; halves the increment when Newton fails (at most
    ``max_cutbacks`` times in a row), grows it by ``grow`` after an increment that took at
    most ``easy_iterations`` iterations (up to ``max_increment``). The starting guess of each
    increment is the secant extrapolation of the last two converged states, which matters at
    large rotations. ``callback`` sees every converged increment.
    """
    solver = make_solver(options.linear_solver)
    y = np.zeros(amap.n_free) if y0 is None else np.array(y0, float)
    lam = lam0
    span = lam_end - lam0
    dlam = span / max(n_steps, 1)
    dmax = abs(span) if max_increment is None else max_increment
    prev: tuple[float, np.ndarray] | None = None
    steps: list[StepInfo] = []
    cut = 0
    t_start = time.perf_counter()
    while (lam_end - lam) * np.sign(span) > 1e-14 * max(abs(span), 1.0):
        dlam_try = dlam if abs(dlam) < abs(lam_end - lam) else lam_end - lam
        lam_try = lam + dlam_try
        if prev is not None and prev[0] != lam:
            guess = y + (y - prev[1]) * (dlam_try / (lam - prev[0]))
        else:
            guess = y
        fs = force_scale(lam_try) if force_scale else 0.0
        nr = newton(problem, amap, guess, lam_try, options, solver, force_scale=fs)
        if not nr.converged and prev is not None:
            # the extrapolated guess can be worse than the last state: retry from it
            nr = newton(problem, amap, y, lam_try, options, solver, force_scale=fs)
        if nr.converged:
            prev = (lam, y)
            lam, y = lam_try, nr.y
            info = StepInfo(len(steps) + 1, lam, y, nr, time.perf_counter() - t_start)
            steps.append(info)
            log.info("step %d: lam = %.6g, %d Newton iterations (%s)", info.step, lam,
                     nr.iterations, nr.reason)
            if callback:
                callback(info)
            cut = 0
            if nr.iterations <= easy_iterations:
                dlam = float(np.sign(span) * min(abs(dlam) * grow, dmax))
            continue
        cut += 1
        log.info("cutback %d at lam = %.6g: %s", cut, lam_try, nr.reason)
        if cut > max_cutbacks:
            return PathResult(steps, False, f"stopped at lam = {lam:.6g}: {nr.reason} "
                                            f"(after {max_cutbacks} cutbacks)")
        dlam *= 0.5
    return PathResult(steps, True, "completed")


# ------------------------------------------------------- controlled (bordered) Newton, arc length
# A control equation c(y, lam) = 0 replaces the prescribed load factor: lam becomes an unknown
# (for a pressure load under volume control it is the pressure, the Lagrange multiplier of the
# volume constraint). The Newton system
#
#     [ Kr     r_lam ] [dy  ]     [ r ]                  r     = T^T grad Pi(u(y, lam), lam)
#     [ c_y^T  c_lam ] [dlam] = - [ c ],                 r_lam = dr/dlam at fixed y
#
# is solved by bordering (two right-hand sides on one factorisation of Kr, which stays the
# symmetric, possibly indefinite, reduced tangent) with one step of iterative refinement on
# the bordered system. Plain block elimination can lose accuracy near a limit point, where Kr
# is singular but the bordered matrix is not (cf. Govaerts 2000, "Numerical methods for
# bifurcations of dynamical equilibria", SIAM, on block elimination with a nearly singular
# block); the refinement step is cheap insurance (same factorisation). On the balloon at
# its pressure maximum it changed nothing measurable: Newton converges either way.
Control = Callable[[np.ndarray, float], tuple[float, np.ndarray, float]]
"""``control(y, lam) -> (c, dc/dy (n_free,), dc/dlam)``: a scalar equation, scaled to be
dimensionless (its tolerance is ``ctol``)."""


@dataclass
class ControlledResult(NewtonResult):
    """A :class:`NewtonResult` whose load factor was an unknown too."""

    lam: float = math.nan
    control: float = math.nan  # |c| at the end


def load_gradient_derivative(problem: EnergyProblem, u: np.ndarray, lam: float,
                             g: np.ndarray | None = None,
                             load_gradient: Callable[[np.ndarray, float], np.ndarray] | None
                             = None) -> np.ndarray:
    """d/dlam of ``problem.energy_gradient(u, lam)[1]`` at fixed u (n,).

    Uses ``load_gradient(u, lam)`` if given, else a method ``problem.load_gradient`` if the
    problem has one, else the difference ``grad Pi(u, lam + 1) - grad Pi(u, lam)`` — exact
    for every problem whose energy is affine in lam (``Pi = E(u) - lam W(u)``, all gelshell
    problems), at the cost of one gradient (``g``, the gradient at lam, saves the other).
    """
    fn = load_gradient or getattr(problem, "load_gradient", None)
    if fn is not None:
        return np.asarray(fn(u, lam), float)
    if g is None:
        g = problem.energy_gradient(u, lam)[1]
    return problem.energy_gradient(u, lam + 1.0)[1] - g


def _bordered_step(fac: object, Kr: sp.csr_matrix, r: np.ndarray, r_lam: np.ndarray,
                   c: float, c_y: np.ndarray, c_lam: float) -> tuple[np.ndarray, float]:
    """Solve the bordered Newton system by block elimination + one refinement step."""
    rhs_y, rhs_c = -r, -c
    dy = np.zeros_like(r)
    dl = 0.0
    for _ in range(2):  # bordering, then one step of iterative refinement
        ab = fac.solve(np.column_stack([rhs_y, -r_lam]))  # type: ignore[attr-defined]
        a, b = ab[:, 0], ab[:, 1]
        denom = float(c_y @ b + c_lam)
        if denom == 0.0 or not np.isfinite(denom):
            raise FloatingPointError("singular bordered system (control parallel to the "
                                     "tangent's null space)")
        ddl = float((rhs_c - c_y @ a) / denom)
        dy = dy + a + ddl * b
        dl = dl + ddl
        rhs_y = -r - (Kr @ dy + r_lam * dl)
        rhs_c = -c - float(c_y @ dy + c_lam * dl)
    return dy, dl


def newton_controlled(problem: EnergyProblem, amap: AffineMap, y0: np.ndarray, lam0: float,
                      control: Control, options: NewtonOptions = NewtonOptions(),
                      solver: LinearSolver | None = None,
                      force_scale: Callable[[float], float] | None = None,
                      load_gradient: Callable[[np.ndarray, float], np.ndarray] | None = None,
                      ctol: float = 1e-10) -> ControlledResult:
    """Solve ``r(y, lam) = 0, control(y, lam) = 0`` for (y, lam) from (y0, lam0).

    Plain Newton on the bordered system (no line search: the system is a saddle point, the
    energy is no merit function). Converged when ``|r| <= atol + rtol r_ref`` and
    ``|c| <= ctol``; r_ref is the largest of the starting residual and, over the iterations,
    of ``force_scale(lam)`` and ``|lam| |r_lam|`` (the size of the external forces). Fails
    (converged False, with the reason) on a linear-solver failure, non-finite values,
    divergence or the iteration limit.
    """
    solver = solver or make_solver(options.linear_solver)
    y = np.array(y0, float)
    lam = float(lam0)
    res = ControlledResult(y=y, converged=False, iterations=0, reason="", lam=lam)
    r_ref = -1.0
    tol = math.inf
    for it in range(0, options.max_iter + 1):
        t0 = time.perf_counter()
        u = amap.expand(y, lam)
        E, g, K = problem.energy_gradient_hessian(u, lam)
        dgl = load_gradient_derivative(problem, u, lam, g, load_gradient)
        res.time_assembly += time.perf_counter() - t0
        r = amap.reduce_vector(g)
        r_lam = amap.reduce_vector(K @ amap.dg(lam) + dgl)
        c, c_y, c_lam = control(y, lam)
        rn = float(np.linalg.norm(r))
        res.residuals.append(rn)
        res.energy, res.control = float(E), abs(float(c))
        if not (np.isfinite(rn) and np.isfinite(c)):
            res.reason = "non-finite residual"
            break
        # the reference grows with the external forces as lam moves (a running maximum)
        fs = force_scale(lam) if force_scale else 0.0
        scale = max(fs, abs(lam) * float(np.linalg.norm(r_lam)))
        if r_ref < 0:
            r_ref = max(rn, scale)
        elif rn > options.divergence * max(r_ref, scale, options.atol):
            res.reason = f"diverged (|r| = {rn:.3e})"
            break
        r_ref = max(r_ref, scale)
        tol = options.atol + options.rtol * r_ref
        log.debug("controlled newton it %d: |r| = %.3e, c = %.3e, lam = %.10g", it, rn, c, lam)
        if rn <= tol and abs(c) <= ctol:
            res.converged, res.reason = True, "residual"
            break
        if it == options.max_iter:
            res.reason = f"no convergence in {options.max_iter} iterations (|r| = {rn:.3e}, " \
                         f"tolerance {tol:.3e}, |c| = {abs(c):.3e})"
            break
        t1 = time.perf_counter()
        Kr = amap.reduce_matrix(K)
        try:
            fac = solver.factorize(Kr)
            dy, dl = _bordered_step(fac, Kr, r, r_lam, float(c), np.asarray(c_y, float),
                                    float(c_lam))
        except Exception as exc:  # noqa: BLE001 - singular tangent, solver failure
            res.reason = f"linear solve failed: {exc}"
            break
        res.time_solve += time.perf_counter() - t1
        res.inertia = fac.inertia  # type: ignore[attr-defined]
        if not (np.all(np.isfinite(dy)) and np.isfinite(dl)):
            res.reason = "bordered solve returned non-finite values"
            break
        y, lam = y + dy, lam + dl
        res.iterations = it + 1
    res.y, res.lam = y, lam
    return res


def load_control(lam_target: float) -> Control:
    """The control ``lam - lam_target = 0`` (ordinary load control, as a Control)."""
    def control(y: np.ndarray, lam: float) -> tuple[float, np.ndarray, float]:
        return lam - lam_target, np.zeros(len(y)), 1.0
    return control


def arc_length_control(y_n: np.ndarray, lam_n: float, ds: float, psi: float) -> Control:
    """Spherical arc-length constraint about the converged state (y_n, lam_n):
    ``(|y - y_n|^2 + psi^2 (lam - lam_n)^2) / ds^2 - 1 = 0`` (Crisfield 1981), here
    linearised consistently by Newton (not solved as a quadratic for dlam)."""
    def control(y: np.ndarray, lam: float) -> tuple[float, np.ndarray, float]:
        dy = y - y_n
        dl = lam - lam_n
        return ((dy @ dy + psi * psi * dl * dl) / ds ** 2 - 1.0, 2.0 * dy / ds ** 2,
                2.0 * psi * psi * dl / ds ** 2)
    return control


def solve_arclength(problem: EnergyProblem, amap: AffineMap, dlam0: float,
                    max_steps: int = 100, y0: np.ndarray | None = None, lam0: float = 0.0,
                    lam_end: float | None = None,
                    stop: Callable[[StepInfo], bool] | None = None,
                    psi: float | None = None, ds_max: float | None = None,
                    target_iterations: int = 5, max_cutbacks: int = 8,
                    options: NewtonOptions = NewtonOptions(),
                    callback: Callable[[StepInfo], None] | None = None,
                    force_scale: Callable[[float], float] | None = None,
                    load_gradient: Callable[[np.ndarray, float], np.ndarray] | None = None,
                    ctol: float = 1e-10) -> PathResult:
    """Follow an equilibrium path through limit points (snap-through and snap-back) by
    the spherical arc-length method (Riks 1979, Crisfield 1981).

    Each increment solves the equilibrium together with
    ``|dy|^2 + psi^2 dlam^2 = ds^2`` by :func:`newton_controlled`. The first predictor is the
    tangent ``dy/dlam = -Kr^-1 r_lam`` at the start, with ``dlam = dlam0`` (its sign sets the
    direction); ``psi`` defaults to ``|dy/dlam|`` there, so load and displacement weigh
    equally at the start, and ``ds`` follows from ``dlam0``. Later predictors are secants
    (the last increment scaled to ``ds``), which pass limit points without any test on the
    tangent's determinant. An increment whose direction reverses the previous one (a
    corrector that ran back along the path) is rejected. ``ds`` is scaled by
    ``sqrt(target_iterations / iterations)`` (within [0.5, 2], at most ``ds_max``) after a
    converged increment and halved after a failed one (at most ``max_cutbacks`` in a row).

    The path ends, completed, when ``stop(step)`` returns True, or at the first crossing of
    ``lam_end`` (the crossing increment is redone under load control so that the last step
    sits exactly at ``lam_end``); it ends incomplete after ``max_steps`` increments or too
    many cutbacks. ``StepInfo.newton`` is a :class:`ControlledResult`. Newton tolerances as
    in :func:`newton_controlled`; ``load_gradient`` as in :func:`load_gradient_derivative`.
    """
    solver = make_solver(options.linear_solver)
    y = np.zeros(amap.n_free) if y0 is None else np.array(y0, float)
    lam = float(lam0)
    kw = dict(options=options, solver=solver, force_scale=force_scale,
              load_gradient=load_gradient, ctol=ctol)
    # tangent at the start
    u = amap.expand(y, lam)
    _, g, K = problem.energy_gradient_hessian(u, lam)
    r_lam = amap.reduce_vector(K @ amap.dg(lam) + load_gradient_derivative(problem, u, lam, g,
                                                                       load_gradient))
    try:
        b = -solver.factorize(amap.reduce_matrix(K)).solve(r_lam)
    except Exception as exc:  # noqa: BLE001
        return PathResult([], False, f"tangent at the start failed: {exc}")
    bn = float(np.linalg.norm(b))
    if psi is None:
        psi = bn if bn > 0 else 1.0
    ds = abs(dlam0) * math.sqrt(bn * bn + psi * psi)
    if not ds > 0:
        return PathResult([], False, "zero initial arc length (dlam0 = 0 or no load)")
    ds_max = math.inf if ds_max is None else float(ds_max)
    t_y, t_l = math.copysign(1.0, dlam0) * b * abs(dlam0) / ds, \
        math.copysign(1.0, dlam0) * abs(dlam0) / ds  # unit tangent in the (y, psi lam) norm
    steps: list[StepInfo] = []
    cut = 0
    t_start = time.perf_counter()
    while len(steps) < max_steps:
        nr = newton_controlled(problem, amap, y + ds * t_y, lam + ds * t_l,
                               arc_length_control(y, lam, ds, psi), **kw)  # type: ignore[arg-type]
        ok = nr.converged
        if ok:
            dy, dl = nr.y - y, nr.lam - lam
            if float(dy @ t_y + psi * psi * dl * t_l) <= 0.0:
                ok, nr.reason = False, "corrector reversed the direction of the path"
        if not ok:
            cut += 1
            log.info("arc length: cutback %d at lam = %.6g (ds = %.3g): %s", cut, lam, ds,
                     nr.reason)
            if cut > max_cutbacks:
                return PathResult(steps, False, f"stopped at lam = {lam:.6g}: {nr.reason} "
                                                f"(after {max_cutbacks} cutbacks)")
            ds *= 0.5
            continue
        cut = 0
        if lam_end is not None and (nr.lam - lam_end) * (lam - lam_end) <= 0.0 \
                and nr.lam != lam:
            s = (lam_end - lam) / (nr.lam - lam)
            nr = newton_controlled(problem, amap, y + s * (nr.y - y), lam_end,
                                   load_control(lam_end), **kw)  # type: ignore[arg-type]
            if not nr.converged:
                return PathResult(steps, False, f"landing on lam_end = {lam_end:.6g} "
                                                f"failed: {nr.reason}")
            info = StepInfo(len(steps) + 1, nr.lam, nr.y, nr, time.perf_counter() - t_start)
            steps.append(info)
            if callback:
                callback(info)
            return PathResult(steps, True, "completed")
        t_y, t_l = (nr.y - y) / ds, (nr.lam - lam) / ds  # secant, unit in the path norm
        y, lam = nr.y, nr.lam
        info = StepInfo(len(steps) + 1, lam, y, nr, time.perf_counter() - t_start)
        steps.append(info)
        log.info("arc length step %d: lam = %.6g, ds = %.3g, %d iterations", info.step, lam,
                 ds, nr.iterations)
        if callback:
            callback(info)
        if stop is not None and stop(info):
            return PathResult(steps, True, "stopped by the stop criterion")
        ds = min(ds * min(2.0, max(0.5, math.sqrt(target_iterations
                                                   / max(nr.iterations, 1)))), ds_max)
    return PathResult(steps, False, f"stopped at lam = {lam:.6g}: {max_steps} steps")


# ----------------------------------------------------------------------------- modified Newton
@dataclass
class TangentCache:
    """A factorised reduced tangent kept across calls of :func:`modified_newton` (and the
    caller's own solves): ``fac`` is None when it must be re-assembled; ``count`` counts the
    tangent assemblies made through it; ``origin`` = (problem, y, lam) where ``fac`` was
    assembled, so that a resumed fracture run can re-assemble the very same tangent
    (:mod:`gelshell.fracture.stepping`: a cached tangent is part of the stepping's state)."""

    solver: LinearSolver
    fac: Factorization | None = None
    count: int = 0
    origin: "tuple[Any, np.ndarray, float] | None" = None

    def factorize(self, amap: AffineMap, K: sp.spmatrix,
                  origin: "tuple[Any, np.ndarray, float] | None" = None) -> Factorization:
        """Factorise the reduced tangent of the full Hessian K (n, n), keep and return it;
        ``origin`` = (problem, y, lam) where K was assembled (kept with it)."""
        self.fac = self.solver.factorize(amap.reduce_matrix(K))
        self.origin = origin
        self.count += 1
        return self.fac


@dataclass
class ModifiedNewtonResult:
    y: np.ndarray         # (n_free,) the last iterate
    converged: bool
    iterations: int       # accepted steps, the fallback's included
    tangents: int         # Hessian assemblies of this call
    reason: str
    r0: float             # |r| at the start


def contact_start(problem: EnergyProblem, amap: AffineMap, y: np.ndarray, lam: float,
                   E: float, r: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(y, E, r) of the start y (n_free,) with the contact's new penetrations projected
    onto the contact face (:meth:`gelshell.contact.Contact.feasible_start`) if that lowers
    the energy E; else the start as it is (E, r its energy and reduced residual). Only for
    a problem with a ``contact`` and its ``contact_state`` (gelshell.problem.ShellProblem).

    Why the energy test: the projection moves vertex positions only (not the edge
    angles), so it adds bending energy while it removes penalty energy; a start with
    more energy than the predictor's would be a worse start for a minimiser. Why in the
    solver and not in the predictor: every start of a mechanics solve (the stepping's
    secant and linear predictors, the staggered scheme's fallback start) gets it, and
    the later solves of an increment, which start at an equilibrium of other
    multipliers, have no new penetrations and are left as they are."""
    contact = getattr(problem, "contact", None)
    cs = getattr(problem, "contact_state", None)
    if contact is None or cs is None:
        return y, E, r
    u = amap.expand(y, lam)
    u2 = contact.feasible_start(u, lam, cs)
    if u2 is u:
        return y, E, r
    y2 = amap.reduce(u2)
    E2, g2 = problem.energy_gradient(amap.expand(y2, lam), lam)
    log.debug("modified newton: feasible start, energy %.6e -> %.6e", E, E2)
    if not E2 < E:
        return y, E, r
    return y2, float(E2), amap.reduce_vector(g2)


def modified_newton(problem: EnergyProblem, amap: AffineMap, y0: np.ndarray, lam: float,
                    options: NewtonOptions, cache: TangentCache, force_scale: float,
                    rtol: float, contraction: float,
                    start: tuple[float, np.ndarray] | None = None,
                    reduction: float = 0.0) -> ModifiedNewtonResult:
    """Minimise the total energy from y0 (n_free,) by Newton with a lazily updated tangent
    and an energy line search (:func:`_energy_backtrack`).

    Why: assembling the shell Hessian costs ~50 gradients (forward-over-reverse AD of the
    21-DOF element), and between nearby solves (the staggered iterations of phase-field
    fracture) the tangent barely changes. So the factorised tangent in ``cache`` (of an
    earlier state) is reused while it contracts the residual by at least ``contraction``
    per iteration with full steps; otherwise (and when its direction is not a descent
    direction) it is re-assembled at the current state. Converged when |r| <= atol + rtol *
    max(|r_0|, force_scale) (``rtol`` given by the caller, ``atol`` from ``options``). If
    this iteration fails, :func:`newton` with the inertia correction is the fallback (a
    minimisation: an indefinite tangent is shifted so that it only descends), to the same
    tolerance (the caller's ``rtol`` and ``reduction``, not ``options.rtol``). ``start`` =
    (E, r) at y0 if already known (r reduced, (n_free,)). ``reduction`` > 0 also accepts a
    residual below ``reduction`` times the starting one (an inexact solve); both
    tolerances are relative to the residual at y0. With contact, the iteration starts from
    y0 with the new penetrations projected onto the obstacles when that lowers the energy
    (:func:`contact_start`: a predictor that moved vertices through a plate otherwise
    cost 10-23 iterations with cut steps and fresh tangents, docs/contact.md, "Entering
    contact inside a Newton step").
    """
    y = np.array(y0, float)
    if start is None:
        E, g = problem.energy_gradient(amap.expand(y, lam), lam)
        r = amap.reduce_vector(g)
    else:
        E, r = start
    r0 = float(np.linalg.norm(r))
    y, E, r = contact_start(problem, amap, y, lam, E, r)
    rn = float(np.linalg.norm(r))
    tol = tol_base = options.atol + rtol * max(r0, force_scale)
    if reduction > 0:
        tol = tol_base = max(tol, reduction * r0)
    its, tangents = 0, 0
    fresh = False  # the cached tangent was assembled at the current y
    halved = False  # a step of this call was halved (or none was found)
    while rn > tol and its < options.max_iter:
        if cache.fac is None:
            u = amap.expand(y, lam)
            _, _, K = problem.energy_gradient_hessian(u, lam)
            tangents += 1
            if options.roundoff > 0:  # the round-off floor, as in newton()
                tol = max(tol_base, options.roundoff * round_off_floor(problem, amap, K, u))
                if rn <= tol:
                    break
            cache.factorize(amap, K, origin=(problem, y.copy(), lam))
            fresh = True
        dy = -cache.fac.solve(r)  # type: ignore[union-attr]
        slope = float(r @ dy)
        if not (np.all(np.isfinite(dy)) and slope < 0):
            if fresh:
                break  # indefinite tangent at this state: leave it to the full Newton
            cache.fac = None
            continue
        # (a stale tangent whose full step fails Armijo is halved like a fresh one, not
        # re-assembled at once: measured, docs/contact.md "A stale tangent's first step")
        # (the full step with its gradient until a step of this call has been halved)
        alpha, at = _energy_backtrack(problem, amap, y, lam, dy, E, slope, options,
                                      first_gradient=not halved)
        halved = halved or alpha is None or alpha < 1.0
        if alpha is None:
            if fresh:
                break
            cache.fac = None
            continue
        y = y + alpha * dy
        its += 1
        E, g = at if at is not None else problem.energy_gradient(amap.expand(y, lam), lam)
        r = amap.reduce_vector(g)
        rn_new = float(np.linalg.norm(r))
        if not np.isfinite(rn_new):
            break
        slow = rn_new > contraction * rn or alpha < 1.0
        log.debug("modified newton it %d: |r| = %.3e, alpha = %.3g, fresh tangent %s",
                  its, rn_new, alpha, fresh)
        rn = rn_new
        fresh = False
        if slow and rn > tol:
            cache.fac = None  # re-assemble at the new state
    if rn <= tol:
        return ModifiedNewtonResult(y, True, its, tangents, "residual", r0)
    log.debug("modified newton: |r| = %.3e > tol %.3e after %d iterations; full Newton",
              rn, tol, its)
    # the fallback solves to the tolerance asked of this call (the caller's rtol and
    # reduction: tol_base), not to options.rtol (in the staggered scheme up to 1000x
    # tighter than asked): newton's tolerance is atol + rtol' max(|r(y)|, ref), with
    # |r(y)| = rn its own first residual, so rtol' = (tol_base - atol) / max(rn, ref)
    ref = max(force_scale, r0)
    top = max(rn, ref) if np.isfinite(rn) else ref
    rtol_fb = (tol_base - options.atol) / top if top > 0 else rtol
    nr = newton(problem, amap, y, lam,
                dataclasses.replace(options, inertia_correction=True, rtol=rtol_fb),
                cache.solver, force_scale=ref)
    cache.fac = None  # newton re-used the solver handle: the cached factors are gone
    tangents += nr.tangents
    cache.count += nr.tangents
    return ModifiedNewtonResult(nr.y, nr.converged, its + nr.iterations, tangents, nr.reason,
                                r0)
