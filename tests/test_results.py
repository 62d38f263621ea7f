"""Results folders: atomic files, refusal to overwrite, resume, checkpoint round trip."""

import json

import numpy as np
import pytest

import gelshell._atomic as _atomic
import gelshell.results as results
from gelshell.results import ResultsFolder, atomic_write_text, read_history


def test_history_manifest_and_checkpoint_round_trip(tmp_path):
    rf = ResultsFolder(tmp_path / "run")
    rf.update_manifest(config={"name": "x"}, versions=results.versions(), steps=np.int64(2))
    rf.add_row({"step": 1, "lam": 0.1, "force": 1.5})
    rf.add_row({"step": 2, "lam": 0.2, "force": 2.5, "min_p": 0.9})
    rf.save_checkpoint(u=np.arange(5.0), lam=0.2, step=2)
    rows = read_history(tmp_path / "run" / "history.csv")
    assert [r["force"] for r in rows] == [1.5, 2.5]
    assert rows[0]["min_p"] == "" and rows[1]["min_p"] == 0.9
    man = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert man["config"] == {"name": "x"} and man["steps"] == 2 and "numpy" in man["versions"]
    again = ResultsFolder(tmp_path / "run", resume=True)
    assert len(again.rows) == 2 and again.manifest["steps"] == 2
    ck = again.load_checkpoint()
    np.testing.assert_array_equal(ck["u"], np.arange(5.0))
    assert float(ck["lam"]) == 0.2
    again.truncate_history(1)
    assert len(read_history(tmp_path / "run" / "history.csv")) == 1


def test_existing_run_is_not_overwritten(tmp_path):
    rf = ResultsFolder(tmp_path / "r")
    rf.update_manifest(a=1)
    rf.save_checkpoint(step=0, rows=0)
    with pytest.raises(FileExistsError, match="already holds a run"):
        ResultsFolder(tmp_path / "r")
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        ResultsFolder(tmp_path / "empty", resume=True)


def test_a_folder_without_checkpoint_starts_again(tmp_path):
    """A run that never reached its first commit point holds nothing: a new run or a
    resume starts it from the beginning (issue: such folders were stuck)."""
    rf = ResultsFolder(tmp_path / "r")
    rf.update_manifest(status="running")
    rf.add_row({"step": 0})
    (tmp_path / "r" / ".history.0123456789ab.tmp.csv").write_text("half")
    for resume in (False, True):
        again = ResultsFolder(tmp_path / "r", resume=resume)
        assert again.committed is None and again.rows == [] and again.manifest == {}
        assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["manifest.json"]


def test_lock_refuses_a_second_run_and_takes_over_a_stale_one(tmp_path):
    import os
    import subprocess
    import sys

    from gelshell._lock import FolderLock, FolderLocked

    first = ResultsFolder(tmp_path / "r", lock=True)
    with pytest.raises(FolderLocked, match=f"in use by another run: pid {os.getpid()}"):
        ResultsFolder(tmp_path / "r", lock=True)
    first.close()
    assert not (tmp_path / "r" / ".lock").exists()
    # a lock file left by a process that died (SIGKILL: no clean-up) is stale
    code = ("import os, signal, sys; from gelshell._lock import FolderLock; "
            "FolderLock(sys.argv[1]).acquire(); os.kill(os.getpid(), signal.SIGKILL)")
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "r")], check=False,
                   env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert (tmp_path / "r" / ".lock").exists()
    with FolderLock(tmp_path / "r") as lock:
        assert lock.held
        assert f'"pid": {os.getpid()}' in (tmp_path / "r" / ".lock").read_text()


def test_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    f = tmp_path / "a.txt"
    atomic_write_text(f, "old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(_atomic.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(f, "new")
    assert f.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]  # no temp file left behind


def test_json_is_strict_nan_and_inf_as_null_history_keeps_nan(tmp_path):
    rf = ResultsFolder(tmp_path / "run")
    rf.update_manifest(peak={"force": float("nan"), "lam": np.float64(np.inf)},
                       values=np.array([1.0, np.nan]), ok=np.bool_(True))
    text = (tmp_path / "run" / "manifest.json").read_text()
    assert "NaN" not in text and "Infinity" not in text and "nan" not in text
    man = json.loads(text)
    assert man["peak"] == {"force": None, "lam": None}
    assert man["values"] == [1.0, None] and man["ok"] is True
    assert results.to_json({"a": np.float32(0.5), "b": -np.inf}) == \
        '{\n  "a": 0.5,\n  "b": null\n}\n'
    rf.add_row({"step": 0, "dp": np.nan, "force": 1.0})
    assert (tmp_path / "run" / "history.csv").read_text() == "step,dp,force\n0,nan,1.0\n"
    assert np.isnan(read_history(tmp_path / "run" / "history.csv")[0]["dp"])


@pytest.mark.parametrize("form", ["bytes", "text", "callback"])
def test_atomic_writes_flush_the_file_and_the_folder(tmp_path, monkeypatch, form):
    import os
    import stat

    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real_fsync(fd)

    monkeypatch.setattr(_atomic.os, "fsync", fsync)
    f = tmp_path / "a.npz"
    if form == "bytes":
        _atomic.atomic_write_bytes(f, b"data")
    elif form == "text":
        _atomic.atomic_write_text(f, "data")
    else:
        def write(tmp):
            assert tmp.parent == tmp_path and tmp.suffix == ".npz" and tmp.name.startswith(".a.")
            tmp.write_text("data")

        _atomic.atomic_write(f, write)
    assert f.read_text() == "data"
    assert synced == [False, True]  # the file before the rename, the folder after it
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]
