"""Run the seed devices' built-in configurations, time them and read off what the seed shows.

    python benchmarks/seed_devices.py                         # all ten, seed mesh sizes
    python benchmarks/seed_devices.py matrix-gc0.1 --repeat 3 # median of 3 wall times
    python benchmarks/seed_devices.py --coarse                # the coarse meshes of the tests
    python benchmarks/seed_devices.py capsule-compression-glued --set parts[0].thickness=0.05
    python benchmarks/seed_devices.py matrix-gc0.3 --profile    # + where the time goes

Each run goes through ``gelshell.run.run_config`` exactly as ``gelshell run NAME`` does
(results folder, ParaView series, pictures), into ``--out``/NAME (default
results/seed_devices/NAME; an existing folder is replaced). One row per run: wall time,
steps, staggered / Newton iterations, tangent assemblies, peak force and its displacement,
crack initiation (monitored displacement or radial displacement, and where), how the run
ended, and per device:

* capsule: distance of the initiation point from the nearest hole rim / l, its polar angle;
* matrix: the longitudinal fibres broken at the end (a fibre is broken when no path of
  uncracked vertices, p >= 0.05, joins its two fixed ends inside the fibre), at
  initiation, and the imposed u/h at which each fibre first shows as broken;
* biosensor: distance of the initiation point (smallest p) and of the driving-energy peak
  (largest H) at initiation from the nearest sensor corner / l, the initiation point in
  the sensor's own coordinates (u, v), p along the base-side edge v = width / 2 and the
  median of p / p_hom.

Run one heavy job at a time on a shared machine; wall times are noisy, read ratios.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from gelshell.geometry.assembled import heart_sensor_coordinates
from gelshell.geometry.matrix import broken_fibres

SEEDS = ["capsule-compression", "capsule-shear", "capsule-compression-glued",
         "capsule-shear-glued", "matrix-gc0.1", "matrix-gc0.2",
         "matrix-gc0.3", "biosensor-gc0.3", "biosensor-gc0.6", "biosensor-gc1.2"]

#: Coarse meshes (the ones tests/test_seed_examples.py builds).
COARSE = {
    "capsule": ["geometry.params.size=0.05"],
    "matrix": ["geometry.params.size=0.05"],
    "biosensor": ["geometry.params.heart_size=1.5", "geometry.params.sensor_site_size=0.5",
                  "geometry.params.sensor_size=0.3"],
}


def coarse_overrides(name: str) -> list[str]:
    return COARSE[name.split("-")[0]]


def fibre_breaks(mesh: Any, folder: Path, h: float) -> dict[float, list[int]]:
    """{u/h of the first recorded step at which fibres are broken: those fibres} over the
    run's ParaView series (so the broken-fibre count at any imposed displacement can be
    read off; u is the monitored displacement of history.csv)."""
    from gelshell.results import read_history
    from gelshell.run import _series_files

    u = {int(float(r["step"])): float(r["displacement"])
         for r in read_history(folder / "history.csv")}
    seen: set[int] = set()
    out: dict[float, list[int]] = {}
    for step in sorted(_series_files(folder / "fields.pvd")):
        pk = _series_p(folder, step)
        new = sorted(set(broken_fibres(mesh, pk)) - seen) if pk is not None else []
        if new and step in u:
            out[round(u[step] / h, 3)] = new
            seen.update(new)
    return out


def _series_p(folder: Path, step: int) -> np.ndarray | None:
    """Nodal p of one recorded step from the run's ParaView series (None if absent)."""
    from gelshell.io import read_mesh_with_data
    from gelshell.run import _series_files

    f = _series_files(folder / "fields.pvd").get(step)
    return None if f is None else read_mesh_with_data(f)[1]["p"]


def describe(name: str, cfg: Any, folder: Path, summary: Any) -> dict[str, Any]:
    """Device-specific reading of a finished run (see the module docstring)."""
    from gelshell.run import build_mesh

    mesh = build_mesh(cfg)
    p = np.load(folder / "checkpoint.npz")["p"]
    ini = summary.initiation
    out: dict[str, Any] = {}
    l_frac = next(pt.l for pt in cfg.parts if pt.l is not None)
    if name.startswith("capsule") and ini:
        x = np.asarray(ini["point"], float)
        rim = mesh.points[mesh.vertex_sets["holes"]]
        out["from hole / l"] = float(np.linalg.norm(rim - x, axis=1).min()) / l_frac
        out["polar deg"] = float(np.degrees(np.arccos(np.clip(x[2] / np.linalg.norm(x),
                                                               -1, 1))))
    if name.startswith("matrix"):
        out["broken fibres (end)"] = broken_fibres(mesh, p)
        out["fibre breaks (u/h: fibres)"] = fibre_breaks(mesh, folder, cfg.parts[0].thickness)
        if ini:
            pi = _series_p(folder, int(ini["step"]))
            if pi is not None:
                out["broken fibres (initiation)"] = broken_fibres(mesh, pi)
    if name.startswith("biosensor") and ini:
        x = np.asarray(ini["point"], float)
        c = mesh.points[mesh.vertex_sets["sensor/corners"]]
        out["from corner / l"] = float(np.linalg.norm(c - x, axis=1).min()) / l_frac
        if ini.get("driving_point") is not None:
            xh = np.asarray(ini["driving_point"], float)
            out["H peak from corner / l"] = float(np.linalg.norm(c - xh, axis=1).min()) / l_frac
        u, v, _, _ = heart_sensor_coordinates(x[None, :], cfg.geometry.params)
        out["initiation (u, v)"] = [round(float(u[0]), 3), round(float(v[0]), 3)]
        out.update(_sensor_damage(mesh, cfg, folder, int(ini["step"])))
    return out


def _sensor_damage(mesh: Any, cfg: Any, folder: Path, step: int) -> dict[str, Any]:
    """How local the sensor's damage is at a step: p along its base-side edge (the edge
    vertices within 0.15 of v = width / 2 in the sensor's own coordinates) as (min, max),
    and the median over the sensor of p / p_hom, p_hom = 1 / (1 + 4 l (1 - K) H / Gc) the
    homogeneous AT2 value of each vertex's own H (1 = purely local damage)."""
    from gelshell.io import read_mesh_with_data
    from gelshell.phasefield import homogeneous_phase_field
    from gelshell.run import _series_files

    f = _series_files(folder / "fields.pvd").get(step)
    if f is None:
        return {}
    _, d, _ = read_mesh_with_data(f)
    part = next(pt for pt in cfg.parts if pt.Gc is not None)
    sv = mesh.vertex_sets["sensor"]
    edge = mesh.vertex_sets["sensor/edge"]
    _, v, _, width = heart_sensor_coordinates(mesh.points[edge], cfg.geometry.params)
    base = edge[v > width / 2 - 0.15]
    p, H = d["p"], d["H"]
    p_hom = homogeneous_phase_field(H[sv], part.Gc, part.l, part.material.K)
    return {"base-edge p": [round(float(p[base].min()), 4), round(float(p[base].max()), 4)],
            "median p/p_hom": round(float(np.median(p[sv] / p_hom)), 3)}


def run(name: str, overrides: list[str], out: Path) -> dict[str, Any]:
    from gelshell.config import load_config
    from gelshell.examples import example_path
    from gelshell.run import run_config

    cfg = load_config(example_path(name), overrides)
    folder = out / name
    if folder.exists():
        shutil.rmtree(folder)
    t0 = time.perf_counter()
    s = run_config(cfg, folder, quiet=True)
    wall = time.perf_counter() - t0
    import json

    man = json.loads((folder / "manifest.json").read_text())
    conv = man.get("convergence", {})
    rows = man.get("steps")
    row: dict[str, Any] = {
        "name": name, "wall": wall, "status": s.status, "steps": rows,
        "vertices": man["mesh"]["vertices"], "triangles": man["mesh"]["triangles"],
        "dofs": man.get("dofs"), "stagger": conv.get("stagger_iterations"),
        "newton": conv.get("newton_iterations"), "peak force": s.peak_force,
        "at displacement": s.peak_displacement,
    }
    ini = s.initiation
    if ini:
        radial = [b for b in cfg.bcs if b.type == "radial"]
        from gelshell.results import read_history

        hist = read_history(folder / "history.csv")
        r = next(h for h in hist if int(float(h["step"])) == int(ini["step"]))
        row["initiation lam"] = float(ini["lam"])
        row["initiation u"] = (float(ini["lam"]) * float(radial[0].amplitude) if radial
                               else float(r["displacement"]))
        row["initiation point"] = [round(float(v), 4) for v in ini["point"]]
    row.update(describe(name, cfg, folder, s))
    row["reason"] = s.reason
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", default=SEEDS)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--coarse", action="store_true", help="the coarse test meshes")
    ap.add_argument("--repeat", type=int, default=1, help="runs per config (median wall)")
    ap.add_argument("--out", type=Path, default=Path("results/seed_devices"))
    ap.add_argument("--profile", action="store_true",
                    help="cProfile each run; print the functions with most own/total time")
    args = ap.parse_args()
    for name in args.names:
        ov = (coarse_overrides(name) if args.coarse else []) + args.set
        walls = []
        for _ in range(args.repeat):
            if args.profile:
                import cProfile
                import pstats

                prof = cProfile.Profile()
                row = prof.runcall(run, name, ov, args.out)
                st = pstats.Stats(prof)
                st.sort_stats("cumulative").print_stats(25)
                st.sort_stats("tottime").print_stats(15)
            else:
                row = run(name, ov, args.out)
            walls.append(row["wall"])
            if args.repeat > 1:  # each run's row as it ends (iteration counts should agree)
                _print_row({"run": f"{len(walls)}/{args.repeat}", **row})
        row["wall"] = statistics.median(walls)
        row["walls"] = [round(w, 1) for w in walls]
        _print_row(row)


def _print_row(row: dict[str, Any]) -> None:
    print(" | ".join(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}"
                     for k, v in row.items()), flush=True)


if __name__ == "__main__":
    main()
