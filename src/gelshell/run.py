"""Run a simulation described by a configuration: build, solve, write results as it goes.

``run_config(cfg, folder)`` builds the mesh (a built-in device or a file, validated), the
parts' sections and fracture properties, the boundary conditions and loads, and follows the
load with the staggered fracture solver (:func:`gelshell.fracture.run_fracture`). Every
accepted step is written at once, with one commit point (the checkpoint; see
:class:`_StepWriter` and docs/results.md): a row of history.csv, a ParaView step (every
``output.every`` steps; the last step is always in the series), and the checkpoint of the
solver state. The manifest names the force monitor and the fracturing parts (what the
pictures need besides the series). Ctrl-C stops cleanly after the last written step;
``resume=True`` continues from the checkpoint to the same result as an uninterrupted run,
after checking that the configuration and the mesh are the checkpoint's. A new run's folder
is created only once the model is built, and locked while the run writes. Pictures
(force-displacement, contours of effective stress and phase field) are drawn at the end.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from .config import ConfigError, SimulationConfig
from .mesh import MeshError, SurfaceMesh
from .results import to_json
from .schema import config_relative

log = logging.getLogger(__name__)

__all__ = ["build_mesh", "configure_mesh", "build_model", "run_config", "RunSummary",
           "Progress"]


# ----------------------------------------------------------------------------- building
def build_mesh(cfg: SimulationConfig) -> SurfaceMesh:
    """The configuration's mesh: a generated device, or a file read and validated, then
    made what the configuration says (:func:`configure_mesh`)."""
    from .validate import validate

    g = cfg.geometry
    if g.device is not None:
        from .geometry import generate

        try:
            mesh = generate(g.device, **g.params)
        except ValueError as exc:  # a range that depends on several parameters
            given = ", ".join(f"{k}={v!r}" for k, v in g.params.items())
            raise ConfigError(f"{cfg.source + ': ' if cfg.source else ''}geometry.params "
                              f"({given}) of device {g.device!r}: {exc}") from None
        checked, report = validate(mesh, merge=False)  # generated meshes are exact
    else:
        path = mesh_path(cfg)
        checked = read_checked(path)
    assert checked is not None
    return configure_mesh(cfg, checked)


def mesh_path(cfg: SimulationConfig) -> Path:
    """The mesh file of a configuration (a relative path is relative to the TOML file:
    :func:`gelshell.schema.config_relative`)."""
    name: str = cfg.geometry.file  # type: ignore[assignment]
    return Path(config_relative(name, Path(cfg.source).parent) if cfg.source else name)


def read_checked(path: Path) -> SurfaceMesh:
    """A mesh file read and validated (repairs logged as warnings naming the file); a
    MeshError names the file."""
    from .io import read_mesh
    from .validate import validate

    raw = read_mesh(path)  # its errors name the file
    try:
        checked, report = validate(raw, raise_on_error=False)
        report.raise_if_error(file=str(path))
    except MeshError as exc:  # one line naming the entity: name the file too
        raise MeshError(f"{path}: {exc}") from None
    for f in report.repairs:
        log.warning("mesh %s: %s", path, f.message)
    assert checked is not None
    return checked


def configure_mesh(cfg: SimulationConfig, mesh: SurfaceMesh) -> SurfaceMesh:
    """A validated mesh made what the configuration says, in this order: scaled from the
    mesh file's unit to the configuration's (``geometry.unit`` -> ``[units] length``), its
    named sets added (``[[set]]``, :func:`gelshell.selectors.define_sets`: selected on the
    face as given, in the configuration's units), moved to the mid-surface
    (``geometry.offset``, :mod:`gelshell.geometry.offset`), its patches placed
    (``[[patch]]``, :func:`gelshell.patch.place_patches`: after the sets, so that a patch
    may be centred on one, and on the reference surface the shell is integrated about, as
    the built-in heart's sensor lies on its mid-wall). Then a warning when the mesh size,
    the thicknesses and the phase-field lengths differ by orders of magnitude (a unit
    mistake, :func:`scale_warnings`). ``gelshell info FILE --config`` shows the same mesh a
    run would use."""
    g = cfg.geometry
    if g.unit is not None and cfg.units.length is not None and g.unit != cfg.units.length:
        from .config import LENGTH_UNITS

        factor = LENGTH_UNITS[g.unit] / LENGTH_UNITS[cfg.units.length]
        mesh = mesh.replace(points=mesh.points * factor)
        log.info("mesh scaled by %g (%s -> %s)", factor, g.unit, cfg.units.length)
    if cfg.sets:
        from .selectors import define_sets

        mesh = define_sets(mesh, cfg.sets, cfg.source)
    if g.offset != "mid":
        from .geometry.offset import offset_mesh

        try:
            mesh = offset_mesh(mesh, g.offset, {p.id: p.thickness for p in cfg.parts})
        except MeshError as exc:
            where = f"{cfg.source}: " if cfg.source else ""
            raise MeshError(f"{where}geometry.offset: {exc}") from None
    if cfg.patches:
        from .patch import place_patches

        try:
            mesh = place_patches(mesh, cfg.patches)
        except (MeshError, ValueError) as exc:
            raise MeshError(f"{cfg.source + ': ' if cfg.source else ''}[[patch]]: "
                            f"{exc}") from None
    for message in scale_warnings(cfg, mesh):
        log.warning("%s%s", f"{cfg.source}: " if cfg.source else "", message)
    return mesh


def scale_warnings(cfg: SimulationConfig, mesh: SurfaceMesh) -> list[str]:
    """Messages for lengths that differ by orders of magnitude, the mark of a unit
    mistake (a mesh in mm with a thickness in m): a part's thickness above the mesh's
    size (bounding-box diagonal) or below 1e-4 of it, a phase-field length l below 1/100
    or above 1000 mean edge lengths. Each names the numbers. Why these bounds: a thin
    shell is thinner than its body, but not ten thousand times (a real membrane on a
    device of a few mm is some um); a phase field is resolved from about l = h and
    meaningless far below it, and l of a thousand elements is a mesh far finer than its
    crack (the numbers are not a quality check, only an order-of-magnitude one)."""
    if mesh.n_triangles == 0:
        return []
    size = float(np.linalg.norm(mesh.points.max(0) - mesh.points.min(0)))
    h = float(mesh.edge_lengths.mean())
    unit = f" {cfg.units.length}" if cfg.units.length else ""
    out = []
    for i, p in enumerate(cfg.parts):
        if p.thickness > size or p.thickness < 1e-4 * size:
            out.append(f"parts[{i}].thickness = {p.thickness:g}{unit} but the mesh is "
                       f"{size:.4g}{unit} across: a unit mistake? (geometry.unit, [units])")
        if p.l is not None and (p.l < 1e-2 * h or p.l > 1e3 * h):
            out.append(f"parts[{i}].l = {p.l:g}{unit} but the mean edge length is "
                       f"{h:.4g}{unit}: a unit mistake? (geometry.unit, [units])")
    return out


def build_model(cfg: SimulationConfig, mesh: SurfaceMesh) -> Any:
    """The :class:`~gelshell.fracture.FractureModel` of a configuration on ``mesh``."""
    from .fracture import FractureModel
    from .phasefield import PhaseFieldParams
    from .shell.model import Section

    from .config import check_sets

    check_sets(cfg, mesh)
    present = set(int(p) for p in np.unique(mesh.part))
    sections, fracture = {}, {}
    for i, p in enumerate(cfg.parts):
        if p.id not in present:
            raise ConfigError(f"parts[{i}].id = {p.id}: the mesh has no part {p.id} "
                              f"(parts: {sorted(present)})")
        sections[p.id] = Section(p.thickness, p.material, p.n_gauss)
        fracture[p.id] = (PhaseFieldParams(p.Gc, p.l, p.phasefield_model
                                           or cfg.phasefield.model)
                          if p.Gc is not None else None)
    missing = sorted(present - set(sections))
    if missing:
        raise ConfigError(f"parts: the mesh has part {missing[0]} but no [[parts]] entry "
                          f"with id = {missing[0]}")
    pc = cfg.phasefield
    return FractureModel(mesh, sections, fracture, list(cfg.bcs), list(cfg.loads),
                         laplacian=pc.laplacian,
                         precrack=[pc.precrack] if pc.precrack else [],
                         separate=pc.separate, obstacles=list(cfg.obstacles),
                         irreversibility=pc.irreversibility)


def _options(cfg: SimulationConfig) -> Any:
    """The run's :class:`~gelshell.fracture.FractureOptions`: the configuration's
    (``cfg.solver.options``) with the increment bounds, unless given, relative to the whole
    load path (1e-3 and 1/4 of |lam_end|, not of what is left of it), so a resumed run
    steps exactly as the uninterrupted one."""
    o = cfg.solver.options
    lam_end = abs(cfg.solver.lam_end)
    return dataclasses.replace(
        o, dlam_min=1e-3 * lam_end if o.dlam_min is None else o.dlam_min,
        dlam_max=0.25 * lam_end if o.dlam_max is None else o.dlam_max)


# ----------------------------------------------------------------------------- progress
#: the flags at the end of a progress line, and what each means (printed in the header)
FLAGS = {"running": "a crack ran at a fixed load",
         "NOT-CONVERGED": "accepted without meeting the tolerances (doubtful)",
         "broken": "the break: the run ends here",
         "at-break": "stopped inside the running increment where the break was found: "
                     "the state is that iterate, not an equilibrium"}


def step_flags(rec: Any) -> list[str]:
    """The :data:`FLAGS` of one step record. A step that stopped at the break inside its
    running increment (``at_break``: what ``stop_when_broken`` asks for) is not flagged
    NOT-CONVERGED: its solve did not fail, the run ended there by design."""
    at_break = bool(getattr(rec, "at_break", False))
    return [k for k, on in (("running", rec.running),
                            ("NOT-CONVERGED", not rec.converged and not at_break),
                            ("broken", rec.broken), ("at-break", at_break)) if on]


@dataclass
class Progress:
    """One terminal line per step, under a header that names each column with its unit.

    Columns: step, load factor, monitored displacement and force (the monitor of the
    manifest: the first displacement-controlled set along its direction), min p (1 intact,
    0 cracked), the step's Newton and staggered iterations, the whole run's elapsed time
    (across resumes: ``elapsed0`` is what earlier sessions took) and the time left, then
    the flags of :data:`FLAGS`.

    Time left: the measured cost of the recent steps per unit of load factor (the last
    ``window`` steps; step 0, which includes compiling the kernels, is left out) times the
    load still to go. Why not the load rate since the start: the first steps include the
    compilation (an estimate of 10x too much at step 1), and a crack that runs at a fixed
    load costs 10-100 elastic increments (docs/seed_devices.md#wall-times) which no earlier
    step predicts. So the figure is marked uncertain (``?``) while a crack may still start
    or is running, i.e. until a crack has started and the last step was not running.
    """

    lam_end: float
    quiet: bool = False
    stream: TextIO | None = None  # None: sys.stderr at the time of printing
    t0: float = dataclasses.field(default_factory=time.perf_counter)
    lam0: float = 0.0
    cracked: bool = False
    monitor: dict[str, Any] | None = None  # the manifest's "monitor" entry
    units: dict[str, str] | None = None    # the manifest's "units" entry ([units])
    elapsed0: float = 0.0                  # seconds of earlier sessions (a resumed run)
    window: int = 5
    _recent: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    _lam_prev: float | None = None

    def header(self) -> None:
        if self.quiet:
            return
        for line in self.header_lines():
            print(line, file=self.stream or sys.stderr, flush=True)

    def header_lines(self) -> list[str]:
        """The legend and the column titles (without printing them)."""
        m = self.monitor or {}
        where = f"of set {m['set']!r}" if m.get("set") else "of the monitored set"
        if m.get("kind") == "radial":
            along = "radially (mean of its vertices)"
        elif m.get("direction") is not None:
            along = "along (" + ", ".join(f"{c:g}" for c in m["direction"]) + ")"
        else:
            along = "along its prescribed direction"
        u = self.units
        length, force = (f"[{u['length']}]", f"[{u['force']}]") if u else \
            ("[length]", "[stress x length^2, stress as mu]")
        lines = [f"load factor lam: 0 -> {self.lam_end:g}; disp: displacement {where} "
                 f"{along} {length}; force: its reaction {along} {force}",
                 "min p: smallest phase field (1 intact, 0 cracked); newton, stagger: "
                 "iterations of the step; elapsed, left: h:mm:ss of the whole run, left "
                 "from the recent steps' cost, '?' while a crack may start or run",
                 "flags: " + "; ".join(f"{k} = {v}" for k, v in FLAGS.items())]
        note = _compile_note()
        if note:
            lines.append(note)
        lines.append(f"{'step':>5s} {'lam':>9s} {'disp':>11s} {'force':>11s} {'min p':>7s} "
                     f"{'newton':>6s} {'stagger':>7s} {'elapsed':>8s} {'left':>9s}  flags")
        return lines

    def step(self, rec: Any) -> None:
        if self.quiet:
            return
        print(self.line(rec), file=self.stream or sys.stderr, flush=True)

    def line(self, rec: Any) -> str:
        """The progress line of step ``rec`` (updates the cost estimate)."""
        el = self.elapsed0 + time.perf_counter() - self.t0
        if self._lam_prev is not None and rec.step > 0:
            self._recent.append((abs(rec.lam - self._lam_prev), float(rec.wall)))
            self._recent = self._recent[-self.window:]
        self._lam_prev = rec.lam
        self.cracked = self.cracked or rec.cracked_vertices > 0
        dlam = sum(d for d, _ in self._recent)
        rate = sum(w for _, w in self._recent) / dlam if dlam > 0 else float("nan")
        left = rate * max(abs(self.lam_end - rec.lam), 0.0)
        if rec.broken or abs(rec.lam) >= abs(self.lam_end) * (1 - 1e-12):
            left = 0.0
        left_s = _hms(left)
        if np.isfinite(left) and left > 0 and (not self.cracked or rec.running):
            left_s += "?"
        flags = step_flags(rec)
        return (f"{rec.step:5d} {rec.lam:9.4g} {rec.displacement_monitor:11.4e} "
                f"{rec.force:11.4e} {rec.min_p:7.4f} {rec.newton_iterations:6d} "
                f"{rec.stagger_iterations:7d} {_hms(el):>8s} {left_s:>9s}"
                + ("  " + " ".join(flags) if flags else ""))


def _compile_note() -> str | None:
    """The line saying that the element kernels will be compiled before step 0, or None.

    numba: the on-disk cache lacks a kernel the run calls, for its argument types
    (:func:`gelshell.shell.fastforms.cached`; e.g. the first run after installing: ~18 CPU
    s, started in the background before the mesh,
    :func:`gelshell.shell.model.compile_fast_kernels`).
    JAX: no persistent compilation cache (``GELSHELL_JAX_CACHE`` unset, as in a script,
    or an empty folder), so this process traces and compiles its kernels itself. Why a
    check of the caches and not a timer: the line must come before the silence, and only
    when a compilation will really happen (a JAX cache that exists may still miss for a
    new mesh size: then nothing is said)."""
    import os

    try:
        from .shell import fastforms
        from .shell.model import fast_kernel_calls
    except Exception:  # noqa: BLE001 - no kernels, nothing to say
        return None
    if not fastforms.cached(fast_kernel_calls()):
        return ("compiling element kernels (first run on this machine, ~30 s) before "
                "step 0 ...")
    jax_cache = os.environ.get("GELSHELL_JAX_CACHE")
    if not jax_cache or not Path(jax_cache).is_dir() or not any(Path(jax_cache).iterdir()):
        return "compiling the JAX element kernels (no compilation cache yet) before step 0 ..."
    return None


def _hms(t: float) -> str:
    if not np.isfinite(t):
        return "-"
    t = int(round(t))
    return f"{t // 3600}:{t % 3600 // 60:02d}:{t % 60:02d}"


# ----------------------------------------------------------------------------- records
def _row(rec: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"step": rec.step, "lam": rec.lam, "displacement": rec.displacement_monitor,
                           "force": rec.force}
    for name, r in rec.reaction.items():
        for c, v in zip("xyz", r):
            row[f"reaction_{name}_{c}"] = float(v)
    for name in ("strain_energy", "crack_energy", "min_p", "cracked_vertices",
                 "newton_iterations", "tangents", "stagger_iterations", "cutbacks", "dp",
                 "residual", "running", "converged", "broken", "at_break", "wall"):
        v = getattr(rec, name)
        row[name] = int(v) if isinstance(v, (bool, np.bool_)) else v
    for name, (fn, ft, along, travel, n_in) in getattr(rec, "obstacles", {}).items():
        # per obstacle: normal and tangential contact force, the force along its reported
        # direction and its travel along it (gelshell.contact)
        row[f"obstacle_{name}_normal"] = fn
        row[f"obstacle_{name}_tangential"] = ft
        row[f"obstacle_{name}_force"] = along
        row[f"obstacle_{name}_travel"] = travel
        row[f"obstacle_{name}_contact_vertices"] = n_in
    return row


def _initiation_dict(ini: Any) -> dict[str, Any]:
    """The manifest's ``initiation``: the :class:`~gelshell.fracture.Initiation` as plain
    data (``lam`` and ``displacement`` located between steps, ``located`` says how: "cut
    back" | "interpolated" | "step";
    ``step_lam`` / ``step_displacement`` the first cracked step's; NaN as None)."""

    def num(v: float) -> float | None:
        return float(v) if np.isfinite(v) else None

    return {"step": int(ini.step), "lam": float(ini.lam), "vertex": int(ini.vertex),
            "point": [float(c) for c in ini.point], "p": float(ini.p),
            "displacement": num(ini.displacement), "located": str(ini.located),
            "lam_tolerance": num(ini.lam_tolerance), "step_lam": num(ini.step_lam),
            "step_displacement": num(ini.step_displacement), "probes": int(ini.probes),
            "driving_vertex": int(ini.driving_vertex),
            "driving_point": (None if ini.driving_point is None
                              else [float(c) for c in ini.driving_point]),
            "driving_H": float(ini.driving_H)}


@dataclass
class RunSummary:
    folder: Path
    status: str           # completed | broken | stopped | interrupted | failed
    reason: str
    steps: int
    wall: float
    initiation: dict[str, Any] | None
    peak_force: float
    peak_displacement: float
    # steps accepted without converging (history.csv converged = 0), but for the one that
    # stopped at the break inside its running increment (that one is ``at_break``)
    unconverged: tuple[int, ...] = ()
    wall_total: float = float("nan")   # the whole run's solve time, across resumes
    # the step whose state is the iterate at which the break was found inside its running
    # increment (history.csv at_break = 1; not an equilibrium), None if there is none
    at_break: int | None = None


#: configuration keys a resumed run may change (what is written, not what is computed);
#: a change is accepted and recorded in the manifest's "resumed" list
#: (solver.max_steps says where the run stops, not what it computes up to there: raised, it
#: lets a run stopped by it go on)
RESUME_HARMLESS = ("description", "output.every", "output.vtu", "output.pictures",
                   "output.contour_levels", "output.folder", "solver.max_steps")


def run_config(cfg: SimulationConfig, folder: str | Path | None = None, resume: bool = False,
               quiet: bool = False, pictures: bool | None = None,
               on_step: Callable[[Any], None] | None = None) -> RunSummary:
    """Run ``cfg`` into ``folder`` (default ``results/<name>``); see the module docstring.

    ``on_step(record)`` is called after each step has been written (a hook for tests and
    front ends; raising KeyboardInterrupt there behaves like Ctrl-C).

    A new run creates its folder only once the mesh and the model are built, so a
    configuration that fails there leaves no folder; the folder is locked while the run
    lives (:mod:`gelshell._lock`). ``resume=True`` continues from the folder's checkpoint
    (from the start if the run never reached one) and refuses a configuration or mesh
    that differs from the checkpoint's, but for :data:`RESUME_HARMLESS` keys.
    """
    from .results import ResultsFolder

    folder = Path(folder if folder is not None else
                  (cfg.output.folder or Path("results") / cfg.name))
    rf = ResultsFolder(folder, resume=resume, lock=True, deferred=not resume)
    try:
        return _run(cfg, rf, quiet, pictures, on_step)
    finally:
        rf.close()


def _run(cfg: SimulationConfig, rf: Any, quiet: bool, pictures: bool | None,
         on_step: Callable[[Any], None] | None) -> RunSummary:
    """:func:`run_config` in its (possibly not yet opened) results folder ``rf``."""
    from .fracture import run_fracture
    from .results import mesh_fingerprint, versions

    t_start = time.perf_counter()
    config = _canonical(cfg)
    if rf.committed is not None:
        _check_resume(rf, config)
    from .shell.model import compile_fast_kernels

    compile_fast_kernels()  # numba compiles (or loads) while the mesh and model are built
    t0 = time.perf_counter()
    mesh = build_mesh(cfg)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = build_model(cfg, mesh)
    model.shell.prepare_kernels()  # XLA compiles (or loads) the JAX kernels meanwhile too
    t_model = time.perf_counter() - t0
    mesh_sha = mesh_fingerprint(mesh)
    state = None
    if rf.committed is not None:
        old = str(rf.committed["mesh_sha256"]) if "mesh_sha256" in rf.committed else mesh_sha
        if old != mesh_sha:
            raise ConfigError(f"{rf.path}: --resume with a different mesh than the run's "
                              f"(mesh fingerprint {old[:12]} -> {mesh_sha[:12]}); resume with "
                              f"the run's mesh or start a new run")
        state = _resume_state(rf)
    else:
        if rf.deferred:
            rf.open()
        rf.update_manifest(name=cfg.name, description=cfg.description, config=config,
                           source=cfg.source, versions=versions(), mesh=mesh.summary(),
                           status="running", timings={"mesh": t_mesh, "model": t_model},
                           dofs=int(model.amap.n_free))
        rf.update_manifest(monitor=model.describe_monitor(),
                           fracturing_parts=model.fracturing_parts())
        if cfg.units.length or cfg.units.stress:  # what the numbers of the results are in
            rf.update_manifest(units=cfg.units.derived())
    stamp = {"config": to_json(config, indent=None, sort_keys=True), "mesh_sha256": mesh_sha}
    writer = _StepWriter(cfg, rf, model, state, quiet, on_step, stamp)
    status, reason, result, error = "failed", "", None, None
    ended = _ended(rf, cfg) if state is not None else None
    try:
        if ended is not None:
            status, reason = ended
        else:
            result = run_fracture(model, lam_end=cfg.solver.lam_end, n_steps=cfg.solver.steps,
                                  options=_options(cfg), state=state, callback=writer,
                                  max_steps=cfg.solver.max_steps)
            status = "broken" if result.broken else ("completed" if result.completed
                                                     else "stopped")
            reason = result.reason
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (resume with --resume)"
    except Exception as exc:  # noqa: BLE001 - recorded in the manifest, then raised
        error, status, reason = exc, "failed", _error_text(exc)
    if error is None:
        try:
            writer.close()
        except Exception as exc:  # noqa: BLE001 - as above
            error, status, reason = exc, "failed", _error_text(exc)
    wall = time.perf_counter() - t_start
    summary = _finish(rf, result, status, reason, wall)
    if error is not None:
        raise error
    draw = cfg.output.pictures if pictures is None else pictures
    if draw and rf.rows and writer.last_state is not None:
        from .pictures import draw_pictures

        try:
            draw_pictures(rf.path, cfg.output.contour_levels)
        except OSError as exc:
            rf.update_manifest(status="failed", reason=f"drawing the pictures: "
                                                       f"{_error_text(exc)}")
            raise
    return summary


def _error_text(exc: BaseException) -> str:
    """One line for the manifest's reason."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _canonical(cfg: SimulationConfig) -> dict[str, Any]:
    """The configuration's TOML tables as plain JSON values (what is stored and compared)."""
    return json.loads(to_json(cfg.to_dict(), indent=None, sort_keys=True))


def _check_resume(rf: Any, config: dict[str, Any]) -> None:
    """Refuse a resume whose configuration differs from the checkpoint's, except in
    :data:`RESUME_HARMLESS` keys (accepted and recorded in the manifest)."""
    from .results import changed_keys

    ck = rf.committed
    if "config" not in ck:
        log.warning("%s: the checkpoint does not record its configuration (an older "
                    "gelshell); the resumed run's cannot be compared with it", rf.path)
        return
    old = json.loads(str(ck["config"]))
    changed = changed_keys(old, config)
    bad = [k for k in changed
           if not any(k == h or k.startswith(h + ".") or k.startswith(h + "[")
                      for h in RESUME_HARMLESS)]
    if bad:
        shown = "; ".join(f"{k}: {_value_at(old, k)} -> {_value_at(config, k)}"
                          for k in bad[:4])
        more = f" and {len(bad) - 4} more" if len(bad) > 4 else ""
        raise ConfigError(f"{rf.path}: --resume with a changed configuration ({shown}{more});"
                          f" resume with the run's configuration (manifest.json, \"config\") "
                          f"or start a new run")
    if changed:
        log.warning("%s: resuming with changed %s (harmless)", rf.path, ", ".join(changed))
        resumed = list(rf.manifest.get("resumed", []))
        resumed.append({"step": int(ck["step"]),
                        "changed": {k: [_value_at(old, k), _value_at(config, k)]
                                    for k in changed}})
        rf.update_manifest(resumed=resumed)


def _value_at(d: Any, key: str) -> Any:
    """The value at a dotted / indexed key of :func:`gelshell.results.changed_keys`
    (``None`` where absent)."""
    import re

    for part in re.findall(r"[^.\[\]]+|\[\d+\]", key):
        if part.startswith("["):
            i = int(part[1:-1])
            d = d[i] if isinstance(d, list) and i < len(d) else None
        else:
            d = d.get(part) if isinstance(d, dict) else None
    return d


def _ended(rf: Any, cfg: SimulationConfig) -> tuple[str, str] | None:
    """(status, reason) when the checkpointed run had already ended (it broke, reached
    ``solver.max_steps``, or gave up after too many unconverged steps) and its end may not
    have been recorded (a kill just after the last checkpoint): resuming must not step
    on. None otherwise."""
    ck = rf.committed
    opts = cfg.solver.options
    if bool(ck.get("broken", False)) and opts.stop_when_broken:
        rule = str(ck.get("restart.broken_by", ""))
        return "broken", (f"broken at step {int(ck['step'])} (lam = {float(ck['lam']):.6g})"
                          + (f": {rule}" if rule else ""))
    if int(ck["step"]) >= cfg.solver.max_steps:
        return "stopped", (f"stopped at lam = {float(ck['lam']):.6g}: "
                           f"{cfg.solver.max_steps} steps (solver.max_steps)")
    if "restart.stalls" in ck and int(ck["restart.stalls"]) >= opts.max_unconverged:
        return "stopped", f"{int(ck['restart.stalls'])} unconverged steps in a row"
    return None


def _resume_state(rf: Any) -> Any:
    """The state to continue from: the checkpoint's (the folder was rolled back to it)."""
    from .fracture import FractureState

    state = FractureState.from_arrays(rf.committed)
    log.info("resuming %s at step %d, load factor %.6g", rf.path, state.step, state.lam)
    return state


class _StepWriter:
    """The run's callback: writes each accepted step at once, with one commit point.

    Per step: the ParaView step file (every ``output.every`` steps and when broken) under
    its final name but not yet in the .pvd, the history row, the initiation into the
    manifest, then the checkpoint (the commit point: state, number of rows, the series'
    entries, the configuration and mesh fingerprints), then the .pvd that names the new
    step file. A kill anywhere leaves a checkpoint and files that are its own or later;
    opening the folder for a resume cuts the history to the checkpoint's rows and the
    series to its entries (:class:`~gelshell.io.TimeSeriesWriter` ``steps``), so nothing
    past the commit point survives. :meth:`close` also writes the last step into the
    series if ``every`` skipped it (with a new commit), so the folder alone has the final
    state. The .pvd time is the load factor (its magnitude, for a decreasing load path);
    each step file carries the load factor, the monitored displacement and force as
    field data."""

    def __init__(self, cfg: SimulationConfig, rf: Any, model: Any, state: Any, quiet: bool,
                 on_step: Callable[[Any], None] | None, stamp: dict[str, str]) -> None:
        from .io import TimeSeriesWriter

        self.cfg, self.rf, self.model, self.on_step = cfg, rf, model, on_step
        self.stamp = stamp
        ck = rf.committed if state is not None else None
        steps = [tuple(e) for e in json.loads(str(ck["series"]))] \
            if ck is not None and "series" in ck else []
        if ck is not None and "series" not in ck:  # an older checkpoint: keep the .pvd's
            series = TimeSeriesWriter(rf.path / "fields.pvd", append=True)
        else:  # rolled back to the commit point (or a new series)
            series = TimeSeriesWriter(rf.path / "fields.pvd", steps=steps)  # type: ignore[arg-type]
        self.series = series if cfg.output.vtu else None
        self.progress = Progress(cfg.solver.lam_end, quiet=quiet,
                                 lam0=state.lam if state is not None else 0.0,
                                 monitor=model.describe_monitor(),
                                 units=(cfg.units.derived() if cfg.units.length
                                        or cfg.units.stress else None),
                                 elapsed0=float(rf.manifest.get("timings", {})
                                                .get("solve_total", 0.0)) if state is not None else 0.0)
        self.progress.header()
        self.n_rows = len(rf.rows)
        self.last_state = state
        self.checkpoint: dict[str, Any] | None = None  # the last commit's entries
        self.unwritten: tuple[Any, Any] | None = None  # (record, state) not in the series

    def __call__(self, rec: Any, st: Any) -> bool | None:
        if getattr(rec, "initiation", None) is not None:
            # into the manifest at once: an interrupted run must not lose it
            self.rf.update_manifest(initiation=_initiation_dict(rec.initiation))
        self.rf.add_row(_row(rec))
        self.n_rows += 1
        wrote = False
        if self.series is not None:
            if rec.step % self.cfg.output.every == 0 or rec.broken:
                self._write(rec, st)
                wrote = True
            else:
                self.unwritten = (rec, st)
        self.checkpoint = {**st.to_arrays(), "rows": self.n_rows, "broken": bool(rec.broken)}
        self._commit()
        if wrote:
            self.series.publish()  # type: ignore[union-attr]
        self.last_state = st
        self.progress.step(rec)
        if self.on_step is not None:
            self.on_step(rec)
        return None

    def _commit(self) -> None:
        entries = self.series.entries if self.series is not None else []
        self.rf.save_checkpoint(**self.checkpoint, series=json.dumps(entries), **self.stamp)

    def _write(self, rec: Any, st: Any) -> None:
        point, cell = self.model.output_fields(st)
        fields = {"load_factor": rec.lam, "monitored_displacement": rec.displacement_monitor,
                  "monitored_force": rec.force, "step": rec.step}
        self.series.write(abs(float(rec.lam)), self.model.mesh,  # type: ignore[union-attr]
                          point_data=point, cell_data=cell, publish=False,
                          field_data={k: float(v) for k, v in fields.items()
                                      if np.isfinite(v)})
        self.unwritten = None

    def close(self) -> None:
        if self.series is None:
            return
        if self.unwritten is not None and self.unwritten[1] is self.last_state \
                and self.checkpoint is not None:
            self._write(*self.unwritten)
            self._commit()
            self.series.publish()
        self.series.close()


def _rejected(before: dict[str, Any], result: Any) -> dict[str, int]:
    """The manifest's ``rejected`` entry: the work of the attempts the stepping cut back
    (``FractureResult.rejected``: attempts, their staggered and Newton iterations and
    tangent assemblies), this session's added to the earlier sessions' (``before``). Why:
    a step's counts are its accepted attempt's, so without these the work thrown away is
    seen only in the wall times (docs/phasefield.md#increments-that-overshoot-measured).
    Not in ``convergence``, which a resumed run reproduces exactly: a killed session never
    writes its share, so after a kill these are a lower bound."""
    now = getattr(result, "rejected", None) or {}
    return {k: int(before.get(k, 0)) + int(now.get(k, 0))
            for k in ("attempts", "stagger", "newton", "tangents")}


def _finish(rf: Any, result: Any, status: str, reason: str, wall: float) -> RunSummary:
    """Write the final manifest entries (status, peak, totals) and summarise the run."""
    rows = rf.rows
    forces = np.array([float(r.get("force", np.nan)) for r in rows], float) if rows else \
        np.zeros(0)
    disps = np.array([float(r.get("displacement", np.nan)) for r in rows], float) if rows else \
        np.zeros(0)
    k = int(np.nanargmax(forces)) if len(forces) and np.isfinite(forces).any() else -1
    initiation = None
    if result is not None and result.initiation is not None:
        initiation = _initiation_dict(result.initiation)
    elif rf.manifest.get("initiation"):  # recorded by the callback (interrupted, resumed)
        initiation = rf.manifest["initiation"]
    timings = dict(rf.manifest.get("timings", {}))
    timings["solve_total"] = timings.get("solve_total", 0.0) + wall
    # the iterate at the break (stop_when_broken inside a running increment) is recorded
    # with converged = 0 but is not a failed solve: it is not an unconverged step
    # (rows of a folder written before the at_break column have none, or "" once a
    # resumed run added the column: not at the break)
    at_break = [int(float(r["step"])) for r in rows if r.get("at_break") in ("1", 1)]
    unconverged = tuple(int(float(r["step"])) for r in rows
                        if not int(float(r.get("converged", 1)))
                        and r.get("at_break") not in ("1", 1))
    rf.update_manifest(status=status, reason=reason, steps=len(rows), timings=timings,
                       unconverged_steps=list(unconverged),
                       at_break_step=at_break[-1] if at_break else None,
                       initiation=initiation,
                       peak={"force": float(forces[k]) if k >= 0 else None,
                             "displacement": float(disps[k]) if k >= 0 else None,
                             "step": int(rows[k]["step"]) if k >= 0 else None},
                       convergence={"newton_iterations": int(sum(r.get("newton_iterations", 0)
                                                                 for r in rows)),
                                    "stagger_iterations": int(sum(r.get("stagger_iterations", 0)
                                                                  for r in rows)),
                                    "cutbacks": int(sum(r.get("cutbacks", 0) for r in rows))},
                       rejected=_rejected(rf.manifest.get("rejected") or {}, result))
    return RunSummary(rf.path, status, reason, len(rows), wall, initiation,
                      float(forces[k]) if k >= 0 else float("nan"),
                      float(disps[k]) if k >= 0 else float("nan"), unconverged,
                      float(timings["solve_total"]), at_break[-1] if at_break else None)
