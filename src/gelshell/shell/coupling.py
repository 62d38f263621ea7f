"""Element kernels of the shell / phase-field coupling (docs/phasefield.md#5-the-monolithic-scheme).

The monolithic Newton of :mod:`gelshell.fracture.monolithic` needs, besides the shell
Hessian of :mod:`gelshell.shell.model`, the derivatives that link the mechanics to the
element phase field p_e (the mean of the element's three nodal values):

* ``dgrad_dpe`` (m, 21): d/dp_e of the element's internal-force vector, the mixed second
  derivative d2 E_e / (dx dp_e) (the degradation g(p_e) scales W+, and the plane-stress
  thickness stretch depends on it);
* ``W`` (m,): the element driving energy Wbar+ (thickness average of the undegraded
  tensile density, exactly :meth:`ShellModel.driving_energy`), with its gradients
  ``dW_dx`` (m, 21) w.r.t. the element DOFs and ``dW_dpe`` (m,) w.r.t. p_e (W+ depends on
  g through lambda3).

Why separate kernels, and why from the same functions: the energy stays the single source
(the mixed derivative is taken of the very element energy whose gradient and Hessian the
shell model assembles, the driving energy of the very function the phase field reads), so
the coupled Jacobian cannot drift from the residual it linearises. The kernels are built
from ``_split_energy_fns`` / ``_fields_fn`` and fed by ``ShellModel._args`` (imported, not
copied), compiled once per (material, n_gauss, variant) and shape bucket like the model's.
Element groups whose material does not fracture (Ogden tissue: no W+, g unused) give zeros
without a kernel call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from .._jax import CachedKernel, jax_x64, source_key
from ..materials import Material
from .model import ShellModel, _fields_fn, _split_energy_fns

__all__ = ["CouplingTerms", "coupling_terms", "element_columns"]

_COUPLING: dict[tuple[type[Material], int, str], Any] = {}

# position of the element phase field p_e in the kernel argument tuple of ShellModel._args
_PE = 10


def _coupling_kernel(material: type[Material], n_gauss: int, variant: str) -> Any:
    """The jitted, vmapped kernel (x, X, ..., pe, weight) -> (dgrad/dpe (21,), Wbar,
    dWbar/dx (21,), dWbar/dpe) for one material class."""
    key = (material, n_gauss, variant)
    if key not in _COUPLING:
        jax = jax_x64()
        forms, from_forms = _split_energy_fns(material, n_gauss, variant)
        fields = _fields_fn(material, n_gauss, variant)

        def energy(x, X, abar, bbar, sign, kind, pp, pn, t, params, pe, weight):
            return from_forms(forms(x, X, sign, kind, pp, pn), abar, bbar, t, params, pe,
                              weight)

        def driving(*args):
            wplus, _, _, _, w = fields(*args)  # unused outputs are dropped by jit
            return (wplus * w).sum() / w.sum()

        grad_x = jax.grad(energy, argnums=0)
        mixed = jax.jacfwd(grad_x, argnums=_PE)  # (21,): one forward pass over the gradient
        drive = jax.value_and_grad(driving, argnums=(0, _PE))

        def one(*args):
            w, (dw_dx, dw_dpe) = drive(*args)
            return mixed(*args), w, dw_dx, dw_dpe

        _COUPLING[key] = CachedKernel(jax.vmap(one, in_axes=(0,) * 12), "shell.coupling",
                                      (source_key(material), str(n_gauss), variant))
    return _COUPLING[key]


@dataclass
class CouplingTerms:
    """Per-element coupling derivatives at one (u, p_e) (see the module docstring)."""

    dgrad_dpe: np.ndarray  # (m, 21)
    W: np.ndarray          # (m,)
    dW_dx: np.ndarray      # (m, 21)
    dW_dpe: np.ndarray     # (m,)


def coupling_terms(shell: ShellModel, u: np.ndarray, p_elem: np.ndarray) -> CouplingTerms:
    """The coupling derivatives of every element at the full DOF vector u (n_dof,) and the
    element phase field p_elem (m,)."""
    x = shell.element_dofs(u)
    m = shell.mesh.n_triangles
    out = CouplingTerms(np.zeros((m, 21)), np.zeros(m), np.zeros((m, 21)), np.zeros(m))
    for grp in shell._groups:  # noqa: SLF001 - the model's own element groups
        if not grp.material.fractures:
            continue
        kern = _coupling_kernel(grp.material, grp.n_gauss, shell.variant)
        dg, w, dwx, dwp = kern(*shell._args(grp, x, p_elem))  # noqa: SLF001
        n = len(grp.elements)
        e = grp.elements
        out.dgrad_dpe[e] = np.asarray(dg)[:n]
        out.W[e] = np.asarray(w)[:n]
        out.dW_dx[e] = np.asarray(dwx)[:n]
        out.dW_dpe[e] = np.asarray(dwp)[:n]
    return out


def element_columns(shell: ShellModel, values: np.ndarray) -> sp.csr_matrix:
    """(n_dof, m) sparse matrix whose column e is the element vector ``values[e]`` (21,)
    scattered to the element's DOFs (duplicates summed): the assembled derivative of the
    internal forces (or of a per-element scalar, transposed) w.r.t. per-element
    quantities. Every element DOF is stored, zero or not, so the pattern does not depend
    on the values."""
    m = shell.mesh.n_triangles
    rows = shell.dof_map.reshape(-1)
    cols = np.repeat(np.arange(m), shell.dof_map.shape[1])
    A = sp.csr_matrix((np.asarray(values, float).reshape(-1), (rows, cols)),
                      shape=(shell.n_dof, m))
    A.sum_duplicates()
    return A
