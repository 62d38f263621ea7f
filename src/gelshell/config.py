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
:mod:`gelshell.schema`.

Validation is strict and names what is wrong: unknown keys are rejected (with the allowed
ones listed), every value is type- and range-checked, and each message gives the dotted
path, the bad value and what is allowed, e.g.
``parts[1].thickness = -0.1: must be > 0``. Errors are :class:`ConfigError` (one line).

Overrides (for sweeps and the command line) use the same dotted paths:
``apply_overrides(raw, ["parts[0].Gc=1e-4", "solver.steps=80"])``.

Schema (all sections but ``geometry`` and ``parts`` optional)::

    name = "capsule-compression"          # run name (results folder)
    description = "..."

    [geometry]
    device = "capsule-eighth"             # a built-in device (gelshell mesh --list) ...
    file = "my.msh"                       # ... or a mesh file (exactly one of the two)
    params = { size = 0.02 }              # generator keywords (device only)

    [[parts]]                             # one table per part
    id = 0                                # part id in the mesh (default: the index)
    name = "gel"
    thickness = 0.02
    material = "hydrogel"                 # or "ogden"
    mu = 1.0                              # hydrogel: mu, chi, K; ogden: mu, kappa, alpha
    chi = 2.17
    K = 1e-3
    Gc = 3e-4                             # fracture energy (hydrogel parts; omit: no fracture)
    l = 0.06                              # phase-field length scale
    n_gauss = 4

    [[bc]]                                # type = fixed | displacement | symmetry | clamp |
    type = "symmetry"                     #   antisymmetry | tie | radial | halfturn | roller
    set = "sym_x"
    normal = [1, 0, 0]

    [[load]]                              # type = point | line | pressure
    type = "pressure"
    value = 0.01

    [solver]                              # load path, and the staggered solver's options:
    lam_end = 1.0                         # the load factor to reach
    steps = 50                            # sets the first increment, lam_end / steps
    max_steps = 2000
    tol_p = 1e-4                          # any field of gelshell.fracture.FractureOptions
    max_stagger_running = 200             # (its default unless given)
    [solver.newton]                       # any field of gelshell.newton.NewtonOptions
    rtol = 1e-8
    linear_solver = "auto"                # auto | pardiso | superlu

    [phasefield]                          # Laplacian, pre-crack, separated sets, and
    crack_threshold = 0.05                # FractureOptions.crack_threshold
    [output]                              # folder, fields, contour levels

The keys of [solver], [solver.newton] and ``phasefield.crack_threshold`` are the fields of
the option dataclasses they set, with those dataclasses' defaults (except ``dlam_min`` and
``dlam_max``: unless given, the runner makes them 1e-3 and 1/4 of |lam_end|).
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
from .loads import ConfigLoad, load_from_config
from .materials import MATERIALS, Hydrogel, Material
from .schema import ConfigError, _fmt, _keys, _num, _str, _table

__all__ = ["ConfigError", "SimulationConfig", "GeometryConfig", "PartConfig", "SolverConfig",
           "PhaseFieldConfig", "OutputConfig", "load_config", "parse_config",
           "apply_overrides"]


# --------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class GeometryConfig:
    device: str | None = None
    file: str | None = None
    params: dict[str, Any] = field(default_factory=dict)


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

    def to_config(self) -> dict[str, Any]:
        """Its [[parts]] table (None entries left out, as in TOML)."""
        out: dict[str, Any] = {"id": self.id, "thickness": self.thickness}
        if self.name is not None:
            out["name"] = self.name
        out.update(self.material.to_config())
        out.update({k: v for k, v in (("Gc", self.Gc), ("l", self.l)) if v is not None})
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
    solver: SolverConfig = SolverConfig()
    phasefield: PhaseFieldConfig = PhaseFieldConfig()
    output: OutputConfig = OutputConfig()
    description: str = ""
    source: str | None = None  # the file it was read from

    def to_dict(self) -> dict[str, Any]:
        """The configuration as the tables of its TOML file (the manifest's "config"): the
        same sections and keys ([[bc]], [[load]], [solver.newton], crack_threshold in
        [phasefield]), unset keys left out, so that a config copied out of a manifest
        parses to this one (``source``, the file it came from, is not part of it)."""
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
            "solver": solver, "phasefield": phase, "output": asdict(self.output)}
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
    _keys("geometry", t, {"device", "file", "params"})
    if ("device" in t) == ("file" in t):
        raise ConfigError("[geometry] needs exactly one of 'device' (a built-in device) "
                          "or 'file' (a mesh file)")
    params = dict(_table("geometry.params", t.get("params", {})))
    if "device" in t:
        from .geometry import DEVICES

        dev = _str("geometry.device", t["device"], tuple(DEVICES))
        allowed = set(DEVICES[dev].parameters()) if params else set()
        bad = sorted(set(params) - allowed)
        if bad:
            raise ConfigError(f"geometry.params: device {dev!r} has no parameter {bad[0]!r}; "
                              f"it takes: {', '.join(sorted(allowed))}")
        return GeometryConfig(device=dev, params=params)
    if params:
        raise ConfigError("geometry.params only applies to a built-in device")
    return GeometryConfig(file=_str("geometry.file", t["file"]))


_PART_KEYS = {"id", "thickness", "material", "name", "Gc", "l", "n_gauss"}


def _part(i: int, raw: Any) -> PartConfig:
    path = f"parts[{i}]"
    t = _table(path, raw)
    names = _PART_KEYS | {k for m in MATERIALS.values() for k in m.config_keys}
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
    _keys("", raw, {"name", "description", "geometry", "parts", "bc", "load", "solver",
                    "phasefield", "output"}, {"geometry", "parts"})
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
    for key, what in (("bc", "boundary conditions"), ("load", "loads")):
        if key in raw and not isinstance(raw[key], list):
            raise ConfigError(f"{key}: must be a list of tables ([[{key}]]) of {what}")
    return SimulationConfig(
        name=name,
        description=_str("description", raw["description"]) if "description" in raw else "",
        geometry=_geometry(raw["geometry"]),
        parts=parts,
        bcs=tuple(bc_from_config(i, b) for i, b in enumerate(raw.get("bc", []))),
        loads=tuple(load_from_config(i, b) for i, b in enumerate(raw.get("load", []))),
        solver=_solver(raw.get("solver", {}), raw.get("phasefield", {})),
        phasefield=_section("phasefield", _without(raw.get("phasefield", {}),
                                                   ("crack_threshold", "initiation_threshold")),
                            PhaseFieldConfig, _PHASE),
        output=_section("output", raw.get("output", {}), OutputConfig, _OUTPUT),
        source=source,
    )


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error becomes a one-line ConfigError naming the file."""
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such configuration file")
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
        raise ConfigError(f"{path}: {exc}") from None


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
