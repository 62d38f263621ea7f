"""Calibrate the fracture energy Gc from a uniaxial tensile test of a gel strip.

Why: the designer measures a strip, the model needs Gc for a chosen length scale l. In a
homogeneous strip the split neo-Hookean phase-field model (docs/theory.md#hydrogel,
docs/theory.md#phase-field) has a
semi-analytic solution (:func:`gelshell.phasefield.homogeneous_uniaxial_tension`): at each
stretch lambda the uniform phase field is the fixed point

    p = 1 / (1 + 4 l (1 - K) H / Gc),   H = W+(lambda; g(p)),   g(p) = (1 - K) p^2 + K,

with the lateral and thickness stretches from S22 = S33 = 0 at that g(p), and the nominal
stress P11(lambda) rises, peaks and softens. The model's *fracture stretch* is the stretch
at peak nominal stress, lambda_c, and its strength the peak P_c (for a curve that ends
abruptly at fracture, the last and largest point is that peak).

Scaling (exact, used throughout): W scales with mu at a fixed ratio r = chi / mu, and p
depends on Gc and l only through the dimensionless group

    beta = Gc / (4 l (1 - K) mu),

so lambda_c = Lambda(beta; r, K) and P_c = mu Pi(beta; r, K). Calibration inverts these
monotone functions with a bracketing root solver (Brent on ln beta):

* ``by="stretch"`` (default): beta from Lambda(beta) = lambda_c (mu not needed);
* ``by="stress"``: beta from mu Pi(beta) = P_c;

then Gc = 4 l (1 - K) mu beta (Gc is proportional to l at a fixed test: choose l first).
mu, when not given, comes from the initial part of a measured curve: the points below
``slope_fraction`` of the peak stress are fitted by least squares with the model curve
itself, mu = sum P_i q_i / sum q_i^2 with q_i = P11(lambda_i) at mu = 1 and the same beta
(exact for model data, unlike a straight line, which would also see the neo-Hookean
stiffening and the early damage). Its small-strain slope is the Young modulus
E = mu (3 r + 2) / (r + 1).

The peak is located as the root of dP11/dlambda (central differences of the semi-analytic
solution, which is smooth to ~1e-13 there), bracketed on a geometric grid of strains.

Optional confirmation: :func:`confirm_with_strip` runs a tiny :class:`FractureModel` strip
(4 x 1 elements, as in tests/test_fracture.py) to the calibrated peak stretch and compares
its nominal stress with the semi-analytic peak.

Check that can fail (tests/test_calibrate.py): for chi = 0, K = 0 and a small peak strain,
the model is the 1D AT2 bar, whose peak is eps_c = sqrt(Gc / (6 l E)) and
P_c = (9/16) E eps_c, i.e. sigma_c = (3/16) sqrt(3 E Gc / ell) with ell = 2 l
(Tanne, Li, Bourdin, Marigo & Maurini 2018, J. Mech. Phys. Solids 110, AT2 model; their
ell is 2 l in the seed's normalisation Gc / (4 l) [(1 - p)^2 + 4 l^2 |grad p|^2]).
"""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.optimize import brentq

log = logging.getLogger(__name__)

__all__ = ["Calibration", "StripCheck", "calibrate_gc", "homogeneous_peak",
           "homogeneous_stress", "gc_from_beta", "beta_from_gc", "read_curve",
           "confirm_with_strip", "young_modulus", "SEED_CHI_OVER_MU"]

SEED_CHI_OVER_MU = 2.17  # seed examples: mu = 1, chi / mu = 2.17


def beta_from_gc(Gc: float, l: float, mu: float, K: float) -> float:
    """beta = Gc / (4 l (1 - K) mu), the one group through which Gc and l enter."""
    return Gc / (4.0 * l * (1.0 - K) * mu)


def gc_from_beta(beta: float, l: float, mu: float, K: float) -> float:
    """Gc = 4 l (1 - K) mu beta."""
    return 4.0 * l * (1.0 - K) * mu * beta


def young_modulus(mu: float, chi: float) -> float:
    """Small-strain Young modulus E = mu (3 chi + 2 mu) / (chi + mu) of the hydrogel (the
    initial slope of a uniaxial nominal stress-stretch curve)."""
    return mu * (3.0 * chi + 2.0 * mu) / (chi + mu)


def _unit_params(r: float, K: float) -> np.ndarray:
    return np.array([1.0, r, K], float)


def _stress_unit(stretch: float, r: float, K: float, beta: float) -> float:
    """P11 / mu of the homogeneous solution at one stretch (loading from 1, so the history
    is the current W+; valid because W+ grows monotonically along uniaxial loading)."""
    from .phasefield import homogeneous_uniaxial_tension

    # mu = 1 and 4 l (1 - K) = 1: Gc = beta
    return float(homogeneous_uniaxial_tension(float(stretch), _unit_params(r, K), beta,
                                              1.0 / (4.0 * (1.0 - K)))["P11"])


def homogeneous_stress(stretch: float | np.ndarray, mu: float, chi: float, K: float,
                       Gc: float, l: float) -> np.ndarray:
    """(k,) nominal stress P11 of the homogeneous strip at ascending stretches (k,)."""
    from .phasefield import homogeneous_uniaxial_tension

    out = homogeneous_uniaxial_tension(np.atleast_1d(np.asarray(stretch, float)),
                                       np.array([mu, chi, K], float), Gc, l)
    return np.asarray(out["P11"], float)


def _dstress_unit(s: float, r: float, K: float, beta: float) -> float:
    h = min(1e-6 * s, 0.1 * (s - 1.0))
    return (_stress_unit(s + h, r, K, beta) - _stress_unit(s - h, r, K, beta)) / (2.0 * h)


def _peak_unit(r: float, K: float, beta: float) -> tuple[float, float]:
    """(lambda_c, P_c / mu) for the group beta: bracket the maximum on a geometric grid of
    strains, then the root of dP/dlambda by Brent's method."""
    if not (math.isfinite(beta) and beta > 0):
        raise ValueError(f"beta must be finite and > 0, got {beta!r}")
    # the peak strain grows like sqrt(beta) (AT2: eps_c^2 = beta / (3 E / mu)); start the
    # grid two decades below that estimate so the first points are on the rising branch
    est = math.sqrt(beta / 3.0)
    e = max(1e-2 * est, 1e-9)
    prev2, prev = (0.0, 0.0), (e, _stress_unit(1.0 + e, r, K, beta))
    while True:
        e *= 1.2
        if e > 1e4:
            raise ValueError(f"no stress peak below stretch 1e4 for beta = {beta:g}")
        cur = (e, _stress_unit(1.0 + e, r, K, beta))
        if cur[1] < prev[1]:
            break
        prev2, prev = prev, cur
    lo, hi = 1.0 + max(prev2[0], 0.5 * prev[0]), 1.0 + cur[0]
    dlo, dhi = _dstress_unit(lo, r, K, beta), _dstress_unit(hi, r, K, beta)
    if not (dlo > 0 > dhi):  # pragma: no cover - the curve is unimodal
        raise RuntimeError(f"could not bracket the stress peak (beta = {beta:g})")
    s = brentq(lambda x: _dstress_unit(x, r, K, beta), lo, hi, xtol=1e-13, rtol=1e-15,
               maxiter=200)
    return float(s), _stress_unit(s, r, K, beta)


def homogeneous_peak(mu: float, chi: float, K: float, Gc: float, l: float
                     ) -> tuple[float, float]:
    """(stretch at peak nominal stress, peak nominal stress) of the homogeneous strip: the
    forward model that :func:`calibrate_gc` inverts."""
    lam, P = _peak_unit(chi / mu, K, beta_from_gc(Gc, l, mu, K))
    return lam, mu * P


def _solve_beta(f: Any, what: str, beta0: float = 0.1) -> float:
    """Root of the increasing function f(ln beta): expand a bracket by decades from beta0,
    then Brent on ln beta."""
    a = math.log(beta0)
    fa = f(a)
    step = math.log(10.0)
    b, fb = a, fa
    for _ in range(30):
        b = a + (step if fa < 0 else -step)
        fb = f(b)
        if (fa < 0) != (fb < 0):
            break
        a, fa = b, fb
    else:
        raise ValueError(f"calibration: no Gc reproduces the measured {what} "
                         f"(searched beta = Gc / (4 l (1 - K) mu) over 1e-30 .. 1e30)")
    lo, hi = min(a, b), max(a, b)
    return math.exp(brentq(f, lo, hi, xtol=1e-14, rtol=1e-15, maxiter=200))


@dataclass(frozen=True)
class StripCheck:
    """A strip simulation at the calibrated parameters: its nominal stress at the
    calibrated peak stretch against the semi-analytic peak."""

    stretch: float
    stress_simulated: float
    stress_model: float
    max_curve_error: float  # max |P_sim - P_model| / P_model_peak over the steps
    steps: int
    wall: float

    @property
    def error(self) -> float:
        return abs(self.stress_simulated - self.stress_model) / abs(self.stress_model)


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate_gc`. ``stretch_at_peak`` / ``peak_stress`` are the
    model's values at the calibrated parameters; ``measured_*`` what was given (None if
    not); ``beta`` = Gc / (4 l (1 - K) mu)."""

    Gc: float
    l: float
    mu: float
    chi: float
    K: float
    by: str
    beta: float
    stretch_at_peak: float
    peak_stress: float
    measured_stretch: float | None
    measured_stress: float | None
    mu_source: str          # "given" or "fitted to the initial curve (k points)"
    young_modulus: float
    strip: StripCheck | None = None

    @property
    def misfit(self) -> float | None:
        """Relative mismatch of the quantity *not* used for the calibration (the model's
        peak stress when calibrated by stretch, its peak stretch - 1 when by stress), or
        None when it was not measured. Large values mean the split neo-Hookean AT2 model
        cannot fit both with this l (change l, or accept the compromise)."""
        if self.by == "stretch" and self.measured_stress is not None:
            return (self.peak_stress - self.measured_stress) / self.measured_stress
        if self.by == "stress" and self.measured_stretch is not None:
            return ((self.stretch_at_peak - self.measured_stretch)
                    / (self.measured_stretch - 1.0))
        return None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["misfit"] = self.misfit
        return d


def _fit_mu(stretch: np.ndarray, stress: np.ndarray, r: float, K: float,
            beta: float) -> float:
    q = np.array([_stress_unit(s, r, K, beta) for s in stretch])
    return float(stress @ q / (q @ q))


def _curve_peak(stretch: np.ndarray, stress: np.ndarray) -> tuple[float, float, int]:
    """(stretch, stress, index) of the measured peak: the largest point, refined by the
    parabola through it and its neighbours when it is an interior point."""
    k = int(np.argmax(stress))
    if 0 < k < len(stress) - 1:
        x, y = stretch[k - 1:k + 2], stress[k - 1:k + 2]
        a, b, c = np.polyfit(x - x[1], y, 2)
        if a < 0:
            xv = -b / (2 * a)
            if x[0] - x[1] < xv < x[2] - x[1]:
                return float(x[1] + xv), float(c - b * b / (4 * a)), k
    return float(stretch[k]), float(stress[k]), k


def calibrate_gc(l: float, *, stretch: float | None = None, stress: float | None = None,
                 curve: tuple[Sequence[float], Sequence[float]] | None = None,
                 mu: float | None = None, chi: float | None = None,
                 chi_over_mu: float | None = None, K: float = 1e-3,
                 by: str | None = None, slope_fraction: float = 0.25) -> Calibration:
    """Gc for length scale ``l`` from a uniaxial tensile test (see the module docstring).

    Give the measured fracture point as ``stretch`` (stretch at peak nominal stress) and/or
    ``stress`` (peak nominal stress = peak force / reference cross-section), or a whole
    ``curve`` = (stretches (k,), nominal stresses (k,)) from which the peak (and mu, if not
    given) is taken. ``by`` chooses the condition that is inverted ("stretch", default
    when a stretch is known, or "stress"). Elasticity: ``mu`` and ``chi`` (absolute), or
    ``chi_over_mu`` (default 2.17, the seed's) when mu is fitted.
    """
    if not (l > 0 and math.isfinite(l)):
        raise ValueError(f"l must be finite and > 0, got {l!r}")
    if not 0.0 <= K < 1.0:
        raise ValueError(f"K must lie in [0, 1), got {K!r}")
    if chi is not None and chi_over_mu is not None:
        raise ValueError("give chi or chi_over_mu, not both")
    if chi is not None and mu is None:
        raise ValueError("chi given without mu: give chi_over_mu when mu is to be fitted")
    xs = ys = None
    if curve is not None:
        if stretch is not None or stress is not None:
            raise ValueError("give a curve or the measured stretch / stress, not both")
        xs = np.asarray(curve[0], float)
        ys = np.asarray(curve[1], float)
        if xs.shape != ys.shape or xs.ndim != 1 or len(xs) < 2:
            raise ValueError("curve: stretches and stresses must be 1D arrays of equal "
                             "length >= 2")
        if np.any(np.diff(xs) <= 0):
            raise ValueError("curve: stretches must increase strictly (a loading curve)")
        stretch, stress, _ = _curve_peak(xs, ys)
    if stretch is not None and not stretch > 1.0:
        raise ValueError(f"fracture stretch must be > 1, got {stretch!r}")
    if stress is not None and not stress > 0.0:
        raise ValueError(f"peak stress must be > 0, got {stress!r}")
    if by is None:
        by = "stretch" if stretch is not None else "stress"
    if by not in ("stretch", "stress"):
        raise ValueError(f"by must be 'stretch' or 'stress', got {by!r}")
    if by == "stretch" and stretch is None:
        raise ValueError("by='stretch' needs the measured fracture stretch (or a curve)")
    if by == "stress" and stress is None:
        raise ValueError("by='stress' needs the measured peak stress (or a curve)")
    if mu is not None and not mu > 0:
        raise ValueError(f"mu must be > 0, got {mu!r}")
    if mu is None and xs is None:
        raise ValueError("mu is needed (or give a force-stretch curve to fit it from its "
                         "initial part)")
    r = (chi / mu if chi is not None else  # type: ignore[operator]
         (chi_over_mu if chi_over_mu is not None else SEED_CHI_OVER_MU))
    if r < 0:
        raise ValueError(f"chi / mu must be >= 0, got {r!r}")

    window = None
    if mu is None:
        assert xs is not None and ys is not None and stress is not None
        sel = (xs > 1.0) & (xs < stretch) & (ys <= slope_fraction * stress)  # type: ignore[operator]
        if not sel.any():
            raise ValueError(f"curve: no point below {slope_fraction:g} x the peak stress "
                             f"to fit mu from (give mu, or a denser curve)")
        window = (xs[sel], ys[sel])

    def mu_of(beta: float) -> float:
        return mu if mu is not None else _fit_mu(window[0], window[1], r, K, beta)  # type: ignore[index]

    if by == "stretch":
        beta = _solve_beta(lambda t: _peak_unit(r, K, math.exp(t))[0] - stretch,
                           "fracture stretch")
    else:
        beta = _solve_beta(lambda t: (mu_of(math.exp(t)) * _peak_unit(r, K, math.exp(t))[1]
                                      - stress), "peak stress")
    mu_val = mu_of(beta)
    lam_c, P_c = _peak_unit(r, K, beta)
    src = "given" if mu is not None else \
        f"fitted to the initial curve ({len(window[0])} points)"  # type: ignore[index]
    cal = Calibration(Gc=gc_from_beta(beta, l, mu_val, K), l=float(l), mu=float(mu_val),
                      chi=float(r * mu_val), K=float(K), by=by, beta=beta,
                      stretch_at_peak=lam_c, peak_stress=mu_val * P_c,
                      measured_stretch=None if stretch is None else float(stretch),
                      measured_stress=None if stress is None else float(stress),
                      mu_source=src, young_modulus=young_modulus(mu_val, r * mu_val))
    log.info("calibrated Gc = %.6g (l = %g, mu = %.6g, beta = %.6g) by %s", cal.Gc, l,
             mu_val, beta, by)
    return cal


def read_curve(path: str | Path, length: float | None = None, area: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """(stretches, nominal stresses) from a CSV file with a header row.

    Accepted columns (case-insensitive; '#' lines are comments): ``stretch`` or ``strain``
    (engineering, stretch = 1 + strain) or ``displacement`` (needs the gauge ``length``);
    ``stress`` (nominal) or ``force`` (needs the reference cross-section ``area``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such curve file")
    with open(path, newline="") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    if len(rows) < 3:
        raise ValueError(f"{path}: needs a header and at least two data rows")
    head = [h.strip().lower() for h in rows[0]]
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:]], float)
    except ValueError as exc:
        raise ValueError(f"{path}: non-numeric data ({exc})") from None

    def col(name: str) -> np.ndarray | None:
        return data[:, head.index(name)] if name in head else None

    if (s := col("stretch")) is not None:
        x = s
    elif (e := col("strain")) is not None:
        x = 1.0 + e
    elif (d := col("displacement")) is not None:
        if not length:
            raise ValueError(f"{path}: a displacement column needs the gauge length")
        x = 1.0 + d / length
    else:
        raise ValueError(f"{path}: needs a 'stretch', 'strain' or 'displacement' column, "
                         f"got {rows[0]}")
    if (p := col("stress")) is not None:
        y = p
    elif (f := col("force")) is not None:
        if not area:
            raise ValueError(f"{path}: a force column needs the cross-section area")
        y = f / area
    else:
        raise ValueError(f"{path}: needs a 'stress' or 'force' column, got {rows[0]}")
    return x, y


def confirm_with_strip(cal: Calibration, nx: int = 4, ny: int = 1, steps: int = 8,
                       length: float = 2.0, width: float = 0.5, thickness: float = 0.05
                       ) -> StripCheck:
    """Run a :class:`~gelshell.fracture.FractureModel` strip (nx x ny elements, left end
    held in x, right end pulled) to the calibrated peak stretch and compare its nominal
    stress (reaction / (width thickness)) with the semi-analytic model at every step."""
    import time

    from .bcs import Displacement
    from .fracture import FractureModel, FractureOptions, run_fracture
    from .materials import Hydrogel
    from .newton import NewtonOptions
    from .phasefield import PhaseFieldParams
    from .shell.model import Section
    from .geometry.simple import rectangle

    t0 = time.perf_counter()
    s_end = cal.stretch_at_peak
    mesh = rectangle(nx, ny, length, width)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"),
           Displacement.prescribed("right", x=(s_end - 1.0) * length)]
    model = FractureModel(mesh, Section(thickness, Hydrogel(cal.mu, cal.chi, cal.K)),
                          PhaseFieldParams(cal.Gc, cal.l), bcs)
    opts = FractureOptions(newton=NewtonOptions(rtol=1e-11), tol_p=1e-9, tol_r=1e-9,
                           dlam_max=1.0 / steps)
    res = run_fracture(model, 1.0, n_steps=steps, options=opts)
    if not res.completed:
        raise RuntimeError(f"strip confirmation did not complete: {res.reason}")
    s = 1.0 + (s_end - 1.0) * res.column("lam")
    P = res.column("force") / (width * thickness)
    ref = homogeneous_stress(s, cal.mu, cal.chi, cal.K, cal.Gc, cal.l)
    return StripCheck(stretch=float(s[-1]), stress_simulated=float(P[-1]),
                      stress_model=cal.peak_stress,
                      max_curve_error=float(np.max(np.abs(P - ref)) / cal.peak_stress),
                      steps=len(res.history) - 1, wall=time.perf_counter() - t0)
