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

from .config import BCConfig, ConfigError, LoadConfig, SimulationConfig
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


def _bc(b: BCConfig, mesh: SurfaceMesh) -> Any:
    from . import bcs

    if b.type == "fixed":
        return bcs.Displacement.fixed(b.set, b.components)  # type: ignore[arg-type]
    if b.type == "displacement":
        return bcs.Displacement.prescribed(b.set, x=b.x, y=b.y, z=b.z)  # type: ignore[arg-type]
    if b.type == "symmetry":
        return bcs.Symmetry(b.set, b.normal, b.point)  # type: ignore[arg-type]
    if b.type == "antisymmetry":
        return bcs.Antisymmetry(b.set, b.normal, b.point)  # type: ignore[arg-type]
    if b.type == "clamp":
        return bcs.Clamp(b.set)  # type: ignore[arg-type]
    if b.type == "tie":
        kw = {} if b.tol is None else {"tol": b.tol}
        return bcs.Tie(b.slave, b.master, **kw)  # type: ignore[arg-type]
    if b.type == "radial":
        return bcs.RadialDisplacement(b.set, b.amplitude, b.axis, b.point)  # type: ignore[arg-type]
    if b.type == "halfturn":
        kw = {} if b.tol is None else {"tol": b.tol}
        return bcs.HalfTurn(b.set, b.axis, b.point, **kw)  # type: ignore[arg-type]
    raise ConfigError(f"unknown boundary condition type {b.type!r}")


def _load(ld: LoadConfig) -> Any:
    from . import loads

    if ld.type == "point":
        return loads.PointForce(ld.set, ld.force, ld.total)  # type: ignore[arg-type]
    if ld.type == "line":
        return loads.LineForce(ld.set, ld.force)  # type: ignore[arg-type]
    if ld.type == "pressure":
        return loads.Pressure(ld.value, ld.set)  # type: ignore[arg-type]
    raise ConfigError(f"unknown load type {ld.type!r}")


def build_model(cfg: SimulationConfig, mesh: SurfaceMesh) -> Any:
    """The :class:`~gelshell.fracture.FractureModel` of a configuration on ``mesh``."""
    from .fracture import FractureModel
    from .materials import Hydrogel, Ogden
    from .phasefield import PhaseFieldParams
    from .shell.model import Section

    present = set(int(p) for p in np.unique(mesh.part))
    sections, fracture = {}, {}
    for i, p in enumerate(cfg.parts):
        if p.id not in present:
            raise ConfigError(f"parts[{i}].id = {p.id}: the mesh has no part {p.id} "
                              f"(parts: {sorted(present)})")
        mat = Hydrogel(p.mu, p.chi, p.K) if p.material == "hydrogel" else \
            Ogden(p.mu, p.kappa, p.alpha)
        sections[p.id] = Section(p.thickness, mat, p.n_gauss)
        fracture[p.id] = PhaseFieldParams(p.Gc, p.l) if p.Gc is not None else None
    missing = sorted(present - set(sections))
    if missing:
        raise ConfigError(f"parts: the mesh has part {missing[0]} but no [[parts]] entry "
                          f"with id = {missing[0]}")
    pc = cfg.phasefield
    return FractureModel(mesh, sections, fracture, [_bc(b, mesh) for b in cfg.bcs],
                         [_load(ld) for ld in cfg.loads], laplacian=pc.laplacian,
                         precrack=[pc.precrack] if pc.precrack else [],
                         separate=pc.separate)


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


def _state_from(ck: dict[str, np.ndarray]) -> Any:
    """The FractureState of a checkpoint (:meth:`FractureState.from_arrays`)."""
    from .fracture import FractureState

    return FractureState.from_arrays(ck)


def _fields(model: Any, st: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Point and cell data of one state for ParaView (:meth:`FractureModel.output_fields`)."""
    return model.output_fields(st)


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
        from dataclasses import asdict

        rf.update_manifest(name=cfg.name, description=cfg.description, config=asdict(cfg),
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
    initiation = summary.initiation
    draw = cfg.output.pictures if pictures is None else pictures
    if draw and rf.rows and writer.last_state is not None:
        _pictures(cfg, model, rf, initiation)
    return summary


def _resume_state(rf: Any) -> Any:
    """The state to continue from: the checkpoint's; the history is cut to its rows."""
    ck = rf.load_checkpoint()
    state = _state_from(ck)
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


def _pictures(cfg: SimulationConfig, model: Any, rf: Any, initiation: Any) -> None:
    """The run's PNGs (as the seed's figures): the load curve ``force_displacement.png``;
    contours of effective stress / mu and of the phase field at each requested
    ``output.contour_levels`` (``stress_at_<level>.png``, ``phase_at_<level>.png``), at crack
    initiation (``*_initiation.png``) and at the last state (``*_final.png``).

    The curve is the monitored force against the monitored displacement (for a radial
    displacement, e.g. the heart's vessel wall: the total radial reaction against the mean
    radial displacement); a run without a monitored force plots the strain energy against
    the load factor. The contour
    levels are values of that abscissa: each picture shows the first recorded step at or
    beyond the level, read back from the ParaView series (levels beyond the run, or steps
    not written because of ``output.every``, are skipped with a log message). Stress is
    divided by each part's own mu. Only the fracturing parts are drawn when the mesh also
    has parts without a phase field (the sensor, not the heart), seen along their mean
    outward normal.
    """
    from .plots import plot_curves

    rows = rf.rows
    x, y, xlabel, ylabel = _curve(cfg, rows)
    steps = np.array([int(float(r["step"])) for r in rows])
    marks = []
    k_ini = None
    if initiation:
        k_ini = int(initiation["step"])
        sel = np.nonzero(steps == k_ini)[0]
        if len(sel):
            marks.append(("crack initiation", x[sel[0]], y[sel[0]]))
    plot_curves([(cfg.name, x, y)], rf.path / "force_displacement.png", xlabel=xlabel,
                ylabel=ylabel, title=cfg.name, marks=marks)
    sel_tri = _picture_triangles(model)
    view = _picture_view(model.mesh, sel_tri)
    series = _series_files(rf.path / "fields.pvd")
    wanted: list[tuple[str, int, str]] = []
    for level in cfg.output.contour_levels:
        hit = np.nonzero(np.abs(x) >= level * (1 - 1e-9))[0]
        if not len(hit):
            log.info("pictures: contour level %g not reached (largest %g)", level,
                     float(np.nanmax(np.abs(x))) if len(x) else float("nan"))
            continue
        wanted.append((f"at_{level:g}", int(steps[hit[0]]), f"{xlabel} = {x[hit[0]]:.4g}"))
    if k_ini is not None:
        wanted.append(("initiation", k_ini, f"crack initiation, {xlabel} = "
                       f"{x[steps == k_ini][0]:.4g}" if (steps == k_ini).any() else
                       "crack initiation"))
    for tag, step, what in wanted:
        f = series.get(step)
        if f is None:
            log.info("pictures: step %d (%s) is not in the ParaView series", step, tag)
            continue
        from .io import read_mesh_with_data

        _, point, cell = read_mesh_with_data(f)
        _contours(cfg, model, point["displacement"], point["p"],
                  cell["von_mises_over_mu"], sel_tri, view, rf.path, tag, what)
    ck = rf.load_checkpoint()
    st = _state_from(ck)
    point, cell = _fields(model, st)
    _contours(cfg, model, point["displacement"], st.p, cell["von_mises_over_mu"],
              sel_tri, view, rf.path, "final", f"last state, {xlabel} = "
              f"{x[-1]:.4g}" if len(x) else "last state")


def _curve(cfg: SimulationConfig, rows: list[dict[str, Any]]
           ) -> tuple[np.ndarray, np.ndarray, str, str]:
    """(x (k,), y (k,), x label, y label) of the run's load curve (see :func:`_pictures`)."""
    def col(name: str) -> np.ndarray:
        return np.array([float(r.get(name, np.nan)) for r in rows], float)

    f, d = col("force"), col("displacement")
    radial = [b for b in cfg.bcs if b.type == "radial"]
    if np.isfinite(f).any() and np.isfinite(d).any():
        if radial and not any(b.type == "displacement" for b in cfg.bcs):
            # the monitor is the radial condition (gelshell.fracture.FractureModel)
            return d, f, f"radial displacement of {radial[0].set}", "radial reaction"
        return d, f, "displacement", "force"
    return col("lam"), col("strain_energy"), "load factor", "strain energy"


def _picture_triangles(model: Any) -> np.ndarray:
    """(m,) bool: the triangles drawn in contour pictures (the fracturing parts, or all)."""
    sel = np.zeros(model.mesh.n_triangles, bool)
    sel[model.phasefield.active_triangles] = True
    return sel if sel.any() else np.ones(model.mesh.n_triangles, bool)


def _picture_view(mesh: SurfaceMesh, sel: np.ndarray) -> tuple[float, float]:
    """(elevation, azimuth) in degrees looking along the area-weighted mean outward normal
    of the selected triangles; the plot default for closed or symmetric surfaces. The
    elevation is capped at 60 degrees so that a flat sheet is seen in relief."""
    av = 0.5 * np.cross(*(mesh.points[mesh.triangles[sel]][:, k] -
                          mesh.points[mesh.triangles[sel]][:, 0] for k in (1, 2)))
    n = av.sum(axis=0)
    total = float(np.linalg.norm(av, axis=1).sum()) or 1.0
    if np.linalg.norm(n) < 0.2 * total:
        return (25.0, -60.0)
    n = n / np.linalg.norm(n)
    elev = float(np.degrees(np.arcsin(np.clip(n[2], -1.0, 1.0))))
    horiz = float(np.hypot(n[0], n[1]))
    azim = float(np.degrees(np.arctan2(n[1], n[0]))) if horiz > 1e-3 else -90.0
    return (float(np.clip(elev, -60.0, 60.0)), azim)


def _series_files(pvd: Path) -> dict[int, Path]:
    """step -> .vtu file of a ParaView series written by the run (empty if none)."""
    import xml.etree.ElementTree as ET

    if not pvd.is_file():
        return {}
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError:
        return {}
    out = {}
    for ds in root.iter("DataSet"):
        f = pvd.parent / ds.get("file", "")
        if f.is_file():
            out[int(round(float(ds.get("timestep", "nan"))))] = f
    return out


def _contours(cfg: SimulationConfig, model: Any, disp: np.ndarray, p: np.ndarray,
              stress: np.ndarray, sel: np.ndarray, view: tuple[float, float], folder: Path,
              tag: str, what: str) -> None:
    """stress_<tag>.png and phase_<tag>.png on the deformed selected triangles: disp
    (n, 3), p (n,), stress (m,) per triangle."""
    from .plots import plot_field

    mesh = model.mesh
    tri = mesh.triangles[sel]
    used = np.unique(tri)
    new = np.full(mesh.n_vertices, -1, np.int64)
    new[used] = np.arange(len(used))
    x = (mesh.points + np.asarray(disp))[used]
    plot_field(x, new[tri], np.asarray(stress)[sel], folder / f"stress_{tag}.png",
               title=f"{cfg.name}: effective stress / mu\n{what}", label="sigma_vm / mu",
               cmap="viridis", view=view)
    plot_field(x, new[tri], np.asarray(p)[used], folder / f"phase_{tag}.png",
               title=f"{cfg.name}: phase field p\n{what}", label="p", clim=(0.0, 1.0),
               cmap="inferno", view=view)
