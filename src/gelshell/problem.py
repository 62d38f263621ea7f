"""A static shell problem: model + boundary conditions + loads -> one total energy.

``Pi(u; lam) = E_int(u; p) - lam * W_ext(u) + Phi_c(u; lam, multipliers)`` with
``u = T y + g(lam)``; Phi_c is the augmented-Lagrangian contact term of rigid obstacles at
frozen multipliers (:mod:`gelshell.contact`, absent without obstacles). This is the object the
Newton solver minimises (:class:`gelshell.newton.EnergyProblem`), plus what a user wants
after a solve: reaction forces on a set, strain energy, effective stress.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from .bcs import BC, build_constraints
from .constraints import AffineMap
from .loads import ExternalWork, Load
from .mesh import SurfaceMesh
from .newton import NewtonOptions, PathResult, solve_path
from .shell.model import Section, ShellModel

if TYPE_CHECKING:
    from .contact import Contact, ContactState

__all__ = ["ShellProblem", "StaticSolution", "solve_static"]


class ShellProblem:
    """Total energy of a shell model under loads, with the element phase field p_elem (m,)
    frozen (None: intact). The phase field is part of the problem's value: a solver that
    changes it makes a new problem with :meth:`with_phase` instead of mutating one that
    others hold. So are the contact multipliers (``contact_state``): :meth:`with_contact`
    makes the problem of other multipliers."""

    def __init__(self, model: ShellModel, loads: Sequence[Load] = (),
                 p_elem: np.ndarray | None = None,
                 external: ExternalWork | None = None,
                 contact: "Contact | None" = None,
                 contact_state: "ContactState | None" = None) -> None:
        self.model = model
        self.external = ExternalWork(model.mesh, list(loads), model.n_dof) \
            if external is None else external
        self.p_elem = p_elem
        self.contact = contact
        self.contact_state = contact_state if contact_state is not None or contact is None \
            else contact.initial_state()

    def with_phase(self, p_elem: np.ndarray | None) -> "ShellProblem":
        """The same model, external work and contact (shared, not rebuilt) at the element
        phase field p_elem (m,) (None: intact)."""
        return ShellProblem(self.model, p_elem=p_elem, external=self.external,
                            contact=self.contact, contact_state=self.contact_state)

    def with_contact(self, state: "ContactState | None") -> "ShellProblem":
        """The same problem at other contact multipliers (None: keep them)."""
        if state is None or self.contact is None:
            return self
        return ShellProblem(self.model, p_elem=self.p_elem, external=self.external,
                            contact=self.contact, contact_state=state)

    def energy(self, u: np.ndarray, lam: float) -> float:
        W, _, _ = self.external.work(u)
        E = self.model.energy(u, self.p_elem) - lam * W
        if self.contact is not None:
            E += self.contact.energy(u, lam, self.contact_state)  # type: ignore[arg-type]
        return E

    def energy_gradient(self, u: np.ndarray, lam: float) -> tuple[float, np.ndarray]:
        E, g = self.model.energy_gradient(u, self.p_elem)
        W, gw, _ = self.external.work(u)
        E, g = E - lam * W, g - lam * gw
        if self.contact is not None:
            Ec, gc = self.contact.energy_gradient(u, lam, self.contact_state)  # type: ignore[arg-type]
            E, g = E + Ec, g + gc
        return E, g

    def energy_gradient_hessian(self, u: np.ndarray, lam: float
                                ) -> tuple[float, np.ndarray, sp.csr_matrix]:
        E, g, K = self.model.energy_gradient_hessian(u, self.p_elem)
        W, gw, Kw = self.external.work(u)
        if Kw is not None:
            K = (K - lam * Kw).tocsr()
        E, g = E - lam * W, g - lam * gw
        if self.contact is not None:
            Ec, gc, Kc = self.contact.energy_gradient_hessian(u, lam, self.contact_state)  # type: ignore[arg-type]
            E, g, K = E + Ec, g + gc, _add_in_pattern(K, Kc)
        return E, g, K

    def dof_magnitudes(self, u: np.ndarray) -> np.ndarray:
        """(n_dof,) the magnitude each unknown has where the element computes with it: the
        distance |X + d| of the vertex from the origin for its three displacement components
        (the kernels work with absolute positions, so a component's round-off is one ulp of
        the position, not of the displacement), 1 + |angle| for an edge angle (trigonometry
        of an angle of order 1). Used for the round-off floor of the Newton residual
        (:func:`gelshell.newton.round_off_floor`)."""
        dofs = self.model.dofs
        x = self.model.positions(u)
        r = np.linalg.norm(x, axis=1)
        return dofs.from_displacements(np.repeat(r[:, None], 3, axis=1),
                                       1.0 + np.abs(dofs.angles(u)))

    def residual(self, u: np.ndarray, lam: float) -> np.ndarray:
        """Full (unreduced) residual: internal minus external forces; at an equilibrium its
        entries on constrained DOFs are the reaction forces."""
        return self.energy_gradient(u, lam)[1]


def _add_in_pattern(K: sp.csr_matrix, Kc: sp.csr_matrix) -> sp.csr_matrix:
    """K + Kc for a Kc whose entries lie in K's pattern (the contact's vertex blocks lie in
    the shell's diagonal blocks), keeping K's pattern (so the cached reduction map and the
    solver's symbolic analysis stay valid while vertices enter and leave contact)."""
    K = sp.csr_matrix(K)
    if not K.has_sorted_indices:
        K.sort_indices()
    Kc = Kc.tocoo()
    keep = Kc.data != 0
    r, c, v = Kc.row[keep], Kc.col[keep], Kc.data[keep]
    out = K.copy()
    if not len(v):
        return out
    # K's entries as sorted keys row * n + col (CSR with sorted indices): one search
    n = K.shape[1]
    keys = np.repeat(np.arange(K.shape[0], dtype=np.int64), np.diff(K.indptr)) * n \
        + K.indices
    kc = r.astype(np.int64) * n + c
    pos = np.minimum(np.searchsorted(keys, kc), len(keys) - 1)
    if not np.array_equal(keys[pos], kc):
        return (K + Kc.tocsr()).tocsr()  # outside the pattern: plain sum
    np.add.at(out.data, pos, v)
    return out


@dataclass
class StaticSolution:
    problem: ShellProblem
    amap: AffineMap
    path: PathResult

    @property
    def model(self) -> ShellModel:
        return self.problem.model

    def u(self, step: int = -1) -> np.ndarray:
        s = self.path.steps[step]
        return self.amap.expand(s.y, s.lam)

    def displacements(self, step: int = -1) -> np.ndarray:
        """(n, 3) vertex displacements."""
        return self.model.dofs.displacements(self.u(step))

    def reaction(self, set_name: str, step: int = -1) -> np.ndarray:
        """(3,) total reaction force on a vertex (or edge) set (forces on related DOFs, e.g.
        tied slaves, are passed to their masters first: see AffineMap.reactions)."""
        s = self.path.steps[step]
        r = self.amap.reactions(self.problem.residual(self.u(step), s.lam))
        verts = self.model.mesh.vertex_set(set_name)
        return self.model.dofs.displacements(r)[verts].sum(axis=0)

    def strain_energy(self, step: int = -1) -> float:
        return self.model.energy(self.u(step), self.problem.p_elem)


def solve_static(mesh: SurfaceMesh, sections: Section | Mapping[int, Section],
                 bcs: Sequence[BC], loads: Sequence[Load] = (), lam_end: float = 1.0,
                 n_steps: int = 10, options: NewtonOptions = NewtonOptions(),
                 variant: str = "sin", **path_kw: object) -> StaticSolution:
    """Build the model, constraints and loads and follow the load path to ``lam_end``."""
    mirror, amap = build_constraints(mesh, bcs)
    model = ShellModel(mesh, sections, mirror_edges=mirror, variant=variant)
    problem = ShellProblem(model, loads)
    fs = problem.external.force_scale()
    path = solve_path(problem, amap, lam_end=lam_end, n_steps=n_steps, options=options,
                      force_scale=lambda lam: abs(lam) * fs, **path_kw)  # type: ignore[arg-type]
    return StaticSolution(problem, amap, path)
