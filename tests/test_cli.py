"""The command line: mesh, info, verify; bad input gives one line and a non-zero exit."""

import subprocess
import sys
from pathlib import Path

import pytest

from gelshell.cli import main


def test_mesh_writes_file_and_prints_counts(tmp_path, capsys):
    out = tmp_path / "plate.vtu"
    assert main(["mesh", "plate", "--size", "0.1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plate:" in text and "triangles" in text and "Euler characteristic 1" in text
    assert out.exists() and out.stat().st_size > 0
    assert main(["info", str(out), "--no-merge"]) == 0
    info = capsys.readouterr().out
    assert "notch_upper" in info and "0 errors" in info


def test_mesh_unknown_device_and_parameter(capsys):
    assert main(["mesh", "teapot", "--out", "x.vtu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown device 'teapot'" in err[0]
    assert main(["mesh", "plate", "-p", "colour=3", "--out", "x.vtu"]) == 2
    assert "no parameter 'colour'" in capsys.readouterr().err


def test_info_bad_file_is_one_line_error(tmp_path):
    bad = tmp_path / "garbage.vtu"
    bad.write_bytes(b"\x00\x01 this is not a mesh")
    missing = tmp_path / "nothere.msh"
    for f in (bad, missing):
        r = subprocess.run([sys.executable, "-m", "gelshell", "info", str(f)],
                           capture_output=True, text=True)
        assert r.returncode != 0
        assert "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_verify_case_passes_and_lists(capsys):
    assert main(["verify", "--list"]) == 0
    assert "cantilever-shear" in capsys.readouterr().out
    assert main(["verify", "uniaxial-strip"]) == 0
    out = capsys.readouterr().out
    assert "uniaxial-strip" in out and "FAIL" not in out and "2 passed, 0 failed" in out
    assert main(["verify", "no-such-case"]) == 2


def test_default_jax_cache_location(monkeypatch, tmp_path):
    from gelshell.cli import default_jax_cache

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_jax_cache() == str(tmp_path / "gelshell" / "jax")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_jax_cache().endswith(".cache/gelshell/jax")


# --------------------------------------------------------- a built-in name and a local path
def test_a_folder_named_like_a_built_in_does_not_hide_it(tmp_path, monkeypatch, caplog,
                                                         capsys):
    """An earlier run's ``--out capsule-shear`` folder in the working folder: the name
    still means the built-in (logged at INFO with the ignored path), for every command
    that takes NAME|FILE.toml."""
    import logging

    from gelshell.cli.run import resolve_config
    from gelshell.examples import example_path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "capsule-shear").mkdir()
    with caplog.at_level(logging.INFO, logger="gelshell.cli"):
        assert resolve_config("capsule-shear") == example_path("capsule-shear")
    assert str(tmp_path / "capsule-shear") in caplog.text and "ignored" in caplog.text
    # the commands read the built-in and get as far as its check of a bad --set, never
    # "not a regular file"
    bad = ["--set", "solver.no_such_key=1"]
    for argv in (["run", "capsule-shear", *bad], ["sweep", "capsule-shear", *bad],
                 ["tune", "capsule-shear", "--target", "survive", "--lam", "1", *bad]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "not a regular file" not in err, argv
        assert "unknown key 'no_such_key' in [solver]" in err, err
    assert main(["info", "nothere.msh", "--config", "capsule-shear"]) == 2
    err = capsys.readouterr().err
    assert "nothere.msh" in err and "not a regular file" not in err, err


def test_a_file_named_like_a_built_in_wins_with_a_warning(tmp_path, monkeypatch, caplog):
    import logging

    from gelshell.cli.run import resolve_config
    from gelshell.examples import example_path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "notched-plate").write_text(example_path("notched-plate").read_text())
    with caplog.at_level(logging.WARNING, logger="gelshell.cli"):
        assert resolve_config("notched-plate") == Path("notched-plate")
    assert "shadows" in caplog.text and "'notched-plate'" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gelshell.cli"):
        assert resolve_config("./notched-plate") == Path("./notched-plate")  # a path
        assert resolve_config("notched-plate.toml") == Path("notched-plate.toml")
    assert caplog.text == ""


def test_neither_a_file_nor_a_built_in_lists_the_built_ins(tmp_path, monkeypatch):
    from gelshell.cli.run import resolve_config
    from gelshell.config import ConfigError
    from gelshell.examples import example_names

    monkeypatch.chdir(tmp_path)
    (tmp_path / "old-results").mkdir()
    for name, what in (("no-such-run", "no such configuration file or built-in example"),
                       ("old-results", "not a regular file")):
        with pytest.raises(ConfigError) as err:
            resolve_config(name)
        msg = str(err.value)
        assert msg.startswith(f"{name}: {what}") and "\n" not in msg
        assert all(n in msg for n in example_names())


# ------------------------------------------- an early exit and the background compilation
SLOW_COMPILE = """
import sys, time
from pathlib import Path
from gelshell.shell import fastforms

def slow(calls):  # a cold machine's numba compilation, made long
    time.sleep(float(sys.argv[2]))
    Path(sys.argv[1]).write_text("compiled")

fastforms.compile_for = slow
fastforms.compile_in_background([])
if sys.argv[3] == "cli":
    sys.argv = ["gelshell", "run", "no-such-configuration"]
    from gelshell.cli import main
    sys.exit(main())
"""


def test_an_early_error_exit_does_not_wait_for_the_background_compilation(tmp_path):
    """The command line ends at once with its error (status 2, one line) while the
    numba compilation is still running; a script's process still waits for it."""
    import time

    script = tmp_path / "slow.py"
    script.write_text(SLOW_COMPILE)
    marker = tmp_path / "marker"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, str(script), str(marker), "60", "cli"],
                       capture_output=True, text=True, timeout=40)
    took = time.perf_counter() - t0
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "no-such-configuration" in lines[0] and not marker.exists()
    assert took < 30, took  # the compilation alone would take 60 s
    r = subprocess.run([sys.executable, str(script), str(marker), "1", "script"],
                       capture_output=True, text=True, timeout=40)
    assert r.returncode == 0 and marker.read_text() == "compiled", r.stderr
