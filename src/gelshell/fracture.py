"""Staggered phase-field fracture of shells (DESIGN 1.5, seed section 3).

A :class:`FractureModel` is a shell model (mesh, sections, boundary conditions, loads) plus
the graph phase field of :mod:`gelshell.phasefield`. :func:`run_fracture` follows the load
factor with the staggered scheme:

per increment lam_n -> lam_n+1 = lam_n + dlam, starting from (u_n, p_n, H_n):

1. mechanics with p frozen: Newton (energy line search) on the total energy with the
   element phase field p_e = mean of its nodes (:func:`gelshell.newton.newton`);
2. history: H = max(H_n, spread(Wbar+(u))), Wbar+ the thickness-averaged tensile energy
   per element (:meth:`ShellModel.driving_energy`), spread to the nodes by area;
3. phase field: one SPD solve S(H) p = d (:meth:`PhaseField.solve`);
4. repeat 1-3 until max |p_k+1 - p_k| <= ``tol_p`` *and* the mechanics residual at the
   updated p is <= ``tol_r`` times the force level (the norm of the internal-force vector,
   reactions included) -- both fields are then consistent.

Adaptive increments: an increment is cut back (halved) when Newton fails, when p changes by
more than ``dp_cut`` within it, or when the staggered iteration needs more than
``max_stagger`` iterations and its measured contraction does not promise convergence
within twice that; after an accepted increment the next one is scaled by
``dp_target / dp`` (between 1/2 and ``grow``; not grown when Newton needed more than
``easy_newton`` iterations). At the smallest increment ``dlam_min`` an unstable crack is
not cut further: the iteration continues at that fixed load (up to ``max_stagger_running``
iterations) until the crack arrests (both tolerances met) or the structure is broken; the
step is then recorded with ``running=True``. If the crack still moves after that many
iterations the state is kept (``converged=False``) and loading goes on; after
``max_unconverged`` such steps in a row the run stops.

Accelerations (measured in docs/phasefield.md): the mechanics reuses a factorised tangent
while it contracts (modified Newton, re-assembled when it does not; its fallback, the full
Newton, shifts an indefinite tangent so that it only descends); the staggered fixed
point is Anderson-accelerated (safeguarded, not at the smallest increment) and over-relaxed
while a crack runs.

Definitions (documented in docs/phasefield.md):

* cracked vertex: p < ``crack_threshold`` (default 0.05: g(p) < 0.35 % of the intact
  stiffness with K = 1e-3, far below p = 3/4, the homogeneous AT2 value at peak stress, so
  diffuse damage never counts as a crack);
* crack initiation: the first step at which a vertex that was not cracked in the unloaded
  state (pre-crack profile at H = 0) is cracked; its location is the first such vertex
  within the staggered iterations of that step (the one with the smallest p when it
  happens), so a crack that runs through in one step is located where it started. The
  initiation also records where the driving energy H peaks at that step (``driving_*``):
  where p is nearly flat over a region (damage that is diffuse on the scale of l, e.g. a
  glued sensor whose strain is imposed by its substrate) the smallest p can sit anywhere
  in it, and the peak of H says where the driving force concentrates;
* broken: (a) the monitored force has dropped below ``broken_fraction`` (default 5 %) of its
  peak after the peak, or (b) when ``separate=(A, B)`` is given, no path of uncracked
  vertices joins the sets A and B (the crack separates them).

The restart state (lam, u, p, H, next increment) is the plain dataclass
:class:`FractureState`; ``run_fracture(model, ..., state=s)`` continues from it.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .bcs import (BC, Displacement, RadialDisplacement, build_constraints, tied_vertices,
                  radial_directions, vertex_set)
from .loads import Load
from .mesh import SurfaceMesh
from .newton import NewtonOptions, newton
from .linsolve import make_solver
from .phasefield import PhaseField, PhaseFieldParams, cracked_apart
from .problem import ShellProblem
from .shell.model import Section, ShellModel

log = logging.getLogger(__name__)

__all__ = ["FractureModel", "FractureOptions", "FractureState", "StepRecord", "Initiation",
           "FractureResult", "run_fracture"]


@dataclass(frozen=True)
class FractureOptions:
    """Tolerances and stepping of :func:`run_fracture` (see the module docstring)."""

    newton: NewtonOptions = NewtonOptions()
    tol_p: float = 1e-4           # max |dp| of one staggered iteration
    tol_r: float = 1e-4           # mechanics residual at the updated p / force level
    max_stagger: int = 30         # per increment before it is cut back
    early_cut_check: int = 10     # after this many, cut if not contracting (0: never)
    stuck_jump: int = 2           # after this many such cuts in one increment: dlam_min
    max_stagger_running: int = 400  # at the smallest increment (a running crack)
    max_unconverged: int = 3      # running steps in a row that may end unconverged
    dlam_min: float | None = None  # default 1e-3 |lam_end - lam0|
    dlam_max: float | None = None  # default |lam_end - lam0| / 4
    dp_target: float = 0.1        # wanted max change of p per increment
    dp_cut: float = 0.4           # cut back when p changes more within one increment
    grow: float = 1.5
    easy_newton: int = 5
    max_cutbacks: int = 16        # consecutive, Newton failures only
    tangent_contraction: float = 0.25  # re-assemble the tangent when |r| drops less
    anderson: int = 3             # depth of the Anderson acceleration of p (0: plain)
    relax_running: float = 1.5    # over-relaxation of p while a crack runs (>= 1)
    running_reduction: float = 0.1  # inexact mechanics while a crack runs (0: exact)
    crack_threshold: float = 0.05
    broken_fraction: float = 0.05
    stop_when_broken: bool = True
    keep_states: bool = True      # a FractureState per recorded step (else only the last)

    def __post_init__(self) -> None:
        if self.tol_r < self.newton.rtol:
            raise ValueError(f"FractureOptions: tol_r = {self.tol_r:g} is below the Newton "
                             f"tolerance rtol = {self.newton.rtol:g}; the staggered "
                             f"residual test could never pass")
        if not 1.0 <= self.relax_running < 2.0:
            raise ValueError("FractureOptions: relax_running must lie in [1, 2)")
        if self.stuck_jump < 0:
            raise ValueError("FractureOptions: stuck_jump must be >= 0 (0: never jump)")
        if not 0 < self.crack_threshold < 1:
            raise ValueError("FractureOptions: crack_threshold must lie in (0, 1)")


@dataclass
class FractureState:
    """Everything a run needs to continue: load factor, full DOF vector u (n_dof,), nodal
    phase field p (n,), history H (n,), and bookkeeping of the stepping."""

    lam: float
    u: np.ndarray
    p: np.ndarray
    H: np.ndarray
    step: int = 0
    dlam: float | None = None     # the next increment the stepping had chosen
    initiated: bool = False
    peak_force: float = 0.0       # largest monitored force so far, and its load factor
    peak_lam: float = 0.0

    def copy(self) -> "FractureState":
        return dataclasses.replace(self, u=self.u.copy(), p=self.p.copy(), H=self.H.copy())


@dataclass
class StepRecord:
    """What one converged step reports (step 0 is the unloaded initial state)."""

    step: int
    lam: float
    displacement: dict[str, np.ndarray]  # set -> (3,) mean displacement of its vertices
    reaction: dict[str, np.ndarray]      # set -> (3,) total reaction force
    force: float                  # monitored reaction along the prescribed direction
    displacement_monitor: float   # monitored mean displacement along that direction
    strain_energy: float
    crack_energy: float           # Gamma(p), pre-crack included (see dissipated)
    min_p: float                  # over vertices that are not pre-cracked
    min_p_point: np.ndarray       # (3,) reference coordinates of that vertex
    cracked_vertices: int         # p < crack_threshold, pre-crack excluded
    newton_iterations: int        # summed over the staggered iterations of the step
    tangents: int                 # tangent (Hessian) assemblies in the step
    stagger_iterations: int
    cutbacks: int                 # rejected attempts before this step
    dp: float                     # max |p - p_previous step|
    residual: float               # reduced mechanics residual at the final (u, p)
    running: bool                 # the crack ran at the smallest (fixed) increment
    converged: bool
    broken: bool
    wall: float                   # seconds for this step, rejected attempts included
    initiation: "Initiation | None" = None  # set on the step at which the crack starts


@dataclass(frozen=True)
class Initiation:
    step: int
    lam: float
    vertex: int
    point: np.ndarray  # (3,) reference coordinates
    p: float
    driving_vertex: int = -1  # vertex of the largest H (pre-cracked excluded) at this step
    driving_point: np.ndarray | None = None  # (3,) its reference coordinates
    driving_H: float = float("nan")


@dataclass
class FractureResult:
    history: list[StepRecord]
    states: list[FractureState]   # aligned with history (or only the last state)
    initiation: Initiation | None
    completed: bool
    broken: bool
    reason: str

    @property
    def state(self) -> FractureState:
        """The last state (to restart from)."""
        return self.states[-1]

    def column(self, name: str) -> np.ndarray:
        """(k,) one StepRecord field over the history (e.g. "lam", "force")."""
        return np.array([getattr(r, name) for r in self.history])

    @property
    def peak(self) -> StepRecord:
        """The step with the largest monitored force."""
        return max(self.history, key=lambda r: r.force)

    @property
    def dissipated(self) -> float:
        """Crack energy created by the run: Gamma(last) - Gamma(first)."""
        return self.history[-1].crack_energy - self.history[0].crack_energy

    @property
    def newton_iterations(self) -> int:
        return int(sum(r.newton_iterations for r in self.history))

    @property
    def stagger_iterations(self) -> int:
        return int(sum(r.stagger_iterations for r in self.history))


class FractureModel:
    """A shell with a graph phase field, boundary conditions and loads.

    Parameters
    ----------
    mesh, sections : as for :class:`~gelshell.shell.model.ShellModel`.
    fracture : one :class:`PhaseFieldParams` (Gc, l) for every hydrogel part, or part id ->
        params (None: no phase field in that part).
    bcs, loads : :mod:`gelshell.bcs` conditions, :mod:`gelshell.loads` loads (scaled by lam).
    laplacian : "intrinsic" (default) or "cotangent" (see :mod:`gelshell.phasefield`).
    precrack : vertex or edge sets with p = 0.
    report : sets whose mean displacement and total reaction each step records (default:
        the sets of the displacement conditions).
    monitor : the set whose reaction along its prescribed direction is "the force" (default:
        the first displacement-controlled set, else the first radial-displacement set).
        For a radial displacement the direction is each vertex's own e_r: the force is the
        total radial reaction sum_v r_v . e_r(v), the displacement the mean radial one.
    separate : optional pair of sets; the structure is broken when the crack separates them.
    """

    def __init__(self, mesh: SurfaceMesh, sections: Section | Mapping[int, Section],
                 fracture: PhaseFieldParams | Mapping[int, PhaseFieldParams | None],
                 bcs: Sequence[BC], loads: Sequence[Load] = (), laplacian: str = "intrinsic",
                 area: str = "barycentric", precrack: Sequence[str] = (),
                 variant: str = "sin", report: Sequence[str] | None = None,
                 monitor: str | None = None,
                 separate: tuple[str, str] | None = None) -> None:
        self.mesh = mesh
        mirror, self.amap = build_constraints(mesh, bcs)
        self.shell = ShellModel(mesh, sections, mirror_edges=mirror, variant=variant)
        self.problem = ShellProblem(self.shell, loads)
        self.phasefield = PhaseField.for_parts(mesh, self.shell.sections, fracture,
                                               laplacian=laplacian, area=area,
                                               precrack=precrack,
                                               tied=tied_vertices(mesh, bcs))
        disp = [bc for bc in bcs if isinstance(bc, Displacement)]
        names = list(dict.fromkeys(bc.set for bc in disp)) if report is None else list(report)
        controlled = [bc for bc in disp if any(v not in (None, 0.0) for v in bc.scaled)]
        radial = [bc for bc in bcs if isinstance(bc, RadialDisplacement)
                  and bc.amplitude != 0.0]
        if monitor is None and controlled:
            monitor = controlled[0].set
        elif monitor is None and radial:
            monitor = radial[0].set
        self.monitor = monitor
        self.direction = np.zeros(3)
        self._monitor_dirs: np.ndarray | None = None  # (k, 3) unit direction per vertex
        if monitor is not None:
            for bc in controlled:
                if bc.set == monitor:
                    self.direction = np.array([v or 0.0 for v in bc.scaled], float)
            n = np.linalg.norm(self.direction)
            rad = [bc for bc in radial if bc.set == monitor]
            pts = mesh.points[vertex_set(mesh, monitor)]
            if n > 0:
                self.direction /= n
                self._monitor_dirs = np.broadcast_to(self.direction, pts.shape)
            elif rad:
                self._monitor_dirs = np.sign(rad[0].amplitude) * radial_directions(
                    pts, rad[0].axis, rad[0].point)
            else:
                raise ValueError(f"monitor set {monitor!r} has no prescribed displacement")
            if monitor not in names:
                names.append(monitor)
        self.report = names
        self._report_vertices = {s: vertex_set(mesh, s) for s in names}
        self.separate = separate
        if separate is not None:
            self._separate_vertices = (vertex_set(mesh, separate[0]),
                                       vertex_set(mesh, separate[1]))
        self._fs = self.problem.external.force_scale()
        self._p_init: np.ndarray | None = None

    # ------------------------------------------------------------------ states
    @property
    def p_initial(self) -> np.ndarray:
        """(n,) the phase field of the unloaded model (the pre-crack profile at H = 0)."""
        if self._p_init is None:
            self._p_init = self.phasefield.solve(np.zeros(self.mesh.n_vertices))
        return self._p_init

    def initial_state(self) -> FractureState:
        n = self.mesh.n_vertices
        return FractureState(lam=0.0, u=self.amap.expand(np.zeros(self.amap.n_free), 0.0),
                             p=self.p_initial.copy(), H=np.zeros(n))

    def forces(self, u: np.ndarray, p: np.ndarray, lam: float
               ) -> tuple[float, np.ndarray, float]:
        """(strain energy, full residual r (n_dof,) = internal - lam external force, force
        level) at (u, p): r's constrained entries are the reactions."""
        E, g = self.shell.energy_gradient(u, self.phasefield.element_field(p))
        if self.problem.external.is_linear:
            r = g - lam * self.problem.external.f
        else:
            _, gw, _ = self.problem.external.work(u)
            r = g - lam * gw
        return E, r, max(float(np.linalg.norm(r)), abs(lam) * self._fs)

    def separated(self, p: np.ndarray, threshold: float) -> bool:
        """True when no path of uncracked vertices (p >= threshold) joins the two
        ``separate`` sets (False when no such pair was given)."""
        if self.separate is None:
            return False
        A, B = self._separate_vertices
        return cracked_apart(self.mesh.edges, p, threshold, A, B)

    def is_broken(self, p: np.ndarray, force: float, state: "FractureState", lam: float,
                  opts: "FractureOptions") -> bool:
        """The definitions of the module docstring. The force criterion needs a crack
        (a cracked vertex outside the pre-crack) and a load at or beyond the peak's (so
        unloading is not mistaken for breaking)."""
        if self.separated(p, opts.crack_threshold):
            return True
        if not (np.isfinite(force) and state.peak_force > 0):
            return False
        beyond = abs(lam) >= abs(state.peak_lam) and np.sign(lam) == np.sign(state.peak_lam)
        cracked = bool(np.any((p < opts.crack_threshold) & self._can_crack(opts)))
        return beyond and cracked and force < opts.broken_fraction * state.peak_force

    def _can_crack(self, opts: "FractureOptions") -> np.ndarray:
        """(n,) vertices that count for initiation: not pre-cracked and not cracked in the
        unloaded state."""
        ok = self.p_initial >= opts.crack_threshold
        ok[self.phasefield.precrack] = False
        return ok

    def monitored_force(self, r: np.ndarray) -> float:
        """The reaction on the monitor set along its prescribed direction, from the full
        residual r (n_dof,) (NaN without a monitor)."""
        if self.monitor is None:
            return float("nan")
        dofs = self.shell.dofs
        return float(self._along_monitor(dofs.displacements(self.amap.reactions(r))).sum())

    def _along_monitor(self, vectors: np.ndarray) -> np.ndarray:
        """(k,) components of a vertex field (n, 3) on the monitor set along its direction."""
        v = self._report_vertices[self.monitor]  # type: ignore[index]
        return np.einsum("ij,ij->i", vectors[v], self._monitor_dirs)

    def _record(self, step: int, state: FractureState, r: np.ndarray, E: float,
                rn: float, info: dict, opts: FractureOptions) -> StepRecord:
        nv = self.mesh.n_vertices
        disp = self.shell.dofs.displacements(state.u)
        rr = self.shell.dofs.displacements(self.amap.reactions(r))
        reac = {s: rr[v].sum(axis=0) for s, v in self._report_vertices.items()}
        dmean = {s: disp[v].mean(axis=0) for s, v in self._report_vertices.items()}
        pf = self.phasefield
        mask = np.ones(nv, bool)
        mask[pf.precrack] = False
        pm = np.where(mask, state.p, np.inf)
        k = int(np.argmin(pm))
        cracked = (state.p < opts.crack_threshold) & self._can_crack(opts)
        if self.monitor is not None:
            force = float(self._along_monitor(rr).sum())
            dmon = float(self._along_monitor(disp).mean())
        else:
            force, dmon = float("nan"), float("nan")
        return StepRecord(step=step, lam=state.lam, displacement=dmean, reaction=reac,
                          force=force, displacement_monitor=dmon, strain_energy=E,
                          crack_energy=pf.crack_energy(state.p), min_p=float(state.p[k]),
                          min_p_point=self.mesh.points[k].copy(),
                          cracked_vertices=int(cracked.sum()), residual=rn, **info)


@dataclass
class _Tangent:
    """The factorised reduced tangent kept across Newton iterations, staggered iterations
    and increments (modified Newton): refreshed only when convergence slows down."""

    solver: object
    fac: object | None = None
    count: int = 0  # tangent assemblies


@dataclass
class _Mech:
    y: np.ndarray
    converged: bool
    iterations: int
    tangents: int
    reason: str
    r0: float


def _mechanics(problem: ShellProblem, amap: object, y0: np.ndarray, lam: float,
               opts: FractureOptions, tan: _Tangent, fscale: float,
               start: tuple[float, np.ndarray] | None = None,
               reduction: float = 0.0) -> _Mech:
    """Minimise the total energy at frozen p from y0 by Newton with a lazily updated
    tangent and an energy line search.

    Why: assembling the shell Hessian costs ~50 gradients (forward-over-reverse AD of the
    21-DOF element), and between staggered iterations the tangent barely changes. So the
    factorised tangent of an earlier state is reused while it contracts the residual by at
    least ``opts.tangent_contraction`` per iteration; otherwise (and when its direction is
    not a descent direction) the tangent is re-assembled at the current state. Convergence
    is the residual test of :func:`gelshell.newton.newton` (|r| <= atol + rtol *
    max(|r_0|, fscale)) with rtol = max(newton.rtol, tol_r / 10) (the staggered scheme
    needs no more); if this iteration fails, that full Newton is the fallback.
    ``start`` = (E, r) at y0 if already known. ``reduction`` > 0 also accepts a residual
    below ``reduction`` times the starting one (an inexact solve: while a crack runs the
    staggered loop re-solves after every p update anyway, and its own test still asks for
    the full tolerance at the end).
    """
    nopt = opts.newton
    y = np.array(y0, float)
    if start is None:
        E, g = problem.energy_gradient(amap.expand(y, lam), lam)
        r = amap.reduce_vector(g)
    else:
        E, r = start
    rn = float(np.linalg.norm(r))
    r0 = rn
    # inexact inner solves: the staggered test asks for tol_r at the end, so the mechanics
    # of one staggered iteration needs no more than a tenth of it
    rtol = max(nopt.rtol, 0.1 * opts.tol_r)
    tol = nopt.atol + rtol * max(rn, fscale)
    if reduction > 0:
        tol = max(tol, reduction * rn)
    its, tangents = 0, 0
    fresh = False  # the cached tangent was assembled at the current y
    while rn > tol and its < nopt.max_iter:
        if tan.fac is None:
            _, _, K = problem.energy_gradient_hessian(amap.expand(y, lam), lam)
            tan.fac = tan.solver.factorize(amap.reduce_matrix(K))  # type: ignore[attr-defined]
            tan.count += 1
            tangents += 1
            fresh = True
        dy = -tan.fac.solve(r)  # type: ignore[attr-defined]
        slope = float(r @ dy)
        if not (np.all(np.isfinite(dy)) and slope < 0):
            if fresh:
                break  # indefinite tangent at this state: leave it to the full Newton
            tan.fac = None
            continue
        alpha, accepted = 1.0, False
        for _ in range(nopt.max_backtracks + 1):
            E_try = problem.energy(amap.expand(y + alpha * dy, lam), lam)
            if np.isfinite(E_try) and (E_try <= E + nopt.armijo * alpha * slope
                                       or abs(E_try - E) <= 1e-13 * (abs(E) + abs(E_try))):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            if fresh:
                break
            tan.fac = None
            continue
        y = y + alpha * dy
        its += 1
        E, g = problem.energy_gradient(amap.expand(y, lam), lam)
        r = amap.reduce_vector(g)
        rn_new = float(np.linalg.norm(r))
        if not np.isfinite(rn_new):
            break
        slow = rn_new > opts.tangent_contraction * rn or alpha < 1.0
        rn = rn_new
        fresh = False
        if slow and rn > tol:
            tan.fac = None  # re-assemble at the new state
    if rn <= tol:
        return _Mech(y, True, its, tangents, "residual", r0)
    # fallback: the project's full Newton from the best state reached, with the inertia
    # correction: the mechanics step of alternate minimisation is a minimisation, and past
    # a crack's cut the frozen-p tangent is indefinite (gelshell.newton._shifted_direction)
    nr = newton(problem, amap, y, lam, dataclasses.replace(nopt, inertia_correction=True),
                tan.solver, force_scale=max(fscale, r0))
    tan.fac = None  # newton re-used the solver handle: the cached factors are gone
    tangents += nr.tangents
    tan.count += nr.tangents
    return _Mech(nr.y, nr.converged, its + nr.iterations, tangents, nr.reason, r0)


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
class _Attempt:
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


def _stagger(model: FractureModel, st: FractureState, lam: float, y0: np.ndarray,
             y_fallback: np.ndarray | None, opts: FractureOptions, tan: _Tangent,
             fscale: float, can_cut: bool, watch: np.ndarray | None = None) -> _Attempt:
    """The staggered iteration of one increment (see the module docstring).

    Iteration k: mechanics at frozen p_k -> u_k; H_k = max(H_n, spread Wbar+(u_k));
    p_k+1 = solve(H_k). Converged when max|p_k+1 - p_k| <= tol_p and the residual at
    (u_k, p_k+1) is <= tol_r times the force level; that residual evaluation is the start
    of the next mechanics solve, so the test costs nothing extra. ``watch`` (n,) bool marks
    the vertices whose first drop below the crack threshold is crack initiation.
    """
    pf, amap, problem = model.phasefield, model.amap, model.problem
    p, y = st.p.copy(), np.array(y0, float)
    out = _Attempt("stalled")
    limit = opts.max_stagger if can_cut else opts.max_stagger_running
    dp = np.inf
    accel = _Anderson(opts.anderson if can_cut else 0, pf.free)
    hist: list[float] = []  # fixed-point residuals max|G(p_k) - p_k|
    k = 0
    while True:
        k += 1
        problem.p_elem = pf.element_field(p)
        u = amap.expand(y, lam)
        E, r, level = model.forces(u, p, lam)
        rr = amap.reduce_vector(r)
        rn = float(np.linalg.norm(rr))
        out.E, out.r, out.rn, out.force_level = E, r, rn, level
        if k > 1:
            if dp <= opts.tol_p and rn <= opts.tol_r * level + opts.newton.atol:
                out.status = "converged"
                return out
            if out.running and opts.stop_when_broken:
                if model.is_broken(p, model.monitored_force(r), st, lam, opts):
                    out.status, out.reason = "broken", "broken while the crack ran"
                    out.p = p.copy()  # the p of the reported forces and energies
                    return out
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
                    return out
            if k > limit:
                # still converging steadily? then finishing is cheaper than a cutback
                extra = _iterations_left(hist, opts.tol_p)
                if can_cut and extra is not None and k + extra <= 2 * opts.max_stagger:
                    limit = k + extra + 2
                else:
                    break
        Ew = E - lam * (problem.external.f @ u) if problem.external.is_linear else \
            problem.energy(u, lam)
        # the inner tolerance must be below the staggered test's: from the second
        # iteration on it is relative to the current force level, not to the first
        # residual of the increment (which, under displacement control of a
        # bending-dominated shell, can be 1e2-1e4 times the equilibrium force level and
        # would let every later mechanics solve stop at once: a deadlock)
        scale = fscale if k == 1 else level
        inexact = opts.running_reduction if (not can_cut and k > 1 and
                                             dp > 10 * opts.tol_p) else 0.0
        mech = _mechanics(problem, amap, y, lam, opts, tan, scale, start=(Ew, rr),
                          reduction=inexact)
        if not mech.converged and k == 1 and y_fallback is not None:
            out.newton += mech.iterations
            out.tangents += mech.tangents
            mech = _mechanics(problem, amap, y_fallback, lam, opts, tan, fscale)
        out.newton += mech.iterations
        out.tangents += mech.tangents
        out.stagger = k
        if not mech.converged:
            out.status, out.reason = "failed", f"Newton: {mech.reason}"
            return out
        if k == 1:
            fscale = max(fscale, mech.r0)
        y = mech.y
        u = amap.expand(y, lam)
        H = pf.update_history(st.H, model.shell.driving_energy(u, problem.p_elem))
        p_new = pf.solve(H)  # G(p): the phase field of the mechanics at frozen p
        f_new = p_new - p    # fixed-point residual
        dp = float(np.max(np.abs(f_new)))
        hist.append(dp)
        out.dp = float(np.max(np.abs(p_new - st.p)))
        out.y, out.u, out.p, out.H = y, u, p_new, H
        if watch is not None and out.first_crack is None:
            new = watch & (p_new < opts.crack_threshold)
            if new.any():  # the first cracked vertex, where the crack starts (may run on)
                idx = np.nonzero(new)[0]
                v = int(idx[np.argmin(p_new[idx])])
                out.first_crack = (v, float(p_new[v]), k)
        if dp <= opts.tol_p:
            p = p_new
        elif can_cut:
            p = accel.next(p_new, f_new)
        else:  # a running crack: over-relaxed plain steps (omega >= 1 keeps instabilities)
            p = np.clip(p + opts.relax_running * f_new, 0.0, 1.0)
            p[pf.precrack] = 0.0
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


def run_fracture(model: FractureModel, lam_end: float = 1.0, n_steps: int = 20,
                 options: FractureOptions = FractureOptions(),
                 state: FractureState | None = None,
                 callback: Callable[[StepRecord, FractureState], bool | None] | None = None
                 ) -> FractureResult:
    """Follow the load factor from the state's lam (0 for a new run) to ``lam_end``.

    ``n_steps`` sets the first increment ((lam_end - lam0) / n_steps) unless the state
    carries one. ``callback(record, state)`` sees every accepted step; returning True stops
    the run. Returns a :class:`FractureResult` whose first record is the starting state.
    """
    opts = options
    t_run = time.perf_counter()
    pf, amap = model.phasefield, model.amap
    tan = _Tangent(make_solver(opts.newton.linear_solver))
    st = model.initial_state() if state is None else state.copy()
    # Until the first step is accepted there is no secant predictor. Newton from the state
    # with only the prescribed vertices moved starts from kinks whose second-order membrane
    # forces meet only the bending stiffness of a flat shell (the coarse matrix's first
    # linear step moved vertices by 34 for a prescribed 0.008 and its first increment was
    # cut twice). So the first increments start from the consistent linear predictor
    # y0 + lam_step * dy1, K0 dy1 = -T^T K0 g1 with the starting state's tangent K0.
    model.problem.p_elem = pf.element_field(st.p)
    _, _, K0 = model.problem.energy_gradient_hessian(st.u, st.lam)
    tan.fac = tan.solver.factorize(amap.reduce_matrix(K0))  # type: ignore[attr-defined]
    tan.count += 1
    y = amap.reduce(st.u)
    g1 = amap.expand(y, st.lam + 1.0) - amap.expand(y, st.lam)
    dy1 = -tan.fac.solve(amap.reduce_vector(K0 @ g1)) if np.any(g1) else None  # type: ignore[attr-defined]
    lam0 = st.lam
    span = lam_end - lam0
    sign = 1.0 if span >= 0 else -1.0
    dmin = opts.dlam_min if opts.dlam_min is not None else 1e-3 * abs(span)
    dmax = opts.dlam_max if opts.dlam_max is not None else 0.25 * abs(span)
    dlam = abs(st.dlam) if st.dlam else abs(span) / max(n_steps, 1)
    dlam = float(np.clip(dlam, dmin, max(dmax, dmin)))
    new_ok = model._can_crack(opts)

    E, r, level = model.forces(st.u, st.p, st.lam)
    rn0 = float(np.linalg.norm(amap.reduce_vector(r)))
    info0 = dict(newton_iterations=0, tangents=0, stagger_iterations=0, cutbacks=0, dp=0.0,
                 running=False, converged=True, broken=False, wall=0.0)
    rec = model._record(st.step, st, r, E, rn0, info0, opts)
    history = [rec]
    states = [st.copy()]
    initiation: Initiation | None = None
    fnorm = level
    prev: tuple[float, np.ndarray] | None = None  # (lam, y) of the step before, for a secant
    prev_smooth = False
    cuts = stalls = 0
    reason, completed, broken = "completed", True, False
    while sign * (lam_end - st.lam) > 1e-12 * max(abs(span), 1.0):
        t0 = time.perf_counter()
        n_cut = stuck = 0
        while True:
            remaining = sign * (lam_end - st.lam)
            step = min(dlam, remaining)
            snap = remaining - step <= 1e-12 * max(abs(span), 1.0)
            lam_try = lam_end if snap else st.lam + sign * step
            can_cut = step > dmin * (1.0 + 1e-9)
            if prev is not None and prev_smooth and prev[0] != st.lam:
                guess = y + (y - prev[1]) * ((lam_try - st.lam) / (st.lam - prev[0]))
                fallback: np.ndarray | None = y
            elif prev is None and dy1 is not None and st.lam == lam0:
                guess, fallback = y + (lam_try - lam0) * dy1, y
            else:
                guess, fallback = y, None
            att = _stagger(model, st, lam_try, guess, fallback, opts, tan, fnorm, can_cut,
                           None if (initiation is not None or st.initiated) else new_ok)
            if att.status in ("converged", "broken", "stalled"):
                break
            n_cut += 1
            log.info("cutback at lam = %.6g (dlam = %.3g): %s", lam_try, step, att.reason)
            if att.status == "failed":
                cuts += 1
                if cuts > opts.max_cutbacks:
                    break
                dlam = 0.5 * step
            else:
                stuck += att.stuck
                # A staggered iteration that does not contract at two increment sizes
                # within one increment is an unstable crack ahead (the equilibrium branch
                # ends within the increment): halving on costs 10-30 iterations per level
                # (measured on the seed-size matrix: 5 levels, 330 of a 960 s run) and ends
                # at the smallest increment anyway, so go there at once; also when half
                # would be < 2 dmin.
                jump = stuck >= opts.stuck_jump > 0 or 0.5 * step < 2.0 * dmin
                dlam = dmin if jump else max(0.5 * step, dmin)
        if att.status == "failed":
            reason = f"stopped at lam = {st.lam:.6g}: {att.reason} " \
                     f"(after {opts.max_cutbacks} cutbacks)"
            completed = False
            break
        cuts = 0
        prev = (st.lam, y)
        prev_smooth = not att.running and att.dp <= opts.dp_target * 2
        y = att.y
        st = FractureState(lam=lam_try, u=att.u, p=att.p, H=att.H, step=st.step + 1,
                           dlam=None, initiated=st.initiated, peak_force=st.peak_force,
                           peak_lam=st.peak_lam)
        info = dict(newton_iterations=att.newton, tangents=att.tangents,
                    stagger_iterations=att.stagger,
                    cutbacks=n_cut, dp=att.dp, running=att.running,
                    converged=att.status == "converged", broken=False,
                    wall=time.perf_counter() - t0)
        rec = model._record(st.step, st, att.r, att.E, att.rn, info, opts)
        fnorm = max(att.force_level, 1e-300)
        if np.isfinite(rec.force) and rec.force > st.peak_force:
            st.peak_force, st.peak_lam = rec.force, st.lam
        rec.broken = att.status == "broken" or model.is_broken(st.p, rec.force, st, st.lam,
                                                               opts)
        if initiation is None and not st.initiated and att.first_crack is not None:
            v, pv, _ = att.first_crack
            hv = int(np.argmax(np.where(new_ok, st.H, -np.inf)))
            initiation = Initiation(st.step, st.lam, v, model.mesh.points[v].copy(), pv,
                                    hv, model.mesh.points[hv].copy(), float(st.H[hv]))
            st.initiated = True
            rec.initiation = initiation
            log.info("crack initiation at step %d, lam = %.6g, vertex %d at %s",
                     st.step, st.lam, v, np.round(initiation.point, 6).tolist())
        # next increment: from how fast p changed and how hard Newton worked
        factor = opts.dp_target / max(att.dp, 1e-12)
        factor = min(max(factor, 0.5), opts.grow)
        if att.newton > opts.easy_newton * max(att.stagger, 1) or att.running:
            factor = min(factor, 1.0)
        dlam = float(np.clip(step * factor, dmin, max(dmax, dmin)))
        st.dlam = sign * dlam
        history.append(rec)
        if opts.keep_states:
            states.append(st.copy())
        else:
            states[-1:] = [st.copy()]
        log.info("step %d: lam = %.6g, force = %.6g, min p = %.4f, Gamma = %.6g, %d stagger, "
                 "%d Newton%s", rec.step, rec.lam, rec.force, rec.min_p, rec.crack_energy,
                 rec.stagger_iterations, rec.newton_iterations,
                 " (crack running)" if rec.running else "")
        if callback is not None and callback(rec, st):
            reason, completed = f"stopped by the callback at lam = {st.lam:.6g}", False
            break
        if rec.broken:
            stalls = 0
        elif att.status == "stalled":
            # the crack is still moving after max_stagger_running iterations at a fixed
            # load: keep the state (recorded as not converged) and load on, but give up
            # after max_unconverged such steps in a row
            stalls += 1
            log.warning("step %d not converged: %s", rec.step, att.reason)
            if stalls >= opts.max_unconverged:
                reason, completed = (f"{att.reason}; {stalls} unconverged steps in a row"), \
                    False
                break
        else:
            stalls = 0
        if rec.broken:
            broken = True
            if opts.stop_when_broken:
                reason = f"broken at step {rec.step} (lam = {st.lam:.6g})"
                completed = False
                break
    log.info("fracture run: %s; %d steps, %d staggered and %d Newton iterations in %.1f s",
             reason, len(history) - 1, sum(r.stagger_iterations for r in history),
             sum(r.newton_iterations for r in history), time.perf_counter() - t_run)
    return FractureResult(history, states, initiation, completed, broken, reason)
