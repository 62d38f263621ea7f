"""3D renderings with pyvista (gelshell.render): files, pixels, colour-bar titles, the
camera at the crack. Skipped without pyvista (the ``viz`` extra)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from gelshell import render
from gelshell.pictures import P_LABEL, STRESS_LABEL

from meshes import grid, icosphere
from offscreen import require_offscreen

pv = pytest.importorskip("pyvista")


@pytest.fixture(autouse=True)
def _offscreen():
    require_offscreen()


def _sphere_with_crack(v: int = 7):
    """An icosphere (radius 1) with p = 0 at vertex ``v``, rising to 1 away from it."""
    pts, tri = icosphere(2)
    p = np.clip(np.linalg.norm(pts - pts[v], axis=1) / 0.8, 0.0, 1.0)
    return pts, tri, p, v


def test_crack_focus_is_the_lowest_p_vertex_seen_along_its_outward_normal():
    """On a sphere the outward normal at a vertex is its position (closed form): the crack
    camera sits on that ray, the overview looks at the centre from the same side."""
    pts, tri, p, v = _sphere_with_crack()
    focus = render.crack_focus(pts, tri, p)
    assert focus.vertex == v
    np.testing.assert_allclose(focus.normal, pts[v], atol=0.02)  # facets: ~1 % off
    pl = render.plotter(pts, tri, p, label=P_LABEL, clim=(0.0, 1.0), cmap="inferno",
                        focus=focus)
    try:
        pl.subplot(1, 0)
        cam = pl.camera
        np.testing.assert_allclose(cam.focal_point, pts[v], atol=1e-12)
        look = np.asarray(cam.position) - np.asarray(cam.focal_point)
        np.testing.assert_allclose(look / np.linalg.norm(look), focus.normal, atol=1e-9)
        pl.subplot(1, 1)
        over = np.asarray(pl.camera.position) - np.asarray(pl.camera.focal_point)
        # 45 degrees off the normal, on the crack's side, the whole sphere in view
        cos = np.dot(over / np.linalg.norm(over), focus.normal)
        assert cos == pytest.approx(np.cos(np.radians(45.0)), abs=1e-6)
        assert list(pl.scalar_bars.keys()) == [P_LABEL]
    finally:
        pl.close()


def test_crack_vertex_is_at_the_image_centre_and_the_picture_is_not_blank(tmp_path):
    """The rendered crack view: the lowest-p pixel colour (black of inferno at p = 0)
    sits at the centre of the left view; the file is an image with contrast."""
    from PIL import Image

    pts, tri, p, v = _sphere_with_crack()
    out = render.render_field(pts, tri, p, tmp_path / "phase.png", title="sphere",
                              label=P_LABEL, clim=(0.0, 1.0), cmap="inferno")
    img = np.asarray(Image.open(out).convert("RGB"), float)
    assert img.shape[:2] == (render.WINDOW[1], render.WINDOW[0])
    assert img.std() > 20.0
    # the left view: columns 0 .. W/2, rows below the title band (weights BAND : 1)
    top = int(round(render.WINDOW[1] * render.BAND / (1 + render.BAND)))
    view = img[top:, : render.WINDOW[0] // 2]
    dark = np.argwhere(view.sum(axis=2) < 60)  # inferno's p ~ 0 end, not the text
    dark = dark[dark[:, 0] > 40]  # not the text
    centre = np.array(view.shape[:2]) / 2
    assert len(dark) and np.linalg.norm(dark.mean(axis=0) - centre) < 0.08 * view.shape[0]


def test_cell_values_context_parts_and_bad_shapes():
    """Per-triangle stress with its label; the other parts translucent grey; a field of
    the wrong length is a one-line error."""
    pts, tri = grid(4, 2, 2.0, 1.0)
    stress = np.linspace(0.0, 1.0, len(tri))
    context = (pts[tri] + [0.0, 0.0, -0.01])[:3]
    pl = render.plotter(pts, tri, stress, label=STRESS_LABEL, context=context)
    try:
        assert list(pl.scalar_bars.keys()) == [STRESS_LABEL]
        pl.subplot(1, 0)
        opacities = sorted(a.prop.opacity for a in pl.renderer.actors.values()
                           if hasattr(a, "prop") and hasattr(a.prop, "opacity"))
        assert opacities[0] == pytest.approx(0.35) and opacities[-1] == 1.0
    finally:
        pl.close()
    with pytest.raises(ValueError, match=r"values must have shape \(15,\) or \(16,\)"):
        render.plotter(pts, tri, np.zeros(3))


def test_the_window_class_is_set_only_if_unset_and_not_at_import(monkeypatch):
    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    render._pyvista()
    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkOSOpenGLRenderWindow"
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW")
    render._pyvista()
    assert os.environ["VTK_DEFAULT_OPENGL_WINDOW"] == "vtkEGLRenderWindow"
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    code = ("import os, gelshell.render, gelshell.pictures; "
            "print('VTK_DEFAULT_OPENGL_WINDOW' in os.environ)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "False"


def test_a_crashing_probe_switches_the_renderer_off_with_one_warning(monkeypatch, caplog):
    """VTK without its OpenGL library crashes instead of raising: the probe runs in a
    child, whose crash (here os.abort) means matplotlib, said once."""
    monkeypatch.setitem(render._state, "off", None)
    monkeypatch.setattr(render, "_PROBE", "import os; os.abort()")
    with caplog.at_level("WARNING", logger="gelshell.render"):
        assert not render.available() and not render.available()
    (msg,) = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert "exited with status" in msg and "matplotlib" in msg
    monkeypatch.setattr(render, "_PROBE", "import sys; sys.exit(0)")
    assert render._probe() == ""


def test_the_crack_path_sheet_looks_at_the_crack_in_every_panel(tmp_path, monkeypatch):
    """Each panel's camera: at the crack vertex of its own state, along one normal."""
    from PIL import Image

    pts, tri, p, v = _sphere_with_crack()
    focus = render.crack_focus(pts, tri, p)
    states = [(pts * s, np.clip(p + (1 - s), 0, 1), f"step {k}")
              for k, s in enumerate((1.0, 1.1, 1.2))]
    cameras = []
    real_close = pv.Plotter.close

    def close(self, *a, **k):  # read the cameras before the sheet's plotter closes
        for r in self.renderers[1:]:
            cameras.append((np.array(r.camera.focal_point), np.array(r.camera.position)))
        return real_close(self, *a, **k)

    monkeypatch.setattr(pv.Plotter, "close", close)
    out = render.render_sheet(states, tri, tmp_path / "path.png", focus=focus,
                              title="sphere", label=P_LABEL, clim=(0.0, 1.0))
    assert np.asarray(Image.open(out).convert("RGB"), float).std() > 20.0
    assert len(cameras) == 3
    for (pts_k, _, _), (focal, position) in zip(states, cameras):
        np.testing.assert_allclose(focal, pts_k[v], atol=1e-12)
        look = (position - focal) / np.linalg.norm(position - focal)
        np.testing.assert_allclose(look, focus.normal, atol=1e-9)
