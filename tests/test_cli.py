"""The command line: mesh, info, verify; bad input gives one line and a non-zero exit."""

import subprocess
import sys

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
