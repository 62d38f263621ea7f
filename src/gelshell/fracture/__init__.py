"""Staggered phase-field fracture of shells (docs/phasefield.md).

A :class:`FractureModel` is a shell model (mesh, sections, boundary conditions, loads) plus
the graph phase field of :mod:`gelshell.phasefield`. :func:`run_fracture` follows the load
factor with the staggered scheme:

per increment lam_n -> lam_n+1 = lam_n + dlam, starting from (u_n, p_n, H_n):

1. mechanics with p frozen: Newton (energy line search) on the total energy with the
   element phase field p_e = mean of its nodes (:func:`gelshell.newton.modified_newton`);
2. history: H = max(H_n, spread(Wbar+(u))), Wbar+ the thickness-averaged tensile energy
   per element (:meth:`ShellModel.driving_energy`), spread to the nodes by area;
3. phase field: one SPD solve S(H) p = d (:meth:`PhaseField.solve`);
4. repeat 1-3 until max |p_k+1 - p_k| <= ``tol_p`` *and* the mechanics residual at the
   updated p is <= ``tol_r`` times the force level (the norm of the internal-force vector,
   reactions included, and at least :data:`~gelshell.fracture.staggered.LEVEL_FLOOR` of
   the largest level of the load path, so that unloading to zero converges) -- both
   fields are then consistent.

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
  happens), so a crack that runs through in one step is located where it started. Its
  load and monitored displacement are located between that step and the one before to
  ``initiation_rtol`` of the load path by extra increments
  (:mod:`~gelshell.fracture.initiation`), so that they do not depend on the step sizes
  (the step's own values are kept beside them). The initiation also records where the
  driving energy H peaks at that step (``driving_*``):
  where p is nearly flat over a region (damage that is diffuse on the scale of l, e.g. a
  glued sensor whose strain is imposed by its substrate) the smallest p can sit anywhere
  in it, and the peak of H says where the driving force concentrates;
* broken (docs/phasefield.md#definitions): (a) no path of uncracked vertices joins the
  ``separate=(A, B)`` sets or, without them, the monitor set and the sets that hold the
  structure (:attr:`FractureModel.holders`); (b) after the peak, with a crack, the
  monitored force is below ``broken_fraction`` (5 %) of its peak or more than
  ``residual_share`` (1/2) of it is carried by the residual stiffness K
  (:meth:`FractureModel.residual_share`); (c) without ``separate``, a running crack that
  lowered the force (:meth:`FractureModel.unstable_drop`, ``unstable_is_broken``).

Schemes (``FractureOptions.scheme``, ``[solver] scheme``): ``"staggered"`` (default) solves
each increment by steps 1-4 above; ``"monolithic"`` solves the same equations by Newton
on (u, p) together (:class:`~gelshell.fracture.monolithic.Monolithic`: the coupled,
nonsymmetric Jacobian, a residual merit line search, the same acceptance test), with the
staggered iteration as its fallback at the smallest increment
(docs/phasefield.md#5-the-monolithic-scheme). The stepping is the same for both.

The restart state (lam, u, p, H, next increment) is the plain dataclass
:class:`FractureState`; ``run_fracture(model, ..., state=s)`` continues from it.

Modules: :mod:`~gelshell.fracture.state` (options, state, records, result),
:mod:`~gelshell.fracture.model` (:class:`FractureModel`: the model, its monitor and what it
reports), :mod:`~gelshell.fracture.staggered` (the staggered iteration of one increment),
:mod:`~gelshell.fracture.monolithic` (Newton on (u, p) for one increment),
:mod:`~gelshell.fracture.stepping` (:func:`run_fracture`),
:mod:`~gelshell.fracture.initiation` (the initiation located between two steps).
"""


from .model import FractureModel
from .monolithic import Monolithic
from .state import (SCHEMES, FractureOptions, FractureResult, FractureState, Initiation,
                    StepRecord)
from .stepping import run_fracture

__all__ = ["FractureModel", "FractureOptions", "FractureState", "StepRecord", "Initiation",
           "FractureResult", "run_fracture", "Monolithic", "SCHEMES"]
