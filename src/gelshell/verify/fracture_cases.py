"""Verification cases of the graph phase field and the staggered fracture solver (issue 4).

References are closed forms of seed eq. 4 (docs/theory.md#closed-form-checks),
the semi-analytic homogeneous
solution of the split model (:func:`gelshell.phasefield.homogeneous_uniaxial_tension`) and,
for the notched plate, Griffith's energy balance (the running crack dissipates Gc t per
unit length) and the geometry (a mode-I crack runs straight from the notch tip). Measured
numbers and the commands behind them: docs/phasefield.md.
"""

from __future__ import annotations

import numpy as np

from ..bcs import Displacement
from ..fracture import FractureModel, FractureOptions, FractureResult, run_fracture
from ..materials import Hydrogel
from ..mesh import SurfaceMesh
from ..newton import NewtonOptions
from ..phasefield import (PhaseField, PhaseFieldParams, at1_threshold,
                          homogeneous_phase_field, homogeneous_uniaxial_tension)
from ..shell.model import Section
from ..geometry.simple import rectangle
from .cases import Check

__all__ = ["phasefield_sphere", "phasefield_profile", "phasefield_bounds",
           "homogeneous_tension", "notched_plate_model", "notched_plate_checks",
           "notched_plate", "icosphere", "NOTCH", "at1_profile", "phasefield_profile_at1",
           "homogeneous_tension_at1", "notched_plate_at1", "notched_plate_energy",
           "bound_violation", "at1_tip_cap"]


# ----------------------------------------------------------------------------- meshes
def icosphere(level: int = 3, bumps: float = 0.15, seed: int = 0) -> SurfaceMesh:
    """Subdivided icosahedron (outward normals) with random radial bumps of relative
    amplitude ``bumps``: a closed, curved, irregular surface."""
    t = (1.0 + 5 ** 0.5) / 2.0
    p = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    pts = list(p / np.linalg.norm(p, axis=1, keepdims=True))
    for _ in range(level):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = pts[a] + pts[b]
                pts.append(m / np.linalg.norm(m))
                cache[key] = len(pts) - 1
            return cache[key]

        new = []
        for a, b, c in f.tolist():
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = np.array(new)
    x = np.array(pts)
    rng = np.random.default_rng(seed)
    return SurfaceMesh(x * rng.uniform(1 - bumps, 1 + bumps, (len(x), 1)), f)


def _strip(h: float, half_length: float, width: float, jitter: float, seed: int
           ) -> SurfaceMesh:
    """[-L, L] x [0, w] with spacing h and a straight vertex column "crack" at x = 0
    (the other vertices jittered by up to ``jitter`` h, boundary ones along the boundary)."""
    nx, ny = int(round(2 * half_length / h)), max(2, int(round(width / h)))
    x, y = np.meshgrid(np.linspace(-half_length, half_length, nx + 1),
                       np.linspace(0, width, ny + 1), indexing="ij")
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    rng = np.random.default_rng(seed)
    mx = (np.abs(x) < half_length).ravel() & (np.abs(x) > 1e-12 * half_length).ravel()
    my = ((y > 0) & (y < width)).ravel()
    p[mx, 0] += rng.uniform(-jitter, jitter, int(mx.sum())) * 2 * half_length / nx
    p[my, 1] += rng.uniform(-jitter, jitter, int(my.sum())) * width / ny
    idx = np.arange(len(p)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return SurfaceMesh(p, tri, vertex_sets={"crack": idx[nx // 2, :]})


# ----------------------------------------------------------------------------- phase field
def phasefield_sphere(fine: bool = False) -> list[Check]:
    """Uniform history on a closed, bumpy sphere: p = 1/(1 + 4 l (1-K) H/Gc) to round-off
    (seed eq. 4: the Laplacian term vanishes on constants), both Laplacians."""
    mesh = icosphere(4 if fine else 3)
    Gc, l, K, H = 0.3, 0.1, 1e-3, 7.5
    ref = float(homogeneous_phase_field(H, Gc, l, K))
    out = []
    for kind in ("intrinsic", "cotangent"):
        p = PhaseField(mesh, Gc, l, K, 0.02, laplacian=kind).solve(
            np.full(mesh.n_vertices, H))
        worst = float(p[np.argmax(np.abs(p - ref))])
        out.append(Check("phasefield-sphere", f"p ({kind})", ref, worst, 1e-13))
    return out


def phasefield_profile(fine: bool = False) -> list[Check]:
    """Fully broken straight line (p = 0 on a vertex column) across a jittered strip,
    intrinsic Laplacian: p = 1 - exp(-|x|/(2l)) within 1 % (max norm) at h = l/4 (shown as
    1 + error against 1), second-order convergence from l/4 to l/8, and crack energy
    Gc x length x t within 2 %."""
    l, Gc, t, w = 0.1, 1.3, 0.05, 0.5
    errs, gam = [], []
    for h in (l / 4, l / 8) if not fine else (l / 4, l / 8, l / 16):
        mesh = _strip(h, 20 * l, w, 0.25, 7)
        pf = PhaseField(mesh, Gc, l, 1e-3, t, precrack=mesh.vertex_sets["crack"])
        p = pf.solve(np.zeros(mesh.n_vertices))
        exact = 1.0 - np.exp(-np.abs(mesh.points[:, 0]) / (2 * l))
        errs.append(float(np.abs(p - exact).max()))
        gam.append(pf.crack_energy(p))
    order = float(np.log2(errs[0] / errs[1]))
    return [Check("phasefield-profile", "1 + max|p - p_ex|", 1.0, 1.0 + errs[0], 0.01),
            Check("phasefield-profile", "order l/4 -> l/8", 2.0, order, 0.25),
            Check("phasefield-profile", "crack energy", Gc * w * t, gam[0], 0.02)]


def phasefield_bounds(fine: bool = False) -> list[Check]:
    """Discrete maximum principle on a mesh of flat obtuse triangles (apex 157 deg, all
    horizontal edges with negative cotangent weights): with the intrinsic-Delaunay
    Laplacian p stays in [0, 1] (max p and 1 - min p shown clipped at 1). The plain
    cotangent Laplacian gives max p = 1.0089 on this mesh (tests/test_phasefield.py)."""
    nx, ny, ratio = 16, 40, 0.1
    pts, idx = [], np.zeros((ny + 1, nx + 1), np.int64)
    for j in range(ny + 1):
        for i in range(nx + 1):
            idx[j, i] = len(pts)
            pts.append([i + 0.5 * (j % 2), j * ratio, 0.0])
    tri = []
    for j in range(ny):
        for i in range(nx):
            if j % 2 == 0:
                tri += [[idx[j, i], idx[j, i + 1], idx[j + 1, i]],
                        [idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]]]
            else:
                tri += [[idx[j, i], idx[j + 1, i + 1], idx[j + 1, i]],
                        [idx[j, i], idx[j, i + 1], idx[j + 1, i + 1]]]
    mesh = SurfaceMesh(np.array(pts), np.array(tri))
    H = np.zeros(mesh.n_vertices)
    H[idx[:, 3]] = 50.0
    pf = PhaseField(mesh, 1.0, 0.5, 1e-3, 1.0, laplacian="intrinsic", precrack=idx[:, 8])
    p = pf.solve(H)
    return [Check("phasefield-bounds", "max(p, 1)", 1.0, max(float(p.max()), 1.0), 1e-14),
            Check("phasefield-bounds", "max(1 - min p, 1)", 1.0,
                  max(1.0 - float(p.min()), 1.0), 1e-14)]


# ----------------------------------------------------------------------------- coupled
def homogeneous_tension(fine: bool = False) -> list[Check]:
    """Uniaxial tension of a hydrogel strip (mu 1, chi 2.17, K 1e-3, Gc 0.15, l 0.1) to
    stretch 1.4, past the stress peak, on a jittered mesh: every staggered step equals the
    semi-analytic homogeneous solution of the split model (max error / peak stress), and
    the sampled peak stress is within 1 % of the semi-analytic peak."""
    smax = 1.4
    _, (res,), mat, fp, W, t = _homogeneous_strip(fine, "AT2", smax)
    dense = homogeneous_uniaxial_tension(np.linspace(1.0, smax, 2001), mat.params(),
                                         fp.Gc, fp.l)
    peak = float(dense["P11"].max())
    if not res.completed:
        return [Check("homogeneous-tension", "peak stress", peak, np.nan, 0.01)]
    s = 1.0 + (smax - 1.0) * res.column("lam")
    P = res.column("force") / (W * t)
    ref = homogeneous_uniaxial_tension(s, mat.params(), fp.Gc, fp.l)
    err = float(np.abs(P - ref["P11"]).max() / peak)
    return [Check("homogeneous-tension", "1 + max|P - P_ref|", 1.0, 1.0 + err, 1e-6),
            Check("homogeneous-tension", "peak stress", peak, float(P.max()), 0.01)]


def at1_profile(x: np.ndarray, l: float) -> np.ndarray:
    """AT1's profile across a fully broken line at x = 0: 1 - p = (1 - |x|/D)^2 for
    |x| <= D = 2 ell = 4 l, p = 1 beyond (the minimiser of Gc/(c_w ell) int(d + ell^2 d'^2)
    with d(0) = 1, c_w = 8/3, ell = 2 l; its energy is Gc per unit crack length)."""
    D = 4.0 * l
    r = np.abs(np.asarray(x, float))
    return np.where(r < D, 1.0 - (1.0 - r / D) ** 2, 1.0)


def at1_tip_cap(l: float, root_radius: float = 0.0) -> float:
    """AT1's radial profile (:func:`at1_profile` in the distance r from the crack's start)
    integrated over the material behind the start, per Gc and thickness: the "tip cap" a
    crack starting at a notch adds to Gc x length. Behind a slit's tip (``root_radius`` 0)
    that material is the half disc r < D = 4 l: pi l / 2. Behind the apex of a U-notch's
    semicircular root of radius R >= D only the sliver between the root circle and the
    tangent at the apex is material: at distance r the angle outside the root is
    pi - 2 arccos(r / (2 R)), so the cap is the integral of that. The profile is an
    admissible field, so this bounds the cap of the minimiser from above (the 2D minimiser
    spends less: docs/phasefield.md#6-at1-an-elastic-threshold)."""
    from scipy.integrate import quad

    D, ell = 4.0 * l, 2.0 * l
    R = float(root_radius)
    if not (R == 0.0 or R >= D):
        raise ValueError(f"root_radius must be 0 (a slit) or >= D = 4 l = {D}, got {R}")

    def density(r: float) -> float:  # AT1 density of the profile, per Gc: 3/(4 ell) (1-r/D)^2
        return 0.75 / ell * (1.0 - r / D) ** 2

    if R == 0.0:
        return float(quad(lambda r: np.pi * r * density(r), 0.0, D)[0])
    return float(quad(lambda r: (np.pi - 2.0 * np.arccos(r / (2.0 * R))) * r * density(r),
                      0.0, D)[0])


def bound_violation(res: FractureResult, mask: np.ndarray | None = None) -> float:
    """The largest violation of 0 <= p <= 1 and of p_k <= p_k-1 over the recorded states of
    a run (at the vertices ``mask`` (n,), all by default): 0.0 when AT1's bounds hold
    exactly in every step."""
    worst = 0.0
    prev = None
    for st in res.states:
        p = st.p if mask is None else st.p[mask]
        worst = max(worst, float(np.max(-p, initial=0.0)), float(np.max(p - 1.0, initial=0.0)))
        if prev is not None:
            worst = max(worst, float(np.max(p - prev, initial=0.0)))
        prev = p
    return worst


def phasefield_profile_at1(fine: bool = False) -> list[Check]:
    """AT1 across a fully broken straight line (p = 0 on a vertex column) of a jittered
    strip, intrinsic Laplacian, h = l/4 (--fine: l/8): the closed form :func:`at1_profile`
    within 1 % (max norm), the support's edge (the farthest vertex with p < 1) within one
    mesh size of D = 4 l, and the crack energy Gc x length x t within 2 %."""
    l, Gc, t, w = 0.1, 1.3, 0.05, 0.5
    h = l / 8 if fine else l / 4
    mesh = _strip(h, 20 * l, w, 0.25, 7)
    pf = PhaseField(mesh, Gc, l, 1e-3, t, precrack=mesh.vertex_sets["crack"], model="AT1")
    p = pf.solve(np.zeros(mesh.n_vertices))
    x = np.abs(mesh.points[:, 0])
    err = float(np.abs(p - at1_profile(x, l)).max())
    edge = float(x[p < 1.0].max())
    return [Check("phasefield-profile-at1", "1 + max|p - p_ex|", 1.0, 1.0 + err, 0.01),
            Check("phasefield-profile-at1", "support edge", 4 * l, edge, h / (4 * l)),
            Check("phasefield-profile-at1", "crack energy", Gc * w * t, pf.crack_energy(p),
                  0.02)]


def _homogeneous_strip(fine: bool, model: str, smax: float,
                       legs: tuple[tuple[float, float], ...] = ((1.0, 0.1),),
                       scheme: str = "staggered", irreversibility: str = "history"
                       ) -> tuple[FractureModel, list[FractureResult], Hydrogel,
                                  PhaseFieldParams, float, float]:
    """The strip of :func:`homogeneous_tension` (2 x 0.5 x 0.05, jittered) pulled to
    stretch ``smax`` in ``legs`` (lam_end, dlam_max) run one after the other (each from
    the last state of the previous), tight tolerances, by ``scheme``, AT1 vertices with
    ``irreversibility``; (model, results, material, params, W, t)."""
    L, W, t = 2.0, 0.5, 0.05
    mat, fp = Hydrogel(1.0, 2.17, 1e-3), PhaseFieldParams(0.15, 0.1, model)
    mesh = rectangle(16 if fine else 8, 4 if fine else 2, L, W, jitter=0.3, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"), Displacement.prescribed("right", x=(smax - 1) * L)]
    model_ = FractureModel(mesh, Section(t, mat), fp, bcs, irreversibility=irreversibility)
    out: list[FractureResult] = []
    state = None
    for lam_end, dlam_max in legs:
        # past the peak the homogeneous branch is a solution but an unstable one (the bar
        # localises it); the check is that the equations are solved on it, so the
        # monolithic scheme's stability test, which would cut those increments
        # (docs/phasefield.md#which-equilibrium), is off
        opts = FractureOptions(newton=NewtonOptions(rtol=1e-11), tol_p=1e-9, tol_r=1e-9,
                               dlam_max=dlam_max, scheme=scheme, stable_only=False)
        out.append(run_fracture(model_, lam_end, n_steps=8, options=opts, state=state))
        state = out[-1].state
        if not out[-1].completed:
            break
    return model_, out, mat, fp, W, t


def homogeneous_tension_at1(fine: bool = False, scheme: str = "staggered",
                            irreversibility: str = "history") -> list[Check]:
    """Uniaxial tension of the :func:`homogeneous_tension` strip with AT1 (Gc 0.15, l 0.1)
    to stretch 1.385, past the elastic limit (W+ = H_c = 3 Gc/(32 l (1-K)) at stretch
    1.3830, where the stress peaks): p = 1 exactly at every vertex in every step below the
    limit and p < 1 beyond it, every step equal to the semi-analytic homogeneous solution
    (max error / peak stress), the sampled peak stress within 1 % of the semi-analytic one,
    and the bounds 0 <= p <= 1, p non-increasing, exactly (shown as 1 + violation).
    ``scheme`` "monolithic": the same by Newton on (u, p) with the bounds as an active set.
    ``irreversibility`` "bound": the same problem (W+ only grows here)."""
    from scipy.optimize import brentq

    smax = 1.385
    # elastic up to stretch 1.37 in eight steps, then increments of 1e-3 in stretch so
    # that the kinked peak is sampled; the homogeneous softening state is unstable in a
    # bar this long (L = 5 ell) and the jittered mesh localises it at stretch 1.3854
    model, legs, mat, fp, W, t = _homogeneous_strip(fine, "AT1", smax,
                                                    ((0.96, 0.24), (1.0, 0.0025)), scheme,
                                                    irreversibility)
    Hc = at1_threshold(fp.Gc, fp.l, mat.K)
    s_c = brentq(lambda s: float(homogeneous_uniaxial_tension(s, mat.params(), fp.Gc, fp.l,
                                                              model="AT1")["Wplus"]) - Hc,
                 1.0 + 1e-9, smax)
    peak = float(homogeneous_uniaxial_tension(s_c, mat.params(), fp.Gc, fp.l,
                                              model="AT1")["P11"])
    name = "homogeneous-tension-at1" + ("" if scheme == "staggered" else f" ({scheme})")
    if not all(r.completed for r in legs) or len(legs) < 2:
        return [Check(name, "peak stress", peak, np.nan, 0.01)]
    history = legs[0].history + legs[1].history[1:]
    states = legs[0].states + legs[1].states[1:]
    s = 1.0 + (smax - 1.0) * np.array([r.lam for r in history])
    P = np.array([r.force for r in history]) / (W * t)
    ref = homogeneous_uniaxial_tension(s, mat.params(), fp.Gc, fp.l, model="AT1")
    err = float(np.abs(P - ref["P11"]).max() / peak)
    below = s <= s_c
    intact = all(bool(np.all(st.p == 1.0)) for st, b in zip(states, below) if b)
    damaged = all(bool(np.all(st.p < 1.0)) for st, b in zip(states, below) if not b)
    viol = max(bound_violation(r) for r in legs)
    viol = max(viol, float(np.max(legs[1].states[0].p - legs[0].state.p)))
    out = [Check(name, "1 + max|P - P_ref|", 1.0, 1.0 + err, 1e-6),
           Check(name, "peak stress", peak, float(P.max()), 0.01),
           Check(name, "p == 1 up to s_c, < 1 beyond", 1.0, float(intact and damaged), 0.0),
           Check(name, "1 + bound violation", 1.0, 1.0 + viol, 0.0)]
    if scheme == "monolithic":  # every increment by Newton on (u, p), no fallback
        out.append(Check(name, "1 + staggered iterations", 1.0,
                         1.0 + sum(r.stagger_iterations for r in legs), 0.0))
    return out


#: The notched plate of the verification and the benchmark (nondimensional): plate W x H,
#: edge slit of length a on the mid line, thickness t, hydrogel mu 1, chi 2.17, K 1e-3,
#: Gc and l, bottom edge held, top edge moved by ``delta`` lam in y (x held: grips), all
#: vertices held in z (a membrane problem in tension).
NOTCH = dict(width=1.0, height=1.0, a=0.5, t=0.01, Gc=0.01, l=0.05, delta=0.12)


def notched_plate_model(h_ratio: float = 2.0, l: float | None = None,
                        laplacian: str = "intrinsic", model: str = "AT2",
                        precrack: bool = False, irreversibility: str = "history",
                        **overrides: float) -> tuple[FractureModel, dict[str, float]]:
    """The notched plate (:data:`NOTCH`) with element size l / h_ratio in a band of
    half-width 3 l around the ligament (gmsh, slit=True) and size 2 l elsewhere, phase-field
    ``model`` "AT2" or "AT1"; ``notch_width`` (an override, in units of l; default 0, the
    slit) > 0 for a U-notch of that width with a semicircular root whose apex is the tip;
    ``precrack`` True: no slit, the notch is a phase-field pre-crack (p = 0 on its line);
    ``irreversibility`` as for :class:`FractureModel`. Returns the model and the parameters used."""
    from ..geometry.plate import notched_plate as plate_mesh

    prm = dict(NOTCH)
    prm.update(overrides)
    if l is not None:
        prm["l"] = l
    prm["h"] = prm["l"] / h_ratio
    prm.setdefault("notch_width", 0.0)
    mesh = plate_mesh(prm["width"], prm["height"], prm["a"], size=2 * prm["l"],
                      refine_size=prm["h"], refine_width=3 * prm["l"], slit=not precrack,
                      notch_width=prm["notch_width"] * prm["l"])
    vs = dict(mesh.vertex_sets)
    vs["all"] = np.arange(mesh.n_vertices)
    mesh = mesh.replace(vertex_sets=vs)
    bcs = [Displacement.fixed("bottom", "xy"), Displacement.fixed("all", "z"),
           Displacement.fixed("top", "x"), Displacement.prescribed("top", y=prm["delta"])]
    model = FractureModel(mesh, Section(prm["t"], Hydrogel(1.0, 2.17, 1e-3)),
                          PhaseFieldParams(prm["Gc"], prm["l"], model), bcs,
                          laplacian=laplacian, precrack=("notch",) if precrack else (),
                          separate=("bottom", "top"), irreversibility=irreversibility)
    return model, prm


def notched_plate_checks(model: FractureModel, res: FractureResult,
                         prm: dict[str, float], name: str = "notched-plate") -> list[Check]:
    """Straight crack, start at the notch, through the ligament, Griffith energy per unit
    length of the running crack (see :func:`notched_plate`)."""
    W, Hh, a, l = prm["width"], prm["height"], prm["a"], prm["l"]
    x = model.mesh.points
    p = res.state.p
    cracked = (p < 0.05) & (x[:, 0] > a)
    if not res.broken or res.initiation is None or not cracked.any():
        return [Check(name, "broken", 1.0, np.nan, 0.0)]
    dev = float(np.abs(x[cracked, 1] - Hh / 2).max())
    e = model.phasefield.vertex_crack_energy(p)  # per-vertex share of Gamma
    x0, x1 = a + 4 * l, W - 2 * l
    band = (np.abs(x[:, 1] - Hh / 2) < 6 * l) & (x[:, 0] >= x0) & (x[:, 0] < x1)
    per_length = float(e[band].sum() / (x1 - x0))
    return [Check(name, "1 + max|y - H/2|", 1.0, 1.0 + dev / Hh, l / Hh),
            Check(name, "initiation x", a, float(res.initiation.point[0]), 3 * l / a),
            Check(name, "crack tip x", W, float(x[cracked, 0].max()), l / W),
            Check(name, "Gamma / length", prm["Gc"] * prm["t"], per_length, 0.10)]


def notched_plate(fine: bool = False) -> list[Check]:
    """Single-edge-notched hydrogel plate in tension (1 x 1, slit 0.5, l 0.05, h = l/2;
    --fine: h = l/4): the crack starts at the notch (within 3 l of the tip), runs straight
    (within l of the mid line) through the ligament until the plate is separated, and the
    running crack dissipates Gc t per unit length within 10 % (energy in a 6 l band,
    interior of the ligament). The total dissipated energy and the peak force under
    refinement are measured by benchmarks/notched_plate.py (docs/phasefield.md)."""
    model, prm = notched_plate_model(4.0 if fine else 2.0)
    res = run_fracture(model, 1.0, n_steps=10, options=FractureOptions(dlam_max=0.1))
    return notched_plate_checks(model, res, prm)


def notched_plate_energy(model: FractureModel, res: FractureResult,
                         prm: dict[str, float]) -> dict[str, float]:
    """Where the notched plate's final crack energy lies, in units of Gc t b: within 6 l of
    the mid line over the ligament (x >= a: the crack), behind the slit tip (x < a), and
    further than 6 l from the mid line ("far"; they sum to Gamma), of which "bulk" is
    the part more than 6 l from the far edge too (where the crack cuts the free edge its
    band widens to ~6 l: that tail is crack, not diffuse damage)."""
    x, l = model.mesh.points, prm["l"]
    e = model.phasefield.vertex_crack_energy(res.state.p)
    near = np.abs(x[:, 1] - prm["height"] / 2) < 6 * l
    inner = x[:, 0] < prm["width"] - 6 * l
    unit = prm["Gc"] * prm["t"] * (prm["width"] - prm["a"])
    return {"ligament": float(e[near & (x[:, 0] >= prm["a"])].sum() / unit),
            "behind_tip": float(e[near & (x[:, 0] < prm["a"])].sum() / unit),
            "far": float(e[~near].sum() / unit),
            "bulk": float(e[~near & inner].sum() / unit)}


def notched_plate_at1(fine: bool = False, notch_width: float = 8.0,
                      irreversibility: str = "bound") -> list[Check]:
    """The notched plate of :func:`notched_plate` with AT1 (b/l = 10, h = l/2; --fine:
    l/4), a U-notch of width 2 D = 8 l by default (semicircular root, apex at the slit's
    tip; ``notch_width`` in units of l, 0 for the slit) and the variational
    irreversibility, the bound p <= p_prev alone (``irreversibility="bound"``,
    :data:`gelshell.phasefield.IRREVERSIBILITY`): the crack starts at the notch, runs
    straight to the far edge (:func:`notched_plate_checks` without its AT2 energy check),
    no diffuse damage (the crack energy further than 6 l from the crack line and from the
    far edge below 1 % of Gc t b, :func:`notched_plate_energy`: AT1 is elastic below its
    threshold), the dissipated energy within 10 % of Gc t b (the issue's criterion) and
    the bounds 0 <= p <= 1, p non-increasing, in every step (shown as 1 + violation).
    Why the U-notch: behind a slit's tip the damage band wraps round the crack's start in
    material (16 % of Gc t b at b/l = 10); a root of radius D leaves almost none there.
    Why "bound": with the history field the band along the ligament is driven by the
    largest past W+ and is wider (1.17 / 1.13 / 1.12 Gc t b at h = l/2 / l/4 / l/8, against
    1.10 / 1.08 / 1.06; docs/phasefield.md#6-at1-an-elastic-threshold, 6.9)."""
    h_ratio = 4.0 if fine else 2.0
    model, prm = notched_plate_model(h_ratio, model="AT1", notch_width=notch_width,
                                     irreversibility=irreversibility)
    res = run_fracture(model, 1.0, n_steps=10, options=FractureOptions(dlam_max=0.1))
    name = "notched-plate-at1"
    out = [c for c in notched_plate_checks(model, res, prm, name=name)
           if c.quantity != "Gamma / length"]
    if not res.broken:
        return out
    b = prm["width"] - prm["a"]
    split = notched_plate_energy(model, res, prm)
    out += [Check(name, "1 + bulk energy / (Gc t b)", 1.0, 1.0 + split["bulk"], 0.01),
            Check(name, "dissipated vs Gc t b", prm["Gc"] * prm["t"] * b, res.dissipated,
                  0.10),
            Check(name, "1 + bound violation", 1.0, 1.0 + bound_violation(res), 0.0)]
    return out
