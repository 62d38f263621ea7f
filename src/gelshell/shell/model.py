"""The shell model: a mesh with sections, its DOF layout and its assembled energy.

One element energy is the single source of truth (docs/theory.md#shell-kinematics):
the 21-DOF discrete
Kirchhoff-Love triangle of :mod:`gelshell.shell.kinematics` with a material density
integrated at ``n_gauss`` points through the thickness. Gradient and Hessian are its JAX
derivatives, vmapped over elements and assembled through a pattern computed once.

DOF layout of the full vector ``u`` (n_dof,): :class:`gelshell.dofs.DofLayout`
(``model.dofs``; vertex displacements, then edge angles). Reference state: u = 0.

Element batches are padded to a few bucket sizes so that meshes of similar size share one
compiled kernel (JAX compiles once per shape; docs/theory.md#kernels-and-linear-solvers);
padded elements get weight 0.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import scipy.sparse as sp

from .._jax import CachedKernel, jax_x64, prepare_in_background, source_key
from ..assembly import SparsePattern, assemble_vector
from ..materials import Hydrogel, Material
from ..mesh import MeshError, SurfaceMesh
from . import kinematics as kin
from .stencil import Stencils, build_stencils

log = logging.getLogger(__name__)

__all__ = ["Section", "ShellModel"]


@dataclass(frozen=True)
class Section:
    """Shell section of a part: thickness, material and thickness quadrature."""

    thickness: float
    material: Material = field(default_factory=Hydrogel)
    n_gauss: int = 4

    def __post_init__(self) -> None:
        if not (np.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(f"Section: thickness must be > 0, got {self.thickness!r}")
        if int(self.n_gauss) < 2:
            raise ValueError(f"Section: n_gauss must be >= 2 (>= 3 advised, "
                             f"docs/theory.md#thickness-integration), "
                             f"got {self.n_gauss!r}")
        if not isinstance(self.material, Material):
            raise TypeError(f"Section: material must be a gelshell.materials.Material "
                            f"(Hydrogel, Ogden), got {type(self.material).__name__}")


#: at most this many elements per kernel call: bounds the memory of one assembly (the
#: element Hessians of one chunk take CHUNK * 441 * 8 bytes, 58 MB) on any mesh size
CHUNK = 16384

#: meshes of at most this many triangles keep the forms and their Jacobians of the last
#: gradient (1 KB per triangle, 32 MB at the bound; see ShellModel._gradient_forms)
GRADIENT_FORMS_KEPT = 32768


def _bucket(m: int) -> int:
    """Padded batch size: 256, then m rounded up to a multiple of 2^(floor(log2 m) - 3)
    (at least 256), so at most ~12 % of a batch is padding (JAX compiles once per shape;
    the old power-of-two rule padded the 2,344-triangle notched plate to 4,096)."""
    if m <= 256:
        return 256
    step = max(256, 1 << (int(m).bit_length() - 4))
    return int(-(-m // step) * step)


def _chunks(elements: np.ndarray) -> list[np.ndarray]:
    """Split a group's elements into near-equal chunks of at most CHUNK elements (so
    they share one padded shape, one compiled material kernel)."""
    n = len(elements)
    k = max(1, -(-n // CHUNK))
    return [elements[i * n // k:(i + 1) * n // k] for i in range(k)]


# ----------------------------------------------------------------------------- kernels
_KERNELS: dict[tuple[type[Material], int, str], dict[str, Any]] = {}


def _element_energy_fn(material: type[Material], n_gauss: int, variant: str):  # noqa: ANN202
    """Energy of one element from its 21 DOFs and its data (pure JAX function)."""
    forms, from_forms = _split_energy_fns(material, n_gauss, variant)

    def energy(x, X, abar, bbar, sign, kind, pp, pn, t, params, pe, weight):
        return from_forms(forms(x, X, sign, kind, pp, pn), abar, bbar, t, params, pe, weight)

    return energy


def _split_energy_fns(material: type[Material], n_gauss: int, variant: str):  # noqa: ANN202
    """The element energy as E(x) = Phi(f(x)): ``forms`` maps the 21 DOFs to the six
    independent components f = (a11, a12, a22, b11, b12, b22) of the fundamental forms
    (kinematics only), ``from_forms`` integrates the material over the thickness (no
    kinematics). The split lets the Hessian be chained (see :func:`_kernels`)."""

    def forms(x, X, sign, kind, pp, pn):
        jnp = kin._jnp()
        q = X + jnp.reshape(x[:18], (6, 3))
        a, b = kin.fundamental_forms(q, x[18:], sign, kind, pp, pn, variant)
        return jnp.stack([a[0, 0], a[0, 1], a[1, 1], b[0, 0], b[0, 1], b[1, 1]])

    def from_forms(f, abar, bbar, t, params, pe, weight):
        jnp = kin._jnp()
        a = jnp.stack([jnp.stack([f[0], f[1]]), jnp.stack([f[1], f[2]])])
        b = jnp.stack([jnp.stack([f[3], f[4]]), jnp.stack([f[4], f[5]])])
        gp = material.kernel_degradation(params, pe)

        def dens(gb, gg):
            return material.energy_density(gb, gg, gp, params)
        return weight * kin.energy_from_forms(a, b, abar, bbar, dens, t, n_gauss)

    return forms, from_forms


def _fields_fn(material: type[Material], n_gauss: int, variant: str):  # noqa: ANN202
    """Per thickness point of one element: (W+, von Mises Cauchy stress, J, max in-plane
    stretch, quadrature weight), each (n_gauss,)."""
    from .. import materials as mat

    def fields(x, X, abar, bbar, sign, kind, pp, pn, t, params, pe, weight):
        jax = jax_x64()
        jnp = kin._jnp()
        q = X + jnp.reshape(x[:18], (6, 3))
        a, b = kin.fundamental_forms(q, x[18:], sign, kind, pp, pn, variant)
        gbar, g, w = kin.thickness_quadrature(a, b, abar, bbar, t, n_gauss)
        gp = material.kernel_degradation(params, pe)
        wplus = jax.vmap(lambda gb, gg: material.tensile_density(gb, gg, gp, params))(gbar, g)
        svm, J, _ = jax.vmap(lambda gb, gg: material.effective_stress(gb, gg, gp, params))(
            gbar, g)
        c1, _ = jax.vmap(mat.inplane_stretches)(gbar, g)
        return wplus, svm, J, jnp.sqrt(c1), w

    return fields


def _kernels(material: type[Material], n_gauss: int, variant: str) -> dict[str, Any]:
    key = (material, n_gauss, variant)
    if key not in _KERNELS:
        jax = jax_x64()
        f = _element_energy_fn(material, n_gauss, variant)
        axes = (0,) * 12
        value_and_grad = jax.value_and_grad(f)

        def grad_with_aux(*args):
            e, g = value_and_grad(*args)
            return g, (e, g)

        # one forward-over-reverse pass gives the Hessian and, as auxiliary output, the
        # value and gradient (no second evaluation of the element energy)
        hess_aux = jax.jacfwd(grad_with_aux, argnums=0, has_aux=True)

        def value_grad_hess_ad(*args):
            h, (e, g) = jax.vmap(hess_aux, in_axes=axes)(*args)
            return e, g, h

        forms, from_forms = _split_energy_fns(material, n_gauss, variant)

        def chained(x, X, abar, bbar, sign, kind, pp, pn, t, params, pe, weight):
            # E = Phi(f(x)), f the 6 form components: H = J^T Phi'' J + d2(Phi' . f)/dx2 with
            # Phi' frozen. The material is differentiated in 6 directions instead of 21, the
            # 21-direction Hessian only runs through the (cheap) kinematics.
            jnp = kin._jnp()
            kin_args = (X, sign, kind, pp, pn)
            mat_args = (abar, bbar, t, params, pe, weight)
            f, Jf = forms(x, *kin_args), jax.jacfwd(forms)(x, *kin_args)  # (6,), (6, 21)
            e, dphi = jax.value_and_grad(from_forms)(f, *mat_args)
            hphi = jax.hessian(from_forms)(f, *mat_args)  # (6, 6)
            lam = jax.lax.stop_gradient(dphi)
            hk = jax.hessian(lambda xx: jnp.dot(lam, forms(xx, *kin_args)))(x)
            return e, Jf.T @ dphi, Jf.T @ hphi @ Jf + hk

        def value_grad_hess(*args):
            return jax.vmap(chained, in_axes=axes)(*args)

        ck = (source_key(material), str(n_gauss), variant)
        fns = {"value": jax.vmap(f, in_axes=axes),
               "value_grad": jax.vmap(value_and_grad, in_axes=axes),
               "value_grad_hess": value_grad_hess,
               "value_grad_hess_ad": value_grad_hess_ad,
               "fields": jax.vmap(_fields_fn(material, n_gauss, variant), in_axes=axes)}
        _KERNELS[key] = {k: CachedKernel(fn, f"shell.{k}", ck) for k, fn in fns.items()}
    return _KERNELS[key]


_REFERENCE_KERNELS: dict[str, Any] = {}


def _reference_kernel(variant: str) -> Any:
    """The reference fundamental forms (abar, bbar) of a padded batch of elements, one
    jitted function per variant for every model: a function made per model is traced and
    compiled again by each new model (tests/test_warm_cache.py), and a batch padded to
    :func:`_bucket` lets meshes of similar size share the executable."""
    if variant not in _REFERENCE_KERNELS:
        jax = jax_x64()
        _REFERENCE_KERNELS[variant] = CachedKernel(jax.vmap(
            lambda q, s, k, pp, pn: kin.reference_forms(q, s, k, pp, pn, variant)),
            "shell.reference_forms", (variant,))
    return _REFERENCE_KERNELS[variant]


_MATERIAL_KERNELS: dict[tuple[type[Material], int], dict[str, Any]] = {}


def _material_kernels(material: type[Material], n_gauss: int) -> dict[str, Any]:
    """The material half Phi(f) of the element energy (:func:`_split_energy_fns`), vmapped
    over elements of padded batches: ``value`` e, ``value_grad`` (e, dPhi/df (6,)),
    ``value_grad_hess`` (e, dPhi/df, d2Phi/df2 (6, 6)), each of (f (M, 6), abar, bbar,
    thickness, params, pe, weight). The kinematics f(x) and its derivatives come from
    :mod:`gelshell.shell.fastforms`.

    The Hessian is chained once more, through the thickness points: Phi(f) =
    sum_k w_k W(gbar_k, g_k(f)) with g_k = a - 2 z_k b + z_k^2 b a^-1 b (3 components)
    and w_k, gbar_k fixed by the reference, so d2Phi = sum_k w_k (G_k^T W''_k G_k) +
    d2(sum_k w_k W'_k . g_k)/df2 with G_k = dg_k/df. AD then differentiates the density in
    3 directions per point instead of the whole quadrature in 6 (3.4x faster than
    jax.hessian of Phi on the notched plate, the same values to round-off)."""
    key = (material, n_gauss)
    if key not in _MATERIAL_KERNELS:
        jax = jax_x64()
        jnp = kin._jnp()
        _, from_forms = _split_energy_fns(material, n_gauss, "sin")  # no variant inside

        def metrics(f, abar, bbar, t):
            a = jnp.stack([jnp.stack([f[0], f[1]]), jnp.stack([f[1], f[2]])])
            b = jnp.stack([jnp.stack([f[3], f[4]]), jnp.stack([f[4], f[5]])])
            gbar, g, w = kin.thickness_quadrature(a, b, abar, bbar, t, n_gauss)
            gv = jnp.stack([g[:, 0, 0], 0.5 * (g[:, 0, 1] + g[:, 1, 0]), g[:, 1, 1]], -1)
            return gv, gbar, w

        def density(gv, gbar, gp, params):
            g = jnp.stack([jnp.stack([gv[0], gv[1]]), jnp.stack([gv[1], gv[2]])])
            return material.energy_density(gbar, g, gp, params)

        density_vg = jax.value_and_grad(density)

        def density_aux(*args):
            e, d = density_vg(*args)
            return d, (e, d)

        density_vgh = jax.jacfwd(density_aux, has_aux=True)

        def value_grad_hess(f, abar, bbar, t, params, pe, weight):
            gp = material.kernel_degradation(params, pe)
            gv, gbar, w = metrics(f, abar, bbar, t)
            hw, (wv, dw) = jax.vmap(density_vgh, in_axes=(0, 0, None, None))(
                gv, gbar, gp, params)
            G = jax.jacfwd(lambda z: metrics(z, abar, bbar, t)[0])(f)  # (ng, 3, 6)
            lam = w[:, None] * dw
            hg = jax.hessian(lambda z: jnp.sum(lam * metrics(z, abar, bbar, t)[0]))(f)
            e = jnp.sum(w * wv)
            grad = jnp.einsum("ki,kia->a", lam, G)
            hess = jnp.einsum("kia,kij,kjb->ab", G, w[:, None, None] * hw, G) + hg
            return weight * e, weight * grad, weight * hess

        axes = (0,) * 7
        ck = (source_key(material), str(n_gauss))
        fns = {"value": jax.vmap(from_forms, in_axes=axes),
               "value_grad": jax.vmap(jax.value_and_grad(from_forms), in_axes=axes),
               "value_grad_hess": jax.vmap(value_grad_hess, in_axes=axes)}
        _MATERIAL_KERNELS[key] = {k: CachedKernel(fn, f"material.{k}", ck)
                                  for k, fn in fns.items()}
    return _MATERIAL_KERNELS[key]


_FAST_WARNED = False


def _fast_module(kernels: str) -> Any:
    """:mod:`gelshell.shell.fastforms` for ``kernels`` "auto" (if numba imports) or
    "numba" (ImportError naming the package if not); None for "jax" (the AD kernels)."""
    global _FAST_WARNED
    if kernels not in ("auto", "numba", "jax"):
        raise ValueError(f"kernels must be 'auto', 'numba' or 'jax', got {kernels!r}")
    if kernels == "jax":
        return None
    try:
        from . import fastforms
    except ImportError:
        if kernels == "numba":
            raise
        if not _FAST_WARNED:
            log.warning("numba is not installed: the shell tangent uses the slower JAX "
                        "kernels (pip install 'numba==0.68.0')")
            _FAST_WARNED = True
        return None
    return fastforms


def _readonly(a: np.ndarray) -> np.ndarray:
    """``a``, made read-only (numba types read-only arrays apart)."""
    a.flags.writeable = False
    return a


def fast_kernel_calls() -> list[tuple[str, tuple]]:
    """One call of each numba entry kernel (:data:`gelshell.shell.fastforms.ENTRY`) with
    arguments of the types :class:`ShellModel` passes: C-contiguous float64 and int64
    arrays, the material's outputs read-only (numpy views of JAX arrays are), the variant
    flag a bool, the block count an int. numba compiles one machine code per argument
    types, so these are what to compile before the first call
    (tests/test_startup.py checks them against a model's real calls)."""
    i8 = np.int64
    u, ids, nblk, tan = np.zeros(21), np.zeros(1, i8), 8, False
    geo = (np.zeros((1, 21), i8), np.zeros((1, 6, 3)), np.zeros((1, 3)),
           np.zeros((1, 3), i8), np.zeros((1, 3, 3)), np.zeros((1, 3, 3)))
    f, J = np.zeros((1, 6)), np.zeros((1, 6, 21))
    g, h = np.zeros((1, 21)), np.zeros((1, 21, 21))
    lam, hphi = _readonly(np.zeros((1, 6))), _readonly(np.zeros((1, 6, 6)))
    return [("forms", (u, *geo, ids, tan, f, nblk)),
            ("forms_jacobian", (u, *geo, ids, tan, f, J, nblk)),
            ("element_hessians", (u, *geo, ids, tan, lam, hphi, g, h, nblk)),
            ("scatter_add", (np.zeros((1, 441), i8), ids, h, np.zeros(441))),
            ("vector_add", (geo[0], ids, g, u)),
            ("gradient_add", (geo[0], ids, J, lam, u))]


def compile_fast_kernels(kernels: str = "auto") -> None:
    """Start compiling (or loading from numba's cache) the numba kernels in a background
    thread, once per process (:func:`gelshell.shell.fastforms.compile_in_background`);
    nothing without numba or for ``kernels="jax"``. :class:`ShellModel` calls it first
    thing, the run (:func:`gelshell.run.run_config`) before it builds the mesh, so the
    compilation overlaps the meshing and the JAX kernels' set-up."""
    fast = _fast_module(kernels)
    if fast is not None:
        fast.compile_in_background(fast_kernel_calls())


@dataclass(frozen=True, eq=False)
class _Chunk:
    """At most CHUNK elements of a group: ``ids`` (n,) the real elements, ``pad`` (M,) the
    padded batch of the material kernel (``ids`` then copies of ids[0]) and the material
    arguments that do not change, (abar, bbar, thickness, params, weight) of ``pad`` as
    JAX arrays (copied to the device once, not per call)."""

    ids: np.ndarray
    pad: np.ndarray
    static: tuple


@dataclass(frozen=True, eq=False)
class _Group:
    """Elements sharing a material class and a thickness quadrature (padded arrays)."""

    material: type[Material]
    n_gauss: int
    elements: np.ndarray  # (mg,) element indices into the mesh
    pad: np.ndarray       # (Mg,) element index per padded slot
    weight: np.ndarray    # (Mg,) 1 for real elements, 0 for padding
    thickness: np.ndarray  # (Mg,)
    params: np.ndarray    # (Mg, 3)
    chunks: list[_Chunk] = field(default_factory=list)  # filled by ShellModel


class ShellModel:
    """Discrete Kirchhoff-Love shell on a :class:`SurfaceMesh` (docs/theory.md#shell-kinematics).

    Parameters
    ----------
    mesh : the reference mid-surface (consistently oriented).
    sections : one :class:`Section` for all triangles, or part id -> Section.
    mirror_edges : ``(edge indices (k,), plane points (k, 3), plane normals (k, 3))`` of
        boundary edges whose director is held by a plane (symmetry planes and clamps; see
        :mod:`gelshell.shell.kinematics`); their edge angles must be fixed to 0 by the
        boundary conditions (:func:`gelshell.bcs` does this). An optional fourth entry,
        partners (k,) int, marks half-turn cuts: where it is >= 0 the edge is a ROTATION
        slot whose ghost is the half-turn image of that vertex about the axis (point,
        direction in the "normal" column), -1 keeps the mirror slot.
    variant : "sin" (default) or "tan" second-form discretisation.
    kernels : "auto" (default: the hand-written numba kinematics of
        :mod:`gelshell.shell.fastforms` with the JAX material, or the JAX AD kernels when
        numba is missing), "numba" (ImportError without numba) or "jax" (the AD kernels,
        the reference; docs/theory.md#kernels-and-linear-solvers).
    """

    def __init__(self, mesh: SurfaceMesh, sections: Section | Mapping[int, Section],
                 mirror_edges: tuple[np.ndarray, ...] | None = None,
                 variant: str = "sin", kernels: str = "auto") -> None:
        if variant not in ("sin", "tan"):
            raise ValueError(f"variant must be 'sin' or 'tan', got {variant!r}")
        self.mesh = mesh
        self.variant = variant
        self._fast = _fast_module(kernels)
        compile_fast_kernels(kernels)
        self.kernels = "jax" if self._fast is None else "numba"
        parts = np.unique(mesh.part)
        if isinstance(sections, Section):
            sections = {int(p): sections for p in parts}
        missing = [int(p) for p in parts if int(p) not in sections]
        if missing:
            raise MeshError(f"no section for part {missing[0]} "
                            f"({int((mesh.part == missing[0]).sum())} triangles)")
        self.sections = dict(sections)
        st = build_stencils(mesh.triangles, mesh.n_vertices)
        if mirror_edges is not None and len(mirror_edges[0]):
            e, pts, nrm = (np.asarray(a) for a in mirror_edges[:3])
            partners = (np.asarray(mirror_edges[3]) if len(mirror_edges) > 3
                        else np.full(len(e), -1))
            pts = np.broadcast_to(pts, (len(e), 3))
            nrm = np.broadcast_to(nrm, (len(e), 3))
            mir = partners < 0
            st = st.with_mirror(e[mir], pts[mir], nrm[mir])
            st = st.with_rotation(e[~mir], partners[~mir], pts[~mir], nrm[~mir])
        self.stencils: Stencils = st
        if not np.array_equal(st.edges, mesh.edges):
            raise AssertionError("stencil and mesh edge numbering differ")
        self.n_vertices = mesh.n_vertices
        self.n_edges = st.n_edges
        self.dofs = st.layout
        self.n_dof = self.dofs.n_dof
        self.dof_map = st.dof_map()  # (m, 21)
        self.pattern = SparsePattern.from_dofs(self.dof_map, self.n_dof)
        self._X = np.concatenate([mesh.points[st.triangles], mesh.points[st.opposite]], axis=1)
        # contiguous element data for the numba kernels (gathered there by element id)
        self._sign = np.ascontiguousarray(st.edge_sign, dtype=float)
        self._kind = np.ascontiguousarray(st.slot_kind, dtype=np.int64)
        self._pp = np.ascontiguousarray(st.plane_point, dtype=float)
        self._pn = np.ascontiguousarray(st.plane_normal, dtype=float)
        self._dmap = np.ascontiguousarray(self.dof_map, dtype=np.int64)
        self._scatter = self.pattern.scatter.reshape(-1, 21 * 21)
        # ((variant, bytes of u), [(f, J) per chunk]) of the last gradient
        self._kept_forms: tuple[tuple[str, bytes], list] | None = None
        self._build_groups()
        self._reference_forms()
        self._build_chunks()

    # ------------------------------------------------------------------ setup
    def _build_groups(self) -> None:
        groups: dict[tuple[type[Material], int], list[int]] = {}
        thick = np.zeros(self.mesh.n_triangles)
        params = np.zeros((self.mesh.n_triangles, 3))
        for pid, sec in self.sections.items():
            sel = np.nonzero(self.mesh.part == pid)[0]
            groups.setdefault((type(sec.material), int(sec.n_gauss)), []).extend(sel.tolist())
            thick[sel] = sec.thickness
            params[sel] = sec.material.params()
        self.thickness = thick
        self._groups: list[_Group] = []
        # ordered by material name (the order of the energy sums)
        for (material, ng), elems in sorted(groups.items(), key=lambda kv: (kv[0][0].name,
                                                                              kv[0][1])):
            e = np.sort(np.asarray(elems, np.int64))
            size = _bucket(len(e))
            pad = np.concatenate([e, np.full(size - len(e), e[0])])
            w = np.zeros(size)
            w[:len(e)] = 1.0
            self._groups.append(_Group(material, ng, e, pad, w, thick[pad], params[pad]))
        self.sections_params = params

    def _reference_forms(self) -> None:
        st = self.stencils
        m = self.mesh.n_triangles
        pad = np.concatenate([np.arange(m), np.zeros(_bucket(m) - m, np.int64)])
        abar, bbar = _reference_kernel(self.variant)(
            self._X[pad], st.edge_sign[pad].astype(float), st.slot_kind[pad],
            st.plane_point[pad], st.plane_normal[pad])
        self.abar = np.asarray(abar)[:m]
        self.bbar = np.asarray(bbar)[:m]
        a, b = self.abar, self.bbar
        self._fbar = np.stack([a[:, 0, 0], a[:, 0, 1], a[:, 1, 1], b[:, 0, 0], b[:, 0, 1],
                               b[:, 1, 1]], axis=-1)  # (m, 6) reference forms
        area2 = self.abar[:, 0, 0] * self.abar[:, 1, 1] - self.abar[:, 0, 1] ** 2
        if np.any(area2 <= 0):
            t = int(np.argmin(area2))
            raise MeshError(f"triangle {t} has zero area in the reference configuration")

    def _build_chunks(self) -> None:
        # device_put, not jnp.asarray: the same arrays, but jnp.asarray stages each one
        # through a small jitted "stage" function, traced and compiled per shape in every
        # process (tests/test_startup.py: a warm process traces nothing)
        jax = jax_x64()
        for grp in self._groups:
            for ids in _chunks(grp.elements):
                size = _bucket(len(ids))
                pad = np.concatenate([ids, np.full(size - len(ids), ids[0])])
                w = np.zeros(size)
                w[:len(ids)] = 1.0
                static = tuple(jax.device_put(a) for a in (
                    self.abar[pad], self.bbar[pad], self.thickness[pad],
                    self.sections_params[pad], w))
                grp.chunks.append(_Chunk(ids, pad, static))

    # ------------------------------------------------------------ JAX kernels
    def jax_kernel_calls(self) -> list[tuple[CachedKernel, tuple]]:
        """(kernel, example arguments) of every JAX kernel this model's energy, gradient,
        tangent and :meth:`point_fields` call, with the arguments' real shapes and types,
        the tangent's first (its compilation is the longest) and the energy's last (the
        first one a run calls: its own thread compiles it meanwhile)."""
        x = np.zeros((self.mesh.n_triangles, 21))
        order = ("value_grad_hess", "fields", "value_grad", "value")
        calls: dict[str, list[tuple[CachedKernel, tuple]]] = {k: [] for k in order}
        for grp in self._groups:
            ad = _kernels(grp.material, grp.n_gauss, self.variant)
            calls["fields"].append((ad["fields"], self._args(grp, x, None)))
            if self._fast is None:  # the AD kernels of the whole element
                for k in ("value_grad_hess", "value_grad", "value"):
                    calls[k].append((ad[k], self._args(grp, x, None)))
                continue
            mk = _material_kernels(grp.material, grp.n_gauss)
            for ch in grp.chunks:
                margs = self._material_args(ch, np.zeros((len(ch.ids), 6)), None)
                for k in ("value_grad_hess", "value_grad", "value"):
                    calls[k].append((mk[k], margs))
        return [c for k in order for c in calls[k]]

    def prepare_kernels(self) -> None:
        """Load or compile the JAX kernels of :meth:`jax_kernel_calls` in a background
        thread (:func:`gelshell._jax.prepare_in_background`) once the numba kernels'
        background compilation has ended; :func:`gelshell.run.run_config` calls it once
        the model is built, so that on a first run the tangent's XLA compilation overlaps
        the first energies and gradients (and their kernels' compilation in the main
        thread) instead of following them.

        Why after numba and not beside it: run beside it, the numba compilation took
        twice its wall time (its thread gives the GIL up for every call into LLVM and
        waited for the JAX tracing's switch interval to get it back), and the cold quick
        start reached step 1 later than without the thread (docs/theory.md). Not done by
        every model: a test or a script may never call the tangent, and its
        compilation would be wasted."""
        after = None
        if self._fast is not None:  # the numba compilation's thread (started already)
            after = self._fast.compile_in_background(fast_kernel_calls())
        prepare_in_background(self.jax_kernel_calls(), after)

    # ------------------------------------------------------------ fast kernels
    def _nblk(self) -> int:
        """Element blocks per numba kernel call (8 per thread), after setting the threads."""
        return 8 * self._fast.use_threads()

    def _chunk_forms(self, u: np.ndarray, ch: _Chunk, at_rest: bool = True,
                     jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Forms f (n, 6) and (``jacobian``) their Jacobians (n, 6, 21) of a chunk's
        elements (None without: an energy or a tangent needs f only, and the forms
        alone cost about a quarter of forms and Jacobian, docs/seed_devices.md)."""
        n = len(ch.ids)
        f = np.empty((n, 6))
        J = None
        args = (u, self._dmap, self._X, self._sign, self._kind, self._pp, self._pn, ch.ids,
                self.variant == "tan")
        if jacobian:
            J = np.empty((n, 6, 21))
            self._fast.entry("forms_jacobian")(*args, f, J, self._nblk())
        else:
            self._fast.entry("forms")(*args, f, self._nblk())
        # an element at rest (all its DOFs exactly 0) gets the reference forms bit for
        # bit: the hand-written forms differ from the JAX reference ones by round-off
        # (~1e-17), and within round-off of the identity the split density's eigen-gap
        # floor gives spurious forces of O(1e-4 mu t) (measured: a damaged capsule at
        # u = 0; the JAX kernels do the same at |u| ~ 1e-18..1e-15)
        if at_rest:
            rest = self._at_rest(u, ch)
            f[rest] = self._fbar[ch.ids[rest]]
        return f, J

    def _at_rest(self, u: np.ndarray, ch: _Chunk) -> np.ndarray:
        """(n,) bool: the chunk's elements whose 21 DOFs are all exactly 0."""
        return ~np.any(u[self._dmap[ch.ids]] != 0.0, axis=1)

    def _material_args(self, ch: _Chunk, f: np.ndarray, p_elem: np.ndarray | None) -> tuple:
        fp = np.empty((len(ch.pad), 6))
        fp[:len(ch.ids)] = f
        fp[len(ch.ids):] = f[0]
        pe = np.ones(len(ch.pad)) if p_elem is None else np.asarray(p_elem, float)[ch.pad]
        abar, bbar, t, params, w = ch.static
        return (fp, abar, bbar, t, params, pe, w)

    # ----------------------------------------------------------------- helpers
    def element_dofs(self, u: np.ndarray) -> np.ndarray:
        """(m, 21) element DOF values of a full DOF vector u (n_dof,)."""
        u = np.asarray(u, float)
        if u.shape != (self.n_dof,):
            raise ValueError(f"u must have shape ({self.n_dof},), got {u.shape}")
        return u[self.dof_map]

    def positions(self, u: np.ndarray) -> np.ndarray:
        """(n, 3) current vertex positions."""
        return self.mesh.points + self.dofs.displacements(u)

    def _args(self, grp: _Group, x: np.ndarray, p_elem: np.ndarray | None) -> tuple:
        st = self.stencils
        e = grp.pad
        pe = np.ones(len(e)) if p_elem is None else np.asarray(p_elem, float)[e]
        return (x[e], self._X[e], self.abar[e], self.bbar[e], st.edge_sign[e].astype(float),
                st.slot_kind[e], st.plane_point[e], st.plane_normal[e], grp.thickness,
                grp.params, pe, grp.weight)

    # ------------------------------------------------------------------ energy
    def _check_u(self, u: np.ndarray) -> np.ndarray:
        u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (self.n_dof,):
            raise ValueError(f"u must have shape ({self.n_dof},), got {u.shape}")
        return u

    def element_energies(self, u: np.ndarray, p_elem: np.ndarray | None = None) -> np.ndarray:
        """(m,) strain energy of each element."""
        out = np.zeros(self.mesh.n_triangles)
        if self._fast is not None:
            u = self._check_u(u)
            for grp in self._groups:
                mk = _material_kernels(grp.material, grp.n_gauss)
                for ch in grp.chunks:
                    f, _ = self._chunk_forms(u, ch, jacobian=False)
                    ev = np.asarray(mk["value"](*self._material_args(ch, f, p_elem)))
                    out[ch.ids] = ev[:len(ch.ids)]
            return out
        x = self.element_dofs(u)
        for grp in self._groups:
            k = _kernels(grp.material, grp.n_gauss, self.variant)
            ev = np.asarray(k["value"](*self._args(grp, x, p_elem)))
            out[grp.elements] = ev[:len(grp.elements)]
        return out

    def energy(self, u: np.ndarray, p_elem: np.ndarray | None = None) -> float:
        """Total strain energy."""
        return float(self.element_energies(u, p_elem).sum())

    def _gradient_forms(self, u: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(f, J) of every chunk (in group order) at u, for a gradient.

        Why kept: a staggered iteration evaluates the gradient twice at the same u, at the
        end of the mechanics solve (frozen p) and at the start of the next iteration (the
        new p: the residual of the convergence test), and the kinematics f(u), J(u) do not
        depend on p. So the (f, J) of the last gradient are kept with the bits of u and
        reused when u is the same to the bit (on meshes of at most GRADIENT_FORMS_KEPT
        triangles: J takes 1 KB per triangle); they are about half of a gradient of the
        coarse capsule (docs/seed_devices.md, session 12)."""
        keep = self.mesh.n_triangles <= GRADIENT_FORMS_KEPT
        key = (self.variant, u.tobytes()) if keep else None
        kept = self._kept_forms
        if keep and kept is not None and kept[0] == key:
            return kept[1]
        forms = [self._chunk_forms(u, ch) for grp in self._groups for ch in grp.chunks]
        if keep:
            self._kept_forms = (key, forms)  # type: ignore[assignment]
        return forms  # type: ignore[return-value]

    def energy_gradient(self, u: np.ndarray,
                        p_elem: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """Strain energy and its gradient (n_dof,) (the internal force vector)."""
        if self._fast is not None:
            u = self._check_u(u)
            E = 0.0
            out = np.zeros(self.n_dof)
            forms = iter(self._gradient_forms(u))
            for grp in self._groups:
                mk = _material_kernels(grp.material, grp.n_gauss)
                for ch in grp.chunks:
                    n = len(ch.ids)
                    f, J = next(forms)
                    e, dphi = mk["value_grad"](*self._material_args(ch, f, p_elem))
                    E += float(np.sum(np.asarray(e)[:n]))
                    self._fast.gradient_add(self._dmap, ch.ids, J, np.asarray(dphi)[:n], out)
            return E, out
        x = self.element_dofs(u)
        E = 0.0
        ge = np.zeros((self.mesh.n_triangles, 21))
        for grp in self._groups:
            k = _kernels(grp.material, grp.n_gauss, self.variant)
            e, g = k["value_grad"](*self._args(grp, x, p_elem))
            n = len(grp.elements)
            E += float(np.sum(np.asarray(e)[:n]))
            ge[grp.elements] = np.asarray(g)[:n]
        return E, assemble_vector(self.dof_map, ge, self.n_dof)

    def energy_gradient_hessian(self, u: np.ndarray, p_elem: np.ndarray | None = None
                                ) -> tuple[float, np.ndarray, sp.csr_matrix]:
        """Strain energy, gradient (n_dof,) and Hessian (n_dof, n_dof) CSR.

        With the numba kernels the element Hessians of one chunk (at most CHUNK
        elements) are summed into the CSR data before the next chunk, so the memory
        stays bounded whatever the mesh size."""
        if self._fast is not None:
            return self._fast_egh(self._check_u(u), p_elem)
        x = self.element_dofs(u)
        E = 0.0
        m = self.mesh.n_triangles
        ge = np.zeros((m, 21))
        he = np.zeros((m, 21, 21))
        for grp in self._groups:
            k = _kernels(grp.material, grp.n_gauss, self.variant)
            e, g, h = k["value_grad_hess"](*self._args(grp, x, p_elem))
            n = len(grp.elements)
            E += float(np.sum(np.asarray(e)[:n]))
            ge[grp.elements] = np.asarray(g)[:n]
            he[grp.elements] = np.asarray(h)[:n]
        return E, assemble_vector(self.dof_map, ge, self.n_dof), self.pattern.matrix(he)

    def _fast_egh(self, u: np.ndarray, p_elem: np.ndarray | None
                  ) -> tuple[float, np.ndarray, sp.csr_matrix]:
        fast = self._fast
        E = 0.0
        grad = np.zeros(self.n_dof)
        data = np.zeros(self.pattern.nnz)
        tan = self.variant == "tan"
        nblk = self._nblk()
        largest = max(len(ch.ids) for grp in self._groups for ch in grp.chunks)
        gbuf = np.empty((largest, 21))
        hbuf = np.empty((largest, 21, 21))
        for grp in self._groups:
            mk = _material_kernels(grp.material, grp.n_gauss)
            for ch in grp.chunks:
                n = len(ch.ids)
                # the element force at rest is exactly 0 (the reference is stress-free);
                # its tangent is taken from the forms as computed (at rest a damaged
                # element sits on the split's kink, where W is C1 only, so any tangent
                # there is one-sided; undamaged, it equals the JAX kernels' to 1e-15)
                f, _ = self._chunk_forms(u, ch, at_rest=False, jacobian=False)
                e, dphi, hphi = mk["value_grad_hess"](*self._material_args(ch, f, p_elem))
                E += float(np.sum(np.asarray(e)[:n]))
                g, h = gbuf[:n], hbuf[:n]
                fast.entry("element_hessians")(
                    u, self._dmap, self._X, self._sign, self._kind, self._pp, self._pn,
                    ch.ids, tan, np.asarray(dphi)[:n], np.asarray(hphi)[:n], g, h, nblk)
                fast.scatter_add(self._scatter, ch.ids, h, data)
                g[self._at_rest(u, ch)] = 0.0
                fast.vector_add(self._dmap, ch.ids, g, grad)
        return E, grad, self.pattern.csr(data)

    # ------------------------------------------------------------------ output
    def point_fields(self, u: np.ndarray, p_elem: np.ndarray | None = None
                     ) -> dict[str, np.ndarray]:
        """Fields at every element and thickness point, for output and the phase field.

        Returns arrays (m, n_gauss_max) (NaN-padded where a part has fewer points):
        ``Wplus`` the undegraded tensile energy density (seed eq. 2; 0 for Ogden tissue),
        ``von_mises`` the effective Cauchy stress, ``J`` the volume ratio, ``stretch_max`` the
        largest in-plane principal stretch, ``weight`` the quadrature weight (volume).
        """
        x = self.element_dofs(u)
        m = self.mesh.n_triangles
        ng = max(g.n_gauss for g in self._groups)
        out = {k: np.full((m, ng), np.nan) for k in
               ("Wplus", "von_mises", "J", "stretch_max", "weight")}
        for grp in self._groups:
            k = _kernels(grp.material, grp.n_gauss, self.variant)
            vals = k["fields"](*self._args(grp, x, p_elem))
            n = len(grp.elements)
            for name, v in zip(("Wplus", "von_mises", "J", "stretch_max", "weight"), vals):
                out[name][grp.elements, :grp.n_gauss] = np.asarray(v)[:n]
        return out

    def driving_energy(self, u: np.ndarray, p_elem: np.ndarray | None = None) -> np.ndarray:
        """(m,) thickness average of W+ per element (Wbar+,
        docs/theory.md#hydrogel), weighted by the
        thickness quadrature (the exact average of the interpolated W+ over the volume)."""
        f = self.point_fields(u, p_elem)
        w = np.nan_to_num(f["weight"])
        return np.nansum(f["Wplus"] * w, axis=1) / w.sum(axis=1)
