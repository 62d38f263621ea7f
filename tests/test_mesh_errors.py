"""A run's mesh problems (issue 17 item 6): a seam whose duplicate vertices collapse
triangles is repaired with a warning that counts them and names the file; an unusable
mesh is a one-line error naming the file and saying how to see the full report; a run
that fails before its first step leaves no results folder."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from gelshell.config import parse_config
from gelshell.io import write_mesh
from gelshell.mesh import MeshError, SurfaceMesh
from gelshell.run import build_mesh, run_config

from meshes import grid


def _seam_file(path):
    """A 3 x 3 grid with a duplicate of vertex 5 and two triangles that use both (they
    collapse when the duplicates merge), written without validation."""
    p, t = grid(3, 3)
    p = np.vstack([p, p[5] + [1e-13, 0, 0]])
    t = np.vstack([t, [[5, 16, 6], [9, 16, 5]]])
    write_mesh(path, SurfaceMesh(p, t))
    return len(t)


def _cfg(path, **extra):
    return parse_config({"geometry": {"file": str(path)}, "parts": [{"thickness": 0.05}],
                         **extra})


def test_collapsed_seam_triangles_are_removed_with_a_warning_naming_the_file(tmp_path,
                                                                             caplog):
    m_in = _seam_file(tmp_path / "seam.vtu")
    with caplog.at_level(logging.WARNING, logger="gelshell.run"):
        mesh = build_mesh(_cfg(tmp_path / "seam.vtu"))
    assert mesh.n_triangles == m_in - 2
    line = next(r.getMessage() for r in caplog.records if ": removed " in r.getMessage())
    assert line.startswith(f"mesh {tmp_path / 'seam.vtu'}: removed 2 triangles that "
                           f"collapse when duplicate vertices are merged")


def test_an_unusable_mesh_names_the_file_and_how_to_see_the_report(tmp_path):
    p, t = grid(3, 3)
    n = len(p)
    p = np.vstack([p, [[5, 0, 0], [6, 0, 0], [7, 0, 0]], [[5, 1, 0], [7, 1, 0], [6, 1.0001, 0]]])
    t = np.vstack([t, [n, n + 1, n + 2], [n + 3, n + 4, n + 5]])  # zero area; a needle
    f = tmp_path / "flat.vtu"
    write_mesh(f, SurfaceMesh(p, t))
    with pytest.raises(MeshError) as exc:
        build_mesh(_cfg(f))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{f}: triangle 18 ")
    assert msg.endswith(f"(and 1 more error; `gelshell info {f}` shows the full validation "
                        f"report)")


@pytest.mark.parametrize("what", ["mesh", "set"])
def test_a_run_that_fails_before_its_first_step_leaves_no_folder(tmp_path, what):
    p, t = grid(3, 3)
    p[0, 0] = np.nan
    write_mesh(tmp_path / "bad.vtu", SurfaceMesh(p, t))
    _seam_file(tmp_path / "ok.vtu")
    out = tmp_path / "results"
    if what == "mesh":
        cfg, error = _cfg(tmp_path / "bad.vtu"), MeshError
    else:  # a [[set]] selecting nothing: found after the mesh is read
        cfg = _cfg(tmp_path / "ok.vtu", set=[{"name": "far", "type": "near_point",
                                              "point": [9, 9, 9], "radius": 0.1}])
        from gelshell.config import ConfigError as error
    with pytest.raises(error):
        run_config(cfg, out, quiet=True)
    assert not out.exists()
