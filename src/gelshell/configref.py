"""The configuration reference: what each key of a configuration means, in which unit.

The keys and their defaults are not listed here: they are walked from the schema itself
(:func:`gelshell.config.schema_keys`), and this module only adds one line of meaning and a
unit per key (:data:`MEANINGS`). Two things are made of it:

* the reference tables of docs/config.md (:func:`reference_markdown`, written between its
  ``<!-- reference -->`` markers by ``python -m gelshell.configref docs/config.md``);
  tests/test_config_docs.py checks the file is what this module writes, so the document
  cannot drift from the schema: a key added to a class without a meaning here fails that
  test (and :func:`reference_markdown` names it);
* the comments of ``gelshell examples --show NAME`` (:func:`annotate_toml`), which add the
  meaning of every key that has no comment of its own.

Units: gelshell has no unit system; lengths are those of the mesh (the built-in devices use
the seed's: capsule radius R = 1, heart and sensor in mm-like units with l = 1), stresses
and moduli those of ``mu`` (so a force is stress x length^2, Gc stress x length). "-"
means dimensionless.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from .config import REQUIRED, SchemaKey, schema_keys, toml_value

__all__ = ["MEANINGS", "TABLES", "reference_markdown", "annotate_toml", "update_file"]

_CAPSULE = {
    "radius": ("length", "sphere radius R"),
    "hole_radius": ("-", "hole rim radius as the ratio r / R (0 < r/R < 0.2)"),
    "n_holes": ("-", "holes on the full sphere: 8, 24 or 48"),
    "size": ("length", "global element size (default: the seed's count for the model)"),
    "hole_size": ("length", "element size at the hole rims (default size / 2)"),
    "refine_distance": ("length", "distance from a rim within which hole_size holds "
                                  "(default r)"),
    "load_cap": ("rad", "polar angle of the `top` / `bottom` caps where the plates act"),
}
_SENSOR = {
    "length": ("length", "sensor arc length along the parallel through its centre"),
    "width": ("length", "sensor arc length along the meridian"),
    "corner_radius": ("length", "corner fillet radius (0: sharp corners)"),
    "polar": ("rad", "polar angle of the centre (none: midway between midline and base)"),
    "azimuth": ("rad", "azimuth of the centre"),
    "rotation": ("rad", "turn of the patch; positive turns its length towards the base"),
    "clearance": ("length", "minimum arc length to the fixed region and the base"),
}
_HEART = {
    "vessel_radius": ("length", "radius of the great-vessel tube (none: the built-in)"),
    "vessel_length": ("length", "length of the great-vessel tube (none: the built-in)"),
    "margin": ("length", "how far beyond the sensor footprint the refinement reaches"),
}

_SET_COMMON = {
    "name": ("", "the set's name (not one the mesh already has); conditions, loads and "
                 "later [[set]] tables use it"),
    "on": ("", "the kind of set made: \"vertices\", \"edges\" or \"triangles\""),
}
_SET_GEOM = {**_SET_COMMON,
             "boundary": ("", "keep only what lies on the mesh boundary (boundary vertices / "
                              "boundary edges)")}
_SET_OPS = {"of": ("", "the sets combined, by name: the mesh's own or those defined "
                       "above (another kind is converted)")}

#: table -> key -> (unit, meaning); tables as in :class:`gelshell.config.SchemaKey`
MEANINGS: dict[str, dict[str, tuple[str, str]]] = {
    "": {"name": ("", "run name: names the results folder (letters, digits, _ . + -); "
                      "default: the file's name without .toml"),
         "description": ("", "one line saying what the run is")},
    "geometry": {
        "device": ("", "a built-in device (`gelshell mesh --list`, parameters below); "
                       "exactly one of device and file"),
        "file": ("", "a mesh file (.msh, .inp, .vtu, .vtk, .stl, .obj, .ply), relative "
                     "to the TOML file's folder; see [Your own mesh](#your-own-mesh)"),
        "params": ("", "the device generator's parameters (device only), e.g. "
                       "`{ size = 0.05 }`"),
        "unit": ("", "the mesh file's length unit (m, mm, um, ...): the mesh is scaled to "
                     "[units] length; see [Units](#units)"),
        "offset": ("length", "which face of the wall the mesh is: \"mid\", \"outer\" "
                             "(the side the triangle normals point to), \"inner\", or the "
                             "mesh's signed distance from the mid-surface along the normals; "
                             "see [Offset](#offset)"),
    },
    "units": {
        "length": ("", "the unit of every length in the file and of the results (m, mm, "
                       "um, ...); only named, no conversion, unless geometry.unit differs"),
        "stress": ("", "the unit of mu and the moduli (any name, e.g. \"kPa\"): only named "
                       "in the results (force = stress*length^2)"),
    },
    **{f"geometry.params:{d}": _CAPSULE
       for d in ("capsule-eighth", "capsule-quarter", "capsule-full", "capsule-half")},
    "geometry.params:matrix": {
        "length": ("length", "sheet extent along x (the fibres' direction)"),
        "width": ("length", "sheet extent along y"),
        "n_fibres_x": ("-", "longitudinal fibres (along x)"),
        "n_fibres_y": ("-", "cross fibres (along y), the two at the fixed edges included"),
        "fibre_width": ("length", "width of the longitudinal (and cross) fibres"),
        "size": ("length", "global element size (default: the seed's count)"),
        "refine_size": ("length", "element size in the refinement bands (default: none)"),
        "cross_fibre_width": ("length", "width of the cross fibres (default fibre_width)"),
        "corner_radius": ("length", "fillet radius of the openings' corners"),
        "refine_at": ("length", "x positions of the refinement bands (default: the middle)"),
        "refine_distance": ("length", "half-width of each band (default half the "
                                      "cross-fibre pitch)"),
        "middle_width": ("length", "restrict the `middle` set to this width around y = "
                                   "width / 2 (default: the whole line)"),
    },
    "geometry.params:heart": {
        "size": ("length", "global element size (default: the seed's count)"),
        "sensor_size": ("length", "element size over the sensor site (default 0.2)"),
        "surface": ("", "\"epicardium\", \"midwall\", \"endocardium\" or [a, c] radii"),
        **_HEART,
        "sensor_length": _SENSOR["length"], "sensor_width": _SENSOR["width"],
        "sensor_polar": _SENSOR["polar"], "sensor_azimuth": _SENSOR["azimuth"],
        "sensor_rotation": _SENSOR["rotation"],
        "transition": ("length", "distance over which the size grows from sensor_size to "
                                 "size (default 8 (size - sensor_size))"),
        "clearance": _SENSOR["clearance"],
    },
    "geometry.params:biosensor": {
        **_SENSOR,
        "size": ("length", "element size (0.1 = l / 10 for l = 1, the seed's)"),
        "surface": ("", "the heart surface the patch lies on (as for the heart)"),
    },
    "geometry.params:plate": {
        "width": ("length", "plate width W (plane z = 0, corner at the origin)"),
        "height": ("length", "plate height H"),
        "notch_length": ("length", "notch from (0, H/2) to the tip (a, H/2), 0 < a < W"),
        "size": ("length", "global element size (default H / 40)"),
        "refine_size": ("length", "element size around the ligament (default size / 4)"),
        "refine_width": ("length", "half-width of the refined band (default H / 20)"),
        "slit": ("", "true: a real slit (duplicated vertices); false: a notch line"),
        "notch_width": ("length", "0: the slit / notch line; w > 0: a U-notch of width w, "
                                  "semicircular root with its apex at the tip"),
    },
    "geometry.params:heart-sensor": {
        "heart_size": ("length", "the heart's global element size (default: the seed's)"),
        "sensor_site_size": ("length", "the heart's element size under the sensor"),
        "sensor_size": ("length", "the sensor's element size"),
        **_SENSOR, **_HEART,
        "surface": ("", "the heart surface (default the mid-wall, where a shell of "
                        "thickness 3 has its reference surface)"),
        "snap_tol": ("-", "largest gap (relative to the heart's size) the sensor is "
                          "snapped across"),
    },
    "parts": {
        "id": ("", "the part id in the mesh (default: the table's index)"),
        "name": ("", "a label for reports"),
        "thickness": ("length", "shell thickness h"),
        "material": ("", "\"hydrogel\" (split neo-Hookean, can fracture) or \"ogden\" "
                         "(tissue, does not fracture)"),
        "Gc": ("stress x length", "fracture energy (hydrogel only; with l; both left out: "
                                  "no phase field in this part)"),
        "l": ("length", "phase-field length scale (with Gc); elements should be <= l / 2"),
        "n_gauss": ("-", "integration points through the thickness (3-12)"),
        "phasefield_model": ("", "this part's phase-field model, \"AT2\" or \"AT1\" "
                                 "(default: [phasefield] model; docs/phasefield.md, 6)"),
    },
    "parts:hydrogel": {
        "mu": ("stress", "initial shear modulus (the stress unit of the run)"),
        "chi": ("stress", "Lame constant of the volumetric part (>= 0)"),
        "K": ("-", "residual stiffness of g(p) = (1 - K) p^2 + K (0 <= K < 1)"),
    },
    "parts:ogden": {
        "mu": ("stress", "small-strain shear modulus"),
        "kappa": ("stress", "bulk modulus (volumetric penalty)"),
        "alpha": ("-", "Ogden exponent (non-zero)"),
    },
    "bc:fixed": {"set": ("", "vertex or edge set"),
                 "components": ("", "the held components, letters of \"xyz\" (default: "
                                    "all three)")},
    "bc:displacement": {
        "set": ("", "vertex or edge set (the first such set is the force monitor)"),
        **{c: ("length", f"u_{c} = lam * {c} (left out: {c} free)") for c in "xyz"},
    },
    "bc:symmetry": {"set": ("", "edge set of boundary edges on the plane"),
                    "normal": ("-", "the plane's normal [nx, ny, nz]"),
                    "point": ("length", "a point of the plane")},
    "bc:antisymmetry": {"set": ("", "edge set of boundary edges on the plane"),
                        "normal": ("-", "the plane's normal (in-plane u held, director "
                                        "free)"),
                        "point": ("length", "a point of the plane")},
    "bc:clamp": {"set": ("", "edge set: vertices fixed, director held")},
    "bc:tie": {"slave": ("", "the glued surface: a vertex, edge or triangle set"),
               "master": ("", "the surface it is glued to: a triangle set"),
               "tol": ("-", "largest slave-master gap, relative to the master's size")},
    "bc:radial": {"set": ("", "vertex or edge set moved radially (force monitor if no "
                              "displacement)"),
                  "amplitude": ("length", "u = lam * amplitude * e_r"),
                  "axis": ("-", "the axis direction"),
                  "point": ("length", "a point of the axis")},
    "bc:halfturn": {"set": ("", "edge set on a cut of 180-degree rotational symmetry"),
                    "axis": ("-", "the rotation axis direction"),
                    "point": ("length", "a point of the axis"),
                    "tol": ("-", "largest distance of a vertex's image from its partner, "
                                 "relative to the mesh size")},
    "bc:roller": {"set": ("", "vertex or edge set resting on the plane (n . u = 0)"),
                  "normal": ("-", "the plane's normal"),
                  "point": ("length", "a point of the plane")},
    "bc:field": {"set": ("", "vertex or edge set whose vertices are moved"),
                 "file": ("", "displacements U per vertex: .npy (n, 3), .csv (ux, uy, uz "
                              "rows) or a .vtu/.vtk point array; u = lam * scale * U"),
                 "on": ("", "mesh file whose vertices the .npy/.csv rows follow (default: "
                            "the run's mesh); a different mesh is interpolated at each "
                            "vertex's closest point"),
                 "array": ("", "the .vtu/.vtk point array (default: its only (n, 3) one)"),
                 "components": ("", "the prescribed components, letters of \"xyz\""),
                 "scale": ("-", "factor on the file's values (e.g. a unit conversion)"),
                 "tol": ("-", "largest distance of a vertex from the data's mesh, relative "
                              "to its size"),
                 "at": ("-", "frames (file a list, or a .npy (K, n, 3)): the load factor "
                             "of each; u piecewise linear in lam from 0, the last held")},
    "patch": {
        "name": ("", "the patch's name: its sets are NAME, NAME/edge, NAME/corners and "
                     "NAME/site (the host triangles under it: the tie's master)"),
        "shape": ("", "\"rectangle\", \"ellipse\" or \"file\" (a patch mesh)"),
        "length": ("length", "extent along the first tangent axis (ellipse: its axis)"),
        "width": ("length", "extent along the second tangent axis"),
        "corner_radius": ("length", "a rectangle's corner fillet radius (0: sharp)"),
        "file": ("", "shape = \"file\": the patch mesh (its two largest principal axes "
                     "are its plane, its centroid its centre)"),
        "centre": ("length", "the point the patch is centred at (projected onto the "
                             "surface)"),
        "centre_set": ("", "or a set whose vertices' centroid is the centre"),
        "angle": ("rad", "turn of the length axis about the surface normal, from "
                         "`reference` (radians, |angle| <= 2 pi)"),
        "reference": ("-", "direction the angle counts from, projected onto the tangent "
                           "plane (default x, or y where x is nearly normal)"),
        "size": ("length", "element size of a generated patch"),
        "part": ("-", "the patch's part id (default: the mesh's largest + 1)"),
        "refine": ("length", "refine the surface under the patch to this edge length "
                             "(default: not refined)"),
        "refine_margin": ("length", "how far beyond the patch the surface is refined"),
        "snap_tol": ("-", "largest patch-surface gap closed by the snap, relative to the "
                          "surface's size"),
    },
    "load:point": {"set": ("", "vertex or edge set"),
                   "force": ("force", "force vector at each vertex (times lam)"),
                   "total": ("", "true: `force` is shared equally by the set's vertices")},
    "load:line": {"set": ("", "edge set"),
                  "force": ("force / length", "force per length of the edges (times lam)")},
    "load:pressure": {"set": ("", "triangle set (left out: all triangles)"),
                      "value": ("stress", "pressure along the normal (times lam)")},
    "solver": {
        "lam_end": ("-", "the load factor to reach (BCs and loads are scaled by lam)"),
        "steps": ("-", "sets the first increment, lam_end / steps"),
        "max_steps": ("-", "stop (not completed) after this many accepted steps"),
        "tol_p": ("-", "largest change of p of a converged staggered iteration"),
        "tol_r": ("-", "mechanics residual at the updated p, relative to the force level"),
        "max_stagger": ("-", "staggered iterations of an increment before it is cut back"),
        "early_cut_check": ("-", "after this many, cut back if not contracting; at once if "
                                 "diverging (0: neither)"),
        "stuck_jump": ("-", "after this many such cuts in one increment: go to dlam_min"),
        "max_stagger_running": ("-", "staggered iterations at dlam_min (a running crack)"),
        "max_unconverged": ("-", "running steps in a row that may end unconverged "
                                 "before the run stops"),
        "dlam_min": ("-", "smallest increment (default 1e-3 lam_end)"),
        "dlam_max": ("-", "largest increment (default lam_end / 4)"),
        "dp_target": ("-", "wanted largest change of p per increment"),
        "dp_cut": ("-", "cut back when p changes more within one increment"),
        "grow": ("-", "largest growth factor of the increment"),
        "easy_newton": ("-", "grow the increment only when Newton needed at most this many"),
        "max_cutbacks": ("-", "consecutive cut-backs (Newton failures) before giving up"),
        "tangent_contraction": ("-", "re-assemble the tangent when |r| drops by less"),
        "anderson": ("-", "depth of the Anderson acceleration of p (0: plain)"),
        "relax_running": ("-", "over-relaxation of p while a crack runs, in [1, 2)"),
        "running_reduction": ("-", "inexact mechanics while a crack runs (0: exact)"),
        "broken_fraction": ("-", "broken when the force is below this fraction of its "
                                 "peak (after the peak, with a crack)"),
        "stop_when_broken": ("", "end the run at the break (false: follow the post-break "
                                 "path to lam_end)"),
        "keep_states": ("", "keep every step's state in memory (scripts; the run writes "
                            "them anyway)"),
        "residual_share": ("-", "broken when this share of the force is carried by K "
                                "(0: off)"),
        "unstable_is_broken": ("", "without `separate`: a running crack that dropped the "
                                   "force is the break"),
        "scheme": ("", "\"staggered\" or \"monolithic\" (Newton on u and p together)"),
        "max_monolithic": ("-", "Newton iterations of one monolithic attempt"),
        "max_transient": ("-", "pseudo-time steps of a monolithic running-crack increment "
                               "(0: staggered iteration)"),
        "stable_only": ("", "monolithic: an increment whose solution the staggered iteration "
                            "would move away from is cut (or, at the smallest, solved by "
                            "the staggered iteration)"),
        "initiation_rtol": ("-", "crack initiation located between steps to this share of "
                                 "the load path (0: at the first cracked step's load)"),
    },
    "solver.newton": {
        "rtol": ("-", "residual relative to the larger of the first one and the load scale"),
        "atol": ("force", "absolute residual floor (0: none)"),
        "etol": ("-", "energy norm of a correction relative to the first one's"),
        "max_iter": ("-", "iterations before Newton gives up (the increment is cut)"),
        "line_search": ("", "energy line search"),
        "max_backtracks": ("-", "line-search halvings"),
        "armijo": ("-", "sufficient-decrease constant of the line search"),
        "divergence": ("-", "residual growth factor that aborts the iteration"),
        "linear_solver": ("", "\"auto\", \"pardiso\" or \"superlu\""),
        "inertia_correction": ("", "shift an indefinite tangent (minimisation only)"),
        "roundoff": ("-", "multiple of the estimated round-off floor that counts as "
                          "converged (0: no floor)"),
        "stagnation": ("-", "shifted iterations in a row without a smaller residual "
                            "after which Newton gives up (0: never)"),
    },
    "phasefield": {
        "model": ("", "\"AT2\" (diffuse damage, no threshold) or \"AT1\" (elastic below "
                      "a critical stress); docs/phasefield.md, 6"),
        "irreversibility": ("", "AT1 parts: \"history\" (driven by the largest past W+, "
                                "with p <= p_prev) or \"bound\" (the current W+, "
                                "p <= p_prev alone); docs/phasefield.md, 6.9"),
        "laplacian": ("", "graph Laplacian: \"intrinsic\" (Delaunay) or \"cotangent\""),
        "precrack": ("", "a vertex or edge set with p = 0 from the start"),
        "separate": ("", "two sets: broken when no uncracked path joins them (default: "
                         "the force monitor against the sets that hold the structure)"),
        "crack_threshold": ("-", "a vertex is cracked when p is below this"),
    },
    "set:box": {**_SET_GEOM,
                "min": ("length", "lowest corner [x, y, z] (bounds included)"),
                "max": ("length", "highest corner [x, y, z]")},
    "set:half_space": {**_SET_GEOM,
                       "point": ("length", "a point of the plane"),
                       "normal": ("-", "points to the side that is selected (the plane "
                                       "included)")},
    "set:slab": {**_SET_GEOM,
                 "point": ("length", "a point of the mid-plane"),
                 "normal": ("-", "the mid-plane's normal"),
                 "width": ("length", "the slab's width (0: on the plane)")},
    "set:near_point": {**_SET_GEOM,
                       "point": ("length", "the centre"),
                       "radius": ("length", "what lies within this distance of it")},
    "set:near_polyline": {**_SET_GEOM,
                          "points": ("length", "the polyline's points (at least two)"),
                          "radius": ("length", "what lies within this distance of it"),
                          "closed": ("", "join the last point to the first")},
    "set:boundary_loop": {**_SET_COMMON,
                          "near": ("length", "the loop (hole, rim) with the boundary vertex "
                                             "nearest this point")},
    "set:normal": {**_SET_GEOM,
                   "direction": ("-", "the cone's axis"),
                   "angle": ("deg", "the cone's half-angle: normals within it are "
                                    "selected (vertex normals angle-weighted)")},
    "set:part": {**_SET_GEOM, "ids": ("", "part ids (one or a list)")},
    "set:union": {**_SET_COMMON, **_SET_OPS},
    "set:intersection": {**_SET_COMMON, **_SET_OPS},
    "set:difference": {**_SET_COMMON, **_SET_OPS},
    "obstacle": {
        "name": ("", "the obstacle's name (history columns obstacle_NAME_*)"),
        "shape": ("", "\"plane\", \"sphere\" or \"cylinder\""),
        "point": ("length", "a point of the plane / the sphere's centre / a point of the "
                            "cylinder's axis, at lam = 0"),
        "normal": ("-", "plane: its normal, pointing to the side of the shell"),
        "axis": ("-", "cylinder: the direction of its axis"),
        "radius": ("length", "sphere, cylinder: the radius (> 0)"),
        "inside": ("", "sphere, cylinder: the shell is inside it (a vessel wall)"),
        "set": ("", "the vertex set that may touch it (default: every vertex)"),
        "friction": ("", "\"frictionless\", \"rough\" (no slip while in contact) or "
                         "\"bonded\" (adhesive: stuck in all directions once touched)"),
        "path": ("length", "the translation at the end of each stage, [[x, y, z], ...]"),
        "at": ("-", "the load factors that end the stages (default 1/k, ..., 1)"),
        "along": ("-", "the direction its force and travel are reported along (default: "
                       "the first stage's)"),
        "penalty": ("-", "augmented-Lagrangian factor: rho = penalty x the vertex's "
                         "reference diagonal stiffness (> 0; sets how fast the multipliers "
                         "converge, not the answer; docs/contact.md)"),
    },
    "output": {
        "folder": ("", "results folder (default results/NAME; `--out` wins)"),
        "contour_levels": ("as the curve's x", "monitored displacements at which stress "
                                                "and phase-field pictures are drawn"),
        "every": ("-", "write every n-th step into the ParaView series (the last always)"),
        "vtu": ("", "write the ParaView series"),
        "pictures": ("", "draw the PNG pictures at the end"),
    },
}

#: table -> heading of its reference table, in document order (groups of tables with a
#: common heading are given by the prefix before ":")
TABLES: dict[str, str] = {
    "": "Top level",
    "geometry": "[geometry]",
    "geometry.params": "[geometry] params: the devices' parameters",
    "units": "[units]",
    "parts": "[[parts]]",
    "bc": "[[bc]]",
    "load": "[[load]]",
    "obstacle": "[[obstacle]]: rigid obstacles in contact (docs/contact.md)",
    "patch": "[[patch]]: patches (a sensor) placed on the surface (docs/own_device.md)",
    "set": "[[set]]: named sets made from geometry (see Named sets above)",
    "solver": "[solver]",
    "solver.newton": "[solver.newton]",
    "phasefield": "[phasefield]",
    "output": "[output]",
}

BEGIN, END = "<!-- reference: generated by python -m gelshell.configref -->", \
    "<!-- end of reference -->"


def _default_cell(k: SchemaKey) -> str:
    if k.default is REQUIRED or k.default == REQUIRED:
        return "required"
    if k.default is None or k.default == {} or k.default == ():
        return "-"
    return f"`{toml_value(k.default)}`"


def _type_name(k: SchemaKey) -> str:
    d = k.default
    if k.kind:
        kinds = [x.strip() for x in k.kind.split("|") if x.strip() != "None"]
        names = {"float": "number", "int": "integer", "bool": "bool", "str": "string",
                 "Sequence[float]": "list of numbers", "list[str]": "list of set names",
                 "list[vec]": "list of [x, y, z]", "list[int]": "list of integers"}
        return " or ".join(dict.fromkeys(names[x] for x in kinds if x in names))
    if k.key in ("set", "slave", "master", "precrack", "device", "file", "name", "folder",
                 "description", "material"):
        return "string"
    if k.key == "separate":
        return "[string, string]"
    if isinstance(d, bool):
        return "bool"
    if isinstance(d, int):
        return "integer"
    if isinstance(d, float):
        return "number"
    if isinstance(d, str) and d != REQUIRED:
        return "string"
    if isinstance(d, (tuple, list)) or k.key in ("normal", "point", "axis", "force"):
        return "list of numbers"
    if isinstance(d, dict):
        return "table"
    return "integer" if k.key in ("id",) else "number"


def reference_markdown() -> str:
    """The reference tables (markdown) of every schema key; KeyError naming the first key
    without a meaning in :data:`MEANINGS`."""
    keys = schema_keys()
    missing = [f"{k.table or '(top level)'}.{k.key}" for k in keys
               if k.key not in MEANINGS.get(k.table, {})]
    if missing:
        raise KeyError(f"configref.MEANINGS has no meaning for {', '.join(missing)}")
    stale = [f"{t}.{key}" for t, m in MEANINGS.items() for key in m
             if not any(k.table == t and k.key == key for k in keys)]
    if stale:
        raise KeyError(f"configref.MEANINGS has keys the schema does not: {', '.join(stale)}")
    out: list[str] = []
    by_table: dict[str, list[SchemaKey]] = {}
    for k in keys:
        by_table.setdefault(k.table, []).append(k)
    for group, heading in TABLES.items():
        tables = [t for t in by_table if t == group or t.split(":")[0] == group]
        if not tables:
            continue
        out.append(f"### {heading}\n")
        for t in tables:
            if ":" in t:
                what = t.split(":")[1]
                label = {"geometry.params": f'device = "{what}"', "parts": f'material = '
                         f'"{what}"', "bc": f'type = "{what}"', "load": f'type = "{what}"',
                         "set": f'type = "{what}"'}
                out.append(f"#### {label[group]}\n")
            out.append("| key | type | default | unit | meaning |")
            out.append("|---|---|---|---|---|")
            for k in by_table[t]:
                unit, meaning = MEANINGS[t][k.key]
                out.append(f"| `{k.key}` | {_type_name(k)} | {_default_cell(k)} | "
                           f"{unit or ''} | {meaning} |")
            out.append("")
    return "\n".join(out)


def update_file(path: str | Path) -> bool:
    """Write :func:`reference_markdown` between the markers of ``path``; True if changed."""
    p = Path(path)
    text = p.read_text()
    i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
    new = text[:i] + "\n\n" + reference_markdown() + "\n" + text[j:]
    if new != text:
        p.write_text(new)
    return new != text


_LINE = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)\s*=")
_HEADER = re.compile(r"^\s*(\[\[?)([A-Za-z_.]+)(\]\]?)")


def annotate_toml(text: str) -> str:
    """``text`` (a configuration) with the meaning of each key appended as a comment where
    the line has none (what ``gelshell examples --show`` prints). Keys of inline tables
    (``params = { ... }``) are explained on the lines after."""
    import tomllib

    raw = tomllib.loads(text)
    device = raw.get("geometry", {}).get("device")
    section, counts, kind = "", {"bc": -1, "load": -1, "parts": -1, "set": -1}, ""
    out: list[str] = []
    for line in text.splitlines():
        h = _HEADER.match(line)
        if h and not _LINE.match(line):
            section = h.group(2)
            if section in counts:
                counts[section] += 1
                items = raw.get(section, [])
                entry = items[counts[section]] if counts[section] < len(items) else {}
                kind = str(entry.get("type" if section != "parts" else "material",
                                     "hydrogel" if section == "parts" else ""))
            out.append(line)
            continue
        m = _LINE.match(line)
        if not m or "#" in line:
            out.append(line)
            continue
        key = m.group(2)
        if key == "type" and section == "set":
            from .selectors import SET_TYPES

            out.append(f"{line}  # selector: one of {', '.join(SET_TYPES)}")
            continue
        if key == "type" and section in ("bc", "load"):
            from .bcs import BC_TYPES
            from .loads import LOAD_TYPES

            names = BC_TYPES if section == "bc" else LOAD_TYPES
            out.append(f"{line}  # {'boundary condition' if section == 'bc' else 'load'}: "
                       f"one of {', '.join(names)}")
            continue
        tables = {"bc": [f"bc:{kind}"], "load": [f"load:{kind}"], "set": [f"set:{kind}"],
                  "parts": ["parts", f"parts:{kind}"]}.get(section, [section])
        meaning = next((MEANINGS[t][key] for t in tables if key in MEANINGS.get(t, {})),
                       None)
        if meaning is None:
            out.append(line)
            continue
        unit, what = meaning
        unit_s = f" [{unit}]" if unit and unit != "-" else ""
        out.append(f"{line}  # {what.replace('`', '')}{unit_s}")
        if section == "geometry" and key == "params" and device:
            params = raw["geometry"].get("params", {})
            for pk in params:
                pu, pw = MEANINGS.get(f"geometry.params:{device}", {}).get(pk, ("", ""))
                pu_s = f" [{pu}]" if pu and pu != "-" else ""
                out.append(f"#   params.{pk}: {pw.replace('`', '')}{pu_s}")
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def main(argv: list[str] | None = None) -> int:
    """``python -m gelshell.configref [FILE]``: update FILE's reference (default: print)."""
    args = sys.argv[1:] if argv is None else argv
    if args:
        changed = update_file(args[0])
        print(f"{args[0]}: {'updated' if changed else 'up to date'}")
    else:
        print(reference_markdown())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
