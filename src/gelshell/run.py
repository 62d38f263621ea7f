"""Run a simulation described by a configuration: build, solve, write results as it goes.

``run_config(cfg, folder)`` builds the mesh (a built-in device or a file, validated), the
parts' sections and fracture properties, the boundary conditions and loads, and follows the
load with the staggered fracture solver (:func:`gelshell.fracture.run_fracture`). Every
accepted step is written at once (atomically, :mod:`gelshell.results`): a row of
history.csv, a ParaView step (every ``output.every`` steps; the last step is always in the
series), and a checkpoint of the solver state. The manifest names the force monitor and
the fracturing parts (what the pictures need besides the series). Ctrl-C stops cleanly
after the last written step; ``resume=True`` continues from the checkpoint. Pictures
(force-displacement, contours of effective stress and phase field) are drawn at the end.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from .config import ConfigError, SimulationConfig
from .mesh import SurfaceMesh

log = logging.getLogger(__name__)

__all__ = ["build_mesh", "build_model", "run_config", "RunSummary", "Progress"]


# ----------------------------------------------------------------------------- building
def build_mesh(cfg: SimulationConfig) -> SurfaceMesh:
    """The configuration's mesh: a generated device, or a file read and validated."""
    from .validate import validate

    g = cfg.geometry
    if g.device is not None:
        from .geometry import generate

        mesh = generate(g.device, **g.params)
        checked, report = validate(mesh, merge=False)  # generated meshes are exact
    else:
        from .io import read_mesh

        path = Path(g.file)  # type: ignore[arg-type]
        if not path.is_absolute() and cfg.source:
            path = Path(cfg.source).parent / path
        checked, report = validate(read_mesh(path))
        for f in report.repairs:
            log.warning("mesh %s: %s", path, f.message)
    assert checked is not None
    return checked


def build_model(cfg: SimulationConfig, mesh: SurfaceMesh) -> Any:
    """The :class:`~gelshell.fracture.FractureModel` of a configuration on ``mesh``."""
    from .fracture import FractureModel
    from .phasefield import PhaseFieldParams
    from .shell.model import Section

    present = set(int(p) for p in np.unique(mesh.part))
    sections, fracture = {}, {}
    for i, p in enumerate(cfg.parts):
        if p.id not in present:
            raise ConfigError(f"parts[{i}].id = {p.id}: the mesh has no part {p.id} "
                              f"(parts: {sorted(present)})")
        sections[p.id] = Section(p.thickness, p.material, p.n_gauss)
        fracture[p.id] = PhaseFieldParams(p.Gc, p.l) if p.Gc is not None else None
    missing = sorted(present - set(sections))
    if missing:
        raise ConfigError(f"parts: the mesh has part {missing[0]} but no [[parts]] entry "
                          f"with id = {missing[0]}")
    pc = cfg.phasefield
    return FractureModel(mesh, sections, fracture, list(cfg.bcs), list(cfg.loads),
                         laplacian=pc.laplacian,
                         precrack=[pc.precrack] if pc.precrack else [],
                         separate=pc.separate, obstacles=list(cfg.obstacles))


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
@dataclass
class Progress:
    """One terminal line per step: step, load, force, min p, iterations, elapsed, time left.

    "left" extrapolates the load rate so far. Until a crack has started it is a lower bound,
    shown as ``>h:mm:ss``: the increments in which a crack starts and runs cost 10-100
    elastic ones (docs/seed_devices.md#wall-times), and nothing before them predicts that.
    """

    lam_end: float
    quiet: bool = False
    stream: TextIO = sys.stderr
    t0: float = dataclasses.field(default_factory=time.perf_counter)
    lam0: float = 0.0
    cracked: bool = False

    def header(self) -> None:
        if not self.quiet:
            print(f"{'step':>5s} {'load':>9s} {'disp':>11s} {'force':>11s} {'min p':>7s} "
                  f"{'newton':>6s} {'stagger':>7s} {'elapsed':>8s} {'left':>9s}",
                  file=self.stream, flush=True)

    def step(self, rec: Any) -> None:
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        done = (rec.lam - self.lam0) / (self.lam_end - self.lam0) if self.lam_end != self.lam0 \
            else 1.0
        left = el * (1 - done) / done if done > 1e-9 else float("nan")
        self.cracked = self.cracked or rec.cracked_vertices > 0
        left_s = _hms(left) if self.cracked or not np.isfinite(left) else ">" + _hms(left)
        flag = " running" if rec.running else ""
        print(f"{rec.step:5d} {rec.lam:9.4g} {rec.displacement_monitor:11.4e} "
              f"{rec.force:11.4e} {rec.min_p:7.4f} {rec.newton_iterations:6d} "
              f"{rec.stagger_iterations:7d} {_hms(el):>8s} {left_s:>9s}{flag}",
              file=self.stream, flush=True)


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
                 "residual", "running", "converged", "broken", "wall"):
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
    return {"step": int(ini.step), "lam": float(ini.lam), "vertex": int(ini.vertex),
            "point": [float(c) for c in ini.point], "p": float(ini.p),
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


def run_config(cfg: SimulationConfig, folder: str | Path | None = None, resume: bool = False,
               quiet: bool = False, pictures: bool | None = None,
               on_step: Callable[[Any], None] | None = None) -> RunSummary:
    """Run ``cfg`` into ``folder`` (default ``results/<name>``); see the module docstring.

    ``on_step(record)`` is called after each step has been written (a hook for tests and
    front ends; raising KeyboardInterrupt there behaves like Ctrl-C).
    """
    from .fracture import run_fracture
    from .results import ResultsFolder, versions

    folder = Path(folder if folder is not None else
                  (cfg.output.folder or Path("results") / cfg.name))
    rf = ResultsFolder(folder, resume=resume)
    t_start = time.perf_counter()
    t0 = time.perf_counter()
    mesh = build_mesh(cfg)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = build_model(cfg, mesh)
    t_model = time.perf_counter() - t0
    state = None
    if resume:
        state = _resume_state(rf)
    else:
        rf.update_manifest(name=cfg.name, description=cfg.description, config=cfg.to_dict(),
                           versions=versions(), mesh=mesh.summary(), status="running",
                           timings={"mesh": t_mesh, "model": t_model},
                           dofs=int(model.amap.n_free))
        rf.update_manifest(monitor=model.describe_monitor(),
                           fracturing_parts=model.fracturing_parts())
    writer = _StepWriter(cfg, rf, model, state, quiet, on_step)
    status, reason, result = "failed", "", None
    try:
        result = run_fracture(model, lam_end=cfg.solver.lam_end, n_steps=cfg.solver.steps,
                              options=_options(cfg), state=state, callback=writer)
        status = "broken" if result.broken else ("completed" if result.completed else "stopped")
        reason = result.reason
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (resume with --resume)"
    finally:
        writer.close()
    wall = time.perf_counter() - t_start
    summary = _finish(rf, result, status, reason, wall)
    draw = cfg.output.pictures if pictures is None else pictures
    if draw and rf.rows and writer.last_state is not None:
        from .pictures import draw_pictures

        draw_pictures(rf.path, cfg.output.contour_levels)
    return summary


def _resume_state(rf: Any) -> Any:
    """The state to continue from: the checkpoint's; the history is cut to its rows."""
    from .fracture import FractureState

    ck = rf.load_checkpoint()
    state = FractureState.from_arrays(ck)
    rf.truncate_history(int(ck["rows"]))
    log.info("resuming %s at step %d, load factor %.6g", rf.path, state.step, state.lam)
    return state


class _StepWriter:
    """The run's callback: writes each accepted step at once (history row, checkpoint,
    ParaView step every ``output.every`` steps and when broken, initiation into the
    manifest), prints its progress line. :meth:`close` also writes the last step into the
    series if ``every`` skipped it, so the folder alone has the final state."""

    def __init__(self, cfg: SimulationConfig, rf: Any, model: Any, state: Any, quiet: bool,
                 on_step: Callable[[Any], None] | None) -> None:
        from .io import TimeSeriesWriter

        self.cfg, self.rf, self.model, self.on_step = cfg, rf, model, on_step
        resume = state is not None
        self.series = TimeSeriesWriter(rf.path / "fields.pvd", append=resume) \
            if cfg.output.vtu else None
        self.progress = Progress(cfg.solver.lam_end, quiet=quiet,
                                 lam0=state.lam if state is not None else 0.0)
        self.progress.header()
        self.n_rows = len(rf.rows)
        self.last_state = state
        self.unwritten: tuple[int, Any] | None = None  # (step, state) not in the series

    def __call__(self, rec: Any, st: Any) -> bool | None:
        if getattr(rec, "initiation", None) is not None:
            # into the manifest at once: an interrupted run must not lose it
            self.rf.update_manifest(initiation=_initiation_dict(rec.initiation))
        self.rf.add_row(_row(rec))
        self.n_rows += 1
        if self.series is not None:
            if rec.step % self.cfg.output.every == 0 or rec.broken:
                self._write(rec.step, st)
            else:
                self.unwritten = (rec.step, st)
        self.rf.save_checkpoint(**st.to_arrays(), rows=self.n_rows)
        self.last_state = st
        self.progress.step(rec)
        if self.on_step is not None:
            self.on_step(rec)
        return None

    def _write(self, step: int, st: Any) -> None:
        point, cell = self.model.output_fields(st)
        self.series.write(float(step), self.model.mesh,  # type: ignore[union-attr]
                          point_data=point, cell_data=cell)
        self.unwritten = None

    def close(self) -> None:
        if self.series is None:
            return
        if self.unwritten is not None and self.unwritten[1] is self.last_state:
            self._write(*self.unwritten)
        self.series.close()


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
    rf.update_manifest(status=status, reason=reason, steps=len(rows), timings=timings,
                       initiation=initiation,
                       peak={"force": float(forces[k]) if k >= 0 else None,
                             "displacement": float(disps[k]) if k >= 0 else None,
                             "step": int(rows[k]["step"]) if k >= 0 else None},
                       convergence={"newton_iterations": int(sum(r.get("newton_iterations", 0)
                                                                 for r in rows)),
                                    "stagger_iterations": int(sum(r.get("stagger_iterations", 0)
                                                                  for r in rows)),
                                    "cutbacks": int(sum(r.get("cutbacks", 0) for r in rows))})
    return RunSummary(rf.path, status, reason, len(rows), wall, initiation,
                      float(forces[k]) if k >= 0 else float("nan"),
                      float(disps[k]) if k >= 0 else float("nan"))
