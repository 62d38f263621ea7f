"""Prescribed displacement fields from data files (``type = "field"``,
:mod:`gelshell.bcs.field`): a field written from set conditions' displacements reproduces
their run to round-off; a field on another mesh of the surface is interpolated at the
closest point (exact for a linear field); the file formats and their errors."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Displacement, DisplacementField, build_constraints
from gelshell.bcs.field import read_field, read_frames
from gelshell.config import parse_config
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.geometry.simple import rectangle
from gelshell.io import write_mesh
from gelshell.materials import Hydrogel
from gelshell.mesh import MeshError
from gelshell.newton import NewtonOptions
from gelshell.phasefield import PhaseFieldParams
from gelshell.schema import ConfigError
from gelshell.shell.model import Section

L, W, T = 2.0, 0.5, 0.05
MAT = Hydrogel(1.0, 2.17, 1e-3)
FR = {0: PhaseFieldParams(0.15, 0.1), 1: PhaseFieldParams(0.12, 0.1)}


def _strip():
    """A 20 x 1 strip with a weaker band at x = 1 (part 1), where the damage starts."""
    mesh = rectangle(20, 1, L, W)
    xc = mesh.points[mesh.triangles].mean(axis=1)[:, 0]
    return mesh.replace(part=(np.abs(xc - 1.0) < 0.03).astype(np.int64))


def test_field_from_set_conditions_reproduces_their_run(tmp_path):
    """The left end fixed and the right end pulled along x (z held) as set conditions, and
    the same as two fields read from files (.npy and .csv) of the set run's prescribed
    displacements: the same steps, load factors, forces, displacements and phase fields to
    round-off, into the damaged range (the force monitor follows the field)."""
    mesh = _strip()
    sets = [Displacement.fixed("left"), Displacement.prescribed("right", x=1.0, z=0.0)]
    _, amap = build_constraints(mesh, sets)
    U = amap.expand(np.zeros(amap.n_free), 1.0)[:3 * mesh.n_vertices].reshape(-1, 3)
    np.save(tmp_path / "right.npy", U)
    np.savetxt(tmp_path / "left.csv", np.zeros_like(U), delimiter=",",
               header="ux,uy,uz", comments="")
    fields = [DisplacementField("left", str(tmp_path / "left.csv")),
              DisplacementField("right", str(tmp_path / "right.npy"), components="xz")]
    opts = FractureOptions(dlam_max=0.1)
    models = [FractureModel(mesh, Section(T, MAT), FR, bcs) for bcs in (sets, fields)]
    assert models[1].monitor == "right" and models[1].holders == ["left"]
    a, b = (run_fracture(m, 0.4, 4, opts) for m in models)
    assert len(a.history) == len(b.history) == 5
    assert a.column("min_p")[-1] < 0.9  # damaged
    for col in ("lam", "force", "displacement_monitor", "min_p", "strain_energy"):
        np.testing.assert_allclose(b.column(col), a.column(col), rtol=1e-10, atol=1e-14)
    assert a.column("force").max() > 0
    np.testing.assert_allclose(b.states[-1].p, a.states[-1].p, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.states[-1].u, a.states[-1].u, rtol=0, atol=1e-10)
    assert a.reason == b.reason
    assert models[1].describe_monitor() == {"set": "right", "kind": "field"}


def test_field_on_another_mesh_is_interpolated_exactly_for_a_linear_field(tmp_path):
    """Values on a coarse mesh of the strip (a .vtu with its mesh, and a .npy with `on`)
    reach the fine mesh's vertices through their closest points: a linear field is
    reproduced to round-off at every vertex, not only at shared ones."""
    fine, coarse = rectangle(40, 4, L, W, jitter=0.3, seed=2), rectangle(7, 3, L, W)
    A = np.array([[0.1, -0.2, 0.0], [0.05, 0.3, 0.0], [0.0, 0.0, 0.0]])
    b = np.array([0.01, -0.02, 0.03])
    write_mesh(tmp_path / "coarse.vtu", coarse, point_data={"u": coarse.points @ A.T + b})
    np.save(tmp_path / "coarse.npy", coarse.points @ A.T + b)
    write_mesh(tmp_path / "coarse.obj", coarse)
    exact = fine.points @ A.T + b
    for bc in (DisplacementField("all", str(tmp_path / "coarse.vtu"), scale=2.0),
               DisplacementField("all", str(tmp_path / "coarse.npy"), scale=2.0,
                                 on=str(tmp_path / "coarse.obj"))):
        _, amap = build_constraints(fine, [bc])
        u = amap.expand(np.zeros(amap.n_free), 0.5)[:3 * fine.n_vertices].reshape(-1, 3)
        np.testing.assert_allclose(u, exact, rtol=0, atol=1e-13)  # lam * scale = 1
    far = fine.replace(points=fine.points + [0, 0, 0.1])
    with pytest.raises(MeshError, match="same surface"):
        DisplacementField("all", str(tmp_path / "coarse.vtu")).values(far)


def test_field_config_and_file_errors(tmp_path):
    """The [[bc]] table: relative files are the configuration file's, the keys are
    checked; a file of the wrong shape or length is a one-line error naming it."""
    base = {"geometry": {"file": "m.vtu"}, "parts": [{"thickness": 0.1}]}
    cfg = parse_config({**base, "bc": [{"type": "field", "set": "all", "file": "d.npy",
                                        "scale": 0.5}]}, source=str(tmp_path / "c.toml"))
    assert cfg.bcs[0].file == str(tmp_path.resolve() / "d.npy")
    assert cfg.bcs[0].to_config()["scale"] == 0.5
    for bad, msg in (({"file": "d.txt"}, "must be a .npy"),
                     ({"file": "d.vtu", "on": "m.stl"}, "carries its own mesh"),
                     ({"file": "d.npy", "components": "xw"}, "letters of 'xyz'"),
                     ({"file": "d.npy", "tol": 0}, "must be > 0"),
                     ({"file": "d.npy", "on": "m.stl"}, "does not keep its vertex order")):
        with pytest.raises(ConfigError, match=msg):
            parse_config({**base, "bc": [{"type": "field", "set": "all", **bad}]})
    mesh = rectangle(2, 1, 1.0, 1.0)
    np.save(tmp_path / "short.npy", np.zeros((3, 3)))
    with pytest.raises(MeshError, match="3 rows for a mesh of 6 vertices"):
        DisplacementField("all", str(tmp_path / "short.npy")).values(mesh)
    np.save(tmp_path / "flat.npy", np.zeros(6))
    with pytest.raises(MeshError, match=r"flat.npy: displacements must be an \(n, 3\)"):
        read_field(tmp_path / "flat.npy")
    (tmp_path / "bad.csv").write_text("ux,uy,uz\n1,2,3\n1,2\n")
    with pytest.raises(MeshError, match="line 3 has 2 numbers"):
        read_field(tmp_path / "bad.csv")


def test_piecewise_linear_prescribed_path_resolves_through_chains():
    """ConstraintBuilder.fix_path: 0 at lam = 0, the values at the knots, linear between,
    held beyond; two paths with different knots share the union; a DOF related to them
    (a tie's chain) carries the same combination; dg is the slope of the segment ahead."""
    from gelshell.constraints import ConstraintBuilder

    b = ConstraintBuilder(4)
    b.fix_path([0], [0.5, 1.0], [[2.0], [1.0]])
    b.fix_path([1], [0.25], [[4.0]])
    b.relate(2, [0, 1], [0.5, 0.25])
    amap = b.build()
    np.testing.assert_array_equal(amap.knots, [0.25, 0.5, 1.0])
    for lam in (0.0, 0.1, 0.25, 0.4, 0.5, 0.8, 1.0, 1.7):
        u = amap.expand(np.zeros(1), lam)
        u0 = np.interp(lam, [0, 0.5, 1.0], [0, 2.0, 1.0])
        u1 = np.interp(lam, [0, 0.25], [0, 4.0])
        np.testing.assert_allclose(u[:3], [u0, u1, 0.5 * u0 + 0.25 * u1], atol=1e-15)
    np.testing.assert_allclose(amap.dg(0.5)[:3], [-2.0, 0.0, -1.0])
    np.testing.assert_allclose(amap.dg(0.1)[:3], [4.0, 16.0, 6.0])
    np.testing.assert_allclose(amap.dg(2.0)[:3], 0.0)


def test_field_frames_follow_the_load_factor(tmp_path):
    """Frames [U/4, U/2] at lam = [0.1, 0.2] are the field 2.5 lam U on [0, 0.2]: the same
    run to the solver's tolerances (damaged, before the crack runs); frames [U/2, U/4]
    (out and half-way back, a cycle) end where the last frame says, with the damage of
    the way out kept (the history is irreversible)."""
    mesh = _strip()
    _, amap = build_constraints(mesh, [Displacement.prescribed("right", x=1.0, z=0.0)])
    U = amap.expand(np.zeros(amap.n_free), 1.0)[:3 * mesh.n_vertices].reshape(-1, 3)
    np.save(tmp_path / "u.npy", U)
    np.save(tmp_path / "frames.npy", np.stack([0.25 * U, 0.5 * U]))
    np.save(tmp_path / "quarter.npy", 0.25 * U)
    right = dict(set="right", components="xz")
    held = Displacement.fixed("left")
    # tight solver tolerances: the two fields differ by round-off in g(lam), and the
    # solutions by what the solver's tolerances let through
    opts = FractureOptions(newton=NewtonOptions(rtol=1e-12), tol_p=1e-10, tol_r=1e-10,
                           dlam_max=0.1)

    def run(bc, lam_end, steps, options=opts):
        return run_fracture(FractureModel(mesh, Section(T, MAT), FR, [held, bc]), lam_end,
                            steps, options)

    a = run(DisplacementField(file=str(tmp_path / "u.npy"), scale=2.5, **right), 0.2, 4)
    b = run(DisplacementField(file=str(tmp_path / "frames.npy"), at=(0.1, 0.2), **right),
            0.2, 4)
    assert len(a.history) == len(b.history) > 2
    assert a.column("min_p")[-1] < 0.9
    for col in ("lam", "force", "min_p", "strain_energy"):
        np.testing.assert_allclose(b.column(col), a.column(col), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(b.states[-1].u, a.states[-1].u, atol=1e-10)
    np.save(tmp_path / "half.npy", 0.5 * U)
    cycle = run(DisplacementField(file=(str(tmp_path / "half.npy"),
                                        str(tmp_path / "quarter.npy")),
                                  at=(0.25, 0.5), **right), 0.5, 4,
                FractureOptions(dlam_max=0.125))
    lam = cycle.column("lam")
    assert cycle.completed and lam[-1] == pytest.approx(0.5)
    u_end = cycle.states[-1].u[:3 * mesh.n_vertices].reshape(-1, 3)
    np.testing.assert_allclose(u_end[mesh.vertex_sets["right"]][:, [0, 2]],
                               U[mesh.vertex_sets["right"]][:, [0, 2]] / 4, atol=1e-15)
    minp = cycle.column("min_p")
    assert minp[-1] <= minp[lam <= 0.25 + 1e-12].min() + 1e-12 and minp[-1] < 0.9


def test_field_files_are_read_once_per_model_build(tmp_path, monkeypatch):
    """A field BC's frames are asked for three times by the model build (the constraints,
    whether it moves, the monitor's directions): its values file and its `on` mesh are
    read once, and the constraints are those of a fresh read."""
    import gelshell.bcs.field as field_module
    import gelshell.io as io_module

    mesh = _strip()
    _, amap = build_constraints(mesh, [Displacement.prescribed("right", x=1.0, z=0.0)])
    U = amap.expand(np.zeros(amap.n_free), 1.0)[:3 * mesh.n_vertices].reshape(-1, 3)
    np.save(tmp_path / "u.npy", U)
    write_mesh(tmp_path / "strip.obj", mesh)
    reads = {"frames": 0, "mesh": 0}

    def counted(name, reader):
        def read(*args, **kw):
            reads[name] += 1
            return reader(*args, **kw)
        return read

    monkeypatch.setattr(field_module, "read_frames", counted("frames", read_frames))
    monkeypatch.setattr(io_module, "read_mesh", counted("mesh", io_module.read_mesh))
    bc = DisplacementField("right", str(tmp_path / "u.npy"), components="xz",
                           on=str(tmp_path / "strip.obj"))
    model = FractureModel(mesh, Section(T, MAT), FR, [Displacement.fixed("left"), bc])
    assert model.monitor == "right"
    assert reads == {"frames": 1, "mesh": 1}
    fresh = DisplacementField("right", str(tmp_path / "u.npy"), components="xz",
                              on=str(tmp_path / "strip.obj"))
    _, a = build_constraints(mesh, [Displacement.fixed("left"), fresh])
    for lam in (0.0, 0.7):
        np.testing.assert_array_equal(model.amap.expand(np.zeros(a.n_free), lam),
                                      a.expand(np.zeros(a.n_free), lam))
    assert reads == {"frames": 2, "mesh": 2}
    assert fresh == bc and hash(fresh) == hash(bc)  # the cache is not part of the value


@pytest.mark.parametrize("scheme", ["staggered", "monolithic"])
def test_frames_unloading_to_zero_converge(tmp_path, scheme):
    """Frames out to U/10 and back to exactly zero (at lam = 0.5, 1): every step converges
    (the monolithic scheme without the staggered fallback) and the strip ends undeformed (strain energy and monitored
    force at round-off of their peaks) with its damage kept. The force level of the tests
    is the norm of the current forces, so at zero it went to round-off: the staggered
    scheme's last step ran 200 iterations without converging, the monolithic one halved
    its increments 9 times and fell back to the staggered iteration
    (staggered.LEVEL_FLOOR)."""
    mesh = _strip()
    _, amap = build_constraints(mesh, [Displacement.prescribed("right", x=1.0, z=0.0)])
    U = amap.expand(np.zeros(amap.n_free), 1.0)[:3 * mesh.n_vertices].reshape(-1, 3)
    np.save(tmp_path / "out.npy", 0.1 * U)
    np.save(tmp_path / "zero.npy", np.zeros_like(U))
    bc = DisplacementField("right", (str(tmp_path / "out.npy"), str(tmp_path / "zero.npy")),
                           components="xz", at=(0.5, 1.0))
    model = FractureModel(mesh, Section(T, MAT), FR, [Displacement.fixed("left"), bc])
    res = run_fracture(model, 1.0, 2, FractureOptions(dlam_max=0.5, scheme=scheme))
    assert res.completed and res.column("lam")[-1] == pytest.approx(1.0)
    # the monolithic scheme needs no staggered fallback (without the floor it halved its
    # increments 9 times towards the zero and fell back at the end); the number of
    # cutbacks itself is not compared: it varies with round-off between processes
    # (the staggered run: 5 or 8 steps)
    if scheme == "monolithic":
        assert all(rec.stagger_iterations == 0 for rec in res.history), \
            [(rec.lam, rec.stagger_iterations) for rec in res.history]
    assert all(rec.converged for rec in res.history), \
        [(rec.lam, rec.stagger_iterations) for rec in res.history]
    energy, force = res.column("strain_energy"), res.column("force")
    assert energy[-1] <= 1e-12 * energy.max() and abs(force[-1]) <= 1e-9 * force.max()
    assert res.column("min_p")[-1] == res.column("min_p").min() < 1.0  # damage kept
    np.testing.assert_array_equal(res.states[-1].u[:3 * mesh.n_vertices].reshape(-1, 3)[
        mesh.vertex_sets["right"]][:, [0, 2]], 0.0)


def test_field_npy_file_errors_are_one_line(tmp_path):
    """A missing .npy (alone or in a list of frames) and an object .npy (it would need
    pickle) are MeshErrors naming the file, not a numpy traceback."""
    np.save(tmp_path / "ok.npy", np.zeros((4, 3)))
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    for files, msg in ((str(tmp_path / "nope.npy"), r"nope.npy: no such displacement file"),
                       ([str(tmp_path / "nope.npy"), str(tmp_path / "ok.npy")],
                        r"nope.npy: no such displacement file"),
                       ([str(tmp_path / "obj.npy")], r"obj.npy: not a numeric .npy array")):
        with pytest.raises(MeshError, match=msg):
            read_frames(files)
    assert read_frames([str(tmp_path / "ok.npy")] * 2)[0].shape == (2, 4, 3)


def test_a_copied_or_pickled_field_carries_no_cached_frames(tmp_path):
    """The frames a field BC has read (its per-mesh cache) are not part of a pickle or a
    copy: a pickled condition that has read its file is the byte size of a fresh one (the
    cache would carry the whole mesh it was keyed on and every frame), an unpickled or
    deep-copied one has an empty cache and reads the same frames again, and a shallow
    copy does not share the original's cache."""
    import copy
    import pickle

    mesh = _strip()
    U = np.random.default_rng(0).normal(size=(mesh.n_vertices, 3))
    np.save(tmp_path / "u.npy", U)
    bc = DisplacementField("right", str(tmp_path / "u.npy"))
    fresh_size = len(pickle.dumps(bc))
    verts, frames = bc.frames(mesh)
    assert bc._read  # noqa: SLF001 - read once, kept for this mesh
    assert len(pickle.dumps(bc)) == fresh_size
    for other in (pickle.loads(pickle.dumps(bc)), copy.deepcopy(bc), copy.copy(bc)):
        assert other == bc and not other._read  # noqa: SLF001
        v2, f2 = other.frames(mesh)
        np.testing.assert_array_equal(v2, verts)
        np.testing.assert_array_equal(f2, frames)
        assert other._read is not bc._read  # noqa: SLF001 - its own cache
    assert bc._read[0][0] is mesh  # noqa: SLF001 - the original's cache untouched
