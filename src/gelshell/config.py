"""Simulation configuration files (TOML): schema, validation, overrides.

A configuration describes a whole run: the geometry (a built-in device with its generator
parameters, or a mesh file with named sets), the parts with their section, material and
fracture parameters, boundary conditions and loads, solver settings and outputs. It is
read into frozen dataclasses; nothing is built here (the runner turns a
:class:`SimulationConfig` into a model). Each boundary condition, load and material is one
class that reads its own table (``from_config``, found through the registries
:data:`gelshell.bcs.BC_TYPES`, :data:`gelshell.loads.LOAD_TYPES`,
:data:`gelshell.materials.MATERIALS`): ``cfg.bcs`` and ``cfg.loads`` hold those objects and
each part its material object. The checks and :class:`ConfigError` live in
:mod:`gelshell.schema`. Named sets made from geometry ([[set]]) are read by
:mod:`gelshell.selectors` (``cfg.sets``) and added to the mesh by the runner
(:func:`gelshell.run.configure_mesh`, which also applies ``geometry.unit`` -> ``[units]
length`` and ``geometry.offset``); ``cfg.units`` only names units (docs/config.md#units).

Validation is strict and names what is wrong: unknown keys are rejected (with the allowed
ones listed), every value is type- and range-checked, and each message gives the dotted
path, the bad value and what is allowed, e.g.
``parts[1].thickness = -0.1: must be > 0``. Errors are :class:`ConfigError` (one line).

Overrides (for sweeps and the command line) use the same dotted paths:
``apply_overrides(raw, ["parts[0].Gc=1e-4", "solver.steps=80"])``.

The reference of every key (type, default, unit, meaning) is docs/config.md, generated
from this schema by :mod:`gelshell.configref` (:func:`schema_keys` walks it: the section
dataclasses here, the option dataclasses, the registries and the device generators'
signatures); the keys of [solver], [solver.newton] and ``phasefield.crack_threshold`` are
the fields of :class:`~gelshell.fracture.FractureOptions` and
:class:`~gelshell.newton.NewtonOptions` with their defaults (except ``dlam_min`` and
``dlam_max``: unless given, the runner makes them 1e-3 and 1/4 of |lam_end|). Device
parameters (``geometry.params``) are typed from the generator's signature and ranged by
:data:`DEVICE_PARAM_RANGES` (:func:`device_param`); the sets a configuration names are
checked against the mesh by :func:`check_sets` before anything is built. An error from an
override names the ``--set`` (:func:`blame`), not the file.

Deprecated keys (still read, with a warning naming the new key): ``solver.newton_rtol``
(-> ``solver.newton.rtol``), ``solver.newton_max_iter`` (-> ``solver.newton.max_iter``),
``solver.linear_solver`` (-> ``solver.newton.linear_solver``), ``solver.staggered_max_iter``
(-> ``solver.max_stagger_running``), ``solver.staggered_tol`` (-> ``solver.tol_p`` and
``solver.tol_r``), ``phasefield.initiation_threshold`` (-> ``phasefield.crack_threshold``).
A configuration with deprecated tolerance keys (staggered_tol, newton_rtol) and no tol_r
keeps their old meaning tol_r = max(tol_p, newton.rtol).
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import logging
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Mapping

from .fracture.state import FractureOptions
from .newton import NewtonOptions

log = logging.getLogger(__name__)

from .bcs import BoundaryCondition, bc_from_config
from .contact import Obstacle, obstacle_from_config
from .loads import ConfigLoad, load_from_config
from .materials import MATERIALS, Hydrogel, Material
from .patch import PatchConfig, patches_from_config
from .schema import ConfigError, _fmt, _keys, _num, _str, _table, _unique_names
from .selectors import SetDefinition, set_from_config

__all__ = ["ConfigError", "SimulationConfig", "GeometryConfig", "PartConfig", "SolverConfig",
           "UnitsConfig", "LENGTH_UNITS",
           "PhaseFieldConfig", "OutputConfig", "load_config", "parse_config",
           "apply_overrides", "check_sets", "blame"]


# --------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class GeometryConfig:
    """[geometry]: a built-in device or a mesh file; ``unit``: the mesh file's length unit
    (scaled to ``[units] length``); ``offset``: which face of the wall the mesh is
    (:mod:`gelshell.geometry.offset`)."""

    device: str | None = None
    file: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    unit: str | None = None
    offset: str | float = "mid"


#: length units and their size in metres (``[units] length``, ``geometry.unit``)
LENGTH_UNITS: dict[str, float] = {"km": 1e3, "m": 1.0, "dm": 1e-1, "cm": 1e-2, "mm": 1e-3,
                                  "um": 1e-6, "nm": 1e-9, "in": 0.0254, "ft": 0.3048}


@dataclass(frozen=True)
class UnitsConfig:
    """[units]: the units the configuration's numbers are in (docs/config.md#units).
    ``length`` is the unit of every length of the file (thickness, l, displacements, set
    and obstacle coordinates, device parameters) and of the results; ``stress`` the unit
    of mu, Gc / length and the other moduli. Only the mesh file is converted (from
    ``geometry.unit``): everything else is already in these units, which the results then
    name (the solver itself has no units)."""

    length: str | None = None
    stress: str | None = None

    def derived(self) -> dict[str, str]:
        """The units of the results: length, stress, force (stress x length^2), energy
        (force x length) and Gc (stress x length); unnamed ones as in docs/config.md."""
        L = self.length or "length"
        S = self.stress or "stress"
        return {"length": L, "stress": S, "force": f"{S}*{L}^2", "energy": f"{S}*{L}^3",
                "Gc": f"{S}*{L}"}


@dataclass(frozen=True)
class PartConfig:
    """One [[parts]] table: the part's section, its material object and, for a material
    that fractures, Gc and l (both or neither)."""

    id: int
    thickness: float
    material: Material = field(default_factory=Hydrogel)
    name: str | None = None
    Gc: float | None = None
    l: float | None = None
    n_gauss: int = 4
    phasefield_model: str | None = None  # "AT2" | "AT1"; None: the [phasefield] model

    def to_config(self) -> dict[str, Any]:
        """Its [[parts]] table (None entries left out, as in TOML)."""
        out: dict[str, Any] = {"id": self.id, "thickness": self.thickness}
        if self.name is not None:
            out["name"] = self.name
        out.update(self.material.to_config())
        out.update({k: v for k, v in (("Gc", self.Gc), ("l", self.l),
                                      ("phasefield_model", self.phasefield_model))
                    if v is not None})
        out["n_gauss"] = self.n_gauss
        return out


@dataclass(frozen=True)
class SolverConfig:
    """[solver]: the load path and the solver's options (see the module docstring)."""

    lam_end: float = 1.0
    steps: int = 50
    max_steps: int = 2000
    options: FractureOptions = FractureOptions()  # [solver], [solver.newton], crack_threshold


@dataclass(frozen=True)
class PhaseFieldConfig:
    """[phasefield]; its key ``crack_threshold`` is kept in ``SolverConfig.options``."""

    laplacian: str = "intrinsic"
    model: str = "AT2"  # the phase-field model of parts without their own phasefield_model
    irreversibility: str = "history"  # AT1: "history" or "bound" (phasefield.IRREVERSIBILITY)
    precrack: str | None = None
    separate: tuple[str, str] | None = None  # broken when the crack separates these sets


@dataclass(frozen=True)
class OutputConfig:
    folder: str | None = None
    contour_levels: tuple[float, ...] = ()
    every: int = 1
    vtu: bool = True
    pictures: bool = True


@dataclass(frozen=True)
class SimulationConfig:
    name: str
    geometry: GeometryConfig
    parts: tuple[PartConfig, ...]
    bcs: tuple[BoundaryCondition, ...] = ()  # gelshell.bcs objects
    loads: tuple[ConfigLoad, ...] = ()       # gelshell.loads objects
    obstacles: tuple[Obstacle, ...] = ()     # gelshell.contact obstacles ([[obstacle]])
    patches: tuple[PatchConfig, ...] = ()    # gelshell.patch patches ([[patch]])
    sets: tuple[SetDefinition, ...] = ()     # gelshell.selectors named sets ([[set]])
    units: UnitsConfig = UnitsConfig()
    solver: SolverConfig = SolverConfig()
    phasefield: PhaseFieldConfig = PhaseFieldConfig()
    output: OutputConfig = OutputConfig()
    description: str = ""
    source: str | None = None  # the file it was read from

    def to_dict(self) -> dict[str, Any]:
        """The configuration as the tables of its TOML file (the manifest's "config"): the
        same sections and keys ([[bc]], [[load]], [[obstacle]], [solver.newton],
        crack_threshold in [phasefield]), unset keys left out, so that a config copied out
        of a manifest parses to this one (``source``, the file it came from, is not part of
        it)."""
        opts = self.solver.options
        solver: dict[str, Any] = {"lam_end": self.solver.lam_end, "steps": self.solver.steps,
                                  "max_steps": self.solver.max_steps}
        solver.update({f.name: getattr(opts, f.name) for f in fields(opts)
                       if f.name not in ("newton", "crack_threshold")})
        solver["newton"] = asdict(opts.newton)
        phase = asdict(self.phasefield)
        phase["crack_threshold"] = opts.crack_threshold
        out: dict[str, Any] = {
            "name": self.name, "description": self.description or None,
            "geometry": asdict(self.geometry), "parts": [p.to_config() for p in self.parts],
            "bc": [b.to_config() for b in self.bcs], "load": [ld.to_config() for ld in self.loads],
            "obstacle": [o.to_config() for o in self.obstacles],
            "solver": solver, "phasefield": phase, "output": asdict(self.output)}
        if self.sets:  # only when given: a config without sets keeps its old fingerprint
            out["set"] = [d.to_config() for d in self.sets]
        if self.patches:  # the same
            out["patch"] = [p.to_config() for p in self.patches]
        if self.units != UnitsConfig():  # the same
            out["units"] = asdict(self.units)
        if self.geometry.offset == "mid":
            out["geometry"].pop("offset")
        return _plain(out)


def _plain(x: Any) -> Any:
    """TOML-able values: None entries (and empty tables, as ``geometry.params`` of a mesh
    file) dropped (TOML has no null), tuples as lists."""
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items() if v is not None and v != {}}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _geometry(raw: Any) -> GeometryConfig:
    t = _table("geometry", raw)
    _keys("geometry", t, {"device", "file", "params", "unit", "offset"})
    if ("device" in t) == ("file" in t):
        raise ConfigError("[geometry] needs exactly one of 'device' (a built-in device) "
                          "or 'file' (a mesh file)")
    extra: dict[str, Any] = {}
    if "offset" in t:
        from .geometry.offset import OFFSETS

        o = t["offset"]
        if isinstance(o, str):
            extra["offset"] = _str("geometry.offset", o, tuple(OFFSETS))
        elif isinstance(o, (int, float)) and not isinstance(o, bool):
            extra["offset"] = _num("geometry.offset", o)
        else:
            raise ConfigError(f"geometry.offset = {_fmt(o)}: must be one of "
                              f"{', '.join(OFFSETS)} or a number (a length)")
    if "unit" in t:
        if "device" in t:
            raise ConfigError("geometry.unit: only for a mesh file (a built-in device is "
                              "made in the [units] of its parameters)")
        extra["unit"] = _str("geometry.unit", t["unit"], tuple(LENGTH_UNITS))
    params = dict(_table("geometry.params", t.get("params", {})))
    if "device" in t:
        from .geometry import DEVICES

        dev = _str("geometry.device", t["device"], tuple(DEVICES))
        signature = DEVICES[dev].parameters() if params else {}
        bad = sorted(set(params) - set(signature))
        if bad:
            raise ConfigError(f"geometry.params: device {dev!r} has no parameter {bad[0]!r}; "
                              f"it takes: {', '.join(sorted(signature))}")
        checked = {k: device_param(f"geometry.params.{k}", k, v,
                                   str(signature[k].annotation), signature[k].default)
                   for k, v in params.items()}
        return GeometryConfig(device=dev, params=checked, **extra)
    if params:
        raise ConfigError("geometry.params only applies to a built-in device")
    return GeometryConfig(file=_str("geometry.file", t["file"]), **extra)


def _units(raw: Any, geometry: GeometryConfig) -> UnitsConfig:
    """[units]; ConfigError for a mesh unit without a length unit to convert it to."""
    t = _table("units", raw)
    _keys("units", t, {"length", "stress"})
    kw: dict[str, Any] = {}
    if "length" in t:
        kw["length"] = _str("units.length", t["length"], tuple(LENGTH_UNITS))
    if "stress" in t:
        kw["stress"] = _str("units.stress", t["stress"])
    if geometry.unit is not None and "length" not in kw:
        raise ConfigError(f"geometry.unit = {geometry.unit!r}: give [units] length too "
                          f"(the unit the mesh is converted to)")
    return UnitsConfig(**kw)


#: ranges of device generator parameters beyond their type, by parameter name (the same
#: name means the same quantity in every generator); the generator checks what depends on
#: several of them (e.g. sensor_size <= size) and run.build_mesh names the device with it
DEVICE_PARAM_RANGES: dict[str, dict[str, float]] = {
    **{k: {"gt": 0} for k in ("size", "hole_size", "refine_size", "sensor_size", "heart_size",
                              "sensor_site_size", "radius", "length", "width", "height",
                              "fibre_width", "cross_fibre_width", "notch_length",
                              "sensor_length", "sensor_width", "vessel_radius",
                              "vessel_length", "margin", "clearance", "transition",
                              "snap_tol", "load_cap")},
    **{k: {"ge": 0} for k in ("refine_distance", "refine_width", "corner_radius")},
    "hole_radius": {"gt": 0, "lt": 0.2},
    **{k: {"ge": 2} for k in ("n_fibres_x", "n_fibres_y")},
}


def device_param(path: str, key: str, value: Any, annotation: str, default: Any) -> Any:
    """One device generator parameter checked against the generator's signature: its type
    from the annotation (``float``, ``int``, ``bool``, ``str``, ``... | None``, ``Sequence``;
    a string annotation, as the generators use ``from __future__ import annotations``) or
    its default, and its range from :data:`DEVICE_PARAM_RANGES`. Why here: a bad value must
    be a one-line error naming the key before gmsh is started (issue 18 item 10)."""
    kinds = {k.strip() for k in annotation.replace("Optional[", "").rstrip("]").split("|")} \
        if annotation not in ("", "<class 'inspect._empty'>") else set()
    if not kinds and default is not None:
        kinds = {type(default).__name__}
    rng = DEVICE_PARAM_RANGES.get(key, {})
    if "bool" in kinds:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} = {_fmt(value)}: must be true or false")
        return value
    if "str" in kinds and isinstance(value, str):
        return _str(path, value)
    if "int" in kinds and "float" not in kinds:
        return _num(path, value, integer=True, **rng)
    sequence = any(k.startswith("Sequence") for k in kinds)
    if sequence and isinstance(value, list):
        return [_num(f"{path}[{j}]", v) for j, v in enumerate(value)]
    if "float" in kinds and not sequence:
        return _num(path, value, **rng)
    allowed = " or ".join(sorted(k for k in kinds if k != "None")) or "a value"
    raise ConfigError(f"{path} = {_fmt(value)}: must be {allowed}")


#: the keys of a [[parts]] table besides its material's, in the reference's order
_PART_KEYS = ("id", "name", "thickness", "material", "Gc", "l", "phasefield_model", "n_gauss")


def _part(i: int, raw: Any) -> PartConfig:
    path = f"parts[{i}]"
    t = _table(path, raw)
    names = set(_PART_KEYS) | {k for m in MATERIALS.values() for k in m.config_keys}
    _keys(path, t, names, {"thickness"})
    kind = _str(f"{path}.material", t.get("material", Hydrogel.name), tuple(MATERIALS))
    kw: dict[str, Any] = {"id": _num(f"{path}.id", t.get("id", i), ge=0, integer=True),
                          "thickness": _num(f"{path}.thickness", t["thickness"], gt=0)}
    if "name" in t:
        kw["name"] = _str(f"{path}.name", t["name"])
    kw["material"] = MATERIALS[kind].from_config(t, path)
    if kw["material"].fractures:
        if ("Gc" in t) != ("l" in t):
            raise ConfigError(f"{path}: give both Gc and l for a part that can fracture, "
                              f"or neither")
        if "Gc" in t:
            kw["Gc"] = _num(f"{path}.Gc", t["Gc"], gt=0)
            kw["l"] = _num(f"{path}.l", t["l"], gt=0)
    if "phasefield_model" in t:
        if "Gc" not in kw:
            raise ConfigError(f"{path}.phasefield_model: only for a part that can fracture "
                              f"(give Gc and l)")
        kw["phasefield_model"] = _str(f"{path}.phasefield_model", t["phasefield_model"],
                                      ("AT2", "AT1"))
    kw["n_gauss"] = _num(f"{path}.n_gauss", t.get("n_gauss", 4), ge=3, le=12, integer=True)
    return PartConfig(**kw)


def _section(name: str, raw: Any, cls: type, checks: dict[str, dict[str, Any]],
             extra: set[str] = frozenset(),  # type: ignore[assignment]
             make: Callable[..., Any] | None = None) -> Any:
    """``cls(**table)`` (or ``make(**table)``) with each value checked by ``checks[key]``;
    the allowed keys are the fields of cls (and ``extra``: names the section also allows,
    read elsewhere)."""
    t = _table(name, raw)
    names = {f.name for f in fields(cls)}
    _keys(name, t, names | extra)
    kw: dict[str, Any] = {}
    for key, value in t.items():
        spec = checks.get(key, {})
        path = f"{name}.{key}"
        if "choices" in spec:
            kw[key] = _str(path, value, spec["choices"])
        elif spec.get("kind") == "str":
            kw[key] = _str(path, value)
        elif spec.get("kind") == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{path} = {_fmt(value)}: must be true or false")
            kw[key] = value
        elif spec.get("kind") == "pair":
            if (not isinstance(value, list) or len(value) != 2
                    or not all(isinstance(v, str) and v for v in value)):
                raise ConfigError(f"{path} = {_fmt(value)}: must be a list of two set names")
            kw[key] = (value[0], value[1])
        elif spec.get("kind") == "levels":
            if not isinstance(value, list):
                raise ConfigError(f"{path} = {_fmt(value)}: must be a list of numbers")
            kw[key] = tuple(_num(f"{path}[{j}]", v, gt=0) for j, v in enumerate(value))
        else:
            kw[key] = _num(path, value, **{k: v for k, v in spec.items() if k != "kind"})
    return (make or cls)(**kw)


_SOLVER = {"lam_end": {"gt": 0}, "steps": {"ge": 1, "integer": True},
           "max_steps": {"ge": 1, "integer": True}}
_PHASE = {"laplacian": {"choices": ("intrinsic", "cotangent")}, "precrack": {"kind": "str"},
          "model": {"choices": ("AT2", "AT1")},
          "irreversibility": {"choices": ("history", "bound")},
          "separate": {"kind": "pair"}}
# ranges of option fields beyond their type (ints >= 0, finite numbers); see _option_checks
_OPTION_RANGES = {"tol_p": {"gt": 0, "lt": 1}, "tol_r": {"gt": 0, "lt": 1},
                  "max_stagger": {"ge": 1}, "max_stagger_running": {"ge": 1},
                  "dlam_min": {"gt": 0}, "dlam_max": {"gt": 0}, "dp_target": {"gt": 0},
                  "dp_cut": {"gt": 0}, "grow": {"ge": 1}, "crack_threshold": {"gt": 0, "lt": 1},
                  "broken_fraction": {"ge": 0, "lt": 1}, "rtol": {"gt": 0, "lt": 1},
                  "atol": {"ge": 0}, "etol": {"ge": 0}, "max_iter": {"ge": 1},
                  "linear_solver": {"choices": ("auto", "pardiso", "superlu")}}
# old key -> (new path, new key)
_DEPRECATED = {"solver": {"newton_rtol": ("solver.newton", "rtol"),
                          "newton_max_iter": ("solver.newton", "max_iter"),
                          "linear_solver": ("solver.newton", "linear_solver"),
                          "staggered_max_iter": ("solver", "max_stagger_running"),
                          "staggered_tol": ("solver", "tol_p")},  # and tol_r, see _solver
               "phasefield": {"initiation_threshold": ("phasefield", "crack_threshold")}}
_OUTPUT = {"folder": {"kind": "str"}, "contour_levels": {"kind": "levels"},
           "every": {"ge": 1, "integer": True}, "vtu": {"kind": "bool"},
           "pictures": {"kind": "bool"}}


def _option_checks(cls: type) -> dict[str, dict[str, Any]]:
    """Checks of an option dataclass's fields for :func:`_section`, from their defaults'
    types (bool, str, int >= 0, else a finite number) and :data:`_OPTION_RANGES`."""
    out: dict[str, dict[str, Any]] = {}
    for f in fields(cls):
        d = f.default
        kind: dict[str, Any] = ({"kind": "bool"} if isinstance(d, bool) else
                                {"kind": "str"} if isinstance(d, str) else
                                {"integer": True, "ge": 0} if isinstance(d, int) else {})
        out[f.name] = {**kind, **_OPTION_RANGES.get(f.name, {})}
    return out


def _without(raw: Any, keys: tuple[str, ...]) -> Any:
    return {k: v for k, v in raw.items() if k not in keys} if isinstance(raw, Mapping) else raw


def _renamed(name: str, raw: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the table with its deprecated keys removed, those keys' values by new key under
    their new path ("solver" or "solver.newton")); a warning names each new key."""
    t, moved = dict(raw), {}
    for old, (path, new) in _DEPRECATED.get(name, {}).items():
        if old in t:
            also = " (and solver.tol_r)" if old == "staggered_tol" else ""
            log.warning("%s.%s is deprecated: use %s.%s%s", name, old, path, new, also)
            moved.setdefault(path, {})[new] = t.pop(old)
    return t, moved


def _solver(raw: Any, phase: Any) -> SolverConfig:
    """[solver] (with [solver.newton]) and [phasefield] crack_threshold -> SolverConfig."""
    t, moved = _renamed("solver", _table("solver", raw))
    ph, ph_moved = _renamed("phasefield", _table("phasefield", phase))
    newton = dict(_table("solver.newton", t.pop("newton", {})))
    opts = {k: v for k, v in t.items() if k not in _SOLVER}
    for table, new in ((newton, moved.get("solver.newton", {})),
                       (opts, moved.get("solver", {})), (ph, ph_moved.get("phasefield", {}))):
        for key, value in new.items():
            if key in table:
                raise ConfigError(f"{key} is given both by its name and by its deprecated key")
            table[key] = value
    if "crack_threshold" in opts:
        raise ConfigError("unknown key 'crack_threshold' in [solver]; it belongs in "
                          "[phasefield]")
    if "crack_threshold" in ph:
        opts["crack_threshold"] = _num("phasefield.crack_threshold", ph["crack_threshold"],
                                       gt=0, lt=1)
    no = _section("solver.newton", newton, NewtonOptions, _option_checks(NewtonOptions))
    if ("staggered_tol" in raw or "newton_rtol" in raw) and "tol_r" not in opts:
        # the old meaning of those keys: tol_r = max(tol_p, newton.rtol)
        tol_p = _num("solver.tol_p", opts.get("tol_p", FractureOptions.tol_p), gt=0, lt=1)
        opts["tol_r"] = max(tol_p, no.rtol)

    def make(**kw: Any) -> FractureOptions:
        try:
            return FractureOptions(newton=no, **kw)
        except ValueError as exc:
            raise ConfigError(f"[solver]: {exc}") from None

    options = _section("solver", opts, FractureOptions, _option_checks(FractureOptions),
                       extra=set(_SOLVER), make=make)
    path = _section("solver", {k: v for k, v in t.items() if k in _SOLVER}, SolverConfig,
                    _SOLVER)
    return dataclasses.replace(path, options=options)


def parse_config(raw: Mapping[str, Any], source: str | None = None) -> SimulationConfig:
    """Validate a configuration given as nested dicts (e.g. parsed TOML)."""
    _keys("", raw, {"name", "description", "geometry", "parts", "bc", "load", "obstacle",
                    "set", "units", "patch", "solver", "phasefield", "output"},
          {"geometry", "parts"})
    name = _str("name", raw.get("name", Path(source).stem if source else "run"))
    # a plain folder name: no separator, and no leading dot ("." and ".." would put the
    # results into the working folder or its parent, ".x" would hide them)
    if not re.fullmatch(r"[A-Za-z0-9_+-][A-Za-z0-9_.+-]*", name):
        raise ConfigError(f"name = {name!r}: use letters, digits and _ . + - only, not "
                          f"starting with '.' (it names the results folder)")
    parts_raw = raw["parts"]
    if not isinstance(parts_raw, list) or not parts_raw:
        raise ConfigError("parts: must be a non-empty list of tables ([[parts]])")
    parts = tuple(_part(i, p) for i, p in enumerate(parts_raw))
    ids = [p.id for p in parts]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ConfigError(f"parts: part id {dup[0]} is given twice")
    for key, what in (("bc", "boundary conditions"), ("load", "loads"),
                      ("obstacle", "rigid obstacles"), ("set", "named sets")):
        if key in raw and not isinstance(raw[key], list):
            raise ConfigError(f"{key}: must be a list of tables ([[{key}]]) of {what}")
    geometry = _geometry(raw["geometry"])
    return SimulationConfig(
        name=name,
        description=_str("description", raw["description"]) if "description" in raw else "",
        geometry=geometry,
        units=_units(raw.get("units", {}), geometry),
        parts=parts,
        bcs=tuple(_relative(bc_from_config(i, b), source)
                  for i, b in enumerate(raw.get("bc", []))),
        loads=tuple(load_from_config(i, b) for i, b in enumerate(raw.get("load", []))),
        obstacles=_obstacles(raw.get("obstacle", [])),
        patches=patches_from_config(raw.get("patch", []), source),
        sets=_sets(raw.get("set", [])),
        solver=_solver(raw.get("solver", {}), raw.get("phasefield", {})),
        phasefield=_section("phasefield", _without(raw.get("phasefield", {}),
                                                   ("crack_threshold", "initiation_threshold")),
                            PhaseFieldConfig, _PHASE),
        output=_section("output", raw.get("output", {}), OutputConfig, _OUTPUT),
        source=source,
    )


def _relative(bc: BoundaryCondition, source: str | None) -> BoundaryCondition:
    """``bc`` with the data files it names relative to the configuration file's folder
    (:meth:`BoundaryCondition.relative_to`), as [geometry] file is."""
    return bc if source is None else bc.relative_to(Path(source).parent)


def check_sets(cfg: SimulationConfig, mesh: Any) -> None:
    """Every set name the configuration uses exists in ``mesh`` (a SurfaceMesh): the
    ``set`` (tie: ``slave``, ``master``) of each [[bc]], [[load]] and [[obstacle]],
    ``phasefield.precrack``
    and ``phasefield.separate`` (the mesh given has the [[set]] sets already:
    :func:`gelshell.run.configure_mesh`). Why here and before the model is built: the message can
    then name the table the user wrote (``bc[2].set``) and the file, which the constraint
    builder, seeing only a set name, cannot (issue 19 item 6). Whether a set is of the
    right kind (an edge set for a symmetry plane) is checked by the condition itself."""
    known = mesh.all_set_names
    uses: list[tuple[str, Any]] = []
    for key, items in (("bc", cfg.bcs), ("load", cfg.loads)):
        for i, item in enumerate(items):
            for attr in ("set", "slave", "master"):
                if isinstance(getattr(item, attr, None), str):
                    uses.append((f"{key}[{i}].{attr}", getattr(item, attr)))
    for i, ob in enumerate(cfg.obstacles):
        if ob.set is not None:
            uses.append((f"obstacle[{i}].set", ob.set))
    pc = cfg.phasefield
    if pc.precrack:
        uses.append(("phasefield.precrack", pc.precrack))
    for j, name in enumerate(pc.separate or ()):
        uses.append((f"phasefield.separate[{j}]", name))
    where = f"{cfg.source}: " if cfg.source else ""
    for path, name in uses:
        if name not in known and not (path.endswith(("slave", "master")) and name.isdigit()):
            listing = "; ".join(f"{kind} sets: {', '.join(names) or 'none'}"
                                for kind, names in mesh.set_names().items())
            raise ConfigError(f"{where}{path} = {name!r}: the mesh has no set {name!r} "
                              f"({listing})")


def _sets(raw: list[Any]) -> tuple[SetDefinition, ...]:
    """The [[set]] tables (gelshell.selectors); ConfigError for a name given twice."""
    out = tuple(set_from_config(i, t) for i, t in enumerate(raw))
    _unique_names("set", [d.name for d in out])
    return out


def _obstacles(raw: list[Any]) -> tuple[Obstacle, ...]:
    """The [[obstacle]] tables (gelshell.contact); ConfigError for a repeated name."""
    out = tuple(obstacle_from_config(i, o) for i, o in enumerate(raw))
    _unique_names("obstacle", [o.name for o in out])
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error becomes a one-line ConfigError naming the file."""
    import tomllib

    p = Path(path)
    if not p.is_file():  # a FIFO or a device: reading may never end
        raise ConfigError(f"{p}: not a regular file; give a configuration file (.toml)"
                          if p.exists() else f"{p}: no such configuration file")
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file") from None
    except RecursionError:
        raise ConfigError(f"{p}: not valid TOML: arrays or tables nested too deeply") from None


def load_config(path: str | Path, overrides: list[str] | None = None) -> SimulationConfig:
    """Read, override and validate a TOML configuration file."""
    raw = read_toml(path)
    if overrides:
        raw = apply_overrides(raw, overrides)
    try:
        return parse_config(raw, source=str(path))
    except ConfigError as exc:
        raise ConfigError(blame(f"{path}: {exc}", overrides or [], str(path))) from None


def blame(message: str, overrides: list[str], source: str | None = None) -> str:
    """A configuration error message that names the ``--set`` whose path it is about
    instead of the file ``source`` (a leading ``source: `` is replaced), else ``message``
    unchanged. Why: a bad value typed on the command line is not the file's fault (issue
    19 item 6); the runner's checks against the mesh (:func:`check_sets`) are blamed the
    same way by the command line."""
    body = message[len(source) + 2:] if source and message.startswith(f"{source}: ") \
        else message
    return _blame(body, overrides) or message


def _blame(message: str, overrides: list[str]) -> str | None:
    """``message`` prefixed by the ``--set`` it is about, or None."""
    for item in reversed(overrides):  # the last override of a path is the one in force
        key = item.partition("=")[0].strip()
        if not key:
            continue
        parent, _, last = key.rpartition(".")
        where = f"in [{parent}]" if parent else "at the top level"
        if message.startswith(f"{key} = "):  # "path = value: reason": the reason is enough
            return f"--set {item.strip()}: {message.partition(': ')[2]}"
        if re.match(re.escape(key) + r"(\[|\.|:)", message) \
                or message.startswith(f"unknown key {last!r} {where}"):
            return f"--set {item.strip()}: {message}"
    return None


_PATH = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def apply_overrides(raw: Mapping[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of ``raw`` with ``path=value`` overrides applied (value: a TOML/Python literal,
    else a string). Paths: ``solver.steps``, ``parts[0].Gc``, ``geometry.params.size``."""
    out = copy.deepcopy(dict(raw))
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r}: expected PATH=VALUE, e.g. parts[0].Gc=1e-4")
        try:
            value: Any = ast.literal_eval(text.strip())
        except (ValueError, SyntaxError):
            value = text.strip()
        if text.strip() in ("true", "false"):
            value = text.strip() == "true"
        node: Any = out
        steps: list[str | int] = []
        for part in key.strip().split("."):
            m = _PATH.fullmatch(part)
            if not m:
                raise ConfigError(f"override {item!r}: bad path element {part!r}")
            steps.append(m.group(1))
            steps.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
        for j, s in enumerate(steps):
            last = j == len(steps) - 1
            if isinstance(s, int):
                if not isinstance(node, list) or s >= len(node):
                    raise ConfigError(f"override {item!r}: index [{s}] out of range")
                if last:
                    node[s] = value
                else:
                    node = node[s]
            else:
                if not isinstance(node, dict):
                    raise ConfigError(f"override {item!r}: {s!r} is not inside a table")
                if last:
                    node[s] = value
                else:
                    node = node.setdefault(s, {})
    return out


# --------------------------------------------------------------------------- reference
#: a key that must be given (its "default" in :func:`schema_keys`)
REQUIRED = "required"


@dataclass(frozen=True)
class SchemaKey:
    """One key of the configuration schema, for its reference (docs/config.md,
    :mod:`gelshell.configref`). ``table`` names the TOML table: ``""`` (top level),
    ``geometry``, ``geometry.params:DEVICE``, ``parts``, ``parts:MATERIAL``,
    ``bc:TYPE``, ``load:TYPE``, ``solver``, ``solver.newton``, ``phasefield``,
    ``output``. ``default`` is the value used when the key is left out (:data:`REQUIRED`
    if it must be given; None: nothing, or computed - the reference says what)."""

    table: str
    key: str
    default: Any
    kind: str = ""  # the type when the default does not say it (device annotations)


def _field_defaults(cls: type) -> dict[str, Any]:
    out = {}
    for f in fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            out[f.name] = f.default_factory()  # type: ignore[misc]
    return out


def schema_keys() -> list[SchemaKey]:
    """Every key a configuration may have, walked from where the schema lives: the section
    dataclasses here, the option dataclasses (:class:`FractureOptions`,
    :class:`NewtonOptions`), the registries of materials, boundary conditions and loads
    (their ``config_keys`` and dataclass defaults) and the device generators' signatures.
    Why walked and not listed: the reference (and its test) cannot miss a key a class adds.
    Deprecated keys are left out (they are listed in the module docstring)."""
    from .bcs import BC_TYPES
    from .geometry import DEVICES
    from .loads import LOAD_TYPES

    out = [SchemaKey("", "name", None), SchemaKey("", "description", "")]
    out += [SchemaKey("geometry", k, None) for k in ("device", "file")]
    out.append(SchemaKey("geometry", "params", {}))
    out.append(SchemaKey("geometry", "unit", None, "str"))
    out.append(SchemaKey("geometry", "offset", "mid", "str | float"))
    out += [SchemaKey("units", k, None, "str") for k in ("length", "stress")]
    for name, dev in DEVICES.items():
        out += [SchemaKey(f"geometry.params:{name}", k, p.default, str(p.annotation))
                for k, p in dev.parameters().items()]
    part = _field_defaults(PartConfig)
    out += [SchemaKey("parts", k, REQUIRED if k == "thickness" else
                      "hydrogel" if k == "material" else part.get(k))
            for k in _PART_KEYS]
    for name, mat in MATERIALS.items():
        d = _field_defaults(mat)
        out += [SchemaKey(f"parts:{name}", k, d[k]) for k in mat.config_keys]
    for kind, cls in BC_TYPES.items():
        allowed, required = cls.config_keys[kind]
        d = _field_defaults(cls)
        out += [SchemaKey(f"bc:{kind}", k, REQUIRED if k in required else d.get(k))
                for k in sorted(allowed - {"type"}, key=_key_order)]
    for kind, cls in LOAD_TYPES.items():
        allowed, required = cls.config_keys
        d = _field_defaults(cls)
        out += [SchemaKey(f"load:{kind}", k, REQUIRED if k in required else d.get(k))
                for k in sorted(allowed - {"type"}, key=_key_order)]
    from .selectors import SET_TYPES

    for kind, (allowed, required) in SET_TYPES.items():
        out += [SchemaKey(f"set:{kind}", "name", REQUIRED),
                SchemaKey(f"set:{kind}", "on", "vertices")]
        if kind not in ("boundary_loop", "union", "intersection", "difference"):
            out.append(SchemaKey(f"set:{kind}", "boundary", False))
        out += [SchemaKey(f"set:{kind}", k, REQUIRED if k in required else False,
                          _SET_KINDS.get(k, "")) for k in sorted(allowed, key=_SET_ORDER.index)]
    from .contact import OBSTACLE_KEYS, PENALTY, Obstacle

    ob = _field_defaults(Obstacle)
    ob["friction"] = "frictionless"
    ob["penalty"] = PENALTY  # None in the dataclass: the Contact's default
    kinds = {"shape": "str", "friction": "str", "along": "Sequence[float]",
             "penalty": "float"}
    out += [SchemaKey("obstacle", k, REQUIRED if k in ("name", "shape", "point") else
                      ob.get(k), kinds.get(k, "")) for k in OBSTACLE_KEYS]
    pd = _field_defaults(PatchConfig)
    pkinds = {"centre": "Sequence[float]", "reference": "Sequence[float]", "shape": "str",
              "file": "str", "centre_set": "str", "length": "float", "width": "float",
              "size": "float", "part": "int", "refine": "float"}
    out += [SchemaKey("patch", f.name, REQUIRED if f.name == "name" else pd.get(f.name),
                      pkinds.get(f.name, "")) for f in fields(PatchConfig)]
    out += [SchemaKey("solver", k, v) for k, v in _field_defaults(SolverConfig).items()
            if k != "options"]
    out += [SchemaKey("solver", k, v) for k, v in _field_defaults(FractureOptions).items()
            if k not in ("newton", "crack_threshold")]
    out += [SchemaKey("solver.newton", k, v)
            for k, v in _field_defaults(NewtonOptions).items()]
    out += [SchemaKey("phasefield", k, v)
            for k, v in _field_defaults(PhaseFieldConfig).items()]
    out.append(SchemaKey("phasefield", "crack_threshold", FractureOptions.crack_threshold))
    out += [SchemaKey("output", k, v) for k, v in _field_defaults(OutputConfig).items()]
    return out


#: the order of [[set]] keys in the reference (how a table is read)
_SET_ORDER = ("min", "max", "point", "normal", "width", "points", "radius", "closed", "near",
              "direction", "angle", "ids", "of")
#: the types of [[set]] keys that their default does not say (for the reference)
_SET_KINDS = {"of": "list[str]", "points": "list[vec]", "ids": "list[int]",
              **{k: "Sequence[float]" for k in ("min", "max", "point", "normal", "near",
                                                 "direction")}}


def _key_order(k: str) -> tuple[int, str]:
    """Set names first, then the rest alphabetically (how a reference table reads best)."""
    return ({"set": 0, "slave": 0, "master": 1}.get(k, 2), k)


def toml_value(v: Any) -> str:
    """``v`` written as a TOML literal (for the reference and generated configs):
    true/false, quoted strings, numbers in their shortest form (1e-8, not 1e-08), lists."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v.is_integer() and abs(v) < 1e6:
            return f"{v:.1f}"
        s = repr(v) if 1e-3 <= abs(v) < 1e6 else f"{v:.6g}"
        return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m.group(1).lstrip("+") + m.group(2), s)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return str(v)
