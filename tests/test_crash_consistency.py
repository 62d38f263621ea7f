"""A run killed with SIGKILL at any moment resumes to the uninterrupted run, digit for digit.

The run: the tests' strip (tests/meshes.py) with a crack that starts and runs at step 5,
where the strip breaks (6 steps, every step written to the ParaView series). Each run is a
``gelshell run`` process; it is killed with SIGKILL either from inside, at a chosen write
event (the test hook of :mod:`gelshell._atomic`: ``GELSHELL_TEST_KILL_AT``, e.g. between a
checkpoint's temporary file and its rename), or from outside at a random moment, and then
``gelshell run --resume`` continues it. What must hold afterwards, against the run that was
never killed: history.csv identical but for the wall-time column, fields.pvd identical, every
step file identical byte for byte, the same status, reason, initiation and peak in the
manifest, no temporary files and no lock left (docs/results.md).

The default suite kills 5 times in 2 chains (kill, resume and kill again, ..., resume to
the end); the slow test kills 20 times at random moments, each followed by one resume.
"""

from __future__ import annotations

import csv
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from meshes import strip_config, write_strip
from gelshell.cli.run import EXIT_UNCONVERGED

SRC = Path(__file__).resolve().parents[1] / "src"
CONFIG = strip_config(Gc=0.003, x=0.8, steps=6, tail="[output]\npictures = false\n")
TIMEOUT = 300  # seconds per process: a hang fails the test instead of blocking it


#: exit statuses of a run that ended as asked (0, or EXIT_UNCONVERGED when the running
#: crack's increments were accepted unconverged, as in the strip here)
ENDED = (0, EXIT_UNCONVERGED)


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GELSHELL_TEST_")}
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def _cmd(toml: Path, out: Path, resume: bool) -> list[str]:
    return [sys.executable, "-m", "gelshell", "run", str(toml), "--out", str(out), "-q",
            "--no-pictures"] + (["--resume"] if resume else [])


def _run(toml: Path, out: Path, resume: bool, kill_at: str | None = None,
         log: Path | None = None) -> int:
    """Exit status of one ``gelshell run`` (-9: killed by SIGKILL)."""
    extra = {}
    if kill_at is not None:
        extra["GELSHELL_TEST_KILL_AT"] = kill_at
    if log is not None:
        extra["GELSHELL_TEST_WRITE_LOG"] = str(log)
    p = subprocess.run(_cmd(toml, out, resume), env=_env(**extra), capture_output=True,
                       text=True, timeout=TIMEOUT, cwd=toml.parent)
    assert p.returncode in (*ENDED, -signal.SIGKILL), p.stderr[-2000:]
    return p.returncode


def _run_killed_after(toml: Path, out: Path, resume: bool, delay: float) -> int:
    """Start a run and SIGKILL it ``delay`` seconds after its first step appeared (the
    folder's history.csv), or let it end; its exit status."""
    p = subprocess.Popen(_cmd(toml, out, resume), env=_env(), cwd=toml.parent,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + TIMEOUT
    while p.poll() is None and not (out / "history.csv").exists() and time.monotonic() < t_end:
        time.sleep(0.01)
    try:
        p.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
    return p.wait(timeout=TIMEOUT)


def _resumable(out: Path) -> bool:
    """Whether a killed run left a folder (else it died before creating one)."""
    return (out / "manifest.json").exists() or (out / ".lock").exists()


def _finish(toml: Path, out: Path) -> None:
    """Resume a killed run to its end (a run killed before it made its folder is started
    anew: there is nothing to resume)."""
    assert _run(toml, out, resume=_resumable(out)) in ENDED


def _contents(out: Path) -> dict[str, object]:
    """What must be identical between runs: rows without the wall time, the .pvd, the step
    files' bytes, the manifest's outcome; and nothing stale in the folder."""
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if ".tmp" in n or n == ".lock"], names
    with open(out / "history.csv", newline="") as fh:
        rows = [{k: v for k, v in r.items() if k != "wall"} for r in csv.DictReader(fh)]
    man = json.loads((out / "manifest.json").read_text())
    return {"files": names, "rows": rows, "pvd": (out / "fields.pvd").read_text(),
            "vtu": {n: (out / n).read_bytes() for n in names if n.endswith(".vtu")},
            "manifest": {k: man.get(k) for k in ("status", "reason", "steps", "initiation",
                                                 "peak", "convergence", "config")}}


def _assert_same(got: dict[str, object], ref: dict[str, object], what: str) -> None:
    assert got["files"] == ref["files"], what
    for i, (a, b) in enumerate(zip(got["rows"], ref["rows"])):  # type: ignore[arg-type]
        assert a == b, f"{what}: history row {i} differs"
    assert len(got["rows"]) == len(ref["rows"]), what  # type: ignore[arg-type]
    assert got["pvd"] == ref["pvd"], what
    for name, data in ref["vtu"].items():  # type: ignore[union-attr]
        assert got["vtu"][name] == data, f"{what}: {name} differs"  # type: ignore[index]
    assert got["manifest"] == ref["manifest"], what


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    folder = tmp_path_factory.mktemp("crash")
    return write_strip(folder, CONFIG)


def _reference_run(strip: Path) -> tuple[dict[str, object], list[str], Path]:
    """(contents, write-event log lines, folder) of the run that is never killed."""
    out = strip.parent / "reference"
    log = strip.parent / "reference.log"
    assert _run(strip, out, resume=False, log=log) in ENDED
    ref = _contents(out)
    assert ref["manifest"]["status"] == "broken"  # type: ignore[index]
    assert ref["manifest"]["initiation"] is not None  # type: ignore[index]
    rows = ref["rows"]
    assert rows[-1]["running"] == "1", "the test needs a running crack"  # type: ignore[index]
    return ref, log.read_text().splitlines(), out


@pytest.fixture(scope="module")
def runs(strip):
    """The reference run and the default suite's kill chains, run side by side (3
    processes at a time: the machine's two cores stay busy while one process imports)."""
    with ThreadPoolExecutor(3) as pool:
        ref = pool.submit(_reference_run, strip)
        chains = {name: pool.submit(_chain, strip, strip.parent / f"chain-{name}", kills)
                  for name, kills in CHAINS.items()}
        return ref.result(), {name: job.result() for name, job in chains.items()}


@pytest.fixture(scope="module")
def reference(strip):
    """(contents, write-event log lines, folder) of the run that is never killed."""
    out = strip.parent / "reference"
    if (out / "manifest.json").exists():  # made by ``runs``
        ref = _contents(out)
        return ref, (strip.parent / "reference.log").read_text().splitlines(), out
    return _reference_run(strip)


def _chain(toml: Path, out: Path, kills: list[str]) -> dict[str, object]:
    """Kill a run at each write event of ``kills`` in turn (the first run, then each
    resume), then resume it to its end; the folder's contents."""
    for i, k in enumerate(kills):
        code = _run(toml, out, resume=i > 0 and _resumable(out), kill_at=k)
        assert code == -signal.SIGKILL, f"the run was not killed at {k}"
    _finish(toml, out)
    return _contents(out)


# the kill points of the default suite, chained (each a run or a resume of the one before):
# A: inside the first checkpoint (nothing committed: resume from the start), then a step
#    file renamed but not yet in the .pvd (past the commit point: dropped and rewritten);
# B: a history.csv temporary file complete but not renamed (a stale temporary), then
#    just after a checkpoint's rename (the .pvd not yet published), then at the start of
#    the manifest's final update (the run had broken: the resume must not step on)
CHAINS = {"A": ["checkpoint.npz:written:1", "fields_00002.vtu:renamed:1"],
          "B": ["history.csv:written:4", "checkpoint.npz:renamed:2", "manifest.json:start:2"]}


def test_killed_runs_resume_to_the_uninterrupted_run(runs):
    (ref, log, _), got = runs
    kinds = {line.split(" ", 1)[1] for line in log}
    assert {"written checkpoint.npz", "renamed fields_00002.vtu", "start manifest.json"} <= kinds
    for name, contents in got.items():
        _assert_same(contents, ref, f"chain {name} ({', '.join(CHAINS[name])})")


def test_resume_with_a_changed_config_is_refused(strip, reference, tmp_path):
    """--resume checks the configuration against the checkpoint's: a changed Gc is refused
    with one line naming the key and both values; a changed output cadence is accepted
    and recorded (the reference run had ended: the resume only records)."""
    out = tmp_path / "run"
    shutil.copytree(reference[2], out)
    p = subprocess.run(_cmd(strip, out, True) + ["--set", "parts[0].Gc=0.004"], env=_env(),
                       capture_output=True, text=True, timeout=TIMEOUT, cwd=strip.parent)
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "parts[0].Gc: 0.003 -> 0.004" in err[0], p.stderr
    p = subprocess.run(_cmd(strip, out, True) + ["--set", "output.every=2"], env=_env(),
                       capture_output=True, text=True, timeout=TIMEOUT, cwd=strip.parent)
    assert p.returncode in ENDED, p.stderr
    man = json.loads((out / "manifest.json").read_text())
    last = int(reference[0]["rows"][-1]["step"])  # type: ignore[index]
    assert man["resumed"] == [{"step": last, "changed": {"output.every": [1, 2]}}]
    assert man["status"] == "broken"
    assert _contents(out)["rows"] == reference[0]["rows"]


@pytest.mark.slow
def test_twenty_random_kills_resume_to_the_uninterrupted_run(strip, reference):
    """20 kills at random moments: 10 at a random write event (of the 87 of the run), 10
    at a random time after the first step; each then resumed once to the end."""
    ref, log, _ = reference
    rng = random.Random(18)
    t0 = time.monotonic()
    assert _run(strip, strip.parent / "timing", resume=False) in ENDED
    span = time.monotonic() - t0
    plans = [("event", str(rng.randint(1, len(log)))) for _ in range(10)] + \
        [("time", f"{rng.uniform(0.0, 0.5 * span):.3f}") for _ in range(10)]

    def one(i: int, plan: tuple[str, str]) -> tuple[str, bool]:
        out = strip.parent / f"random-{i}"
        kind, value = plan
        if kind == "event":
            code = _run(strip, out, resume=False, kill_at=value)
        else:
            code = _run_killed_after(strip, out, resume=False, delay=float(value))
        _finish(strip, out)
        _assert_same(_contents(out), ref, f"kill {i} at {kind} {value}")
        return f"{kind} {value}", code == -signal.SIGKILL

    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(one, range(len(plans)), plans))
    killed = sum(k for _, k in results)
    print(f"\n{killed} of {len(results)} runs killed (the others ended first), every one "
          f"resumed to the uninterrupted run: {results}")
    assert killed >= 15, results  # the others ended before their moment came
