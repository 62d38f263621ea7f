"""gelshell: phase-field fracture of thin, curved hydrogel shells at large deformation.

The names a script needs are importable from the package itself (see
docs/scripting.md for a whole example)::

    import gelshell as gs

    mesh = gs.generate("plate", size=0.05, refine_size=0.0125)   # or gs.read_mesh(path)
    gel = gs.Section(0.01, gs.Hydrogel(mu=1.0, chi=2.17, K=1e-3))
    model = gs.FractureModel(mesh, gel, gs.PhaseFieldParams(Gc=1e-3, l=0.025),
                             [gs.Displacement.fixed("bottom"),
                              gs.Displacement.prescribed("top", y=0.08)])
    result = gs.run_fracture(model, lam_end=1.0, n_steps=20)

Importing the package has no side effects: each name is imported on first use (PEP 562),
so ``import gelshell`` does not load gmsh, JAX or meshio.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

#: public name -> module that owns it
_EXPORTS = {
    # meshes
    "SurfaceMesh": "mesh", "MeshError": "mesh", "read_mesh": "io", "write_mesh": "io",
    "generate": "geometry", "join_meshes": "parts",
    # materials and sections
    "Hydrogel": "materials", "Ogden": "materials", "Section": "shell.model",
    "PhaseFieldParams": "phasefield",
    # boundary conditions and loads
    "Displacement": "bcs", "Symmetry": "bcs", "Antisymmetry": "bcs", "Clamp": "bcs",
    "Tie": "bcs", "RadialDisplacement": "bcs", "HalfTurn": "bcs", "Roller": "bcs",
    "PointForce": "loads", "LineForce": "loads", "Pressure": "loads",
    # solving
    "FractureModel": "fracture", "FractureOptions": "fracture", "run_fracture": "fracture",
    "FractureResult": "fracture", "FractureState": "fracture", "NewtonOptions": "newton",
    # configurations and runs
    "load_config": "config", "run_config": "run",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    """Import a public name from the module that owns it, on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gelshell' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
