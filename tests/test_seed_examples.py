"""The seed devices' built-in configurations (issue 5): they parse, state the seed's
parameters, build their models on coarse meshes, and a coarse run shows the seed's
behaviour. Measured runs at the seed's sizes: docs/seed_devices.md."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from gelshell.config import load_config
from gelshell.examples import example_names, example_path
from gelshell.run import build_mesh, build_model

SEEDS = ["capsule-compression", "capsule-shear", "capsule-compression-glued",
         "capsule-shear-glued", "matrix-gc0.1", "matrix-gc0.2",
         "matrix-gc0.3", "biosensor-gc0.3", "biosensor-gc0.6", "biosensor-gc1.2"]

#: Coarse meshes: seconds to build, same element-count buckets across tests.
COARSE = {
    "capsule-compression": ["geometry.params.size=0.1"],
    "capsule-shear": ["geometry.params.size=0.14"],
    "capsule-compression-glued": ["geometry.params.size=0.1"],
    "capsule-shear-glued": ["geometry.params.size=0.14"],
    "matrix": ["geometry.params.size=0.08"],
    "biosensor": ["geometry.params.heart_size=2.5", "geometry.params.sensor_site_size=0.6",
                  "geometry.params.sensor_size=0.6"],
}


def coarse(name: str) -> list[str]:
    return COARSE.get(name, COARSE.get(name.split("-")[0], []))


def test_examples_are_listed():
    assert set(SEEDS) <= set(example_names())


@pytest.mark.parametrize("name", SEEDS)
def test_config_states_the_seed_parameters(name):
    """Nondimensional groups of docs/theory.md#seed-devices, read from the files as shipped."""
    cfg = load_config(example_path(name))
    assert cfg.name == name and cfg.description
    gel = [p for p in cfg.parts if p.material.name == "hydrogel"]
    assert len(gel) == 1
    g = gel[0]
    assert (g.material.mu, g.material.chi) == (1.0, 2.17)
    if name.startswith("capsule"):
        assert g.l == pytest.approx(0.06) and g.Gc == pytest.approx(0.3e-3)  # R = 1, mu = 1
    elif name.startswith("matrix"):
        level = float(name.split("gc")[1])
        assert g.thickness == 0.1
        assert g.l / g.thickness == pytest.approx(0.06)
        assert g.Gc / (g.material.mu * g.thickness) == pytest.approx(level * 1e-3)
    else:
        level = float(name.split("gc")[1])
        assert g.l == 1.0 and g.Gc / (g.material.mu * g.l) == pytest.approx(level * 1e-4)
        tissue = [p for p in cfg.parts if p.material.name == "ogden"]
        assert len(tissue) == 3
        for p in tissue:
            m = p.material
            assert (m.mu / g.material.mu, m.kappa / g.material.mu, m.alpha, p.thickness) == (
                0.1, 1.0, -20.0, 3.0)


@pytest.mark.parametrize("name", SEEDS)
def test_config_builds_its_model_coarse(name):
    cfg = load_config(example_path(name), coarse(name))
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    assert model.amap.n_free > 0
    u1 = model.amap.expand(np.zeros(model.amap.n_free), 1.0)[:3 * mesh.n_vertices]
    u1 = u1.reshape(-1, 3)
    if name == "capsule-compression":
        # a frictionless plate touching the pole's contact face (t/2 above it) at lam = 0
        (o,) = model.contact.obstacles
        t = cfg.parts[0].thickness
        assert model.describe_monitor()["obstacle"] == "plate"
        assert o.friction == "frictionless"
        u0 = model.amap.expand(np.zeros(model.amap.n_free), 0.0)
        assert model.contact.gaps(u0, 0.0).min() == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(o.translation(1.0), [0, 0, -0.3])
        assert o.point[2] == pytest.approx(1.0 + t / 2)
    elif name == "capsule-shear":
        (o,) = model.contact.obstacles
        assert o.friction == "bonded" and model.describe_monitor()["obstacle"] == "plate"
        np.testing.assert_allclose(o.direction(), [1, 0, 0])
        # squeezed by 0.11 R up to lam = 0.3, then slid by 0.2 R along x
        np.testing.assert_allclose(o.translation(0.3), [0, 0, -0.11])
        np.testing.assert_allclose(o.translation(1.0), [0.2, 0, -0.11])
        assert mesh.points[:, 1].min() == 0.0 and mesh.points[:, 2].min() == 0.0
    elif name == "capsule-compression-glued":
        assert model.monitor == "top"
        np.testing.assert_allclose(model.direction, [0, 0, -1])
        np.testing.assert_allclose(u1[mesh.vertex_sets["top"], 2], -0.065)
    elif name == "capsule-shear-glued":
        assert model.monitor == "top"
        np.testing.assert_allclose(model.direction, [1, 0, 0])
        top = u1[mesh.vertex_sets["top"]]
        np.testing.assert_allclose(top[:, [0, 2]], np.tile([0.09, 0.0], (len(top), 1)))
        # the quarter model: cut at y = 0 (mirror) and z = 0 (half-turn about y)
        assert mesh.points[:, 1].min() == 0.0 and mesh.points[:, 2].min() == 0.0
        assert len(model.phasefield.tied) == (len(mesh.vertex_sets["sym_z"]) - 1) // 2
    elif name.startswith("matrix"):
        assert model.monitor == "middle"
        np.testing.assert_allclose(model.direction, [0, 0, 1])
        for side in ("left", "right"):
            np.testing.assert_array_equal(u1[mesh.vertex_sets[side]], 0.0)
    else:
        # radial dilation of the vessel wall: lam * amplitude * e_r, no axial motion
        # (amplitude 0.5, 1.0 for the highest Gc, which does not crack by 0.5)
        amp = 1.0 if name == "biosensor-gc1.2" else 0.5
        assert model.monitor == "heart/vessel_wall"
        wall = mesh.vertex_sets["heart/vessel_wall"]
        r = mesh.points[wall, :2]
        er = r / np.linalg.norm(r, axis=1, keepdims=True)
        np.testing.assert_allclose(u1[wall, :2], amp * er, atol=1e-12)
        np.testing.assert_array_equal(u1[wall, 2], 0.0)
        np.testing.assert_array_equal(u1[mesh.vertex_sets["heart/fixed"]], 0.0)
        # every sensor vertex is tied (no unknowns of its own), the heart's are free
        dep = np.ones(model.amap.n, bool)
        dep[model.amap.free] = False
        sensor = mesh.vertex_sets["sensor"]
        assert dep[3 * sensor].all() and dep[3 * sensor + 2].all()
        # only the sensor has a phase field
        assert set(np.unique(mesh.part[model.phasefield.active_triangles])) == {3}


@pytest.mark.parametrize("rotation", [0.0, 0.5, -1.0])
def test_heart_sensor_device_is_one_snapped_mesh(rotation):
    """The sensor lies on the heart's facets after snapping (zero gap), so the tie holds
    at a tight tolerance and a rigid motion of the heart moves the sensor rigidly; the
    heart's sensor site covers a turned sensor too."""
    from gelshell.geometry import generate
    from gelshell.tie import project_slave

    mesh = generate("heart-sensor", heart_size=2.5, sensor_site_size=0.6, sensor_size=0.6,
                    rotation=rotation)
    assert sorted(np.unique(mesh.part).tolist()) == [0, 1, 2, 3]
    proj = project_slave(mesh, "sensor", "heart/sensor_site", tol=1e-9)
    assert proj.distance.max() < 1e-9 * 40


def test_capsule_half_is_the_full_models_upper_half():
    from gelshell.geometry import generate

    half = generate("capsule-half", size=0.14)
    full = generate("capsule-full", size=0.14)
    assert half.area == pytest.approx(full.area / 2, rel=1e-12)
    # the cut is the only boundary besides the hole rims
    cut = half.edge_set_indices("sym_y")
    rims = half.edge_set_indices("holes")
    assert len(cut) + len(rims) == len(half.boundary_edges)
    assert (half.points[half.vertex_sets["sym_y"], 1] == 0.0).all()


def _stop_at_initiation(rec, st) -> bool:
    """run_fracture callback: end the run with the step at which the crack starts (its
    initiation is located within that step's increment, before the callback sees it)."""
    return rec.initiation is not None


def _initiation(name: str, overrides: list[str]) -> tuple[object, np.ndarray, object]:
    """(FractureResult, initiation point (3,), mesh) of a run of a built-in config, up to
    the step at which the crack starts (the steps after it change nothing of the
    initiation: the coarse biosensor run's 18 steps to lam = 1 took 6 more after it)."""
    from gelshell.fracture import run_fracture
    from gelshell.run import _options

    cfg = load_config(example_path(name), overrides)
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    res = run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, _options(cfg),
                       callback=_stop_at_initiation)
    assert res.initiation is not None, res.reason
    return res, res.initiation.point, mesh


def _base_corner_distance(cfg, x: np.ndarray) -> float:
    """Distance, in the sensor's own coordinates, of a point from the corner (length / 2,
    width / 2), the one nearest the base for the shipped turn."""
    from gelshell.geometry.assembled import heart_sensor_coordinates

    u, v, length, width = heart_sensor_coordinates(np.asarray(x, float)[None, :],
                                                   cfg.geometry.params)
    return float(np.hypot(u[0] - length / 2, v[0] - width / 2))


#: Coarse biosensor run: heart 2.5, sensor 0.6 l, vessel dilated to 1.0 (twice the
#: shipped amplitude, so that the coarse, smoother field cracks within the load path).
RUN = COARSE["biosensor"] + ["bc[1].amplitude=1.0", "solver.steps=10"]


def test_biosensor_cracks_first_at_its_corner_nearest_the_base_coarse():
    """Seed: the sensor cracks first at its corner. Coarse run of the shipped config (the
    sensor turned 0.5 rad, so one corner lies nearest the base, where the vessel's
    dilation strains the wall most): the first cracked vertex is the sensor's corner
    (u, v) = (3, 1.875) to the snap onto the heart's facets, within the load path; p only
    decreases (history, up to the initiation: the run stops there). The aligned sensor
    starts mid base-side edge instead (docs/seed_devices.md). (Measured: initiation at
    step 11, lam 0.3169; ~15 s CPU.)"""
    res, x, mesh = _initiation("biosensor-gc0.3", RUN)
    cfg = load_config(example_path("biosensor-gc0.3"), RUN)
    corners = mesh.points[mesh.vertex_sets["sensor/corners"]]
    assert np.linalg.norm(corners - x, axis=1).min() < 1e-12  # a corner vertex ...
    assert _base_corner_distance(cfg, x) < 0.02  # ... the one nearest the base
    assert 0.05 < res.initiation.lam < 1.0
    minp = res.column("min_p")
    assert np.all(np.diff(minp) <= 1e-12)


@pytest.mark.slow
def test_biosensor_cracks_later_for_higher_gc():
    """Seed: the sensor cracks later for higher Gc. Heart 1.0, sensor 0.15 l (h_ele / l
    1.5x the seed's): the vessel's radial displacement at initiation grows with Gc (the
    configs' travels differ, so lam * amplitude is compared), and each starts at the
    corner nearest the base (the seed's other claim; the sensor is turned). ~9 min."""
    ov = ["geometry.params.heart_size=1.0", "geometry.params.sensor_site_size=0.3",
          "geometry.params.sensor_size=0.15"]
    disp = []
    for name in ("biosensor-gc0.3", "biosensor-gc0.6", "biosensor-gc1.2"):
        res, x, mesh = _initiation(name, ov)
        cfg = load_config(example_path(name), ov)
        amp = next(b.amplitude for b in cfg.bcs if b.type == "radial")
        disp.append(res.initiation.lam * amp)
        sensor = mesh.points[mesh.vertex_sets["sensor"]]
        assert np.linalg.norm(sensor - x, axis=1).min() < 1e-12  # the sensor cracks
        assert _base_corner_distance(cfg, x) < 0.02  # at its corner nearest the base
    assert disp[0] < disp[1] < disp[2]


def _elastic_reaction(mesh, bcs, monitor: str, direction, lam: float) -> float:
    """Reaction on ``monitor`` along ``direction`` of the intact shell (no phase field) of
    the capsule configs' section at load factor ``lam`` (static Newton path)."""
    from gelshell.materials import Hydrogel
    from gelshell.problem import solve_static
    from gelshell.shell.model import Section

    sol = solve_static(mesh, Section(0.03, Hydrogel(1.0, 2.17, 1e-3)), bcs, lam_end=lam,
                       n_steps=2)
    return float(sol.reaction(monitor) @ np.asarray(direction, float))


@functools.lru_cache(maxsize=None)
def _full_sphere(size: float):
    """The full capsule of the two reaction checks below (one mesh for both: generated
    and its kernels compiled once)."""
    from gelshell.geometry import generate

    return generate("capsule-full", size=size, load_cap=0.45)


def test_capsule_eighth_reaction_matches_the_full_sphere():
    """Issue 5: the reduced model's reaction matches a full-sphere coarse run (within 2 %;
    the meshes are exact mirror copies, so the match is to the solver tolerance at any
    size: measured 1e-14 at h = 0.14 and at h = 0.1). Intact shell, the compression
    set-up at 1/4 of the travel (beyond the linear range)."""
    from gelshell.bcs import Displacement, Symmetry
    from gelshell.geometry import generate

    size, u = 0.14, 0.02
    eighth = generate("capsule-eighth", size=size, load_cap=0.45)
    bcs8 = [Symmetry("sym_x", (1, 0, 0)), Symmetry("sym_y", (0, 1, 0)),
            Symmetry("sym_z", (0, 0, 1)), Displacement.prescribed("top", z=-u)]
    r8 = _elastic_reaction(eighth, bcs8, "top", (0, 0, -1), 1.0)
    full = _full_sphere(size)
    on_x = np.nonzero(np.all(np.isclose(full.points, [1.0, 0.0, 0.0], atol=1e-12), axis=1))[0]
    vs = dict(full.vertex_sets)
    vs["x_axis"] = on_x
    full = full.replace(vertex_sets=vs)
    bcs = [Displacement.prescribed("top", z=-u), Displacement.prescribed("bottom", z=u),
           Displacement.fixed("pole_top", "xy"), Displacement.fixed("pole_bottom", "xy"),
           Displacement.fixed("x_axis", "y")]  # rigid motions only
    r_full = _elastic_reaction(full, bcs, "top", (0, 0, -1), 1.0)
    assert r8 > 0
    assert 4 * r8 == pytest.approx(r_full, rel=0.02)


def _run(name: str, overrides: list[str]):
    """(FractureResult, mesh, cfg) of a run of a built-in config (no results folder)."""
    from gelshell.fracture import run_fracture
    from gelshell.run import _options

    cfg = load_config(example_path(name), overrides)
    mesh = build_mesh(cfg)
    model = build_model(cfg, mesh)
    return run_fracture(model, cfg.solver.lam_end, cfg.solver.steps, _options(cfg)), mesh, cfg


def _rim_distance(mesh, x) -> float:
    rim = mesh.points[mesh.vertex_sets["holes"]]
    return float(np.linalg.norm(rim - np.asarray(x, float), axis=1).min())


def test_capsule_compression_glued_damages_first_at_a_hole_and_softens():
    """Fast version of the glued-cap capsule check (h = 0.05 R ~ l, up to the force peak, ~20 s):
    once damage is noticeable (min p < 0.95) the least intact vertex lies next to a hole
    and moves towards it: within 3 l of a rim throughout and within 2.5 l at the last step
    (measured 2.6 l -> 2.0 l; the hole radius 0.05 R is below l, so the smoothed damage
    centres on the meridian below the hole, not on the rim; the whole run's crack starts
    1.05 l from it, see the slow test). The load curve softens (secant stiffness falls by
    > 20 % before the peak)."""
    res, mesh, cfg = _run("capsule-compression-glued", ["geometry.params.size=0.05",
                                                        "solver.lam_end=0.55",
                                                        "solver.steps=6"])
    l = cfg.parts[0].l
    f = res.column("force")
    d = res.column("displacement_monitor")
    assert np.all(np.diff(f) > 0)  # still rising up to u/R = 0.036
    secant = f[1:] / d[1:]
    assert secant[-1] < 0.8 * secant[0]
    damaged = [r for r in res.history if r.min_p < 0.95]
    assert len(damaged) >= 2
    dist = [_rim_distance(mesh, r.min_p_point) for r in damaged]
    assert max(dist) < 3 * l
    assert dist[-1] < 2.5 * l and dist[-1] < dist[0]


@pytest.mark.slow
def test_capsule_compression_glued_cracks_suddenly_at_a_hole_coarse():
    """The whole coarse run (h = 0.05 R, ~3 min): the force peaks, then drops by > 40 % in
    one step (the crack runs at a fixed load), and the crack starts within 1.5 l of a
    hole rim (measured: 1.05 l, below the hole nearest the pole)."""
    res, mesh, cfg = _run("capsule-compression-glued", ["geometry.params.size=0.05"])
    l = cfg.parts[0].l
    assert res.initiation is not None
    assert _rim_distance(mesh, res.initiation.point) < 1.5 * l
    f = res.column("force")
    k = res.initiation.step
    assert f[k] < 0.6 * f[k - 1]
    assert f.max() > f[k - 1]  # softening before the drop: the peak came earlier


@pytest.mark.slow
def test_capsule_shear_glued_quarter_cracks_at_the_cap_edge_and_runs_into_a_hole_coarse():
    """The whole coarse shear run on the quarter model (h = 0.06 R, ~2-4 min): the force
    softens, then drops by > 25 % in one step; the crack starts within l of the loaded
    cap's edge (measured: polar angle 24.7 deg, the cap's edge at 25.8) and by the end
    a path of cracked vertices (p < 0.05) joins it to a hole rim (measured: the nearest
    hole, p = 0.045 on its rim)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    res, mesh, cfg = _run("capsule-shear-glued", ["geometry.params.size=0.06"])
    l = cfg.parts[0].l
    assert res.initiation is not None
    x = np.asarray(res.initiation.point)
    polar = np.arccos(x[2] / np.linalg.norm(x))
    assert abs(polar - 0.45) < l  # on the unit sphere: arc length = angle
    f = res.column("force")
    k = res.initiation.step
    assert f[k] < 0.75 * f[k - 1]
    assert f.max() > f[k - 1]
    p = res.state.p
    cracked = p < 0.05
    e = mesh.edges[cracked[mesh.edges].all(axis=1)]
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(mesh.n_vertices,) * 2)
    _, comp = connected_components(g, directed=False)
    rim = mesh.vertex_sets["holes"]
    reached = comp[rim[cracked[rim]]]
    assert comp[res.initiation.vertex] in reached


def test_matrix_damages_central_fibres_first_and_less_for_higher_gc():
    """Fast version of the matrix check (coarse h = 0.08, up to a third of the travel,
    before any crack): the least intact vertex is on a central longitudinal fibre (1 or 2
    of 0..3) next to the loaded middle line, and at every load the damage is smaller for
    the higher Gc (so it initiates later): min p(Gc 0.1e-3) < min p(Gc 0.3e-3)."""
    ov = ["geometry.params.size=0.08", "solver.lam_end=0.35", "solver.steps=4"]
    minp = {}
    for name in ("matrix-gc0.1", "matrix-gc0.3"):
        res, mesh, _ = _run(name, ov)
        fibres = {k: set(np.unique(mesh.triangles[mesh.triangle_sets[f"fibre_x_{k}"]])
                         .tolist()) for k in range(4)}
        last = res.history[-1]
        v = int(np.argmin(np.linalg.norm(mesh.points - last.min_p_point, axis=1)))
        assert {k for k, vs in fibres.items() if v in vs} <= {1, 2}
        assert abs(last.min_p_point[0] - 2.0) < 0.2
        minp[name] = dict(zip(np.round(res.column("lam"), 9), res.column("min_p")))
    common = sorted(set(minp["matrix-gc0.1"]) & set(minp["matrix-gc0.3"]) - {0.0})
    assert common and common[-1] == pytest.approx(0.35)
    for lam in common:
        assert minp["matrix-gc0.1"][lam] < minp["matrix-gc0.3"][lam] < 1.0
    assert minp["matrix-gc0.1"][common[-1]] < 0.97


@pytest.mark.slow
def test_matrix_breaks_central_fibres_first_and_fewer_for_higher_gc():
    """Issue 5's matrix claims, whole runs on the coarse mesh (h = 0.05, ~3 min each):
    for both Gc the first crack cuts exactly the two central fibres (1, 2) and the outer
    ones break later, each event at a larger displacement for the higher Gc; and there is
    a window of displacements in which Gc 0.1e-3 has all four fibres cut and Gc 0.3e-3 only
    the central two (measured u/h: 1.64 / 2.02 / 2.08 against 2.22 / 2.97 / 3.15: the
    window 2.22-2.97)."""
    from gelshell.geometry.matrix import broken_fibres

    breaks = {}
    for name in ("matrix-gc0.1", "matrix-gc0.3"):
        res, mesh, cfg = _run(name, ["geometry.params.size=0.05"])
        seen: dict[int, float] = {}
        for rec, st in zip(res.history, res.states):
            for k in broken_fibres(mesh, st.p):
                seen.setdefault(k, rec.displacement_monitor)
        breaks[name] = seen
        first = min(seen.values())
        assert {k for k, u in seen.items() if u == first} == {1, 2}, seen
        assert sorted(seen) == [0, 1, 2, 3], seen  # the run goes on until all are cut
        assert min(seen[0], seen[3]) > first
    lo, hi = breaks["matrix-gc0.1"], breaks["matrix-gc0.3"]
    assert all(hi[k] > lo[k] for k in range(4)), breaks
    # a window of displacements in which Gc 0.1e-3 has all four fibres cut and Gc 0.3e-3
    # only the central two: from both of those states on, until 0.3e-3's first outer break
    u_from = max(max(lo.values()), min(hi.values()))
    assert u_from < min(hi[0], hi[3]), breaks


def test_capsule_half_shear_reaction_matches_the_full_sphere():
    """Issue 5 for the shear model: the half sphere with its y = 0 mirror condition gives
    the full sphere's shear reaction (within 2 %; intact shell, 1/4 of the travel)."""
    from gelshell.bcs import Displacement, Symmetry
    from gelshell.geometry import generate

    size, u = 0.14, 0.03
    half = generate("capsule-half", size=size, load_cap=0.45)
    bcs_h = [Symmetry("sym_y", (0, 1, 0)), Displacement.prescribed("top", x=u, z=0.0),
             Displacement.prescribed("bottom", x=-u, z=0.0)]
    r_h = _elastic_reaction(half, bcs_h, "top", (1, 0, 0), 1.0)
    full = _full_sphere(size)
    bcs_f = [Displacement.prescribed("top", x=u, z=0.0),
             Displacement.prescribed("bottom", x=-u, z=0.0),
             Displacement.fixed("pole_top", "y")]  # the rigid motion along y only
    r_f = _elastic_reaction(full, bcs_f, "top", (1, 0, 0), 1.0)
    assert r_h > 0
    assert 2 * r_h == pytest.approx(r_f, rel=0.02)
