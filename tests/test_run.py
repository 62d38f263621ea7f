"""Running a configuration end to end: results folder, interrupt and resume, bad configs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gelshell.config import ConfigError, load_config
from gelshell.io import write_mesh
from gelshell.results import read_history
from gelshell.run import run_config
from gelshell.geometry.simple import rectangle

from meshes import strip_config, write_strip

CONFIG = strip_config(Gc=0.15, x=0.8, steps=6, tail="[output]\npictures = false\n")


@pytest.fixture()
def strip_config_file(tmp_path):
    return write_strip(tmp_path, CONFIG)


def test_run_writes_results_and_resume_matches_uninterrupted(strip_config_file, tmp_path):
    cfg = load_config(strip_config_file)
    full = run_config(cfg, tmp_path / "full", quiet=True)
    assert full.status in ("completed", "broken"), full.reason
    rows = read_history(tmp_path / "full" / "history.csv")
    assert rows[0]["step"] == 0 and abs(rows[0]["force"]) < 1e-12
    assert len(rows) == full.steps >= 4
    man = json.loads((tmp_path / "full" / "manifest.json").read_text())
    assert man["status"] == full.status and man["mesh"]["triangles"] == 8
    assert (tmp_path / "full" / "fields.pvd").exists()
    assert (tmp_path / "full" / "checkpoint.npz").exists()

    def interrupt(rec):
        if rec.step == 2:
            raise KeyboardInterrupt

    part = run_config(cfg, tmp_path / "part", quiet=True, on_step=interrupt)
    assert part.status == "interrupted" and part.steps == 3
    with pytest.raises(FileExistsError):
        run_config(cfg, tmp_path / "part", quiet=True)
    resumed = run_config(cfg, tmp_path / "part", resume=True, quiet=True)
    assert resumed.status == full.status
    a = read_history(tmp_path / "full" / "history.csv")
    b = read_history(tmp_path / "part" / "history.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b]
    # exact resume: every column but the wall time, to the last digit
    for ra, rb in zip(a, b):
        assert {k: v for k, v in rb.items() if k != "wall"} == \
            {k: v for k, v in ra.items() if k != "wall"}


def test_bad_config_part_id(strip_config_file, tmp_path):
    text = strip_config_file.read_text().replace("[[parts]]\n", "[[parts]]\nid = 3\n")
    strip_config_file.write_text(text)
    cfg = load_config(strip_config_file)
    with pytest.raises(ConfigError, match="parts\\[0\\].id = 3: the mesh has no part 3"):
        run_config(cfg, tmp_path / "x", quiet=True)


def test_interrupted_run_keeps_its_crack_initiation(strip_config_file, tmp_path):
    """The initiation goes into the manifest at the step it happens: a run stopped by
    Ctrl-C after it reports the same initiation as the uninterrupted run."""
    strip_config_file.write_text(strip_config_file.read_text().replace("Gc = 0.15", "Gc = 0.003"))
    cfg = load_config(strip_config_file)
    full = run_config(cfg, tmp_path / "full", quiet=True)
    assert full.initiation is not None, "the strip must crack for this test"
    k = int(full.initiation["step"])

    def interrupt(rec):
        if rec.step == k:
            raise KeyboardInterrupt

    part = run_config(cfg, tmp_path / "part", quiet=True, on_step=interrupt)
    assert part.status == "interrupted"
    man = json.loads((tmp_path / "part" / "manifest.json").read_text())
    assert man["initiation"] is not None
    assert man["initiation"]["step"] == k
    assert man["initiation"]["vertex"] == full.initiation["vertex"]
    assert part.initiation == man["initiation"]
    # the located load and displacement too (docs/phasefield.md#locating-the-initiation)
    for key in ("lam", "displacement", "located", "step_lam", "step_displacement"):
        assert man["initiation"][key] == full.initiation[key], key
    assert full.initiation["located"] in ("cut back", "interpolated")
    assert full.initiation["lam"] <= full.initiation["step_lam"]


def test_series_stress_is_divided_by_each_parts_mu(tmp_path):
    """Two side-by-side strips of the same gel at different stiffness (mu, chi both x3)
    under the same homogeneous stretch: stress / mu (each part's own) is equal in both."""
    from gelshell.io import read_mesh_with_data

    mesh = rectangle(4, 2, 2.0, 0.5)
    centroid_y = mesh.points[mesh.triangles, 1].mean(axis=1)
    mesh = mesh.replace(part=(centroid_y > 0.25).astype(int))
    write_mesh(tmp_path / "two.vtu", mesh)
    text = CONFIG.replace('file = "strip.vtu"', 'file = "two.vtu"')
    text = text.replace("[[parts]]\n", "[[parts]]\nid = 0\n", 1)
    text = text.replace("[[bc]]", "[[parts]]\nid = 1\nthickness = 0.05\nmu = 3.0\n"
                        "chi = 6.51\nK = 1e-3\nGc = 0.45\nl = 0.1\n\n[[bc]]", 1)
    text = text.replace("x = 0.8", "x = 0.1").replace("steps = 6", "steps = 1")
    (tmp_path / "two.toml").write_text(text)
    cfg = load_config(tmp_path / "two.toml")
    run_config(cfg, tmp_path / "out", quiet=True)
    files = sorted((tmp_path / "out").glob("fields_*.vtu"))
    _, _, cell = read_mesh_with_data(files[-1])
    s = np.asarray(cell["von_mises_over_mu"]).ravel()
    part = mesh.part
    assert s[part == 0].mean() > 0.01
    # the stretch is homogeneous to ~1e-3 (boundary vertices' phase field); dividing by
    # the wrong mu would put the two parts a factor 3 apart
    assert s[part == 1].mean() == pytest.approx(s[part == 0].mean(), rel=5e-3)


def test_bending_under_displacement_control_does_not_deadlock(tmp_path):
    """Regression: a thin plate pushed out of plane at mid-span. The first residual of an
    increment (prescribed vertices moved, the rest not) is far above the equilibrium force
    level; the inner mechanics tolerance used to stay relative to it, so every later
    staggered iteration stopped at once and the increment stalled at dlam_min."""
    mesh = rectangle(40, 4, 2.0, 0.5)
    mid = np.nonzero(np.isclose(mesh.points[:, 0], 1.0))[0]
    mesh = mesh.replace(vertex_sets={**mesh.vertex_sets, "middle": mid})
    write_mesh(tmp_path / "plate.vtu", mesh)
    text = CONFIG.replace('file = "strip.vtu"', 'file = "plate.vtu"')
    text = text.replace("thickness = 0.05", "thickness = 0.01").replace("Gc = 0.15",
                                                                        "Gc = 1e-4")
    head, _, rest = text.partition("[[bc]]")
    bcs = ('[[bc]]\ntype = "fixed"\nset = "left"\ncomponents = "xyz"\n'
           '[[bc]]\ntype = "fixed"\nset = "right"\ncomponents = "xyz"\n'
           '[[bc]]\ntype = "displacement"\nset = "middle"\nz = 0.1\n\n')
    solver = "[solver]" + rest.partition("[solver]")[2]
    solver = solver.replace("steps = 6", "steps = 4\nlam_end = 0.1")
    for tight in ("tol_p = 1e-9\n", "tol_r = 1e-9\n", "newton = { rtol = 1e-10 }\n"):
        solver = solver.replace(tight, "")
    (tmp_path / "plate.toml").write_text(head + bcs + solver)
    cfg = load_config(tmp_path / "plate.toml")
    out = run_config(cfg, tmp_path / "out", quiet=True)
    rows = read_history(tmp_path / "out" / "history.csv")
    assert out.status == "completed", out.reason
    assert rows[-1]["lam"] == pytest.approx(0.1)
    assert all(r["converged"] for r in rows)
    assert sum(r["cutbacks"] for r in rows) == 0  # the old test cut the first increment
    assert max(r["stagger_iterations"] for r in rows[1:]) < 20


def test_last_step_is_in_the_series_and_the_manifest_has_the_monitor(tmp_path):
    """With output.every skipping steps, the last accepted step is still written to the
    ParaView series (pictures can be drawn from the folder alone); a new run's manifest
    names the force monitor and the fracturing parts."""
    import xml.etree.ElementTree as ET

    text = CONFIG.replace("[output]\n", "[output]\nevery = 4\n")
    cfg = load_config(write_strip(tmp_path, text))
    out = run_config(cfg, tmp_path / "out", quiet=True)
    rows = read_history(tmp_path / "out" / "history.csv")
    last = int(rows[-1]["step"])
    assert last % 4 != 0, "the test needs a last step that 'every' skips"
    root = ET.parse(tmp_path / "out" / "fields.pvd").getroot()
    want = sorted({s for s in range(0, last + 1, 4)} | {last})
    # the .pvd time is the load factor; each step file names its step in its field data
    times = [float(d.get("timestep")) for d in root.iter("DataSet")]
    assert times == [rows[s]["lam"] for s in want]
    import meshio

    files = [tmp_path / "out" / d.get("file") for d in root.iter("DataSet")]
    fd = [meshio.read(f).field_data for f in files]
    assert [int(f["step"][0]) for f in fd] == want
    assert [float(f["monitored_displacement"][0]) for f in fd] == \
        [rows[s]["displacement"] for s in want]
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["monitor"] == {"set": "right", "kind": "direction",
                              "direction": [1.0, 0.0, 0.0]}
    assert man["fracturing_parts"] == [0]
    assert out.steps == len(rows)


def test_failed_start_leaves_no_folder_and_a_failed_write_is_recorded(strip_config_file,
                                                                      tmp_path, monkeypatch):
    """A configuration that fails before the first step leaves no results folder; a write
    that fails during the run (a full disk, a file-size limit) ends it with the manifest
    saying "failed" and naming the file, and the error raised."""
    import errno

    import gelshell.io.series as series

    text = strip_config_file.read_text().replace('set = "right"', 'set = "nowhere"')
    bad = write_strip(tmp_path, text)
    with pytest.raises(Exception, match="nowhere"):
        run_config(load_config(bad), tmp_path / "never", quiet=True)
    assert not (tmp_path / "never").exists()

    cfg = load_config(write_strip(tmp_path, CONFIG))
    real = series._write_vtu
    calls = []

    def full_disk(path, *a, **k):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.EFBIG, "File too large")
        return real(path, *a, **k)

    monkeypatch.setattr(series, "_write_vtu", full_disk)
    with pytest.raises(OSError, match="fields_00002.vtu"):
        run_config(cfg, tmp_path / "full", quiet=True)
    man = json.loads((tmp_path / "full" / "manifest.json").read_text())
    assert man["status"] == "failed" and "File too large" in man["reason"]
    assert "fields_00002.vtu" in man["reason"]
    assert not (tmp_path / "full" / ".lock").exists()


def test_second_run_on_a_locked_folder_is_refused(strip_config_file, tmp_path):
    """Two runs on one folder at once: the second is refused naming the first's pid."""
    import os

    from gelshell._lock import FolderLocked

    cfg = load_config(strip_config_file)
    seen = []

    def second(rec):
        if rec.step == 1:
            with pytest.raises(FolderLocked, match=f"pid {os.getpid()}"):
                run_config(cfg, tmp_path / "out", quiet=True, resume=True)
            seen.append(True)
            raise KeyboardInterrupt

    part = run_config(cfg, tmp_path / "out", quiet=True, on_step=second)
    assert seen and part.status == "interrupted"


def test_results_files_have_the_umask_mode_and_the_manifest_config_runs(strip_config_file,
                                                                        tmp_path):
    """Every file of a results folder has the mode of a file the user creates (0666 less
    the umask); the manifest's config, written back as TOML, is the same configuration."""
    import os
    import stat

    cfg = load_config(strip_config_file)
    run_config(cfg, tmp_path / "out", quiet=True)
    umask = os.umask(0)
    os.umask(umask)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "out").iterdir()}
    assert set(modes.values()) == {0o666 & ~umask}, modes
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    from gelshell.config import parse_config

    again = parse_config(man["config"], source=cfg.source)
    assert again == cfg  # the manifest's config uses the TOML's keys ([[bc]], [[load]])
    assert "bc" in man["config"] and "bcs" not in man["config"]
