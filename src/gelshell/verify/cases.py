"""The verification cases of ``gelshell verify``."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..bcs import Clamp, Displacement
from ..geometry.simple import rectangle
from ..loads import LineForce
from ..materials import Hydrogel, uniaxial_tension_hydrogel
from ..newton import NewtonOptions
from ..problem import solve_static
from ..shell.model import Section

__all__ = ["Check", "CASES", "case", "run_cases", "rectangle"]


@dataclass(frozen=True)
class Check:
    case: str
    quantity: str
    reference: float
    computed: float
    tolerance: float  # on the relative error

    @property
    def error(self) -> float:
        return abs(self.computed - self.reference) / abs(self.reference)

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.computed) and self.error <= self.tolerance)


def uniaxial_strip(fine: bool = False) -> list[Check]:
    """Hydrogel strip in homogeneous uniaxial plane-stress tension (stretch 1.6) against the
    semi-analytic solution (a scalar root for the lateral stretch, closed-form thickness
    stretch): force and lateral contraction within 1e-6 relative, on a jittered mesh."""
    L, W, t = 2.0, 0.5, 0.05
    mesh = rectangle(16 if fine else 8, 4 if fine else 2, L, W, jitter=0.2, seed=1)
    mat = Hydrogel(mu=1.0, chi=2.17, K=1e-3)
    stretch = 1.6
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "y"),
           Displacement.fixed("all", "z"), Displacement.prescribed("right", x=(stretch - 1) * L)]
    sol = solve_static(mesh, Section(t, mat), bcs, n_steps=3, options=NewtonOptions(rtol=1e-11))
    ref = uniaxial_tension_hydrogel(stretch, 1.0, mat.params())
    if not sol.path.completed:
        return [Check("uniaxial-strip", "force", ref["P11"] * W * t, np.nan, 1e-6)]
    x = mesh.points + sol.displacements()
    return [Check("uniaxial-strip", "force P", float(ref["P11"] * W * t),
                  float(sol.reaction("right")[0]), 1e-6),
            Check("uniaxial-strip", "lateral stretch", float(ref["lateral"]),
                  float(np.ptp(x[:, 1]) / W), 1e-6)]


def cantilever_shear(fine: bool = False) -> list[Check]:
    """Cantilever under end shear (Sze, Liu & Lo 2004, Finite Elem. Anal. Des. 40): L 10,
    b 1, h 0.1, E 1.2e6, nu 0, P 4: tip w 6.698, -u 3.286. Neo-Hookean with chi = 0 (nu = 0)
    and mu = E/2 equals the reference's linear material at these small strains."""
    L, b, h, E = 10.0, 1.0, 0.1, 1.2e6
    mesh = rectangle(64 if fine else 32, 2, L, b)
    sec = Section(h, Hydrogel(mu=E / 2, chi=0.0, K=0.0), n_gauss=4)
    sol = solve_static(mesh, sec, [Clamp("left")], [LineForce("right", (0, 0, 4.0 / b))],
                       n_steps=8, options=NewtonOptions(rtol=1e-9))
    if not sol.path.completed:
        return [Check("cantilever-shear", "tip w", 6.698, np.nan, 0.02)]
    u = sol.displacements()[mesh.vertex_sets["right"]].mean(axis=0)
    return [Check("cantilever-shear", "tip w", 6.698, float(u[2]), 0.02),
            Check("cantilever-shear", "tip -u", 3.286, float(-u[0]), 0.02)]


# name -> "module:function" in gelshell.verify; modules are imported on use, so each group
# of cases lives in its own module.
CASES: dict[str, str] = {
    "uniaxial-strip": "cases:uniaxial_strip",
    "cantilever-shear": "cases:cantilever_shear",
    "rollup": "nonlinear:rollup",
    "balloon": "nonlinear:balloon",
    "scordelis-lo": "obstacle:scordelis_lo",
    "pinched-hemisphere": "obstacle:pinched_hemisphere",
    "pinched-cylinder": "obstacle:pinched_cylinder",
    "phasefield-sphere": "fracture_cases:phasefield_sphere",
    "phasefield-profile": "fracture_cases:phasefield_profile",
    "phasefield-bounds": "fracture_cases:phasefield_bounds",
    "homogeneous-tension": "fracture_cases:homogeneous_tension",
    "notched-plate": "fracture_cases:notched_plate",
    "phasefield-profile-at1": "fracture_cases:phasefield_profile_at1",
    "homogeneous-tension-at1": "fracture_cases:homogeneous_tension_at1",
    "notched-plate-at1": "fracture_cases:notched_plate_at1",
}


def case(name: str) -> Callable[..., list[Check]]:
    """The function of case ``name`` (KeyError listing the known cases otherwise)."""
    import importlib

    if name not in CASES:
        raise KeyError(f"unknown verification case {name!r}; known: {', '.join(CASES)}")
    module, func = CASES[name].split(":")
    return getattr(importlib.import_module(f"gelshell.verify.{module}"), func)


def run_cases(names: list[str] | None = None, fine: bool = False,
              report: Callable[[Check, float], None] | None = None) -> list[Check]:
    """Run the named cases (all by default); ``report`` sees each check and the case time."""
    names = list(CASES) if not names else names
    fns = [case(n) for n in names]  # fail on an unknown name before running anything
    out: list[Check] = []
    for fn in fns:
        t0 = time.perf_counter()
        checks = fn(fine=fine)
        dt = time.perf_counter() - t0
        for c in checks:
            if report:
                report(c, dt)
        out.extend(checks)
    return out
