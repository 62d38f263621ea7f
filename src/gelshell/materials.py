"""Hyperelastic materials evaluated at one thickness point of a shell, under plane stress.

Two materials (docs/theory.md#hydrogel, docs/theory.md#heart-tissue):

* :class:`Hydrogel` -- compressible neo-Hookean with the tension/compression split of the seed
  (eq. 1-3): ``W = g(p) W+ + W-``. The split is applied at every thickness point, not to
  membrane and bending parts separately (Kiendl et al. 2016, CMAME 312).
* :class:`Ogden` -- one-term Ogden with a volumetric penalty (seed eq. 5-6), for heart tissue.

Both follow the :class:`Material` protocol (TOML name and keys, ``params()``, the kernel
functions: energy density, tensile part, effective stress, and whether it fractures), which
is all the shell model, the phase field and the configuration ask of a material; a new
material is one more subclass (registered in :data:`MATERIALS`) plus its test. The
degradation g(p) is :func:`degradation`, the one place it is written.

Kernel convention (what the shell vmaps over elements x thickness points):

* ``gbar``, ``g`` -- (2, 2) covariant metric tensors of the reference and current
  configuration at one thickness point. Only the symmetric part is used, so derivatives with
  respect to the full (2, 2) array are the symmetric tensor derivative ``dW/dg_ab`` (each
  off-diagonal entry carries half of ``dW/dg_12``).
* ``params`` -- (3,) float64 vector from ``Material.params()``; it may differ per element.
* ``gp`` -- scalar degradation value ``g(p) = (1 - K) p^2 + K`` (hydrogel only).

The in-plane right Cauchy-Green tensor is ``C2 = gbar^-1 g``; its eigenvalues ``c1 >= c2`` are
the squared in-plane principal stretches. They are computed from the symmetrised tensor
``Cs = L^-1 g L^-T`` (``L`` the explicit 2x2 Cholesky factor of ``gbar``) with the
cancellation-free discriminant ``s = ((a - c)/2)^2 + b^2``. Eigenvalues are only used where the
energy really needs them (the mixed branch of the split, the Ogden power sum away from
``c1 = c2``); elsewhere the code uses the invariants, so value, gradient and Hessian are finite
and exact at repeated stretches, in particular at the reference state.

The thickness stretch ``lambda3`` is eliminated by plane stress (``dW/dlambda3 = 0``): in closed
form for the hydrogel, by a fixed-count local Newton method (frozen) plus one differentiable
Newton step on the local quadratic model for Ogden.
Because ``lambda3`` is a stationary point, ``jax.grad``/``jax.hessian`` of the returned energy
are the exact condensed stress and consistent condensed tangent.

No LAPACK calls anywhere (jax 0.10.2 hangs when vmapped kernels with LAPACK custom calls exceed
~1,500 elements, docs/theory.md#kernels-and-linear-solvers); all 2x2 algebra is written out.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, Mapping

import numpy as np
from scipy.optimize import brentq

from gelshell._jax import jax_x64

__all__ = [
    "Material",
    "MATERIALS",
    "Hydrogel",
    "Ogden",
    "degradation",
    "inplane_stretches",
    "hydrogel_density",
    "hydrogel_thickness_stretch",
    "hydrogel_effective_stress",
    "ogden_density",
    "ogden_thickness_stretch",
    "ogden_effective_stress",
    "ogden_power_sum",
    "mixed_cauchy",
    "von_mises_plane",
    "uniaxial_tension_hydrogel",
    "uniaxial_tension_ogden",
    "OGDEN_NEWTON_ITERATIONS",
]

Array = Any  # a jax or numpy array

#: Fixed number of safeguarded Newton iterations of the Ogden plane-stress solve (in ln lambda3).
#: Measured (max |error of ln lambda3| vs 200 iterations): seed material (alpha = -20,
#: kappa/mu = 10) with c_i in [0.5, 3]: round-off after 10; c_i in [0.05, 20]: after 14.
#: 2e5 random states with alpha in {-40..40}, kappa/mu in [1e-3, 1e6], c_i in [0.05, 20]:
#: 4e-13 after 16, round-off (6e-15) after 18. 24 leaves a margin; each iteration is cheap
#: (primal only, three exponentials).
OGDEN_NEWTON_ITERATIONS = 24

#: Series / closed-form switch of the Ogden power sum, in x = s / m^2 (see ogden_power_sum).
_POWER_SUM_X0 = 4e-3
#: Number of series terms beyond j = 0; truncation error < 1e-16 relative for |alpha| <= 40.
_POWER_SUM_TERMS = 12


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {name}={value!r}")
    return v


class Material:
    """What every material gives the shell, the phase field and the configuration reader.

    A material is a frozen dataclass of its parameters that subclasses this class; the
    subclass registers itself under its TOML name (``MATERIALS[name]``), so adding a
    material is one class (here or in another module) plus its test. It provides:

    * ``name`` -- the TOML ``material = "..."`` value; ``fractures`` -- True when its
      tensile part drives a phase field (the part may then take Gc and l);
    * :meth:`from_config` / :meth:`to_config` -- its keys of a ``[[parts]]`` table;
    * :meth:`params` -- the (3,) array the element kernels get per element;
    * the kernel functions (pure JAX, one thickness point; gbar, g (2, 2) metrics, gp the
      scalar degradation, params (3,)): :meth:`kernel_degradation` (gp from the element's
      phase field), :meth:`energy_density` (W), :meth:`tensile_density` (the undegraded
      driving part W+), :meth:`effective_stress` (von Mises, J, lambda3).
    The kernels are static, so the compiled-kernel cache is keyed by the class.
    """

    name: ClassVar[str] = ""
    fractures: ClassVar[bool] = False
    #: the keys of a [[parts]] table this material reads, in check order
    config_keys: ClassVar[tuple[str, ...]] = ()
    #: why another material's key is rejected (the message after "parts[i].key: ")
    foreign_key_message: ClassVar[str] = ""

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if cls.__dict__.get("name"):  # its own name, not an inherited one
            MATERIALS[cls.name] = cls

    @property
    def residual_stiffness(self) -> float | None:
        """K of g(p) = (1 - K) p^2 + K for a material that fractures, else None."""
        return None

    def params(self) -> np.ndarray:
        raise NotImplementedError

    @classmethod
    def from_config(cls, table: Mapping[str, Any], path: str) -> "Material":
        """The material of a ``[[parts]]`` table (``path`` e.g. ``parts[0]``): rejects the
        keys of other materials (and Gc, l if it does not fracture), checks its own and
        takes the dataclass defaults for missing ones. Raises ConfigError (one line)."""
        from .schema import ConfigError

        own = set(cls.config_keys)
        foreign = [k for m in MATERIALS.values() for k in m.config_keys if k not in own]
        foreign += [] if cls.fractures else ["Gc", "l"]
        for bad in dict.fromkeys(foreign):
            if bad in table:
                raise ConfigError(f"{path}.{bad}: {cls.foreign_key_message}")
        defaults = {f.name: f.default for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        kw = {k: cls._check(f"{path}.{k}", k, table.get(k, defaults[k]))
              for k in cls.config_keys}
        return cls(**kw)

    @classmethod
    def _check(cls, path: str, key: str, value: Any) -> float:
        """One parameter checked for the configuration (ConfigError naming ``path``)."""
        raise NotImplementedError

    def to_config(self) -> dict[str, Any]:
        """The material's part of a ``[[parts]]`` table (inverse of :meth:`from_config`)."""
        return {"material": self.name, **{k: getattr(self, k) for k in self.config_keys}}

    @staticmethod
    def kernel_degradation(params: Array, pe: Array) -> Array:
        """Scalar gp the density gets from the element's phase field pe (1 if unused)."""
        return 1.0

    @staticmethod
    def energy_density(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
        raise NotImplementedError

    @staticmethod
    def tensile_density(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
        """The undegraded tensile energy W+ that drives the phase field (0: none)."""
        return _jnp().zeros(())

    @staticmethod
    def effective_stress(gbar: Array, g: Array, gp: Array, params: Array
                         ) -> tuple[Array, Array, Array]:
        raise NotImplementedError


#: TOML material name -> class, filled by Material subclasses in definition order
MATERIALS: dict[str, type[Material]] = {}


@dataclasses.dataclass(frozen=True)
class Hydrogel(Material):
    """Neo-Hookean hydrogel with tension/compression split (seed eq. 1-3, docs/theory.md#hydrogel).

    mu: initial shear modulus (> 0); chi: Lame constant (>= 0); K: residual stiffness of the
    degradation g(p) = (1 - K) p^2 + K (0 <= K < 1).
    """

    name: ClassVar[str] = "hydrogel"
    fractures: ClassVar[bool] = True
    config_keys: ClassVar[tuple[str, ...]] = ("mu", "chi", "K")
    foreign_key_message: ClassVar[str] = ("not a hydrogel parameter "
                                          "(hydrogel takes mu, chi, K, Gc, l)")

    mu: float = 1.0
    chi: float = 2.17
    K: float = 1e-3

    def __post_init__(self) -> None:
        mu = _finite("mu", self.mu)
        chi = _finite("chi", self.chi)
        K = _finite("K", self.K)
        if not mu > 0.0:
            raise ValueError(f"Hydrogel: mu must be > 0, got mu={self.mu!r}")
        if not chi >= 0.0:
            raise ValueError(f"Hydrogel: chi must be >= 0, got chi={self.chi!r}")
        if not 0.0 <= K < 1.0:
            raise ValueError(f"Hydrogel: K must satisfy 0 <= K < 1, got K={self.K!r}")

    @classmethod
    def _check(cls, path: str, key: str, value: Any) -> float:
        from .schema import _num

        bounds = {"mu": {"gt": 0}, "chi": {"ge": 0}, "K": {"ge": 0, "lt": 1}}[key]
        return _num(path, value, **bounds)

    @property
    def residual_stiffness(self) -> float:
        return self.K

    def params(self) -> np.ndarray:
        """(3,) float64 [mu, chi, K], the ``params`` argument of the hydrogel kernels."""
        return np.array([self.mu, self.chi, self.K], dtype=np.float64)

    def degradation(self, p: Array) -> Array:
        """g(p) = (1 - K) p^2 + K (works on numpy or jax arrays)."""
        return degradation(p, self.K)

    @staticmethod
    def kernel_degradation(params: Array, pe: Array) -> Array:
        return degradation(pe, params[2])

    @staticmethod
    def energy_density(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
        return hydrogel_density(gbar, g, gp, params)[0]

    @staticmethod
    def tensile_density(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
        return hydrogel_density(gbar, g, gp, params)[1]

    @staticmethod
    def effective_stress(gbar: Array, g: Array, gp: Array, params: Array
                         ) -> tuple[Array, Array, Array]:
        return hydrogel_effective_stress(gbar, g, gp, params)


@dataclasses.dataclass(frozen=True)
class Ogden(Material):
    """One-term Ogden with volumetric penalty (seed eq. 5-6, docs/theory.md#heart-tissue).

    W = 2 mu/alpha^2 (sum_i lbar_i^alpha - 3) + kappa/2 (J - 1)^2, lbar_i = J^(-1/3) lambda_i.
    With this normalisation the small-strain shear modulus is mu and the bulk modulus kappa.
    mu > 0, kappa > 0, alpha != 0. It does not fracture (no tensile part, gp unused).
    """

    name: ClassVar[str] = "ogden"
    config_keys: ClassVar[tuple[str, ...]] = ("mu", "kappa", "alpha")
    foreign_key_message: ClassVar[str] = ("not an Ogden parameter (ogden takes mu, kappa, "
                                          "alpha; tissue does not fracture)")

    mu: float = 0.1
    kappa: float = 1.0
    alpha: float = -20.0

    def __post_init__(self) -> None:
        mu = _finite("mu", self.mu)
        kappa = _finite("kappa", self.kappa)
        alpha = _finite("alpha", self.alpha)
        if not mu > 0.0:
            raise ValueError(f"Ogden: mu must be > 0, got mu={self.mu!r}")
        if not kappa > 0.0:
            raise ValueError(f"Ogden: kappa must be > 0, got kappa={self.kappa!r}")
        if alpha == 0.0:
            raise ValueError(f"Ogden: alpha must be != 0, got alpha={self.alpha!r}")

    @classmethod
    def _check(cls, path: str, key: str, value: Any) -> float:
        from .schema import ConfigError, _num

        v = _num(path, value, **({} if key == "alpha" else {"gt": 0}))
        if key == "alpha" and v == 0:
            raise ConfigError(f"{path} = 0: must be non-zero")
        return v

    def params(self) -> np.ndarray:
        """(3,) float64 [mu, kappa, alpha], the ``params`` argument of the Ogden kernels."""
        return np.array([self.mu, self.kappa, self.alpha], dtype=np.float64)

    @staticmethod
    def energy_density(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
        return ogden_density(gbar, g, params)

    @staticmethod
    def effective_stress(gbar: Array, g: Array, gp: Array, params: Array
                         ) -> tuple[Array, Array, Array]:
        return ogden_effective_stress(gbar, g, params)


def degradation(p: Array, K: float | Array) -> Array:
    """Degradation function g(p) = (1 - K) p^2 + K (seed eq. 3); p = 1 intact, 0 broken."""
    return (1.0 - K) * p * p + K


# ----------------------------------------------------------------------------------------------
# in-plane kinematics
# ----------------------------------------------------------------------------------------------


def _jnp() -> Any:
    jax_x64()
    import jax.numpy as jnp

    return jnp


def _sym_inplane(gbar: Array, g: Array) -> tuple[Array, Array, Array, Array]:
    """Invariants of C2 = gbar^-1 g without eigen-decomposition.

    Returns (m, s, det, Cs) with Cs = L^-1 g L^-T = [[a, b], [b, c]] (L = chol(gbar), explicit),
    m = (a + c)/2, s = ((a - c)/2)^2 + b^2 (the squared half eigen-gap, computed without
    cancellation), det = det g / det gbar. Eigenvalues are m +- sqrt(s).
    """
    jnp = _jnp()
    G11, G22 = gbar[0, 0], gbar[1, 1]
    G12 = 0.5 * (gbar[0, 1] + gbar[1, 0])
    g11, g22 = g[0, 0], g[1, 1]
    g12 = 0.5 * (g[0, 1] + g[1, 0])
    l11 = jnp.sqrt(G11)
    l21 = G12 / l11
    l22 = jnp.sqrt(G22 - l21 * l21)  # L L^T = gbar
    # L^-1 = [[i11, 0], [i21, i22]]
    i11 = 1.0 / l11
    i22 = 1.0 / l22
    i21 = -l21 * i11 * i22
    a = i11 * i11 * g11
    b = i11 * (i21 * g11 + i22 * g12)
    c = i21 * i21 * g11 + 2.0 * i21 * i22 * g12 + i22 * i22 * g22
    m = 0.5 * (a + c)
    h = 0.5 * (a - c)
    s = h * h + b * b
    det = (g11 * g22 - g12 * g12) / (G11 * G22 - G12 * G12)
    return m, s, det, (a, b, c)


def _safe_half_gap(m: Array, s: Array, floor: float = 1e-100) -> tuple[Array, Array]:
    """d = sqrt(s) with the double-where trick: (d, s_pos). d = 0 and zero derivative at s = 0.

    The relative floor (default 1e-100 m^2) keeps the second derivative s^(-3/2) of the unused
    branch finite (0 * inf would poison the Hessian); below it the two eigenvalues agree to
    sqrt(floor).
    """
    jnp = _jnp()
    pos = s > floor * m * m
    d = jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)
    return d, pos


def inplane_stretches(gbar: Array, g: Array) -> tuple[Array, Array]:
    """Squared in-plane principal stretches (c1, c2), c1 >= c2, of C2 = gbar^-1 g.

    For output and tests; the energies do not differentiate through this where c1 = c2.
    c2 = det / c1 avoids the cancellation of m - d when c2 << c1.
    """
    m, s, det, _ = _sym_inplane(gbar, g)
    d, _ = _safe_half_gap(m, s)
    c1 = m + d
    return c1, det / c1


# ----------------------------------------------------------------------------------------------
# hydrogel
# ----------------------------------------------------------------------------------------------


def _hydrogel_lambda3(j2: Array, gp: Array, mu: Array, chi: Array) -> tuple[Array, Array]:
    """Closed-form plane-stress thickness stretch; returns (lambda3, up) with up = j2 > 1.

    lambda3 dW/dlambda3 = mu k1 (lambda3^2 - 1) + chi k2 (J - 1) J, J = j2 lambda3, with
    k1 = gp if lambda3 > 1 else 1 and k2 = gp if J > 1 else 1. W is convex in lambda3, so this
    residual changes sign once; its values at the breakpoints are R(1) = chi k2 (j2 - 1) j2 and
    R(1/j2) = mu k1 (1/j2^2 - 1), of opposite signs, so the root always lies between them:
    j2 > 1 gives 1/j2 < lambda3 < 1, J > 1 (k1 = 1, k2 = gp); j2 < 1 gives 1 < lambda3 < 1/j2,
    J < 1 (k1 = gp, k2 = 1). On that branch A lambda3^2 - B lambda3 - mu k1 = 0 with
    A = mu k1 + chi k2 j2^2, B = chi k2 j2 >= 0, whose positive root
    (B + sqrt(B^2 + 4 A mu k1)) / (2 A) adds two non-negative terms (no cancellation).
    At j2 = 1 both branches give lambda3 = 1. A = 0 only if chi = 0 and gp = 0 (energy flat in
    lambda3); lambda3 = 1 is returned then.
    """
    jnp = _jnp()
    up = j2 > 1.0
    k1 = jnp.where(up, 1.0, gp)
    k2 = jnp.where(up, gp, 1.0)
    A = mu * k1 + chi * k2 * j2 * j2
    B = chi * k2 * j2
    ok = A > 0.0
    A_s = jnp.where(ok, A, 1.0)
    disc = jnp.where(ok, B * B + 4.0 * A_s * mu * k1, 1.0)
    lam3 = jnp.where(ok, (B + jnp.sqrt(disc)) / (2.0 * A_s), 1.0)
    return lam3, up


def _h(c: Array) -> Array:
    """h(c) = c - 1 - ln c = lambda^2 - 1 - 2 ln lambda (>= 0, zero with zero slope at c = 1)."""
    jnp = _jnp()
    return c - 1.0 - jnp.log(c)


def _hydrogel_state(gbar: Array, g: Array, gp: Array, params: Array) -> tuple[Array, ...]:
    """(W, Wplus, lambda3, j2) at one thickness point; see hydrogel_density."""
    jnp = _jnp()
    mu, chi = params[0], params[1]
    m, s, det, _ = _sym_inplane(gbar, g)
    # Floor 1e-16 m^2 (eigen-gap d < 1e-8 m counts as repeated): at the reference state of a
    # non-orthogonal gbar, round-off leaves s ~ 1e-33, and the mixed branch's Hessian term
    # h'(c1) d''(s) ~ eps / d would then be ~1e15 instead of O(1). Below the floor the mixed
    # branch differs from the repeated-stretch formula by at most h''(1) d^2 ~ 1e-16 in W.
    d, gap = _safe_half_gap(m, s, floor=1e-16)
    c1 = m + d
    c2 = det / c1
    # sum_i h(c_i) over the in-plane stretches from invariants: tr - 2 - ln det (smooth).
    h_all = 2.0 * m - 2.0 - jnp.log(det)
    # Below the floor the stretches count as repeated: never take the mixed branch there
    # (with d frozen at 0 it would lose the deviatoric stiffness: zero-energy shear modes).
    both_ge = (c2 >= 1.0) | (~gap & (m >= 1.0))
    both_le = ((c1 <= 1.0) | (~gap & (m < 1.0))) & ~both_ge
    # mixed branch c1 > 1 > c2: only there are the eigenvalues needed, and there d > 0
    hp_mixed = _h(c1)
    hm_mixed = _h(c2)
    h_plus = jnp.where(both_ge, h_all, jnp.where(both_le, 0.0, hp_mixed))
    h_minus = jnp.where(both_ge, 0.0, jnp.where(both_le, h_all, hm_mixed))

    j2 = jnp.sqrt(det)
    lam3, up = _hydrogel_lambda3(j2, gp, mu, chi)
    h3 = lam3 * lam3 - 1.0 - 2.0 * jnp.log(lam3)
    J = j2 * lam3
    vol = 0.5 * chi * (J - 1.0) ** 2
    # up (j2 > 1): lambda3 < 1 (compressive, W-), J > 1 (tensile, W+); otherwise the reverse
    w_plus = 0.5 * mu * (h_plus + jnp.where(up, 0.0, h3)) + jnp.where(up, vol, 0.0)
    w_minus = 0.5 * mu * (h_minus + jnp.where(up, h3, 0.0)) + jnp.where(up, 0.0, vol)
    W = gp * w_plus + w_minus
    return W, w_plus, lam3, j2


def hydrogel_density(gbar: Array, g: Array, gp: Array, params: Array) -> tuple[Array, Array]:
    """Plane-stress hydrogel energy per reference volume at one thickness point.

    gbar, g: (2, 2) reference/current covariant metrics; gp: scalar g(p); params: (3,)
    [mu, chi, K] (K unused here: it enters through gp).
    Returns (W, Wplus): W = gp W+ + W- (seed eq. 1-3) with lambda3 from plane stress in closed
    form, and the undegraded tensile part W+ (the fracture driving energy) at that lambda3.
    jax.grad/jax.hessian of W w.r.t. g are the exact condensed stress and tangent.
    W is C1 (not C2) where a stretch or J crosses 1, by construction of the split.
    """
    W, w_plus, _, _ = _hydrogel_state(gbar, g, gp, params)
    return W, w_plus


def hydrogel_thickness_stretch(gbar: Array, g: Array, gp: Array, params: Array) -> Array:
    """Plane-stress thickness stretch lambda3 (scalar) of the hydrogel at one point."""
    jnp = _jnp()
    _, _, det, _ = _sym_inplane(gbar, g)
    lam3, _ = _hydrogel_lambda3(jnp.sqrt(det), gp, params[0], params[1])
    return lam3


# ----------------------------------------------------------------------------------------------
# Ogden
# ----------------------------------------------------------------------------------------------


def _poly(c: Array, x: Array) -> Array:
    """Horner evaluation of sum_j c[j] x^j (c: (n,)), with a compact custom JVP.

    The JVP is again a polynomial evaluation (coefficients j c[j]), so derivatives of any order
    cost one Horner pass each instead of AD through the whole recurrence.
    """
    p = c[-1]
    for j in range(c.shape[0] - 2, -1, -1):
        p = p * x + c[j]
    return p


def _make_poly() -> Any:
    jax = jax_x64()
    jnp = _jnp()
    poly = jax.custom_jvp(_poly)

    zero = jax.custom_derivatives.SymbolicZero

    def jvp(primals: tuple[Array, Array], tangents: tuple[Array, Array]) -> tuple[Array, Array]:
        c, x = primals
        c_dot, x_dot = tangents
        dc = c[1:] * jnp.arange(1, c.shape[0], dtype=c.dtype)
        out = poly(c, x)
        t = jnp.zeros_like(out)
        if not isinstance(x_dot, zero):
            t = t + poly(dc, x) * x_dot
        if not isinstance(c_dot, zero):  # the coefficients depend on alpha only
            t = t + poly(c_dot, x)
        return out, t

    poly.defjvp(jvp, symbolic_zeros=True)
    return poly


_POLY: Any = None


def ogden_power_sum(m: Array, s: Array, k: Array, det: Array | None = None) -> Array:
    """S = c1^k + c2^k with c1,2 = m +- sqrt(s), smooth (value, gradient, Hessian) at s = 0.

    S is even in sqrt(s), hence analytic in s. For x = s/m^2 < 4e-3 the series
    S = 2 m^k sum_j binom(k, 2j) x^j (12 terms beyond j = 0, truncation < 1e-16 relative in
    value and first two x-derivatives for |k| <= 20) is used; it has no sqrt(s), so derivatives
    are exact at repeated eigenvalues. Otherwise the closed form, whose derivatives through
    sqrt(s) lose about eps/sqrt(x) (measured <= 1e-14 relative for |k| <= 20). Double-where keeps
    the unused branch NaN-free. c2 = det/c1 avoids the cancellation of m - sqrt(s) when
    c2 << c1; pass det = c1 c2 computed from the metrics (det g / det gbar) if available, else
    m^2 - s is used.
    """
    global _POLY
    jnp = _jnp()
    if _POLY is None:
        _POLY = _make_poly()
    x = s / (m * m)
    small = x < _POWER_SUM_X0
    # binom(k, 2j) by recurrence; the polynomial is finite for any x, so it needs no guard
    coef = [jnp.ones_like(k)]
    for j in range(1, _POWER_SUM_TERMS + 1):
        coef.append(coef[-1] * (k - 2 * j + 2) * (k - 2 * j + 1) / ((2 * j - 1) * (2 * j)))
    series = 2.0 * jnp.exp(k * jnp.log(m)) * _POLY(jnp.stack(coef), x)
    # closed form; the guard keeps sqrt away from s = 0 in the unused branch
    s_big = jnp.where(small, 0.25 * m * m, s)
    c1 = m + jnp.sqrt(s_big)
    # any det > 0 keeps the unused branch finite, so the true det needs no guard
    c2 = (m * m - s_big if det is None else det) / c1
    closed = jnp.exp(k * jnp.log(c1)) + jnp.exp(k * jnp.log(c2))
    return jnp.where(small, series, closed)


def _ogden_f(t: Array, S2: Array, lj2: Array, mu: Array, kappa: Array, alpha: Array):
    """Energy at thickness log-stretch t = ln lambda3 and its first two t-derivatives.

    W(t) = 2 mu/alpha^2 (S2 E1 + E2 - 3) + kappa/2 (J - 1)^2 with J = j2 e^t,
    E1 = J^(-alpha/3), E2 = J^(-alpha/3) lambda3^alpha = exp(alpha (2 t - ln j2) / 3).
    """
    jnp = _jnp()
    E1 = jnp.exp(-alpha * (lj2 + t) / 3.0)
    E2 = jnp.exp(alpha * (2.0 * t - lj2) / 3.0)
    J = jnp.exp(lj2 + t)
    f0 = 2.0 * mu / (alpha * alpha) * (S2 * E1 + E2 - 3.0) + 0.5 * kappa * (J - 1.0) ** 2
    f1 = 2.0 * mu / (3.0 * alpha) * (2.0 * E2 - S2 * E1) + kappa * (J - 1.0) * J
    f2 = 2.0 * mu / 9.0 * (S2 * E1 + 4.0 * E2) + kappa * (2.0 * J - 1.0) * J
    return f0, f1, f2


def _ogden_state(gbar: Array, g: Array, params: Array) -> tuple[Array, Array, Array]:
    """(W, lambda3, j2) of the plane-stress Ogden material at one point; see ogden_density."""
    jax = jax_x64()
    jnp = _jnp()
    mu, kappa, alpha = params[0], params[1], params[2]
    m, s, det, _ = _sym_inplane(gbar, g)
    S2 = ogden_power_sum(m, s, 0.5 * alpha, det)
    lj2 = 0.5 * jnp.log(det)

    # Plane stress f1(t) = lambda3 dW/dlambda3 = 0. The isochoric part of f1 increases in t and
    # vanishes at t_iso (lambda3^alpha = S2/2), the volumetric part kappa (J - 1) J is < 0 for
    # J < 1 and > 0 for J > 1 (zero at t_J = -ln j2): the root lies in [min, max] of the two.
    # Safeguarded Newton in t = ln lambda3 (robust for alpha = -20) on that bracket, with the
    # inputs frozen (stop_gradient): the loop only has to find the number.
    S2c, lj2c = jax.lax.stop_gradient(S2), jax.lax.stop_gradient(lj2)
    muc, kac, alc = (jax.lax.stop_gradient(v) for v in (mu, kappa, alpha))
    t_iso = jnp.log(0.5 * S2c) / alc
    t_j = -lj2c
    lo0 = jnp.minimum(t_iso, t_j)
    hi0 = jnp.maximum(t_iso, t_j)

    def body(_: int, state: tuple[Array, ...]) -> tuple[Array, ...]:
        # Newton with bisection fall-back (Numerical Recipes' rtsafe): bisect when the Newton
        # point leaves the bracket or would not halve the step of two iterations ago (far from
        # the root r grows like lambda3^(2 alpha/3), and plain Newton crawls by ~1/|alpha|).
        # Steps below 1e-12 are always taken: XLA may round r differently in the bracket test
        # and in the step (separate fusions), and a sign flip at round-off level must not
        # trigger a bisection away from the converged root.
        t, lo, hi, dx_old, dx = state
        _, r, dr = _ogden_f(t, S2c, lj2c, muc, kac, alc)
        lo = jnp.where(r < 0.0, t, lo)
        hi = jnp.where(r > 0.0, t, hi)
        step = r / jnp.where(dr > 0.0, dr, 1.0)
        newton = t - step
        tiny = (dr > 0.0) & (jnp.abs(step) <= 1e-12 * (1.0 + jnp.abs(t)))
        halving = jnp.abs(step) <= 0.5 * jnp.abs(dx_old)
        good = (dr > 0.0) & (newton >= lo) & (newton <= hi) & halving
        t_new = jnp.where(good | tiny, newton, 0.5 * (lo + hi))
        return t_new, lo, hi, dx, t_new - t

    # start: root of the two parts linearised about their own zeros (slopes a_iso at t_iso,
    # kappa at t_J), which lies in the bracket
    a_iso = 2.0 * muc / 3.0 * S2c * jnp.exp(-alc * (lj2c + t_iso) / 3.0)
    t0 = (a_iso * t_iso + kac * t_j) / (a_iso + kac)
    t0 = jnp.clip(t0, lo0, hi0)
    width = hi0 - lo0
    t_star = jax.lax.fori_loop(
        0, OGDEN_NEWTON_ITERATIONS, body, (t0, lo0, hi0, 2.0 * width, width)
    )[0]
    t_star = jax.lax.stop_gradient(t_star)
    # One differentiable Newton step from the frozen root t*, taken on the local quadratic model
    # of W in t: with f0, f1 = W_t, f2 = W_tt evaluated at (q, t*) (q = metric entries, params;
    # only the loop is frozen), the step is dt(q) = -f1/f2 and the model value after it is
    #     Wc(q) = f0 + f1 dt + f2 dt^2 / 2 = f0 - f1^2 / (2 f2).
    # At the root f1 = 0 (to round-off), so Wc = W and, differentiating the expression,
    #     dWc  = W_q                      (envelope theorem: the term with f1 vanishes),
    #     d2Wc = W_qq - W_qt W_tq / W_tt  (the f1 d2f1 terms vanish),
    # which is exactly the condensed (Schur-complement) tangent with lambda3_q = -W_tq / W_tt.
    # So AD gradient and Hessian are exact without differentiating the iteration. This equals
    # W(t* + dt) to O(f1^3) but needs the exponentials at one t only (cheaper than evaluating W
    # again at t* + dt); lambda3 = exp(t* + dt) carries the exact first derivative.
    f0, f1, f2 = _ogden_f(t_star, S2, lj2, mu, kappa, alpha)
    dt = -f1 / f2
    W = f0 + 0.5 * f1 * dt
    return W, jnp.exp(t_star + dt), jnp.exp(lj2)


def ogden_density(gbar: Array, g: Array, params: Array) -> Array:
    """Plane-stress Ogden energy per reference volume at one thickness point (seed eq. 5-6).

    gbar, g: (2, 2) reference/current covariant metrics; params: (3,) [mu, kappa, alpha].
    Returns the scalar W with lambda3 eliminated by plane stress (local Newton + one
    differentiable step, see _ogden_state); grad/hessian w.r.t. g are exact and consistent.
    """
    W, _, _ = _ogden_state(gbar, g, params)
    return W


def ogden_thickness_stretch(gbar: Array, g: Array, params: Array) -> Array:
    """Plane-stress thickness stretch lambda3 (scalar) of the Ogden material at one point."""
    _, lam3, _ = _ogden_state(gbar, g, params)
    return lam3


# ----------------------------------------------------------------------------------------------
# stresses
# ----------------------------------------------------------------------------------------------


def mixed_cauchy(dW_dg: Array, g: Array, J: Array) -> Array:
    """In-plane mixed Cauchy components sigma^a_b = (2/J) (dW/dg_ac) g_cb, (2, 2).

    dW_dg is the symmetric tensor derivative (2, 2) (jax.grad w.r.t. the (2, 2) metric of the
    densities here); sigma33 = 0 by plane stress. Eigenvalues are the principal Cauchy stresses.
    """
    jnp = _jnp()
    gs = 0.5 * (g + jnp.swapaxes(g, -1, -2))
    return (2.0 / J) * (dW_dg @ gs)


def von_mises_plane(sigma: Array) -> Array:
    """Von Mises stress of a plane-stress state from the (2, 2) mixed Cauchy tensor.

    sqrt(s1^2 + s2^2 - s1 s2) = sqrt(tr^2 - 3 det); double-where so the gradient is finite at 0.
    """
    jnp = _jnp()
    tr = sigma[0, 0] + sigma[1, 1]
    det = sigma[0, 0] * sigma[1, 1] - sigma[0, 1] * sigma[1, 0]
    q = tr * tr - 3.0 * det
    pos = q > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, q, 1.0)), 0.0)


def hydrogel_effective_stress(
    gbar: Array, g: Array, gp: Array, params: Array
) -> tuple[Array, Array, Array]:
    """(sigma_vm, J, lambda3) of the degraded hydrogel at one point (plane stress)."""
    jax = jax_x64()
    dW = jax.grad(lambda gg: _hydrogel_state(gbar, gg, gp, params)[0])(g)
    _, _, lam3, j2 = _hydrogel_state(gbar, g, gp, params)
    J = j2 * lam3
    return von_mises_plane(mixed_cauchy(dW, g, J)), J, lam3


def ogden_effective_stress(gbar: Array, g: Array, params: Array) -> tuple[Array, Array, Array]:
    """(sigma_vm, J, lambda3) of the Ogden material at one point (plane stress)."""
    jax = jax_x64()
    dW = jax.grad(lambda gg: _ogden_state(gbar, gg, params)[0])(g)
    _, lam3, j2 = _ogden_state(gbar, g, params)
    J = j2 * lam3
    return von_mises_plane(mixed_cauchy(dW, g, J)), J, lam3


# ----------------------------------------------------------------------------------------------
# semi-analytic homogeneous uniaxial plane-stress tension (numpy / scipy, float64 scalars)
# ----------------------------------------------------------------------------------------------


def _bracket_log(fun, t0: float, step: float = 0.5, max_expand: int = 80) -> tuple[float, float]:
    """Expand [t0 - step, t0 + step] geometrically until fun changes sign (fun increasing)."""
    lo, hi = t0 - step, t0 + step
    for _ in range(max_expand):
        flo, fhi = fun(lo), fun(hi)
        if flo <= 0.0 <= fhi:
            return lo, hi
        if flo > 0.0:
            lo -= step
        if fhi < 0.0:
            hi += step
        step *= 1.6
    raise RuntimeError("uniaxial tension: no sign change found for the lateral stretch")


def _hyd_lam3_np(j2: float, gp: float, mu: float, chi: float) -> float:
    if j2 > 1.0:
        k1, k2 = 1.0, gp
    else:
        k1, k2 = gp, 1.0
    A = mu * k1 + chi * k2 * j2 * j2
    if A <= 0.0:
        return 1.0
    B = chi * k2 * j2
    return (B + math.sqrt(B * B + 4.0 * A * mu * k1)) / (2.0 * A)


def _hyd_W3_np(lam: tuple[float, float, float], gp: float, mu: float, chi: float):
    J = lam[0] * lam[1] * lam[2]
    wp = wm = 0.0
    for li in lam:
        hi = li * li - 1.0 - 2.0 * math.log(li)
        if li > 1.0:
            wp += 0.5 * mu * hi
        else:
            wm += 0.5 * mu * hi
    if J > 1.0:
        wp += 0.5 * chi * (J - 1.0) ** 2
    else:
        wm += 0.5 * chi * (J - 1.0) ** 2
    return gp * wp + wm, wp


def _scalar_or_array(values: list[float], like: Any) -> Any:
    arr = np.asarray(values, dtype=np.float64).reshape(np.shape(like))
    return float(arr) if arr.ndim == 0 else arr


def uniaxial_tension_hydrogel(
    stretch: float | np.ndarray,
    gp: float = 1.0,
    params: np.ndarray | None = None,
) -> dict[str, Any]:
    """Homogeneous uniaxial plane-stress tension of a hydrogel strip (semi-analytic reference).

    lambda1 = stretch (scalar or array); lambda2 from S22 = 0 (brentq in ln lambda2, the residual
    lambda2 dW/dlambda2 at the plane-stress lambda3), lambda3 from the closed form.
    Returns dict(P11, lateral, lambda3, W, Wplus) (floats or arrays like ``stretch``):
    P11 = dW/dlambda1 at fixed lambda2, lambda3 (nominal stress; lambda2, lambda3 stationary,
    so also the total derivative of W along the path).
    """
    mu, chi = (Hydrogel().params() if params is None else np.asarray(params, np.float64))[:2]
    mu, chi, gp = float(mu), float(chi), float(gp)
    out: dict[str, list[float]] = {k: [] for k in ("P11", "lateral", "lambda3", "W", "Wplus")}
    for l1 in np.atleast_1d(np.asarray(stretch, np.float64)).ravel():
        l1 = float(l1)

        def resid(t: float, l1: float = l1) -> float:
            l2 = math.exp(t)
            l3 = _hyd_lam3_np(l1 * l2, gp, mu, chi)
            J = l1 * l2 * l3
            k = gp if l2 > 1.0 else 1.0
            kJ = gp if J > 1.0 else 1.0
            return mu * k * (l2 * l2 - 1.0) + chi * kJ * (J - 1.0) * J

        lo, hi = _bracket_log(resid, -0.5 * math.log(l1))
        t2 = brentq(resid, lo, hi, xtol=1e-15, maxiter=200)
        l2 = math.exp(t2)
        l3 = _hyd_lam3_np(l1 * l2, gp, mu, chi)
        J = l1 * l2 * l3
        k = gp if l1 > 1.0 else 1.0
        kJ = gp if J > 1.0 else 1.0
        P11 = (mu * k * (l1 * l1 - 1.0) + chi * kJ * (J - 1.0) * J) / l1
        W, Wp = _hyd_W3_np((l1, l2, l3), gp, mu, chi)
        for key, val in zip(out, (P11, l2, l3, W, Wp)):
            out[key].append(val)
    return {k: _scalar_or_array(v, stretch) for k, v in out.items()}


def _ogden_lam3_np(l1: float, l2: float, mu: float, kappa: float, alpha: float) -> float:
    """Plane-stress lambda3 of Ogden by brentq in ln lambda3 on the bracket of _ogden_state."""
    S2 = l1**alpha + l2**alpha
    lj2 = math.log(l1 * l2)

    def f1(t: float) -> float:
        E1 = math.exp(-alpha * (lj2 + t) / 3.0)
        E2 = math.exp(alpha * (2.0 * t - lj2) / 3.0)
        J = math.exp(lj2 + t)
        return 2.0 * mu / (3.0 * alpha) * (2.0 * E2 - S2 * E1) + kappa * (J - 1.0) * J

    t_iso, t_j = math.log(0.5 * S2) / alpha, -lj2
    lo, hi = min(t_iso, t_j), max(t_iso, t_j)
    if hi - lo < 1e-300 or f1(lo) == 0.0:
        return math.exp(lo)
    if f1(hi) == 0.0:
        return math.exp(hi)
    return math.exp(brentq(f1, lo, hi, xtol=1e-15, maxiter=200))


def uniaxial_tension_ogden(
    stretch: float | np.ndarray, params: np.ndarray | None = None
) -> dict[str, Any]:
    """Homogeneous uniaxial plane-stress tension of an Ogden strip (semi-analytic reference).

    As uniaxial_tension_hydrogel: lambda2 from S22 = 0, lambda3 from S33 = 0 (both brentq).
    Returns dict(P11, lateral, lambda3, W).
    """
    p = Ogden().params() if params is None else np.asarray(params, np.float64)
    mu, kappa, alpha = (float(v) for v in p[:3])
    out: dict[str, list[float]] = {k: [] for k in ("P11", "lateral", "lambda3", "W")}

    def lam_dW(li: float, lam: tuple[float, float, float]) -> float:
        # li dW/dli = 2 mu/alpha J^(-alpha/3) (li^alpha - sum/3) + kappa (J - 1) J
        J = lam[0] * lam[1] * lam[2]
        ssum = sum(v**alpha for v in lam)
        return 2.0 * mu / alpha * J ** (-alpha / 3.0) * (li**alpha - ssum / 3.0) + kappa * (
            J - 1.0
        ) * J

    for l1 in np.atleast_1d(np.asarray(stretch, np.float64)).ravel():
        l1 = float(l1)

        def resid(t: float, l1: float = l1) -> float:
            l2 = math.exp(t)
            l3 = _ogden_lam3_np(l1, l2, mu, kappa, alpha)
            return lam_dW(l2, (l1, l2, l3))

        lo, hi = _bracket_log(resid, -0.5 * math.log(l1))
        l2 = math.exp(brentq(resid, lo, hi, xtol=1e-15, maxiter=200))
        l3 = _ogden_lam3_np(l1, l2, mu, kappa, alpha)
        lam = (l1, l2, l3)
        J = l1 * l2 * l3
        W = 2.0 * mu / alpha**2 * (J ** (-alpha / 3.0) * sum(v**alpha for v in lam) - 3.0)
        W += 0.5 * kappa * (J - 1.0) ** 2
        for key, val in zip(out, (lam_dW(l1, lam) / l1, l2, l3, W)):
            out[key].append(val)
    return {k: _scalar_or_array(v, stretch) for k, v in out.items()}
