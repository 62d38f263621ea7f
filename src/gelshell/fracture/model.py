"""The fracture model: a shell with a graph phase field, boundary conditions, loads and a
force monitor (what is solved and what each step reports; the solving is in
:mod:`gelshell.fracture.staggered` and :mod:`gelshell.fracture.stepping`)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from ..bcs import (BC, Clamp, Displacement, DisplacementField, RadialDisplacement,
                   build_constraints, tied_vertices, radial_directions)
from ..contact import Contact, ContactState, Obstacle
from ..graph import cracked_apart
from ..loads import Load
from ..mesh import SurfaceMesh
from ..phasefield import PhaseField, PhaseFieldParams
from ..problem import ShellProblem
from ..shell.model import Section, ShellModel
from .state import FractureOptions, FractureState, StepRecord

if TYPE_CHECKING:
    from ..linsolve import LinearSolver

__all__ = ["FractureModel"]

_DK = 1e-3  # relative change of K for dr/dK in FractureModel.residual_share


def _holding_sets(mesh: SurfaceMesh, bcs: Sequence[BC], monitor: str) -> list[str]:
    """The sets that hold the structure against the monitor set: those of the displacement,
    displacement-field and clamp conditions other than the monitor's that share no vertex
    with it (a set such as "all vertices held in z" overlaps the monitor and cannot be
    separated from it). Symmetry planes, ties and radial conditions hold nothing apart."""
    mon = set(mesh.vertex_set(monitor).tolist())
    out: list[str] = []
    for bc in bcs:
        if isinstance(bc, (Displacement, Clamp, DisplacementField)) and bc.set != monitor \
                and bc.set not in out:
            if not mon & set(mesh.vertex_set(bc.set).tolist()):
                out.append(bc.set)
    return out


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
        the first displacement-controlled set, else the first radial-displacement set,
        else the set of the first displacement field not shared with a displacement
        condition). For a radial displacement the direction is each vertex's own e_r: the
        force is the total radial reaction sum_v r_v . e_r(v), the displacement the mean
        radial one; for a field each vertex's own U_v / |U_v| (:mod:`gelshell.bcs.field`),
        the displacement the mean over the vertices that move (those with U_v != 0), so
        that a field equal to set conditions reports the same curve.
    separate : optional pair of sets; the structure is broken when the crack separates them.
        Without it the monitor set is tested against the sets that hold the structure (the
        other displacement and clamp conditions whose vertices it does not share), see
        :meth:`separated`.
    obstacles : rigid obstacles (:mod:`gelshell.contact`); without a displacement-controlled
        or radial monitor the first obstacle with a path is monitored: "the force" is its
        contact force along its reported direction (:meth:`Obstacle.direction`: its
        approach unless ``along`` is given), "the displacement" its travel along it.
    contact : keyword arguments of :class:`~gelshell.contact.Contact` (penalty, tol, rtol).
    irreversibility : "history" (default) or "bound", how AT1 vertices stay broken
        (:data:`gelshell.phasefield.IRREVERSIBILITY`).
    """

    def __init__(self, mesh: SurfaceMesh, sections: Section | Mapping[int, Section],
                 fracture: PhaseFieldParams | Mapping[int, PhaseFieldParams | None],
                 bcs: Sequence[BC], loads: Sequence[Load] = (), laplacian: str = "intrinsic",
                 area: str = "barycentric", precrack: Sequence[str] = (),
                 variant: str = "sin", report: Sequence[str] | None = None,
                 monitor: str | None = None,
                 separate: tuple[str, str] | None = None,
                 obstacles: Sequence[Obstacle] = (),
                 contact: Mapping[str, float] | None = None,
                 irreversibility: str = "history") -> None:
        self.mesh = mesh
        mirror, self.amap = build_constraints(mesh, bcs)
        self.shell = ShellModel(mesh, sections, mirror_edges=mirror, variant=variant)
        self.contact: Contact | None = None
        if obstacles:
            K0 = self.shell.energy_gradient_hessian(np.zeros(self.shell.n_dof))[2]
            self.contact = Contact.build(mesh, self.shell.sections, obstacles, K0,
                                         **dict(contact or {}))
        self.problem = ShellProblem(self.shell, loads, contact=self.contact)
        self.phasefield = PhaseField.for_parts(mesh, self.shell.sections, fracture,
                                               laplacian=laplacian, area=area,
                                               precrack=precrack,
                                               tied=tied_vertices(mesh, bcs),
                                               irreversibility=irreversibility)
        disp = [bc for bc in bcs if isinstance(bc, Displacement)]
        names = list(dict.fromkeys(bc.set for bc in disp)) if report is None else list(report)
        controlled = [bc for bc in disp if any(v not in (None, 0.0) for v in bc.scaled)]
        radial = [bc for bc in bcs if isinstance(bc, RadialDisplacement)
                  and bc.amplitude != 0.0]
        fields = [bc for bc in bcs if isinstance(bc, DisplacementField)]
        if monitor is None and controlled:
            monitor = controlled[0].set
        elif monitor is None and radial:
            monitor = radial[0].set
        elif monitor is None and fields:  # the first field that moves its set
            monitor = next((bc.set for bc in fields if bc.moves(mesh)), None)
        self._obstacle: int | None = None  # the monitored obstacle
        if monitor is None and self.contact is not None:
            moving = [i for i, o in enumerate(self.contact.obstacles) if o.path]
            if moving:
                self._obstacle = moving[0]
        self.monitor = monitor
        self.direction = np.zeros(3)
        self._monitor_kind: str | None = None  # "direction" | "radial" | "field"
        self._monitor_dirs: np.ndarray | None = None  # (k, 3) unit direction per vertex
        if monitor is not None:
            for bc in controlled:
                if bc.set == monitor:
                    self.direction = np.array([v or 0.0 for v in bc.scaled], float)
            n = np.linalg.norm(self.direction)
            rad = [bc for bc in radial if bc.set == monitor]
            pts = mesh.points[mesh.vertex_set(monitor)]
            if n > 0:
                self.direction /= n
                self._monitor_dirs = np.broadcast_to(self.direction, pts.shape)
                self._monitor_kind = "direction"
            elif fld := [bc for bc in fields if bc.set == monitor]:
                # each vertex along its own prescribed direction (bcs.field), the
                # displacement the mean over the vertices that move
                self._monitor_kind = "field"
                _, U = fld[0].values(mesh)
                U = np.where([[c in fld[0].components for c in "xyz"]], U, 0.0)
                size = np.linalg.norm(U, axis=1)
                self._monitor_dirs = np.sign(fld[0].scale) * U / np.where(
                    size > 0, size, 1.0)[:, None]
                self._monitor_moving = max(int((size > 0).sum()), 1)
            elif rad:
                self._monitor_kind = "radial"
                self._monitor_dirs = np.sign(rad[0].amplitude) * radial_directions(
                    pts, rad[0].axis, rad[0].point)
            else:
                raise ValueError(f"monitor set {monitor!r} has no prescribed displacement")
            if monitor not in names:
                names.append(monitor)
        self.report = names
        self._report_vertices = {s: mesh.vertex_set(s) for s in names}
        self.separate = separate
        self._separate_vertices: tuple[np.ndarray, np.ndarray] | None = None
        self.holders: list[str] = []  # the sets of the default separation test
        if separate is not None:
            self._separate_vertices = (mesh.vertex_set(separate[0]),
                                       mesh.vertex_set(separate[1]))
        elif monitor is not None:
            self.holders = _holding_sets(mesh, bcs, monitor)
            if self.holders:
                self._separate_vertices = (mesh.vertex_set(monitor), np.unique(
                    np.concatenate([mesh.vertex_set(h) for h in self.holders])))
        self._fs = self.problem.external.force_scale()
        self._p_init: np.ndarray | None = None
        self._bcs, self._mirror, self._variant = list(bcs), mirror, variant
        self._shell_dK: ShellModel | None = None  # the shell with K -> K (1 + _DK)
        self._share_solver: LinearSolver | None = None  # residual_share's, kept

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
                             p=self.p_initial.copy(), H=np.zeros(n),
                             contact=None if self.contact is None
                             else self.contact.initial_state())

    def forces(self, u: np.ndarray, p: np.ndarray, lam: float,
               contact: ContactState | None = None) -> tuple[float, np.ndarray, float]:
        """(strain energy, full residual r (n_dof,) = internal - lam external - contact
        force, force level) at (u, p) and the contact multipliers ``contact`` (frozen; None:
        no contact forces): r's constrained entries are the reactions. The force level
        counts the contact forces as external forces."""
        E, g = self.shell.energy_gradient(u, self.phasefield.element_field(p))
        if self.problem.external.is_linear:
            r = g - lam * self.problem.external.f
        else:
            _, gw, _ = self.problem.external.work(u)
            r = g - lam * gw
        level = max(float(np.linalg.norm(r)), abs(lam) * self._fs)
        if self.contact is not None and contact is not None:
            r = r + self.contact.energy_gradient(u, lam, contact)[1]
            level = max(level, self.contact.force_level(contact))
        return E, r, level

    def separated(self, p: np.ndarray, threshold: float) -> bool:
        """True when no path of uncracked vertices (p >= threshold) joins the two sets of
        the separation test: the ``separate`` pair, or else the monitor set and the union
        of the :attr:`holders` (False when there is neither)."""
        if self._separate_vertices is None:
            return False
        A, B = self._separate_vertices
        return cracked_apart(self.mesh.edges, p, threshold, A, B)

    def is_broken(self, p: np.ndarray, force: float, state: "FractureState", lam: float,
                  opts: "FractureOptions", u: np.ndarray | None = None) -> bool:
        """Whether :meth:`broken_by` names a rule."""
        return bool(self.broken_by(p, force, state, lam, opts, u=u))

    def broken_by(self, p: np.ndarray, force: float, state: "FractureState", lam: float,
                  opts: "FractureOptions", u: np.ndarray | None = None) -> str:
        """The rule by which the structure is broken, "" if it is not: separated
        (:meth:`separated`), or the force criterion of :mod:`gelshell.fracture` (with u
        (n_dof,) the equilibrium at (p, lam) also its residual-stiffness share,
        :meth:`residual_share`). The force criterion needs a crack (a cracked vertex
        outside the pre-crack) and a load at or beyond the peak's (so unloading is not
        mistaken for breaking). Why a name: the run's summary says which rule ended it,
        so a user can tell a separation from a force judged to be the residual
        stiffness's."""
        if self.separated(p, opts.crack_threshold):
            a, b = (self.separate if self.separate is not None
                    else (self.monitor, " + ".join(self.holders)))
            return f"separated: no uncracked path joins {a} and {b}"
        if not (np.isfinite(force) and state.peak_force > 0):
            return ""
        beyond = abs(lam) >= abs(state.peak_lam) and np.sign(lam) == np.sign(state.peak_lam)
        cracked = bool(np.any((p < opts.crack_threshold) & self.can_crack(opts)))
        if not (beyond and cracked):
            return ""
        if force < opts.broken_fraction * state.peak_force:
            return f"force below {opts.broken_fraction:g} of its peak"
        if u is None or opts.residual_share <= 0 or not force < state.peak_force:
            return ""
        share = self.residual_share(u, p, lam)
        if share >= opts.residual_share:
            return f"the residual stiffness K carries {share:.0%} of the force"
        return ""

    def residual_share(self, u: np.ndarray, p: np.ndarray, lam: float) -> float:
        """s = (K / F) dF/dK at the equilibrium u (n_dof,) of (p, lam): the share of the
        monitored force F that the residual stiffness K carries (NaN without a monitor or
        with F = 0).

        Why: the post-break plateau of the notched plate (8-9 % of the peak) is carried by
        K alone (re-equilibrated with K = 3e-4 instead of 1e-3 the force falls to 39 %, p
        set to 0 on the cracked vertices changes it by 6 %; docs/phasefield.md), i.e. F
        grows with K like K^0.8, while a structure whose load path avoids its cracks
        carries its force independently of K (s ~ 0). So "the force goes through broken
        material" is s >= 1/2, with no fraction of the peak to tune. dF/dK is the linear
        sensitivity of the equilibrium: Kt du/dK = -dr/dK on the free unknowns, with dr/dK
        the difference of the internal forces of the shell with every hydrogel's K scaled
        by 1 + 1e-3 (the energy is linear in K at fixed stretches, so the difference is
        exact up to the plane-stress condensation); it costs one tangent, one
        factorisation and two gradients."""
        if self.monitor is None:  # (an obstacle monitor included: not available)
            return float("nan")
        pe = self.phasefield.element_field(p)
        E, g, Kt = self.problem.with_phase(pe).energy_gradient_hessian(u, lam)
        F = self.monitored_force(g)
        K_max = max((float(getattr(sec.material, "K", 0.0))
                     for sec in self.shell.sections.values()), default=0.0)
        if not (F != 0 and np.isfinite(F) and K_max > 0):
            return float("nan")
        _, g2 = self._shell_with_scaled_K().energy_gradient(u, pe)
        _, g1 = self.shell.energy_gradient(u, pe)
        drdk = (g2 - g1) / _DK  # d r / d ln K: the internal forces change with K
        amap = self.amap
        if self._share_solver is None:
            # kept across calls: PARDISO then analyses the tangent's pattern once (about
            # half of a factorisation); its symmetric analysis does not read the values
            from ..linsolve import make_solver
            self._share_solver = make_solver("auto")
        fac = self._share_solver.factorize(amap.reduce_matrix(Kt))
        dy = -fac.solve(amap.reduce_vector(drdk))
        dr = drdk + Kt @ (amap.T @ dy)
        return float(self.monitored_force(dr) / F)

    def _shell_with_scaled_K(self) -> ShellModel:
        """The shell with every fracturing material's K multiplied by 1 + _DK (built once)."""
        if self._shell_dK is None:
            secs = {}
            for pid, sec in self.shell.sections.items():
                mat = sec.material
                if getattr(mat, "K", None) is not None and getattr(mat, "fractures", False):
                    mat = dataclasses.replace(mat, K=mat.K * (1.0 + _DK))  # type: ignore[attr-defined]
                secs[pid] = dataclasses.replace(sec, material=mat)
            self._shell_dK = ShellModel(self.mesh, secs, mirror_edges=self._mirror,
                                        variant=self._variant)
        return self._shell_dK

    def breaks_at(self, rec: StepRecord, before: StepRecord, state: "FractureState",
                  opts: "FractureOptions", u: np.ndarray | None = None) -> str:
        """The rule by which the accepted step ``rec`` (state ``state``, equilibrium u
        (n_dof,), after the step ``before``) is the break ("" if it is not):
        :meth:`broken_by`, or, for a model
        without a ``separate`` pair and with ``opts.unstable_is_broken``, an
        :meth:`unstable_drop`."""
        rule = self.broken_by(state.p, rec.force, state, state.lam, opts, u=u)
        if rule:
            return rule
        if opts.unstable_is_broken and self.separate is None and self.unstable_drop(rec, before):
            return "a running crack lowered the force"
        return ""

    def unstable_drop(self, rec: StepRecord, before: StepRecord) -> bool:
        """True when the step ``rec`` is an unstable crack that took load off the
        structure: the crack ran at the smallest increment (``rec.running``), a vertex is
        cracked, and the monitored force ended below the previous step's (``before``; at
        a fixed load only the crack lowers it). The break of a device
        that does not come apart (docs/phasefield.md#definitions)."""
        return bool(rec.running and rec.cracked_vertices > 0 and np.isfinite(rec.force)
                    and np.isfinite(before.force) and abs(rec.force) < abs(before.force))

    def can_crack(self, opts: "FractureOptions") -> np.ndarray:
        """(n,) vertices that count for initiation: not pre-cracked and not cracked in the
        unloaded state."""
        ok = self.p_initial >= opts.crack_threshold
        ok[self.phasefield.precrack] = False
        return ok

    def monitored_force(self, r: np.ndarray, u: np.ndarray | None = None,
                        lam: float = 0.0, contact: ContactState | None = None) -> float:
        """The reaction on the monitor set along its prescribed direction, from the full
        residual r (n_dof,) (NaN without a monitor); for a monitored obstacle its normal
        contact force at (u, lam, contact) (NaN without them)."""
        if self._obstacle is not None and self.contact is not None:
            if u is None or contact is None:
                return float("nan")
            return float(self.contact.obstacle_forces(u, lam, contact)[self._obstacle]
                         ["along"])
        if self.monitor is None:
            return float("nan")
        dofs = self.shell.dofs
        return float(self._along_monitor(dofs.displacements(self.amap.reactions(r))).sum())

    def _along_monitor(self, vectors: np.ndarray) -> np.ndarray:
        """(k,) components of a vertex field (n, 3) on the monitor set along its direction."""
        v = self._report_vertices[self.monitor]  # type: ignore[index]
        return np.einsum("ij,ij->i", vectors[v], self._monitor_dirs)

    def record(self, step: int, state: FractureState, r: np.ndarray, E: float, rn: float,
               info: Mapping[str, Any], opts: FractureOptions) -> StepRecord:
        """The :class:`StepRecord` of ``state``: r (n_dof,) the full residual there (its
        constrained entries the reactions), E the strain energy, rn the reduced residual
        norm; ``info`` the solver's counts (the StepRecord fields newton_iterations,
        tangents, stagger_iterations, cutbacks, dp, running, converged, broken, wall)."""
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
        cracked = (state.p < opts.crack_threshold) & self.can_crack(opts)
        obstacles: dict[str, tuple[float, float, float, float, int]] = {}
        if self.contact is not None and state.contact is not None:
            for d in self.contact.obstacle_forces(state.u, state.lam, state.contact):
                obstacles[d["name"]] = (d["normal"], d["tangential"], d["along"],
                                        d["travel"], d["in_contact"])
        if self.monitor is not None:
            force = float(self._along_monitor(rr).sum())
            along = self._along_monitor(disp)
            dmon = float(along.sum() / self._monitor_moving if self._monitor_kind == "field"
                         else along.mean())
        elif self._obstacle is not None and obstacles:
            _, _, force, dmon, _ = obstacles[self.contact.obstacles[self._obstacle].name]  # type: ignore[union-attr]
        else:
            force, dmon = float("nan"), float("nan")
        return StepRecord(step=step, lam=state.lam, displacement=dmean, reaction=reac,
                          force=force, displacement_monitor=dmon, strain_energy=E,
                          crack_energy=pf.crack_energy(state.p), min_p=float(state.p[k]),
                          min_p_point=self.mesh.points[k].copy(),
                          cracked_vertices=int(cracked.sum()), residual=rn,
                          obstacles=obstacles, **info)

    # ------------------------------------------------------------------ what it reports
    def describe_monitor(self) -> dict[str, Any] | None:
        """The force monitor as plain data (None without one): ``{"set": name, "kind":
        "direction", "direction": [x, y, z]}`` (the unit prescribed direction) or
        ``{"set": name, "kind": "radial"}`` (each vertex's own e_r, see the class) or
        ``{"set": name, "kind": "field"}`` (each vertex's own prescribed direction)."""
        if self.monitor is None and self._obstacle is not None:
            o = self.contact.obstacles[self._obstacle]  # type: ignore[union-attr]
            return {"set": None, "kind": "obstacle", "obstacle": o.name,
                    "direction": [float(c) for c in o.direction()]}
        if self.monitor is None:
            return None
        if self._monitor_kind == "direction":
            return {"set": self.monitor, "kind": "direction",
                    "direction": [float(c) for c in self.direction]}
        return {"set": self.monitor, "kind": self._monitor_kind}

    def fracturing_parts(self) -> list[int]:
        """The ids of the parts that have a phase field, ascending."""
        tri = self.phasefield.active_triangles
        return sorted(int(i) for i in np.unique(self.mesh.part[tri]))

    def output_fields(self, state: FractureState
                      ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """(point data, cell data) of one state for the ParaView series: displacement
        (n, 3), p (n,) and H (n,) per vertex; per triangle (m,) the effective stress
        divided by the mu of the triangle's own part (a stiff sensor on soft tissue reads
        in its own units), the largest principal stretch and the element phase field."""
        shell = self.shell
        pe = self.phasefield.element_field(state.p)
        f = shell.point_fields(state.u, pe)
        mu = self._mu_per_triangle()
        point = {"displacement": shell.dofs.displacements(state.u), "p": state.p,
                 "H": state.H}
        if self.contact is not None and state.contact is not None:
            # the contact region (1 in contact, 2 stuck) and the nodal contact pressure
            point["contact"] = self.contact.region(state.contact)
            point["contact_pressure"] = self.contact.pressure(state.contact)
        cell = {"von_mises_over_mu": np.nanmax(f["von_mises"], axis=1) / mu,
                "stretch_max": np.nanmax(f["stretch_max"], axis=1), "p_element": pe}
        return point, cell

    def _mu_per_triangle(self) -> np.ndarray:
        """(m,) mu of each triangle's part (the unit of its stress in the output)."""
        secs = self.shell.sections
        return np.array([secs[int(p)].material.mu for p in self.mesh.part], float)
