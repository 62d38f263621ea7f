"""Run a simulation described by a configuration: build, solve, write results as it goes.

``run_config(cfg, folder)`` builds the mesh (a built-in device or a file, validated), the
parts' sections and fracture properties, the boundary conditions and loads, and follows the
load with the staggered fracture solver (:func:`gelshell.fracture.run_fracture`). Every
accepted step is written at once (atomically, :mod:`gelshell.results`): a row of
history.csv, a ParaView step, and a checkpoint of the solver state. Ctrl-C stops cleanly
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
                         separate=pc.separate)


def _options(cfg: SimulationConfig) -> Any:
    from .fracture import FractureOptions
    from .newton import NewtonOptions

    s = cfg.solver
    newton = NewtonOptions(rtol=s.newton_rtol, max_iter=s.newton_max_iter,
                           linear_solver=s.linear_solver)
    # increments bounded relative to the whole load path (not to what is left of it), so a
    # resumed run steps exactly as the uninterrupted one
    return FractureOptions(newton=newton, tol_p=s.staggered_tol,
                           dlam_min=1e-3 * abs(s.lam_end), dlam_max=0.25 * abs(s.lam_end),
                           tol_r=max(s.staggered_tol, s.newton_rtol),
                           max_stagger_running=s.staggered_max_iter,
                           crack_threshold=cfg.phasefield.initiation_threshold)


# ----------------------------------------------------------------------------- progress
@dataclass
class Progress:
    """One terminal line per step: step, load, force, min p, iterations, elapsed, time left.

    "left" extrapolates the load rate so far. Until a crack has started it is a lower bound,
    shown as ``>h:mm:ss``: the increments in which a crack starts and runs cost 10-100
    elastic ones (the seed-size capsule: 312 of 821 s in the one increment of the running
    crack), and nothing before them predicts that.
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
    return row


def _initiation_dict(ini: Any) -> dict[str, Any]:
    return {"step": int(ini.step), "lam": float(ini.lam), "vertex": int(ini.vertex),
            "point": [float(c) for c in ini.point], "p": float(ini.p),
            "driving_vertex": int(ini.driving_vertex),
            "driving_point": (None if ini.driving_point is None
                              else [float(c) for c in ini.driving_point]),
            "driving_H": float(ini.driving_H)}


def _state_arrays(st: Any, n_rows: int) -> dict[str, Any]:
    return {"lam": st.lam, "u": st.u, "p": st.p, "H": st.H, "step": st.step,
            "dlam": np.nan if st.dlam is None else st.dlam, "initiated": st.initiated,
            "peak_force": st.peak_force, "peak_lam": st.peak_lam, "rows": n_rows}


def _state_from(ck: dict[str, np.ndarray]) -> Any:
    from .fracture import FractureState

    dlam = float(ck["dlam"])
    return FractureState(lam=float(ck["lam"]), u=ck["u"].copy(), p=ck["p"].copy(),
                         H=ck["H"].copy(), step=int(ck["step"]),
                         dlam=None if np.isnan(dlam) else dlam,
                         initiated=bool(ck["initiated"]), peak_force=float(ck["peak_force"]),
                         peak_lam=float(ck["peak_lam"]))


def _fields(model: Any, st: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Point and cell data of one state for ParaView: effective stress divided by the mu
    of each triangle's own part (a stiff sensor on soft tissue reads in its own units);
    the part ids travel with the mesh."""
    shell = model.shell
    pe = model.phasefield.element_field(st.p)
    f = shell.point_fields(st.u, pe)
    mu = _mu_per_triangle(model)
    point = {"displacement": shell.dofs.displacements(st.u), "p": st.p, "H": st.H}
    cell = {"von_mises_over_mu": np.nanmax(f["von_mises"], axis=1) / mu,
            "stretch_max": np.nanmax(f["stretch_max"], axis=1), "p_element": pe}
    return point, cell


def _initial_record(model: Any, options: Any) -> Any:
    """The StepRecord of the unloaded state (what run_fracture reports as its step 0)."""
    st = model.initial_state()
    E, r, _ = model.forces(st.u, st.p, st.lam)
    rn = float(np.linalg.norm(model.amap.reduce_vector(r)))
    info = dict(newton_iterations=0, tangents=0, stagger_iterations=0, cutbacks=0, dp=0.0,
                running=False, converged=True, broken=False, wall=0.0)
    return model._record(0, st, r, E, rn, info, options)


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
    from .io import TimeSeriesWriter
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
        ck = rf.load_checkpoint()
        state = _state_from(ck)
        rf.truncate_history(int(ck["rows"]))
        log.info("resuming %s at step %d, load factor %.6g", folder, state.step, state.lam)
    else:
        rf.update_manifest(name=cfg.name, description=cfg.description, config=cfg.to_dict(),
                           versions=versions(), mesh=mesh.summary(), status="running",
                           timings={"mesh": t_mesh, "model": t_model},
                           dofs=int(model.amap.n_free))
    series = TimeSeriesWriter(folder / "fields.pvd", append=resume) if cfg.output.vtu else None
    progress = Progress(cfg.solver.lam_end, quiet=quiet,
                        lam0=state.lam if state is not None else 0.0)
    progress.header()
    n_rows = len(rf.rows)
    last_state: list[Any] = [state]

    def callback(rec: Any, st: Any) -> bool | None:
        nonlocal n_rows
        if getattr(rec, "initiation", None) is not None:
            # into the manifest at once: an interrupted run must not lose it
            rf.update_manifest(initiation=_initiation_dict(rec.initiation))
        rf.add_row(_row(rec))
        n_rows += 1
        if series is not None and (rec.step % cfg.output.every == 0 or rec.broken):
            point, cell = _fields(model, st)
            series.write(float(rec.step), mesh, point_data=point, cell_data=cell)
        rf.save_checkpoint(**_state_arrays(st, n_rows))
        last_state[0] = st
        progress.step(rec)
        if on_step is not None:
            on_step(rec)
        return None

    status, reason, result = "failed", "", None
    options = _options(cfg)
    try:
        if state is None:  # the unloaded state is step 0 of the history
            callback(_initial_record(model, options), model.initial_state())
        result = run_fracture(model, lam_end=cfg.solver.lam_end, n_steps=cfg.solver.steps,
                              options=options, state=state, callback=callback)
        status = "broken" if result.broken else ("completed" if result.completed else "stopped")
        reason = result.reason
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (resume with --resume)"
    finally:
        if series is not None:
            series.close()
    wall = time.perf_counter() - t_start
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
    draw = cfg.output.pictures if pictures is None else pictures
    if draw and rows and last_state[0] is not None:
        from .pictures import draw_pictures

        draw_pictures(rf.path, cfg.output.contour_levels)
    return RunSummary(folder, status, reason, len(rows), wall, initiation,
                      float(forces[k]) if k >= 0 else float("nan"),
                      float(disps[k]) if k >= 0 else float("nan"))


def _mu_per_triangle(model: Any) -> np.ndarray:
    """(m,) mu of each triangle's part (the unit of its stress in the series and pictures)."""
    secs = model.shell.sections
    return np.array([secs[int(p)].material.mu for p in model.mesh.part], float)
