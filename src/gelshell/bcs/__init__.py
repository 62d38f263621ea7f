"""Boundary conditions on named sets, turned into one affine constraint map.

A boundary condition names a set of the mesh and says what it holds; each is one class in
one module of this package, which owns its TOML ``type``, keys, validation and its
constraints (the protocol and :func:`build_constraints`: :mod:`gelshell.bcs.base`):

* :class:`Displacement` (``fixed``, ``displacement``) — vertex displacement components on
  a vertex (or edge) set: fixed (0), prescribed at a value, and/or scaled by the load
  factor (displacement control).
* :class:`Symmetry` — an edge set on a symmetry plane (mirror slots, edge angle 0).
* :class:`Antisymmetry` — in-plane displacement zero on a plane, director free.
* :class:`Clamp` — vertices fixed, director held at the reference normal.
* :class:`Tie` — a slave surface glued to a master surface (:mod:`gelshell.tie`).
* :class:`RadialDisplacement` (``radial``) — a set moved by lam * amplitude along its
  radial unit vectors from an axis.
* :class:`HalfTurn` (``halfturn``) — a cut of 180-degree rotational symmetry; applied after
  all others; its vertex pairs share the phase field (:func:`tied_vertices`).
* :class:`Roller` — a frictionless planar support, n . u = 0 on a set.
* :class:`DisplacementField` (``field``) — per-vertex displacements read from a data file
  (on the mesh or interpolated from another mesh of the surface), scaled by the load factor.

A new condition: a module here with a :class:`BoundaryCondition` subclass (its
``config_keys`` register it for ``[[bc]] type = ...``), imported below, plus its test.
"""

from .base import (BC, BC_TYPES, BoundaryCondition, ConstraintContext, bc_from_config,
                   build_constraints, radial_directions, tied_vertices)
from .displacement import Displacement
from .planes import Antisymmetry, Clamp, Symmetry
from .tie import Tie
from .radial import RadialDisplacement
from .halfturn import HalfTurn
from .roller import Roller
from .field import DisplacementField

__all__ = ["Displacement", "Symmetry", "Clamp", "Antisymmetry", "Tie", "RadialDisplacement",
           "HalfTurn", "Roller", "DisplacementField", "BC", "BoundaryCondition", "BC_TYPES", "ConstraintContext",
           "bc_from_config", "build_constraints", "radial_directions",
           "tied_vertices"]
