"""Honest progress and results that say when they are doubtful (issue 19 items 2 and 4):
the progress header names every column with its unit and explains the flags, the time
left comes from the measured cost of recent steps and is marked uncertain while a crack
may run, the summary line says the reason once and the whole run's time, and a step that
did not converge is marked in history.csv, the manifest, the summary, the load curve and
the exit status."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass

import pytest

from gelshell.cli.run import EXIT_UNCONVERGED, exit_status, summary_line
from gelshell.run import FLAGS, Progress, RunSummary

from meshes import strip_config, write_strip


@dataclass
class _Rec:
    step: int
    lam: float
    wall: float = 1.0
    cracked_vertices: int = 0
    running: bool = False
    converged: bool = True
    broken: bool = False
    displacement_monitor: float = 0.0
    force: float = 0.0
    min_p: float = 1.0
    newton_iterations: int = 3
    stagger_iterations: int = 2


def _progress(**kw) -> Progress:
    return Progress(1.0, stream=io.StringIO(), **kw)


def test_header_names_each_column_with_its_unit_and_the_flags(monkeypatch, tmp_path):
    import gelshell.run as run

    monkeypatch.setattr(run, "_compile_note", lambda: None)
    pr = _progress(monitor={"set": "top", "kind": "direction", "direction": [0, 0, 1.0]})
    text = "\n".join(pr.header_lines())
    for word in ("load factor lam", "set 'top' along (0, 0, 1) [length]",
                 "[stress x length^2", "1 intact, 0 cracked", "h:mm:ss"):
        assert word in text, word
    assert all(f"{k} = {v}" in text for k, v in FLAGS.items())
    assert "compiling" not in text
    radial = "\n".join(_progress(monitor={"set": "vessel", "kind": "radial"}).header_lines())
    assert "set 'vessel' radially" in radial
    # the compile line only when the kernels will be compiled
    monkeypatch.undo()
    monkeypatch.setenv("GELSHELL_JAX_CACHE", str(tmp_path))  # exists, but empty
    assert any(ln.startswith("compiling") for ln in pr.header_lines())
    (tmp_path / "entry").write_text("x")
    notes = [ln for ln in pr.header_lines() if ln.startswith("compiling")]
    assert notes == [] or notes[0].startswith("compiling element kernels (first run")


def test_time_left_is_the_recent_cost_per_load_and_uncertain_while_a_crack_may_run():
    """Steps of 0.1 load factor costing 2 s each: 0.5 to go is 10 s, marked '?' until a
    crack has started; again '?' on a running step; step 0 (the compilation) is not
    counted; the last step and a broken one leave 0."""
    pr = _progress()
    pr.line(_Rec(0, 0.0, wall=100.0))  # compiling: ignored
    for k in range(1, 6):
        out = pr.line(_Rec(k, 0.1 * k, wall=2.0))
    assert out.split()[-1] == "0:00:10?"
    out = pr.line(_Rec(6, 0.6, wall=2.0, cracked_vertices=3))
    assert out.split()[-1] == "0:00:08"
    out = pr.line(_Rec(7, 0.6 + 1e-3, wall=60.0, cracked_vertices=9, running=True))
    assert out.split()[-2].endswith("?") and out.split()[-1] == "running"
    done = pr.line(_Rec(8, 1.0, wall=1.0, cracked_vertices=9))
    assert done.split()[-1] == "0:00:00"
    bad = pr.line(_Rec(9, 1.0, converged=False, broken=True))
    assert bad.endswith("NOT-CONVERGED broken")


def test_elapsed_counts_earlier_sessions():
    pr = _progress(elapsed0=3725.0)
    assert pr.line(_Rec(0, 0.0)).split()[7] == "1:02:05"


def _summary(**kw) -> RunSummary:
    base = dict(folder=".", status="broken", reason="broken at step 8 (lam = 0.42)",
                steps=9, wall=70.8, initiation=None, peak_force=1.0, peak_displacement=1.0)
    return RunSummary(**{**base, **kw})


def test_summary_line_says_the_reason_once_and_the_whole_runs_time():
    assert summary_line("plate", _summary()) == \
        "plate: broken at step 8 (lam = 0.42); 9 steps in 70.8 s"
    done = _summary(status="completed", reason="completed", wall=613.8, wall_total=613.8)
    assert summary_line("c", done) == "c: completed; 9 steps in 0:10:14"
    resumed = _summary(status="completed", reason="", wall=30.0, wall_total=3630.0)
    assert summary_line("c", resumed) == "c: completed; 9 steps in 1:00:30 (this session 30.0 s)"
    stopped = _summary(status="stopped", reason="max_steps reached")
    assert summary_line("c", stopped).startswith("c: stopped: max_steps reached;")


def test_exit_status_says_whether_steps_did_not_converge():
    assert exit_status(_summary()) == 0
    assert exit_status(_summary(unconverged=(3,))) == EXIT_UNCONVERGED
    assert exit_status(_summary(status="completed", unconverged=(3, 5))) == EXIT_UNCONVERGED
    assert exit_status(_summary(status="stopped")) == 1


def test_an_unconverged_step_is_marked_everywhere(tmp_path, monkeypatch, capsys):
    """The strip with at most 3 staggered iterations per increment: its first step at the
    smallest increment ends unconverged and (max_unconverged = 1) stops the run. The step
    is 0 in history.csv's converged column, listed in the manifest, flagged on its
    progress line, named by the summary, and marked on the load curve."""
    import gelshell.plots as plots
    from gelshell.cli import main

    marks = []
    real = plots.plot_curves

    def spy(*args, **kw):
        marks.extend(kw.get("marks", ()))
        return real(*args, **kw)

    monkeypatch.setattr(plots, "plot_curves", spy)
    cfg = write_strip(tmp_path, strip_config(Gc=0.15, x=0.8, steps=6, tail=(
        "[output]\nvtu = false\n")).replace(
        "steps = 6\n", "steps = 6\nmax_stagger = 3\nmax_stagger_running = 3\n"
        "early_cut_check = 0\nmax_unconverged = 1\n"))
    status = main(["run", str(cfg), "--out", str(tmp_path / "res")])
    out, err = capsys.readouterr()
    assert status == 1  # stopped by max_unconverged
    rows = list(csv.DictReader(open(tmp_path / "res" / "history.csv")))
    bad = [int(r["step"]) for r in rows if r["converged"] == "0"]
    assert bad and bad[-1] == int(rows[-1]["step"])
    man = json.loads((tmp_path / "res" / "manifest.json").read_text())
    assert man["unconverged_steps"] == bad
    assert f"NOT CONVERGED: {len(bad)} step" in out
    assert any(ln.split()[0] == str(bad[0]) and ln.endswith("NOT-CONVERGED")
               for ln in err.splitlines() if ln.strip() and ln.split()[0].isdigit())
    (mark,) = [m for m in marks if m[0].startswith("not converged")]
    assert len(mark[1]) == len(bad) and mark[3] == "warning"


def test_the_iterate_at_the_break_is_not_an_unconverged_step():
    """A run stopped inside its running increment at the break (stop_when_broken) ends as
    asked: its last step is flagged at-break (not NOT-CONVERGED), the summary's
    unconverged steps leave it out and the exit status is 0; another step that did not
    converge still gives EXIT_UNCONVERGED, and a step flagged both ways keeps both
    meanings apart."""
    pr = _progress()
    line = pr.line(_Rec(8, 0.42, converged=False, broken=True, running=True))
    assert line.endswith("running NOT-CONVERGED broken")  # an unconverged break
    at = _Rec(8, 0.42, converged=False, broken=True, running=True)
    at.at_break = True  # type: ignore[attr-defined]
    line = pr.line(at)
    assert line.endswith("running broken at-break") and "NOT-CONVERGED" not in line
    assert "at-break" in FLAGS
    assert exit_status(_summary(at_break=8)) == 0
    assert exit_status(_summary(at_break=8, unconverged=(5,))) == EXIT_UNCONVERGED


def test_a_run_stopped_at_the_break_inside_the_running_crack_exits_0(tmp_path, capsys):
    """The strip without the unstable-drop rule: its crack arrests once (step 5), then the
    next running increment cuts the strip and the run stops at that iterate (separated
    while the crack ran). history.csv keeps converged = 0 for it and says at_break = 1;
    the manifest lists no unconverged step but names the break iterate; the progress line
    says at-break, not NOT-CONVERGED; the summary says the last state is no equilibrium;
    the exit status is 0."""
    from gelshell.cli import main
    from gelshell.cli.run import at_break_line

    cfg = write_strip(tmp_path, strip_config(Gc=0.003, x=0.8, steps=6, tail=(
        "[output]\nvtu = false\npictures = false\n")))
    status = main(["run", str(cfg), "--out", str(tmp_path / "res"),
                   "--set", "solver.unstable_is_broken=false"])
    out, err = capsys.readouterr()
    rows = list(csv.DictReader(open(tmp_path / "res" / "history.csv")))
    last = rows[-1]
    assert (last["running"], last["converged"], last["broken"], last["at_break"]) == \
        ("1", "0", "1", "1")
    assert all(r["at_break"] == "0" and r["converged"] == "1" for r in rows[:-1])
    man = json.loads((tmp_path / "res" / "manifest.json").read_text())
    assert man["status"] == "broken" and "(while the crack ran)" in man["reason"]
    assert man["unconverged_steps"] == [] and man["at_break_step"] == int(last["step"])
    # the work of the cut-back attempts: one attempt per cutback of the rows
    assert man["rejected"]["attempts"] == sum(int(r["cutbacks"]) for r in rows)
    assert man["rejected"]["stagger"] >= man["rejected"]["attempts"]
    assert at_break_line(int(last["step"])) in out and "NOT CONVERGED" not in out
    (line,) = [ln for ln in err.splitlines() if ln.split()[:1] == [last["step"]]]
    assert line.endswith("running broken at-break")
    assert status == 0
