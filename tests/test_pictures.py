"""Pictures drawn from a results folder alone (gelshell.pictures, ``gelshell plot``)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from gelshell.cli import main
from gelshell.config import load_config
from gelshell.geometry.simple import rectangle
from gelshell.pictures import (NotAResultsFolder, P_LABEL, _curve, _picture_triangles,
                                draw_pictures)
from gelshell.run import run_config

from meshes import strip_config, write_strip

CONFIG = strip_config(Gc=0.15, x=0.8, steps=3, tail="[output]\ncontour_levels = [0.3, 5.0]\n")
CONTOURS = ["stress_at_0.3.png", "phase_at_0.3.png", "stress_final.png", "phase_final.png"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A tiny strip run (3 steps, pictures on): its results folder."""
    d = tmp_path_factory.mktemp("pictures")
    run_config(load_config(write_strip(d, CONFIG)), d / "res", quiet=True)
    return d / "res"


def _copy(results, tmp_path, **manifest):
    """The results folder without its pictures, manifest entries replaced."""
    out = tmp_path / "res"
    shutil.copytree(results, out)
    for f in out.glob("*.png"):
        f.unlink()
    man = json.loads((out / "manifest.json").read_text())
    man.update(manifest)
    (out / "manifest.json").write_text(json.dumps(man))
    return out


def test_the_run_draws_its_pictures(results):
    names = sorted(f.name for f in results.glob("*.png"))
    assert names == sorted(["force_displacement.png"] + CONTOURS)  # level 5.0 not reached


def test_pictures_from_the_folder_alone_are_the_runs(results, tmp_path):
    """Drawn again from the files, the pictures are byte for byte the run's; a crack
    initiation in the manifest adds its pair."""
    out = _copy(results, tmp_path)
    written = draw_pictures(out)
    assert sorted(f.name for f in written) == sorted(["force_displacement.png"] + CONTOURS)
    for f in written:
        assert f.read_bytes() == (results / f.name).read_bytes(), f.name
    ini = json.loads((out / "manifest.json").read_text())
    ini["initiation"] = {"step": 2, "lam": 0.6}
    (out / "manifest.json").write_text(json.dumps(ini))
    names = {f.name for f in draw_pictures(out, levels=[])}
    assert names == {"force_displacement.png", "stress_initiation.png",
                     "phase_initiation.png", "stress_final.png", "phase_final.png",
                     "phase_path.png"}  # the crack path: steps 1-4 on one sheet


def test_manifest_monitor_and_fracturing_parts_are_used_when_present(results, tmp_path):
    out = _copy(results, tmp_path, monitor={"set": "right", "kind": "radial"},
                fracturing_parts=[0])
    assert {f.name for f in draw_pictures(out, [0.3])} == \
        {"force_displacement.png", *CONTOURS}
    rows = [{"step": 0.0, "displacement": 0.0, "force": 0.0, "lam": 0.0},
            {"step": 1.0, "displacement": 0.1, "force": 2.0, "lam": 0.5}]
    assert _curve(rows, {"set": "vessel_wall", "kind": "radial"})[2:] == \
        ("radial displacement of vessel_wall [length]", "radial reaction [mu x length^2]")
    assert _curve(rows, {"set": "right", "kind": "direction", "direction": [1, 0, 0]})[2:] \
        == ("displacement u_x of right [length]", "force F_x on right [mu x length^2]")
    assert _curve(rows, {"set": "top", "kind": "direction", "direction": [0, 0, -1]})[2:] \
        == ("displacement -u_z of top [length]", "force -F_z on top [mu x length^2]")
    # without a monitored force: strain energy against the load factor
    no_force = [{**r, "force": "nan", "strain_energy": 1.0} for r in rows]
    x, _, xl, yl = _curve(no_force, None)
    assert (xl, yl) == ("load factor", "strain energy [mu x length^3]") and list(x) == [0.0, 0.5]


def test_fallback_without_the_new_manifest_entries(results, tmp_path):
    """Folders written before the manifest had "monitor" and "fracturing_parts": the
    curve is labelled displacement / force, every triangle is drawn."""
    out = _copy(results, tmp_path)
    man = json.loads((out / "manifest.json").read_text())
    man.pop("monitor", None)
    man.pop("fracturing_parts", None)
    (out / "manifest.json").write_text(json.dumps(man))
    assert len(draw_pictures(out)) == 1 + len(CONTOURS)
    rows = [{"step": 0.0, "displacement": 0.0, "force": 0.0}]
    assert _curve(rows)[2:] == ("displacement [length]", "force [mu x length^2]")
    mesh = rectangle(2, 1, 1.0, 1.0)
    mesh = mesh.replace(part=np.array([0, 0, 1, 1]))
    assert _picture_triangles(mesh).all()
    assert list(_picture_triangles(mesh, [1])) == [False, False, True, True]
    assert _picture_triangles(mesh, []).all()  # no fracturing part: draw all


def test_plot_command(results, tmp_path, capsys):
    out = _copy(results, tmp_path)
    assert main(["plot", str(out), "--levels", "0.3"]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / n) for n in ["force_displacement.png"] + CONTOURS)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["plot", str(empty)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"gelshell plot: error: {empty} is not a results folder (no manifest.json "
                   f"and history.csv)"]
    with pytest.raises(NotAResultsFolder, match="no such folder"):
        draw_pictures(tmp_path / "nowhere")


def test_picture_labels_say_units_conventions_and_the_state(results, tmp_path, monkeypatch):
    """Labels, not pixels: the load curve's axes have units and its legend does not
    repeat the title; the phase-field colour bar says 1 = intact; the stress colour bar
    says which face; the stress picture at initiation shows the step before it; the
    contour pictures look at the crack initiation point along the normal there."""
    import gelshell.plots as plots
    from gelshell.pictures import P_LABEL, STRESS_LABEL, _crack_view

    calls = []
    monkeypatch.setattr(plots, "plot_curves", lambda *a, **k: calls.append(("curve", a, k))
                        or a[1])
    monkeypatch.setattr(plots, "plot_field", lambda *a, **k: calls.append(("field", a, k))
                        or a[3])
    monkeypatch.setattr(plots, "plot_fields", lambda *a, **k: calls.append(("fields", a, k))
                        or a[2])
    out = _copy(results, tmp_path, initiation={"step": 2, "lam": 0.6,
                                               "point": [1.0, 0.5, 0.0]})
    draw_pictures(out, levels=[], renderer="matplotlib")
    (curve,) = [c for c in calls if c[0] == "curve"]
    assert curve[1][0][0][0] == "" and curve[2]["title"] == "strip"
    assert "[length]" in curve[2]["xlabel"] and "[mu x length^2]" in curve[2]["ylabel"]
    fields = {str(c[1][3].name): c[2] for c in calls if c[0] == "field"}
    assert fields["phase_final.png"]["label"] == P_LABEL and "1 = intact" in P_LABEL
    assert fields["stress_final.png"]["label"] == STRESS_LABEL and "face" in STRESS_LABEL
    assert "step 1, just before crack initiation (step 2)" in \
        fields["stress_initiation.png"]["title"]
    assert "step 1" not in fields["phase_initiation.png"]["title"]
    (sheet,) = [c for c in calls if c[0] == "fields"]
    assert [p[2].split(":")[0] for p in sheet[1][0]] == \
        ["step 1", "step 2", "step 3", "step 4"]
    assert sheet[2]["label"] == P_LABEL
    # a flat strip in z = 0: its normal is +-z, the view from above or below (elev +-90)
    assert abs(fields["phase_final.png"]["view"][0]) == pytest.approx(90.0)
    mesh = rectangle(2, 1, 1.0, 1.0)
    assert abs(_crack_view(mesh, np.ones(mesh.n_triangles, bool), [0.5, 0.5, 0])[0]) \
        == pytest.approx(90.0)


def test_assembly_picture_when_some_parts_do_not_fracture(results, tmp_path, monkeypatch):
    """With a part that has no phase field (the heart under a sensor) the whole assembly
    is drawn once more, the other parts in grey around the fracturing one."""
    import gelshell.plots as plots

    calls = []
    monkeypatch.setattr(plots, "plot_field", lambda *a, **k: calls.append((a, k)) or a[3])
    out = _copy(results, tmp_path, fracturing_parts=[1])
    vtus = sorted(out.glob("*.vtu"))
    from gelshell.io import read_mesh_with_data, write_mesh

    for f in vtus:  # make the left half of the strip part 1 (the "sensor")
        mesh, point, cell = read_mesh_with_data(f)
        part = (mesh.points[mesh.triangles].mean(axis=1)[:, 0] < 1.0).astype(np.int64)
        write_mesh(f, mesh.replace(part=part), point_data=point, cell_data=cell)
    draw_pictures(out, levels=[], renderer="matplotlib")
    (a, k), = [(a, k) for a, k in calls if a[3].name == "phase_assembly_final.png"]
    n_grey = len(k["context"])
    assert n_grey > 0 and n_grey + len(a[1]) == read_mesh_with_data(vtus[0])[0].n_triangles


def _reset_renderer(monkeypatch):
    """A fresh process's renderer state (not decided, no warning given yet)."""
    from gelshell import render

    monkeypatch.setitem(render._state, "off", None)


def test_without_pyvista_matplotlib_draws_with_one_warning(results, tmp_path, monkeypatch,
                                                           caplog):
    """pyvista not importable: the same pictures, drawn by matplotlib, and one warning
    for the whole run that names the extra to install."""
    import sys

    import gelshell.plots as plots

    _reset_renderer(monkeypatch)
    monkeypatch.setitem(sys.modules, "pyvista", None)  # import pyvista -> ImportError
    drawn = []
    real = plots.plot_field
    monkeypatch.setattr(plots, "plot_field", lambda *a, **k: drawn.append(a[3].name)
                        or real(*a, **k))
    out = _copy(results, tmp_path)
    with caplog.at_level("WARNING", logger="gelshell.render"):
        names = sorted(f.name for f in draw_pictures(out))
    assert names == sorted(["force_displacement.png"] + CONTOURS)
    assert sorted(drawn) == sorted(CONTOURS)
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and 'pip install "gelshell[viz]"' in warnings[0]


def test_a_failing_rendering_falls_back_once(results, tmp_path, monkeypatch, caplog):
    """A rendering that raises (no EGL here): matplotlib draws that picture and the rest,
    one warning; with renderer="pyvista" the error is raised."""
    from gelshell import render

    _reset_renderer(monkeypatch)
    monkeypatch.setitem(render._state, "off", "")  # pyvista "imports"
    tries = []

    def broken(*a, **k):
        tries.append(a[3].name)
        raise RuntimeError("no EGL display")

    monkeypatch.setattr(render, "render_field", broken)
    out = _copy(results, tmp_path)
    with caplog.at_level("WARNING", logger="gelshell.render"):
        names = sorted(f.name for f in draw_pictures(out))
    assert names == sorted(["force_displacement.png"] + CONTOURS)
    assert all((out / n).stat().st_size > 0 for n in names)
    assert len(tries) == 1  # given up after the first failure
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "no EGL display" in warnings[0]
    with pytest.raises(RuntimeError, match="no EGL display"):
        draw_pictures(out, renderer="pyvista")
    with pytest.raises(ValueError, match="renderer must be one of auto, pyvista, "
                                         "matplotlib, got 'vtk'"):
        draw_pictures(out, renderer="vtk")


def test_with_pyvista_the_field_pictures_are_renderings(results, tmp_path, monkeypatch):
    """pyvista installed: the phase and stress pictures are the two-view renderings
    (gelshell.render's window size), the load curve stays matplotlib; the crack camera
    looks at the lowest-p vertex of the last state."""
    from offscreen import require_offscreen
    from PIL import Image

    require_offscreen()
    from gelshell import render
    from gelshell.io import read_mesh_with_data

    _reset_renderer(monkeypatch)
    seen = []
    real = render.plotter
    monkeypatch.setattr(render, "plotter", lambda *a, **k: seen.append((a, k)) or
                        real(*a, **k))
    out = _copy(results, tmp_path)
    draw_pictures(out, levels=[])
    for name in ("phase_final.png", "stress_final.png"):
        assert Image.open(out / name).size == render.WINDOW, name
    assert Image.open(out / "force_displacement.png").size != render.WINDOW
    (a, k), = [(a, k) for a, k in seen if k["label"] == P_LABEL]
    _, point, _ = read_mesh_with_data(sorted(out.glob("fields_*.vtu"))[-1])
    assert np.asarray(a[2])[k["focus"].vertex] == pytest.approx(point["p"].min())
