"""The plain data of a fracture run: its options, its restart state, what each step reports.

:class:`FractureOptions` holds the tolerances and the stepping of
:func:`gelshell.fracture.run_fracture` (their meaning: :mod:`gelshell.fracture` and
docs/phasefield.md); :class:`FractureState` is everything a run needs to continue (it maps
itself to and from the plain arrays of a checkpoint file); :class:`StepRecord` is one
accepted step, :class:`Initiation` where and when the crack started, and
:class:`FractureResult` the whole run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from ..contact import ContactState
from ..newton import NewtonOptions

#: the increment solvers: the staggered iteration (:mod:`gelshell.fracture.staggered`) and
#: Newton on (u, p) together (:mod:`gelshell.fracture.monolithic`)
SCHEMES = ("staggered", "monolithic")

#: the counts of :attr:`FractureResult.rejected` (the work of cut-back attempts)
REJECTED_KEYS = ("attempts", "newton", "tangents", "stagger", "cpu")

__all__ = ["FractureOptions", "FractureState", "StepRecord", "Initiation", "FractureResult",
           "REJECTED_KEYS"]


@dataclass(frozen=True)
class FractureOptions:
    """Tolerances and stepping of :func:`~gelshell.fracture.run_fracture` (see
    :mod:`gelshell.fracture`)."""

    newton: NewtonOptions = NewtonOptions()
    tol_p: float = 1e-4           # max |dp| of one staggered iteration
    tol_r: float = 1e-4           # mechanics residual at the updated p / force level
    max_stagger: int = 30         # per increment before it is cut back
    early_cut_check: int = 10     # after this many, cut if not contracting; at once if
    #                               diverging (staggered.DIVERGING; 0: neither)
    stuck_jump: int = 2           # after this many such cuts in one increment: dlam_min
    max_stagger_running: int = 200  # at the smallest increment (a running crack)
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
    relax_running: float = 1.9    # over-relaxation of p while a crack runs, in [1, 2)
    running_reduction: float = 0.1  # inexact mechanics while a crack runs (0: exact)
    crack_threshold: float = 0.05
    broken_fraction: float = 0.05
    stop_when_broken: bool = True
    keep_states: bool = True      # a FractureState per recorded step (else only the last)
    residual_share: float = 0.5   # broken when this share of the force is K's (0: off)
    unstable_is_broken: bool = True  # without `separate`: an unstable crack that dropped
    #                                  the force is the break (FractureModel.unstable_drop)
    scheme: str = "staggered"     # how an increment is solved: staggered | monolithic
    max_monolithic: int = 25      # Newton iterations of one monolithic attempt
    max_transient: int = 200      # pseudo-time steps of a running crack (0: staggered)
    stable_only: bool = True      # monolithic: accept only states that are stable fixed
    #                               points of the staggered iteration (its linearisation's
    #                               largest eigenvalue mu < 1, CoupledSystem.staggered_rate)
    initiation_rtol: float = 2e-3  # initiation located to this share of |lam_end - lam0|
    #                                (gelshell.fracture.initiation; 0: the step's load)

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
        if not 0.0 <= self.residual_share <= 1.0:
            raise ValueError("FractureOptions: residual_share must lie in [0, 1] "
                             "(0: no residual-stiffness test)")
        if not self.newton.roundoff >= 0.0:
            raise ValueError("FractureOptions: newton.roundoff must be >= 0 (0: no "
                             "round-off floor)")
        if self.max_monolithic < 1:
            raise ValueError("FractureOptions: max_monolithic must be >= 1")
        if self.max_transient < 0:
            raise ValueError("FractureOptions: max_transient must be >= 0 (0: the "
                             "staggered iteration for a running crack)")
        if not self.initiation_rtol >= 0.0:
            raise ValueError("FractureOptions: initiation_rtol must be >= 0 (0: the "
                             "initiation at the step's load, not located)")
        if self.scheme not in SCHEMES:
            raise ValueError(f"FractureOptions: scheme must be one of "
                             f"{' | '.join(SCHEMES)}, got {self.scheme!r}")


@dataclass
class FractureState:
    """Everything a run needs to continue: load factor, full DOF vector u (n_dof,), nodal
    phase field p (n,), history H (n,), the contact multipliers (None without obstacles)
    and bookkeeping of the stepping."""

    lam: float
    u: np.ndarray
    p: np.ndarray
    H: np.ndarray
    step: int = 0
    dlam: float | None = None     # the next increment the stepping had chosen
    initiated: bool = False
    peak_force: float = 0.0       # largest monitored force so far, and its load factor
    peak_lam: float = 0.0
    # the stepping's own state after this step (predictor history, force level, counters,
    # where the cached tangents were assembled), so that a run continued from this state
    # takes bit for bit the steps the uninterrupted run takes (filled by run_fracture;
    # keys and meaning: gelshell.fracture.stepping._Stepper.snapshot)
    restart: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    contact: ContactState | None = None  # the contact multipliers (runs with obstacles)

    def copy(self) -> "FractureState":
        return dataclasses.replace(self, u=self.u.copy(), p=self.p.copy(), H=self.H.copy(),
                                   restart=dict(self.restart),
                                   contact=None if self.contact is None
                                   else self.contact.copy())

    def to_arrays(self) -> dict[str, np.ndarray | float]:
        """The state as the named arrays and numbers of a checkpoint file: lam, u, p, H,
        step, dlam (NaN for None), initiated, peak_force, peak_lam, the stepping's
        ``restart.<key>`` entries (and the contact_* arrays of
        :meth:`ContactState.to_arrays` with obstacles)."""
        out: dict[str, np.ndarray | float] = {
            "lam": self.lam, "u": self.u, "p": self.p, "H": self.H, "step": self.step,
            "dlam": np.nan if self.dlam is None else self.dlam,
            "initiated": self.initiated, "peak_force": self.peak_force,
            "peak_lam": self.peak_lam}
        out.update({f"restart.{k}": v for k, v in self.restart.items()})
        if self.contact is not None:
            out.update(self.contact.to_arrays())
        return out

    @classmethod
    def from_arrays(cls, d: Mapping[str, np.ndarray]) -> "FractureState":
        """The state of :meth:`to_arrays`' keys (e.g. a loaded checkpoint; other keys are
        ignored); the arrays are copied."""
        dlam = float(d["dlam"])
        restart = {k[len("restart."):]: np.array(v, copy=True) for k, v in d.items()
                   if k.startswith("restart.")}
        return cls(lam=float(d["lam"]), u=np.array(d["u"], copy=True),
                   p=np.array(d["p"], copy=True), H=np.array(d["H"], copy=True),
                   step=int(d["step"]), dlam=None if np.isnan(dlam) else dlam,
                   initiated=bool(d["initiated"]), peak_force=float(d["peak_force"]),
                   peak_lam=float(d["peak_lam"]), restart=restart,
                   contact=ContactState.from_arrays(d))


#: the solver counts of a record that took no iterations (the starting state, a probe's
#: monitored displacement): the ``info`` of :meth:`FractureModel.record`
NO_ITERATIONS: Mapping[str, Any] = MappingProxyType(dict(
    newton_iterations=0, tangents=0, stagger_iterations=0, cutbacks=0, dp=0.0,
    running=False, converged=True, broken=False, wall=0.0))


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
    # obstacle name -> (normal force, tangential force, force along its reported
    # direction, travel along it, vertices in contact) (gelshell.contact)
    obstacles: dict[str, tuple[float, float, float, float, int]] = dataclasses.field(
        default_factory=dict)
    # the step ended inside its running increment, at the iterate where a break rule first
    # held (``stop_when_broken``): ``converged`` is False by design (the run stops there
    # as asked, not because the solve failed) and its state is that iterate, not an
    # equilibrium (docs/results.md#how-a-run-ends)
    at_break: bool = False


@dataclass(frozen=True)
class Initiation:
    """Where and when the crack started. ``step`` is the first step with a cracked vertex;
    ``lam`` and ``displacement`` (the monitored one) are where the crack threshold was
    crossed: located between the step before and this one to ``lam_tolerance`` when
    ``located`` is "cut back" (by probe increments, :mod:`gelshell.fracture.initiation`)
    or "interpolated" (the step's increment was already no wider than the tolerance: min
    p's zero on the line between the two steps), else ("step", locating off) this step's
    own values. ``step_lam`` / ``step_displacement`` are the step's values either
    way; ``vertex``, ``point`` and ``p`` the first cracked vertex (in the probe just above
    the located load when located); ``probes`` the extra increments the location solved."""

    step: int
    lam: float
    vertex: int
    point: np.ndarray  # (3,) reference coordinates
    p: float
    driving_vertex: int = -1  # vertex of the largest H (pre-cracked excluded) at this step
    driving_point: np.ndarray | None = None  # (3,) its reference coordinates
    driving_H: float = float("nan")
    displacement: float = float("nan")
    located: str = "step"         # step | cut back | interpolated
    lam_tolerance: float = float("nan")  # width of the final bracket in lam (located)
    step_lam: float = float("nan")
    step_displacement: float = float("nan")
    probes: int = 0


@dataclass
class FractureResult:
    history: list[StepRecord]
    states: list[FractureState]   # aligned with history (or only the last state)
    initiation: Initiation | None
    completed: bool
    broken: bool
    reason: str
    # the work of the attempts the stepping cut back (rejected) in this call: counts of
    # REJECTED_KEYS (attempts, their Newton iterations, tangent assemblies, staggered
    # iterations, and their process time "cpu" in s); the accepted steps' own counts are in
    # the history. Why: a step's counts are those of its accepted attempt only, so the work
    # thrown away by cutbacks is otherwise seen only in the wall column
    rejected: dict[str, float] = dataclasses.field(
        default_factory=lambda: dict.fromkeys(REJECTED_KEYS, 0))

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
