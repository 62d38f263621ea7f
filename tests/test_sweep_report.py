"""What a sweep tells its user while and after it runs (issue 19 items 4 and 5): one line
per finished run with a running count, summary.csv with one convention for missing
values, and a plot whose ticks are readable and whose no-crack values are marked."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import gelshell.plots as plots
from gelshell.cli import main
from gelshell.cli.sweep import run_line

from meshes import write_strip
from test_tune import CONFIG


def test_cli_sweep_prints_a_line_per_run_and_no_nan_cells(tmp_path, capsys):
    strip = write_strip(tmp_path, CONFIG)
    out = tmp_path / "sw"
    rc = main(["sweep", str(strip), "--set", "parts[0].Gc=0.006,0.02,-1", "--set",
               "solver.lam_end=0.1", "--out", str(out), "--retries", "0"])
    text = capsys.readouterr().err  # progress goes to stderr, as gelshell run's
    assert rc == 1
    lines = [ln for ln in text.splitlines() if ln.startswith("[")]
    assert [ln.split()[0] for ln in lines] == ["[1/3]", "[2/3]", "[3/3]"]
    assert "000-Gc-0.006: broken, initiation at u = " in lines[0]
    assert "001-Gc-0.02: completed, no crack, peak force " in lines[1]
    assert lines[2].endswith("failed: ConfigError: parts[0].Gc = -1: must be > 0")
    rows = list(csv.DictReader(open(out / "summary.csv")))
    cells = [v for r in rows for v in r.values()]
    assert "nan" not in {c.lower() for c in cells}
    assert rows[1]["initiation_displacement"] == "" and rows[1]["initiation_step"] == ""
    assert float(rows[0]["initiation_displacement"]) > 0
    # the folders are named as the docs say (the bad value made none)
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == \
        ["000-Gc-0.006", "001-Gc-0.02"]


def test_cli_tune_prints_a_line_per_run(tmp_path, capsys):
    strip = write_strip(tmp_path, CONFIG)
    main(["tune", str(strip), "--target", "initiate", "--displacement", "0.1", "--bracket",
          "0.005", "0.02", "--rtol", "0.3", "--out", str(tmp_path / "t"), "--max-runs", "6"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("[")]
    assert lines and [ln.split(",")[0] for ln in lines] == \
        [f"[{k + 1}" for k in range(len(lines))]
    assert all(", at most 6] " in ln and "-Gc=" in ln for ln in lines)


def test_run_line_of_a_failed_and_a_cracked_run():
    row = {"name": "003-Gc-1e-4", "status": "broken", "initiation_displacement": 0.0323,
           "initiation_lam": 0.4, "peak_force": 4.12e-4, "wall": 70.81}
    assert run_line(row, 3, 8) == ("[3/8] 003-Gc-1e-4: broken, initiation at u = 0.0323 "
                                   "(load factor 0.4), peak force 0.000412, 70.81 s")


def _figure(monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, path, dpi=130: figs.append(fig) or path)
    return figs


def test_sweep_plot_ticks_are_the_values_and_missing_ones_are_marked(monkeypatch, tmp_path):
    figs = _figure(monkeypatch)
    x = np.array([2.85e-4, 2.900029e-4, 2.95e-4, 3.0e-4])
    ini = np.array([0.1, 0.12, np.nan, np.nan])
    plots.plot_sweep(x, {"initiation displacement": ini, "peak force": np.ones(4)},
                     tmp_path / "s.png", xlabel="parts[0].Gc",
                     missing={"initiation displacement": "no crack"},
                     notes=["", "", "", "failed"])
    ax = figs[0].axes[0]
    figs[0].canvas.draw()
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == ["0.000285", "0.00029", "0.000295", "0.0003"]
    assert sorted(t.get_text() for t in ax.get_legend().get_texts()) == ["failed", "no crack"]
    assert figs[0].axes[1].get_legend() is None  # nothing missing there
    # a wide positive range is drawn on a log axis
    plots.plot_sweep(np.array([1e-4, 1e-3, 1e-2]), {"peak force": np.ones(3)},
                     tmp_path / "t.png")
    assert figs[1].axes[0].get_xscale() == "log"


def test_load_curve_legend_does_not_repeat_the_title(monkeypatch, tmp_path):
    figs = _figure(monkeypatch)
    plots.plot_curves([("", np.arange(3.0), np.arange(3.0))], tmp_path / "c.png",
                      title="run", marks=[("crack initiation", 1.0, 1.0)])
    texts = [t.get_text() for t in figs[0].axes[0].get_legend().get_texts()]
    assert texts == ["crack initiation"]
    with pytest.raises(KeyError):
        plots.plot_curves([], tmp_path / "d.png", marks=[("x", 1.0, 1.0, "nonsense")])
