"""docs/own_device.md: a plain STL written by the user's own generator
(docs/examples/own_device/bumpy_sphere.py) becomes a cracked sensor with nothing but the
TOML file docs/examples/own_device/sensor.toml: [[set]] makes the fixed base and the loaded
rim, [[patch]] places the sensor (refining the surface under it), a tie glues it. The
coarse build runs in the default suite; the coarse run to the crack is ``slow``."""

from __future__ import annotations

import runpy
import shutil
from pathlib import Path

import numpy as np
import pytest

from gelshell.config import load_config
from gelshell.run import build_mesh, build_model

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "own_device"
#: coarse: 12 rings (552 triangles), sensor elements 0.75, the surface refined to 1.0
COARSE = ["patch[0].size=0.75", "patch[0].refine=1.0"]


def _example(tmp_path: Path, rings: int = 12) -> Path:
    """The example's folder in tmp_path: bumpy.stl written by its generator, its TOML."""
    gen = runpy.run_path(str(EXAMPLE / "bumpy_sphere.py"))
    points, triangles = gen["bumpy_sphere"](rings)
    import meshio

    meshio.write(tmp_path / "bumpy.stl", meshio.Mesh(points, [("triangle", triangles)]))
    shutil.copy(EXAMPLE / "sensor.toml", tmp_path / "sensor.toml")
    return tmp_path / "sensor.toml"


def _corner_nearest_rim(mesh) -> np.ndarray:
    corners = mesh.points[mesh.vertex_sets["sensor/corners"]]
    return corners[np.argmax(corners[:, 2])]  # the rim is the opening at the top


def test_own_device_builds_from_the_stl_and_the_toml(tmp_path):
    """The STL has no sets and one part; the configuration gives it a held base, a
    dilated rim, a sensor of the asked size with its corners, the surface refined under
    it, the sensor tied (every sensor vertex a dependent of the surface) and only the
    sensor with a phase field; at lam = 1 the rim moves radially by 1."""
    cfg = load_config(_example(tmp_path), COARSE)
    mesh = build_mesh(cfg)
    assert sorted(np.unique(mesh.part).tolist()) == [0, 1]
    sensor = mesh.triangle_sets["sensor"]
    assert mesh.triangle_areas[sensor].sum() == pytest.approx(6.0 * 3.75, rel=0.02)
    site = mesh.triangle_sets["sensor/site"]
    assert mesh.edge_lengths[mesh.triangle_edges[site]].max() <= 1.0
    assert len(mesh.vertex_sets["sensor/corners"]) == 4
    # the turned sensor has a single highest corner, nearest the rim
    z = np.sort(mesh.points[mesh.vertex_sets["sensor/corners"], 2])
    assert z[-1] - z[-2] > 2.0
    model = build_model(cfg, mesh)
    dep = np.ones(model.amap.n, bool)
    dep[model.amap.free] = False
    s = mesh.vertex_sets["sensor"]
    assert dep[3 * s].all() and dep[3 * s + 1].all() and dep[3 * s + 2].all()
    assert set(np.unique(mesh.part[model.phasefield.active_triangles])) == {1}
    u = model.amap.expand(np.zeros(model.amap.n_free), 1.0)[:3 * mesh.n_vertices]
    u = u.reshape(-1, 3)
    rim = mesh.vertex_sets["rim"]
    np.testing.assert_allclose(np.linalg.norm(u[rim, :2], axis=1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(u[mesh.vertex_sets["base"]], 0.0)
    assert model.monitor == "rim"


@pytest.mark.slow
def test_own_device_sensor_cracks_first_at_its_corner_nearest_the_rim_coarse(tmp_path):
    """As the built-in heart's sensor (tests/test_seed_examples.py): the rim's dilation
    strains the wall most near it, and the turned sensor cracks first at its corner
    nearest the rim, early in the load path: at that corner to one sensor element (0.75
    here: on this coarse mesh the first cracked vertex is the corner or its neighbour on
    the edge, depending on the step sizes - measured: the corner for lam_end 0.4 in 4
    steps, the neighbour for 0.3 in 3), and not at any of the other three corners (> 3
    away). 1-3 min on the loaded 2-core machine (most of it
    compiling the Ogden kernels)."""
    from gelshell.fracture import run_fracture
    from gelshell.run import _options

    cfg = load_config(_example(tmp_path), COARSE + ["solver.lam_end=0.3",
                                                    "solver.steps=3"])
    mesh = build_mesh(cfg)
    res = run_fracture(build_model(cfg, mesh), cfg.solver.lam_end, cfg.solver.steps,
                       _options(cfg))
    ini = res.initiation
    assert ini is not None, res.reason
    assert 0.05 < ini.lam < 0.3
    corners = mesh.points[mesh.vertex_sets["sensor/corners"]]
    d = np.sort(np.linalg.norm(corners - ini.point, axis=1))
    assert np.linalg.norm(_corner_nearest_rim(mesh) - ini.point) == d[0] <= 0.75 * 1.05
    assert d[1] > 3.0
    assert np.all(np.diff(res.column("min_p")) <= 1e-12)
