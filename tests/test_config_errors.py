"""Errors point at what the user wrote (issue 19 item 6, issue 18 item 10): the ``--set``
that failed rather than the file, the ``bc[i]`` / ``load[i]`` and the set name, the device
parameter's key - each one line, checked before anything is built."""

from __future__ import annotations

import pytest

from gelshell.config import ConfigError, blame, check_sets, load_config
from gelshell.geometry.simple import rectangle
from gelshell.mesh import SurfaceMesh

from test_config import GOOD, _write


@pytest.mark.parametrize("override, message", [
    ("parts[0].Gc=abc", r"^--set parts\[0\]\.Gc=abc: must be a number$"),
    ("geometry.params.size=-1", r"^--set geometry\.params\.size=-1: must be > 0$"),
    ("geometry.params.size='abc'", r"^--set geometry\.params\.size='abc': must be a number$"),
    ("geometry.params.n_holes=2.5", r"^--set geometry\.params\.n_holes=2\.5: must be an integer$"),
    ("geometry.params.hole_radius=0.3", r"must be < 0\.2$"),
    ("solver.nonsense=1", r"^--set solver\.nonsense=1: unknown key 'nonsense' in \[solver\]"),
    ("bc[1].z=[1]", r"^--set bc\[1\]\.z=\[1\]: must be a number$"),
])
def test_a_bad_override_names_the_override_not_the_file(tmp_path, override, message):
    p = _write(tmp_path, GOOD)
    with pytest.raises(ConfigError, match=message) as err:
        load_config(p, overrides=[override])
    assert str(p) not in str(err.value) and "\n" not in str(err.value)


def test_a_bad_value_in_the_file_still_names_the_file(tmp_path):
    """An override elsewhere does not take the blame for the file's own mistake."""
    p = _write(tmp_path, GOOD.replace("thickness = 0.02", "thickness = -1"))
    with pytest.raises(ConfigError, match=r"run\.toml: parts\[0\]\.thickness = -1") as err:
        load_config(p, overrides=["solver.steps=3"])
    assert "--set" not in str(err.value)


@pytest.mark.parametrize("key, value, message", [
    ("size", "abc", r"geometry\.params\.size = 'abc': must be a number"),
    ("size", 0, r"geometry\.params\.size = 0: must be > 0"),
    ("refine_distance", -1, r"geometry\.params\.refine_distance = -1: must be >= 0"),
    ("n_holes", True, r"geometry\.params\.n_holes = True: must be an integer"),
])
def test_device_parameters_are_typed_by_the_generator_signature(tmp_path, key, value, message):
    text = GOOD.replace("params = { size = 0.05 }", f"params = {{ {key} = {value!r} }}"
                        .replace("True", "true").replace("'", '"'))
    with pytest.raises(ConfigError, match=message):
        load_config(_write(tmp_path, text))


def test_device_parameters_keep_their_types(tmp_path):
    text = GOOD.replace("params = { size = 0.05 }", "params = { size = 1, n_holes = 8 }")
    params = load_config(_write(tmp_path, text)).geometry.params
    assert params == {"size": 1.0, "n_holes": 8}
    assert type(params["size"]) is float and type(params["n_holes"]) is int


def _strip_mesh() -> SurfaceMesh:
    return rectangle(4, 2, 2.0, 1.0)


def test_a_missing_set_names_the_table_and_the_set(tmp_path):
    cfg = load_config(_write(tmp_path, GOOD.replace('set = "top"', 'set = "tpo"')))
    mesh = _strip_mesh()
    with pytest.raises(ConfigError) as err:
        check_sets(cfg, mesh)
    msg = str(err.value)
    assert msg.startswith(f"{cfg.source}: bc[0].set = 'sym_x': the mesh has no set 'sym_x'")
    assert "vertex sets: " + ", ".join(sorted(mesh.vertex_sets)) in msg and "\n" not in msg
    # the second table's typo once the first set exists
    named = mesh.replace(edge_sets={**mesh.edge_sets, "sym_x": mesh.edge_sets["left"]})
    with pytest.raises(ConfigError, match=r"bc\[1\]\.set = 'tpo'"):
        check_sets(cfg, named)
    # and as the command line reports it when the set came from --set
    assert blame(f"{cfg.source}: bc[1].set = 'tpo': no set", ["bc[1].set=tpo"], cfg.source) \
        == "--set bc[1].set=tpo: no set"
