"""Sweeps (gelshell.sweep): serial and Dask run the same tasks and give the same numbers;
a task that raises is retried, then reported in the summary; the CLI writes the summary
table and plot. Tiny model: the 4 x 1 element strip of tests/test_tune.py."""

from __future__ import annotations

import csv
import json
import math
import sys

import pytest

from gelshell.cli import main
from gelshell.recipe import read_recipe
from gelshell.sweep import (SerialExecutor, parse_sweep, require_dask, run_sweep,
                            split_values)

from meshes import write_strip
from test_tune import CONFIG

# not initiation_x: the strip is stretched homogeneously, so every vertex reaches the
# crack threshold in the same step and which one counts as "first" is decided by
# round-off (seen: x = 1.5 in the test process after the suite, 1.0 on fresh workers)
NUMBERS = ("steps", "initiation_step", "initiation_lam", "initiation_displacement",
           "peak_force", "peak_displacement", "final_lam")


@pytest.fixture()
def strip(tmp_path):
    return write_strip(tmp_path, CONFIG)


SWEEP = ["parts[0].Gc=0.006,0.02,-1", "solver.lam_end=0.1"]


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12)
    return a == b


def test_dask_sweep_equals_serial_and_reports_failures(strip, tmp_path) -> None:
    pytest.importorskip("distributed")
    from gelshell.sweep import dask_executor

    spec = parse_sweep(SWEEP)
    serial = run_sweep(strip, spec, tmp_path / "serial", executor=SerialExecutor())
    with dask_executor(n_workers=2) as ex:
        assert ex.workers == 2
        dask = run_sweep(strip, spec, tmp_path / "dask", executor=ex)
    # Gc = 0.006 initiates before the end and the crack cuts the strip (a broken run
    # stops there: docs/phasefield.md), Gc = 0.02 does not initiate
    assert [r["status"] for r in serial.rows] == ["broken", "completed", "failed"]
    assert math.isfinite(serial.rows[0]["initiation_displacement"])
    assert math.isnan(serial.rows[1]["initiation_displacement"])
    for s, d in zip(serial.rows, dask.rows):
        assert s["status"] == d["status"] and s["attempts"] == d["attempts"]
        for k in NUMBERS:
            assert _same(s[k], d[k]), (k, s[k], d[k])
    for res in (serial, dask):
        bad = res.rows[2]
        assert bad["attempts"] == 2  # retried once, then reported
        assert bad["error"] == "ConfigError: parts[0].Gc = -1: must be > 0"
        rows = list(csv.DictReader(open(res.summary)))
        assert [r["status"] for r in rows] == ["broken", "completed", "failed"]
        assert rows[2]["error"] == bad["error"]
        assert rows[0]["parts[0].Gc"] == "0.006"
        assert res.plot is not None and res.plot.exists()
        assert (res.folder / "000-Gc-0.006" / "manifest.json").exists()


def test_task_raising_at_run_time_is_retried_then_reported(strip, tmp_path) -> None:
    """A missing mesh file raises inside the run, before its results folder is made: the
    task is retried, then reported, and leaves no empty folder (docs/results.md)."""
    res = run_sweep(strip, parse_sweep(["geometry.file=missing.vtu,strip.vtu",
                                        "solver.lam_end=0.05"]), tmp_path / "sw")
    bad, good = res.rows
    assert bad["status"] == "failed" and bad["attempts"] == 2
    assert "missing.vtu" in bad["error"] and "\n" not in bad["error"]
    assert good["status"] == "completed" and good["attempts"] == 1
    assert not (tmp_path / "sw" / "000-file-missing.vtu").exists()
    assert not (tmp_path / "sw" / "000-file-missing.vtu.attempt-1").exists()


def test_transient_failure_succeeds_on_retry(strip, tmp_path, monkeypatch) -> None:
    import gelshell.run as run_mod

    real = run_mod.run_config
    calls = {"n": 0}

    def flaky(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("worker lost\nsecond line")
        return real(*args, **kw)

    monkeypatch.setattr(run_mod, "run_config", flaky)
    res = run_sweep(strip, parse_sweep(["solver.lam_end=0.05"]), tmp_path / "sw")
    (row,) = res.rows
    assert row["status"] == "completed" and row["attempts"] == 2
    res2 = run_sweep(strip, parse_sweep(["solver.lam_end=0.05"]), tmp_path / "sw2",
                     retries=0)
    assert res2.rows[0]["attempts"] == 1  # no failure, no retry
    with pytest.raises(FileExistsError, match="not empty"):
        run_sweep(strip, parse_sweep(["solver.lam_end=0.05"]), tmp_path / "sw")


def test_recipe_sweep_sets_material(strip, tmp_path) -> None:
    table = tmp_path / "recipe.csv"
    table.write_text("water,mu,chi,Gc\n0.7,1.2,2.604,0.02\n0.9,0.8,1.736,0.004\n")
    res = run_sweep(strip, parse_sweep(["water=0.7,0.8", "solver.lam_end=0.02"]),
                    tmp_path / "sw", recipe=read_recipe(table))
    assert [r["status"] for r in res.rows] == ["completed", "completed"]
    man = json.loads((tmp_path / "sw" / "001-water-0.8" / "manifest.json").read_text())
    part = man["config"]["parts"][0]
    assert part["mu"] == pytest.approx(1.0) and part["Gc"] == pytest.approx(0.012)
    with pytest.raises(ValueError, match="outside the data"):
        run_sweep(strip, parse_sweep(["water=0.5,0.8"]), tmp_path / "sw3",
                  recipe=read_recipe(table))


def test_cli_sweep(strip, tmp_path, capsys) -> None:
    out = tmp_path / "cli"
    rc = main(["sweep", str(strip), "--set", "parts[0].Gc=0.006,0.02", "--set",
               "solver.lam_end=0.1", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "2 runs, 0 failed" in text
    assert (out / "summary.csv").exists() and (out / "sweep.png").exists()
    rc = main(["sweep", str(strip), "--set", "parts[0].Gc=0.02,-1", "--set",
               "solver.lam_end=0.05", "--out", str(tmp_path / "cli2")])
    text = capsys.readouterr().out
    assert rc == 1 and "2 runs, 1 failed" in text and "ConfigError" in text


def test_parse_sweep_values() -> None:
    assert split_values("1e-4, 2e-4") == ["1e-4", "2e-4"]
    assert split_values("[1,0,0],[0,1,0]") == ["[1,0,0]", "[0,1,0]"]
    assert split_values("'a,b',c") == ["'a,b'", "c"]
    assert parse_sweep(["parts[0].Gc=1,2", "solver.steps=5"]) == [
        ("parts[0].Gc", ["1", "2"]), ("solver.steps", ["5"])]
    with pytest.raises(ValueError, match="empty value"):
        split_values("1,,2")
    with pytest.raises(ValueError, match="PATH="):
        parse_sweep(["parts[0].Gc"])


def test_missing_dask_names_the_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"gelshell\[dask\]"):
        require_dask()
