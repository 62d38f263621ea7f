"""Configuration files: a complete config parses; every kind of mistake is one clear line."""

import json
from pathlib import Path

import pytest

from gelshell.config import ConfigError, apply_overrides, load_config, parse_config

GOOD = """
name = "capsule-compression"
description = "1/8 capsule pressed between plates"

[geometry]
device = "capsule-eighth"
params = { size = 0.05 }

[[parts]]
thickness = 0.02
mu = 1.0
chi = 2.17
Gc = 3e-4
l = 0.06

[[bc]]
type = "symmetry"
set = "sym_x"
normal = [1, 0, 0]

[[bc]]
type = "displacement"
set = "top"
z = -0.05

[[load]]
type = "pressure"
value = 0.0

[solver]
steps = 40

[solver.newton]
linear_solver = "superlu"

[phasefield]
laplacian = "cotangent"

[output]
contour_levels = [0.01, 0.02]
"""


def _write(tmp_path, text, name="run.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_config_parses(tmp_path):
    cfg = load_config(_write(tmp_path, GOOD))
    assert cfg.name == "capsule-compression"
    assert cfg.geometry.device == "capsule-eighth" and cfg.geometry.params == {"size": 0.05}
    (part,) = cfg.parts
    assert part.id == 0 and part.Gc == 3e-4 and part.l == 0.06 and part.n_gauss == 4
    assert [b.type for b in cfg.bcs] == ["symmetry", "displacement"]
    assert cfg.bcs[0].normal == (1.0, 0.0, 0.0) and cfg.bcs[1].scaled == (None, None, -0.05)
    assert cfg.solver.steps == 40 and cfg.solver.options.newton.linear_solver == "superlu"
    assert cfg.phasefield.laplacian == "cotangent"
    assert cfg.output.contour_levels == (0.01, 0.02)


#: mistakes in [solver] and [solver.newton] (the option dataclasses' fields) and in
#: phasefield.crack_threshold
SOLVER_MISTAKES = [
    (("steps = 40", "steps = 40\ntol_p = 2"), r"solver.tol_p = 2: must be < 1"),
    (("steps = 40", "steps = 40\nanderson = 1.5"), r"solver.anderson = 1.5: must be an integer"),
    (("steps = 40", "steps = 40\ncrack_threshold = 0.1"),
     r"'crack_threshold' in \[solver\]; it belongs in \[phasefield\]"),
    (("steps = 40", "steps = 40\ntol_p = 1e-5\nstaggered_tol = 1e-5"),
     r"tol_p is given both by its name and by its deprecated key"),
    (('linear_solver = "superlu"', 'linear_solver = "mumps"'),
     r"solver.newton.linear_solver = 'mumps': must be one of auto"),
    (('linear_solver = "superlu"', 'rtol = 1e-3'),
     r"\[solver\]: FractureOptions: tol_r = 0.0001 is below the Newton tolerance"),
    (('laplacian = "cotangent"', 'crack_threshold = 1.5'),
     r"phasefield.crack_threshold = 1.5: must be < 1"),
    (("steps = 40", "steps = 40\nresidual_share = 2"),
     r"FractureOptions: residual_share must lie in \[0, 1\]"),
    (('linear_solver = "superlu"', 'linear_solver = "superlu"\nroundoff = -1'),
     r"FractureOptions: newton.roundoff must be >= 0"),
    (("steps = 40", "steps = 40\nmax_monolithic = 0"),
     r"max_monolithic"),
]


@pytest.mark.parametrize("change, message", [
    (("[solver]", "[solver]\nstep = 3"), r"unknown key 'step' in \[solver\]; allowed: .*steps"),
    (("steps = 40", "steps = -2"), r"solver.steps = -2: must be >= 1"),
    (("steps = 40", "steps = 2.5"), r"solver.steps = 2.5: must be an integer"),
    (("thickness = 0.02", "thickness = -0.1"), r"parts\[0\].thickness = -0.1: must be > 0"),
    (('device = "capsule-eighth"', 'device = "teapot"'),
     r"geometry.device = 'teapot': must be one of capsule-eighth"),
    (("params = { size = 0.05 }", "params = { colour = 1 }"),
     r"device 'capsule-eighth' has no parameter 'colour'"),
    (('laplacian = "cotangent"', 'laplacian = "graph"'),
     r"phasefield.laplacian = 'graph': must be one of intrinsic, cotangent"),
    (("normal = [1, 0, 0]", "normal = [1, 0]"), r"bc\[0\].normal = \[1, 0\]: must be a list of 3"),
    (("normal = [1, 0, 0]", "normal = [0, 0, 0]"), r"bc\[0\].normal = \[0.0, 0.0, 0.0\]: must be non-zero"),
    (('type = "symmetry"', 'type = "glue"'), r"bc\[0\].type = 'glue': must be one of fixed"),
    (('type = "symmetry"', 'type = "halfturn"'),
     r"unknown key 'normal' in \[bc\[0\]\]; allowed: axis, point, set, tol, type"),
    (("Gc = 3e-4\n", ""), r"parts\[0\]: give both Gc and l"),
    (("chi = 2.17", "chi = 2.17\nalpha = 3"), r"parts\[0\].alpha: not a hydrogel parameter"),
    (("z = -0.05", "z = -0.05\nforce = [0, 0, 1]"), r"unknown key 'force' in \[bc\[1\]\]"),
    (("value = 0.0", "value = 'high'"), r"load\[0\].value = 'high': must be a number"),
] + SOLVER_MISTAKES)
def test_each_mistake_gives_one_clear_line(tmp_path, change, message):
    old, new = change
    assert old in GOOD
    p = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_config(p)
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_solver_keys_are_the_option_fields_with_their_defaults(tmp_path):
    """[solver] keys are FractureOptions fields, [solver.newton] NewtonOptions fields,
    phasefield.crack_threshold FractureOptions.crack_threshold; what is not given keeps
    the dataclass's default (one default per option)."""
    from gelshell.fracture import FractureOptions
    from gelshell.newton import NewtonOptions

    base = GOOD.replace('linear_solver = "superlu"\n', "")
    assert load_config(_write(tmp_path, base)).solver.options == FractureOptions()
    text = base.replace("steps = 40\n", "steps = 40\ntol_p = 1e-6\ntol_r = 1e-5\n"
                        "max_stagger_running = 50\nanderson = 0\nstop_when_broken = false\n")
    text = text.replace("[solver.newton]\n", "[solver.newton]\nrtol = 1e-9\nmax_iter = 12\n")
    text = text.replace('laplacian = "cotangent"', 'laplacian = "cotangent"\n'
                        'crack_threshold = 0.1')
    o = load_config(_write(tmp_path, text)).solver.options
    assert o == FractureOptions(newton=NewtonOptions(rtol=1e-9, max_iter=12), tol_p=1e-6,
                                tol_r=1e-5, max_stagger_running=50, anderson=0,
                                stop_when_broken=False, crack_threshold=0.1)


def test_deprecated_solver_keys_are_read_with_a_warning(tmp_path, caplog):
    """The old names give the options they gave before (tol_r = max(staggered_tol,
    newton_rtol)), each with a warning naming the new key."""
    old = GOOD.replace('[solver.newton]\nlinear_solver = "superlu"\n', "").replace(
        "steps = 40\n", "steps = 40\nstaggered_tol = 1e-6\nnewton_rtol = 1e-7\n"
        "newton_max_iter = 12\nstaggered_max_iter = 50\nlinear_solver = \"superlu\"\n")
    old = old.replace('laplacian = "cotangent"', 'laplacian = "cotangent"\n'
                      'initiation_threshold = 0.1')
    new = GOOD.replace("steps = 40\n", "steps = 40\ntol_p = 1e-6\ntol_r = 1e-6\n"
                       "max_stagger_running = 50\n").replace(
        "[solver.newton]\n", "[solver.newton]\nrtol = 1e-7\nmax_iter = 12\n").replace(
        'laplacian = "cotangent"', 'laplacian = "cotangent"\ncrack_threshold = 0.1')
    caplog.set_level("WARNING", logger="gelshell.config")
    a = load_config(_write(tmp_path, old, "old.toml"))
    for key, use in (("newton_rtol", "solver.newton.rtol"),
                     ("newton_max_iter", "solver.newton.max_iter"),
                     ("linear_solver", "solver.newton.linear_solver"),
                     ("staggered_max_iter", "solver.max_stagger_running"),
                     ("staggered_tol", "solver.tol_p"),
                     ("initiation_threshold", "phasefield.crack_threshold")):
        assert any(key in r.getMessage() and use in r.getMessage() for r in caplog.records), key
    b = load_config(_write(tmp_path, new, "new.toml"))
    assert a.solver == b.solver and a.phasefield == b.phasefield
    # the old rule: tol_r is the larger of the two old tolerances
    big = old.replace("newton_rtol = 1e-7", "newton_rtol = 1e-5")
    assert load_config(_write(tmp_path, big, "big.toml")).solver.options.tol_r == 1e-5


def test_file_level_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "name = [unclosed"))
    with pytest.raises(ConfigError, match="needs exactly one of 'device'"):
        parse_config({"geometry": {"device": "plate", "file": "x.msh"},
                      "parts": [{"thickness": 1.0}]})
    with pytest.raises(ConfigError, match="needs 'parts'"):
        parse_config({"geometry": {"device": "plate"}})
    with pytest.raises(ConfigError, match="part id 0 is given twice"):
        parse_config({"geometry": {"device": "plate"},
                      "parts": [{"thickness": 1.0}, {"id": 0, "thickness": 2.0}]})


def test_overrides(tmp_path):
    import tomllib

    raw = tomllib.loads(GOOD)
    out = apply_overrides(raw, ["parts[0].Gc=1e-4", "solver.steps=80",
                                "geometry.params.size=0.03", "output.vtu=false"])
    cfg = parse_config(out)
    assert cfg.parts[0].Gc == 1e-4 and cfg.solver.steps == 80
    assert cfg.geometry.params["size"] == 0.03 and cfg.output.vtu is False
    assert raw["parts"][0]["Gc"] == 3e-4  # the original is not modified
    with pytest.raises(ConfigError, match=r"index \[3\] out of range"):
        apply_overrides(raw, ["parts[3].Gc=1"])
    with pytest.raises(ConfigError, match="expected PATH=VALUE"):
        apply_overrides(raw, ["solver.steps"])
    cfg = load_config(_write(tmp_path, GOOD), overrides=["solver.steps=7"])
    assert cfg.solver.steps == 7


# one table per registered BC type and load type (every class of the registries)
_TABLES = {
    "bc": [{"type": "fixed", "set": "a", "components": "xz"},
           {"type": "displacement", "set": "a", "y": 0.1},
           {"type": "symmetry", "set": "s", "normal": [1.0, 0.0, 0.0], "point": [0.0, 1.0, 0.0]},
           {"type": "antisymmetry", "set": "s", "normal": [0.0, 1.0, 1.0],
            "point": [0.0, 0.0, 0.0]},
           {"type": "clamp", "set": "c"},
           {"type": "tie", "slave": "a", "master": "b", "tol": 1e-3},
           {"type": "radial", "set": "r", "amplitude": 0.2, "axis": [1.0, 0.0, 0.0],
            "point": [0.0, 1.0, 0.0]},
           {"type": "halfturn", "set": "h", "axis": [0.0, 1.0, 0.0], "point": [0.0, 0.0, 0.0],
            "tol": 1e-3},
           {"type": "roller", "set": "b", "normal": [0.0, 0.0, 1.0], "point": [0.0, 0.0, 0.0]},
           {"type": "field", "set": "a", "file": "/data/u.npy", "on": "/data/m.obj",
            "components": "xy", "scale": 2.0, "tol": 1e-2}],
    "load": [{"type": "point", "set": "a", "force": [0.0, 0.0, 1.0], "total": True},
             {"type": "line", "set": "e", "force": [1.0, 0.0, 0.0]},
             {"type": "pressure", "value": 0.1, "set": "t"}],
}


def test_bc_and_load_tables_round_trip_through_their_classes():
    """Every registered type reads its table into its class, whose to_config gives the
    same table back; the manifest's config holds these tables and the parts' keys."""
    from gelshell.bcs import BC_TYPES
    from gelshell.loads import LOAD_TYPES

    assert sorted(t["type"] for t in _TABLES["bc"]) == sorted(BC_TYPES)
    assert sorted(t["type"] for t in _TABLES["load"]) == sorted(LOAD_TYPES)
    raw = {"geometry": {"device": "plate"},
           "parts": [{"thickness": 0.01, "Gc": 1e-3, "l": 0.1},
                     {"id": 1, "thickness": 0.02, "material": "ogden", "alpha": 5.0}],
           **_TABLES}
    cfg = parse_config(raw)
    assert [type(b) for b in cfg.bcs] == [BC_TYPES[t["type"]] for t in _TABLES["bc"]]
    assert [b.type for b in cfg.bcs] == [t["type"] for t in _TABLES["bc"]]
    assert [b.to_config() for b in cfg.bcs] == _TABLES["bc"]
    assert [ld.to_config() for ld in cfg.loads] == _TABLES["load"]
    d = cfg.to_dict()
    assert d["bc"] == _TABLES["bc"] and d["load"] == _TABLES["load"]
    assert d["parts"] == [
        {"id": 0, "thickness": 0.01, "material": "hydrogel", "mu": 1.0, "chi": 2.17,
         "K": 1e-3, "Gc": 1e-3, "l": 0.1, "n_gauss": 4},
        {"id": 1, "thickness": 0.02, "material": "ogden", "mu": 0.1, "kappa": 1.0,
         "alpha": 5.0, "n_gauss": 4}]
    assert d["solver"]["steps"] == cfg.solver.steps and d["geometry"]["device"] == "plate"
    again = parse_config({"geometry": raw["geometry"], "parts": d["parts"], "bc": d["bc"],
                          "load": d["load"]})
    assert again.bcs == cfg.bcs and again.loads == cfg.loads and again.parts == cfg.parts
    json.dumps(d)  # plain data
    # the whole dict is the TOML layout: it parses back to the same configuration
    assert parse_config(json.loads(json.dumps(d))) == cfg


def test_sweep_paths_act_on_the_raw_tables():
    import tomllib

    raw = tomllib.loads(GOOD)
    cfg = parse_config(apply_overrides(raw, ["bc[1].z=-0.1", "bc[0].normal=[0, 1, 0]",
                                             "parts[0].mu=2.0"]))
    assert cfg.bcs[1].scaled == (None, None, -0.1) and cfg.bcs[0].normal == (0.0, 1.0, 0.0)
    assert cfg.parts[0].material.mu == 2.0


def test_relative_file_names_are_the_configuration_files(tmp_path, monkeypatch):
    """[geometry] file, a [[patch]] file and a field BC's files and `on` mesh, given
    relative, are relative to the configuration file's folder (also when that is given
    relative to the working directory), made absolute; absolute names stay as given."""
    from gelshell.run import mesh_path

    monkeypatch.chdir(tmp_path)
    elsewhere = str(tmp_path.resolve() / "data" / "d2.npy")
    raw = {"geometry": {"file": "m.vtu"}, "parts": [{"thickness": 0.1}],
           "patch": [{"name": "s", "shape": "file", "file": "p.obj",
                      "centre": [0, 0, 0]}],
           "bc": [{"type": "field", "set": "all", "file": "d.npy", "on": "m.obj"},
                  {"type": "field", "set": "all", "file": ["d.npy", elsewhere],
                   "at": [0.5, 1.0]}]}
    cfg = parse_config(raw, source="sub/c.toml")
    folder = tmp_path.resolve() / "sub"
    assert mesh_path(cfg) == folder / "m.vtu"
    assert cfg.patches[0].file == str(folder / "p.obj")
    assert (cfg.bcs[0].file, cfg.bcs[0].on) == (str(folder / "d.npy"), str(folder / "m.obj"))
    assert cfg.bcs[1].file == (str(folder / "d.npy"), elsewhere)
    assert mesh_path(parse_config(raw)) == Path("m.vtu")  # no file: as given
