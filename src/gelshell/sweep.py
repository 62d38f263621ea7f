"""Parameter sweeps as independent tasks, run serially or on Dask (one code path).

Why: a designer asks how Gc (or a recipe) moves the crack; that is many full runs that do
not depend on each other. Each run is a :class:`Task` (the configuration as parsed TOML,
the overrides of that run, its own results folder) executed by :func:`run_task`, a plain
module-level function, so the same function runs in this process
(:class:`SerialExecutor`) or in Dask worker processes (:class:`DaskExecutor`, a local
cluster by default or a scheduler address for a remote one).

Retries and failures (:func:`run_tasks`): a task that raises is submitted again (``retries``
times, default 1; the failed attempt's folder is kept beside it as ``NAME.attempt-K``),
then reported with status ``failed`` and its one-line error; it is never dropped. A run
that ends normally but without reaching its load (e.g. Newton stopped) is a result, not a
failure: its status is that of :class:`gelshell.run.RunSummary` and it is not retried.

Summary: one row per task (swept values, status, error, initiation load and
displacement, peak force, ...), written to ``summary.csv`` in the sweep folder, and when a
single numeric parameter varies, ``sweep.png`` (initiation displacement and peak force
against it, :func:`gelshell.plots.plot_sweep`).

Dask is optional (``pip install 'gelshell[dask]'``); JAX kernels are compiled by each
worker process itself; the persistent compile cache (``GELSHELL_JAX_CACHE``, passed to
local workers) makes that cheap after the first time. A remote cluster needs gelshell
installed on its workers and a file system shared with the client (mesh files and results
folders are opened by path).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import logging
import math
import os
import re
import shutil
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from ._jax import default_jax_cache

log = logging.getLogger(__name__)

__all__ = ["Task", "TaskOutcome", "SweepResult", "SerialExecutor", "DaskExecutor",
           "dask_executor", "make_executor", "run_task", "run_tasks", "run_sweep", "parse_sweep",
           "split_values", "summary_row", "write_summary", "require_dask", "SUMMARY_COLUMNS"]

SUMMARY_COLUMNS = ("status", "error", "attempts", "steps", "wall", "initiation_step",
                   "initiation_lam", "initiation_displacement", "initiation_x",
                   "initiation_y", "initiation_z", "peak_force", "peak_displacement",
                   "final_lam", "reason", "folder")


def require_dask() -> Any:
    """The ``distributed`` module, or an ImportError naming the extra to install."""
    try:
        import distributed
    except ImportError as exc:
        raise ImportError("running on Dask needs dask.distributed: "
                          "pip install 'gelshell[dask]'") from exc
    return distributed


# ----------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    """One run: ``raw`` (parsed TOML before overrides), its ``source`` path (relative mesh
    paths are resolved against it), ``overrides`` (``PATH=VALUE``), the results ``folder``
    and the swept ``values`` it stands for (reported in the summary)."""

    name: str
    raw: Mapping[str, Any]
    source: str | None
    overrides: tuple[str, ...]
    folder: str
    values: Mapping[str, Any] = field(default_factory=dict)
    pictures: bool = False


def summary_row(summary: Any) -> dict[str, Any]:
    """Plain numbers of a :class:`~gelshell.run.RunSummary` for the summary table; the
    initiation displacement is the located one of the manifest's initiation (an older
    manifest without it: the monitored displacement of the initiation step's row)."""
    from .results import read_history

    nan = float("nan")
    row: dict[str, Any] = {"status": summary.status, "error": "", "steps": summary.steps,
                           "wall": summary.wall, "peak_force": summary.peak_force,
                           "peak_displacement": summary.peak_displacement,
                           "reason": summary.reason, "folder": str(summary.folder)}
    rows = read_history(Path(summary.folder) / "history.csv")
    row["final_lam"] = float(rows[-1]["lam"]) if rows else nan
    ini = summary.initiation
    if ini:
        step = int(ini["step"])
        disp = [float(ini["displacement"])] if ini.get("displacement") is not None else \
            [float(r["displacement"]) for r in rows if int(r["step"]) == step]
        pt = list(ini["point"])
        row.update(initiation_step=step, initiation_lam=float(ini["lam"]),
                   initiation_displacement=disp[0] if disp else nan,
                   initiation_x=float(pt[0]), initiation_y=float(pt[1]),
                   initiation_z=float(pt[2]))
    else:
        row.update(initiation_step="", initiation_lam=nan, initiation_displacement=nan,
                   initiation_x=nan, initiation_y=nan, initiation_z=nan)
    return row


def run_task(task: Task, attempt: int = 1) -> dict[str, Any]:
    """Run one task into its own results folder and return its summary row (worker side;
    exceptions propagate so that the driver can retry and report them)."""
    from .config import apply_overrides, parse_config
    from .run import run_config

    folder = Path(task.folder)
    if attempt > 1 and folder.exists():  # keep the failed attempt, start clean
        keep = folder.with_name(f"{folder.name}.attempt-{attempt - 1}")
        if keep.exists():
            shutil.rmtree(keep)
        folder.rename(keep)
    raw = apply_overrides(task.raw, list(task.overrides))
    cfg = parse_config(raw, source=task.source)
    summary = run_config(cfg, folder, quiet=True, pictures=task.pictures)
    return summary_row(summary)


@dataclass
class TaskOutcome:
    """What became of a task: its row (the summary row, or a failure row) and attempts."""

    task: Task
    row: dict[str, Any]
    attempts: int
    error: str | None = None

    @property
    def failed(self) -> bool:
        return self.error is not None


def _error_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}".rstrip(": ")


# ----------------------------------------------------------------------------- executors
Call = tuple[Callable[..., Any], tuple[Any, ...]]


#: called as each call finishes: (its index in the batch, its value, its exception)
OnResult = Callable[[int, Any, "BaseException | None"], None]


class SerialExecutor:
    """Runs calls one after another in this process."""

    workers = 1

    def run(self, calls: Sequence[Call], on_result: OnResult | None = None
            ) -> list[tuple[Any, BaseException | None]]:
        out: list[tuple[Any, BaseException | None]] = []
        for i, (fn, args) in enumerate(calls):
            try:
                out.append((fn(*args), None))
            except Exception as exc:  # noqa: BLE001 - reported by the driver
                log.warning("task failed: %s", _error_line(exc))
                out.append((None, exc))
            if on_result is not None:
                on_result(i, *out[-1])
        return out


class DaskExecutor:
    """Runs calls as Dask futures on ``client`` (a ``distributed.Client``); results come
    back in submission order, exceptions are returned, not raised."""

    def __init__(self, client: Any) -> None:
        self.client = client

    @property
    def workers(self) -> int:
        n = sum(self.client.nthreads().values())
        return max(int(n), 1)

    def run(self, calls: Sequence[Call], on_result: OnResult | None = None
            ) -> list[tuple[Any, BaseException | None]]:
        """Results in submission order; ``on_result`` is called in the order the
        futures finish (so a long sweep reports each run as it ends)."""
        distributed = require_dask()
        tag = uuid.uuid4().hex[:8]
        futures = [self.client.submit(fn, *args, pure=False, key=f"gelshell-{tag}-{i}")
                   for i, (fn, args) in enumerate(calls)]
        index = {fut.key: i for i, fut in enumerate(futures)}
        out: list[tuple[Any, BaseException | None] | None] = [None] * len(futures)
        for fut in distributed.as_completed(futures):
            i = index[fut.key]
            try:
                out[i] = (fut.result(), None)
            except Exception as exc:  # noqa: BLE001 - reported by the driver
                log.warning("task failed on Dask: %s", _error_line(exc))
                out[i] = (None, exc)
            if on_result is not None:
                on_result(i, *out[i])  # type: ignore[misc]
        return out  # type: ignore[return-value]


def _worker_env(threads: int) -> dict[str, str]:
    """Environment of local worker processes: the JAX compile cache, CPU JAX, and thread
    pools (XLA, MKL/PARDISO, OpenMP, OpenBLAS) limited to the worker's threads so that
    the workers do not oversubscribe the cores (values the user set are kept)."""
    n = str(max(int(threads), 1))
    env = {"GELSHELL_JAX_CACHE": default_jax_cache(),
           "JAX_PLATFORMS": "cpu", "OMP_NUM_THREADS": n, "MKL_NUM_THREADS": n,
           "OPENBLAS_NUM_THREADS": n}
    if n == "1":
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    return {k: os.environ.get(k, v) for k, v in env.items()}


@contextlib.contextmanager
def dask_executor(scheduler: str | None = None, n_workers: int = 2,
                  threads_per_worker: int = 1) -> Iterator[DaskExecutor]:
    """A :class:`DaskExecutor` on the scheduler at ``scheduler`` (``tcp://host:port``) or,
    by default, on a new LocalCluster of ``n_workers`` processes x ``threads_per_worker``
    threads (2 x 1 fits a 2-core machine: one run per process, no shared kernels). Local
    workers get ``GELSHELL_JAX_CACHE`` (default: :func:`gelshell._jax.default_jax_cache`)
    so that they reuse compiled kernels, and thread pools of their size
    (:func:`_worker_env`)."""
    distributed = require_dask()
    cluster = None
    if scheduler:
        client = distributed.Client(scheduler)
    else:
        env = _worker_env(threads_per_worker)
        cluster = distributed.LocalCluster(n_workers=n_workers,
                                           threads_per_worker=threads_per_worker,
                                           processes=True, dashboard_address=None, env=env,
                                           silence_logs=logging.CRITICAL)
        client = distributed.Client(cluster)
    try:
        yield DaskExecutor(client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextlib.contextmanager
def make_executor(dask: bool = False, scheduler: str | None = None, n_workers: int = 2
                  ) -> Iterator[Any]:
    """Serial executor, or Dask (local cluster of ``n_workers`` processes, or the
    scheduler at ``scheduler``) when ``dask`` or ``scheduler`` is given."""
    if dask or scheduler:
        with dask_executor(scheduler, n_workers=n_workers) as ex:
            yield ex
    else:
        yield SerialExecutor()


def run_tasks(tasks: Sequence[Task], executor: Any = None, retries: int = 1,
              on_outcome: Callable[[TaskOutcome, int, int], None] | None = None
              ) -> list[TaskOutcome]:
    """Run tasks on ``executor`` (default serial); a task that raises is run again up to
    ``retries`` times, then reported as failed (status ``failed``, its error line).
    Outcomes are returned in task order; ``on_outcome(outcome, done, total)`` is called
    as each task reaches its final outcome (a running count for progress lines)."""
    executor = executor or SerialExecutor()
    outcomes: dict[int, TaskOutcome] = {}
    pending = list(range(len(tasks)))
    attempt = 1
    while pending:
        again: list[int] = []
        batch = list(pending)

        def settle(j: int, row: Any, exc: BaseException | None, batch: list[int] = batch,
                   attempt: int = attempt) -> None:
            i = batch[j]
            if exc is None:
                row = dict(row)
                row["attempts"] = attempt
                outcomes[i] = TaskOutcome(tasks[i], row, attempt)
            elif attempt <= retries:
                log.info("task %s failed (attempt %d), retrying: %s", tasks[i].name,
                         attempt, _error_line(exc))
                again.append(i)
                return
            else:
                err = _error_line(exc)
                row = {k: float("nan") for k in SUMMARY_COLUMNS}
                row.update(status="failed", error=err, attempts=attempt, steps=0,
                           initiation_step="", reason="", folder=tasks[i].folder)
                outcomes[i] = TaskOutcome(tasks[i], row, attempt, err)
            if on_outcome is not None:
                on_outcome(outcomes[i], len(outcomes), len(tasks))

        executor.run([(run_task, (tasks[i], attempt)) for i in batch], on_result=settle)
        pending = sorted(again)
        attempt += 1
    return [outcomes[i] for i in range(len(tasks))]


# ----------------------------------------------------------------------------- sweeps
def split_values(text: str) -> list[str]:
    """Split ``v1,v2,...`` at top-level commas (commas inside [...], {...} or quotes stay:
    ``[1,0,0],[0,1,0]`` is two values)."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    if any(v == "" for v in out):
        raise ValueError(f"empty value in {text!r}")
    return out


def parse_sweep(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["parts[0].Gc=1e-4,2e-4", "solver.steps=40"]`` -> [(key, [values...]), ...]; a key
    with one value is a fixed override, keys with several values are swept (all
    combinations)."""
    out: list[tuple[str, list[str]]] = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected PATH=V1,V2,..., e.g. "
                             f"parts[0].Gc=1e-4,2e-4")
        if any(k == key for k, _ in out):
            raise ValueError(f"--set {key}: given twice")
        out.append((key, split_values(text)))
    return out


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "", text.replace("=", "-"))[:60] or "run"


def _number(v: str) -> float:
    try:
        return float(v)
    except ValueError:
        return math.nan


@dataclass
class SweepResult:
    """Rows of the summary table (one per task, in task order), the sweep folder, and the
    files written there."""

    folder: Path
    keys: list[str]
    rows: list[dict[str, Any]]
    summary: Path
    plot: Path | None

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] == "failed"]

    def column(self, name: str) -> list[Any]:
        return [r[name] for r in self.rows]


def _cell(v: Any) -> Any:
    """A summary cell: a missing value (None, NaN: the event was not reached, the run
    failed) is an empty cell, the one convention of summary.csv (CSV has no null; "nan"
    beside empty cells read as two kinds of missing)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return v


def write_summary(path: str | Path, rows: Sequence[Mapping[str, Any]],
                  first: Sequence[str] = ()) -> Path:
    """Write rows as CSV (columns: ``first``, then the others in order of appearance),
    atomically; missing values are empty cells (:func:`_cell`)."""
    from .results import atomic_write_text

    cols = list(first)
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k, "")) for k in cols})
    atomic_write_text(path, buf.getvalue())
    return Path(path)


def _recipe_parts(raw: Mapping[str, Any]) -> list[int]:
    """Indices of the [[parts]] entries that can fracture (have a Gc)."""
    return [i for i, p in enumerate(raw.get("parts", [])) if "Gc" in p]


def run_sweep(config: str | Path, sweep: Sequence[tuple[str, Sequence[str]]],
              folder: str | Path, overrides: Sequence[str] = (), executor: Any = None,
              retries: int = 1, pictures: bool = False, recipe: Any = None,
              recipe_parts: Sequence[int] | None = None, plot: bool = True,
              progress: Callable[[dict[str, Any], int, int], None] | None = None
              ) -> SweepResult:
    """Run the configuration file ``config`` once per combination of the swept values.

    ``sweep``: [(path, [values...])] as from :func:`parse_sweep`; keys with one value are
    fixed. A key that is an input of ``recipe`` (a :class:`gelshell.recipe.Recipe`, e.g.
    ``water``) sets mu, chi, Gc (every output of the table) of ``recipe_parts`` (default:
    the parts with a Gc). ``overrides`` apply to every run. Each run writes
    ``folder/NNN-KEY-VALUE`` (e.g. ``000-Gc-3e-4``: the last path element of each swept
    key, ``=`` written as ``-``); the summary goes to ``folder/summary.csv`` (and
    ``sweep.png``). The folder must not exist yet or be empty (nothing is overwritten).
    ``progress(row, done, total)`` is called as each run ends (its summary row, with
    ``name`` and the swept values), for a line per run on the terminal.
    """
    from .config import apply_overrides, parse_config, read_toml
    from .recipe import RecipeError

    config = Path(config).resolve()
    raw = read_toml(config)
    folder = Path(folder)
    if folder.exists() and any(folder.iterdir()):
        raise FileExistsError(f"{folder} is not empty; choose a new sweep folder")
    fixed = [f"{k}={v[0]}" for k, v in sweep if len(v) == 1]
    swept = [(k, list(v)) for k, v in sweep if len(v) > 1]
    rkeys = set(recipe.names) if recipe is not None else set()
    parts = list(recipe_parts) if recipe_parts is not None else _recipe_parts(raw)
    if rkeys and not parts:
        raise ValueError("a recipe sweep needs a part with Gc (or give recipe_parts)")
    base = list(overrides) + [o for o in fixed if o.split("=", 1)[0] not in rkeys]
    fixed_recipe = {k: _number(v[0]) for k, v in sweep if len(v) == 1 and k in rkeys}
    # fail fast on a broken base configuration (one error, not one per task)
    parse_config(apply_overrides(raw, base), source=str(config))
    keys = [k for k, _ in swept]
    combos = list(itertools.product(*[v for _, v in swept])) if swept else [()]
    tasks = []
    for n, combo in enumerate(combos):
        values = dict(zip(keys, combo))
        ov = list(base)
        rvals = dict(fixed_recipe)
        for k, v in values.items():
            if k in rkeys:
                rvals[k] = _number(v)
            else:
                ov.append(f"{k}={v}")
        if rvals:
            try:
                ov += recipe.overrides(parts, **rvals)
            except RecipeError as exc:
                raise type(exc)(f"sweep point {values}: {exc}") from None
        label = "_".join(_slug(f"{k.split('.')[-1]}={v}") for k, v in values.items())
        name = f"{n:03d}" + (f"-{label}" if label else "")
        tasks.append(Task(name, raw, str(config), tuple(ov), str(folder / name), values,
                          pictures))
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log.info("sweep of %d runs into %s", len(tasks), folder)
    # a task's position by its name (unique: numbered; outcomes from Dask workers carry
    # copies of the tasks, not the objects themselves)
    index = {t.name: n for n, t in enumerate(tasks)}

    def _row(oc: TaskOutcome) -> dict[str, Any]:
        row: dict[str, Any] = {"index": index[oc.task.name], "name": oc.task.name}
        row.update(oc.task.values)
        row.update(oc.row)
        return row

    outcomes = run_tasks(tasks, executor, retries, on_outcome=None if progress is None else
                         lambda oc, done, total: progress(_row(oc), done, total))
    rows = [_row(oc) for oc in outcomes]
    summary = write_summary(folder / "summary.csv", rows, ["index", "name", *keys,
                                                           *SUMMARY_COLUMNS])
    png = None
    if plot and len(keys) == 1:
        x = [_number(str(r[keys[0]])) for r in rows]
        if all(math.isfinite(v) for v in x):
            png = _plot(folder / "sweep.png", keys[0], x, rows)
    log.info("sweep done in %.1f s: %d runs, %d failed", time.perf_counter() - t0,
             len(rows), sum(r["status"] == "failed" for r in rows))
    return SweepResult(folder, keys, rows, summary, png)


def _plot(path: Path, key: str, x: list[float], rows: list[dict[str, Any]]) -> Path | None:
    import numpy as np

    from .plots import plot_sweep

    order = np.argsort(x)
    xs = np.asarray(x)[order]
    series = {name: np.array([float(rows[i][col]) for i in order]) for name, col in
              (("initiation displacement", "initiation_displacement"),
               ("peak force", "peak_force"))}
    notes = ["failed" if rows[i]["status"] == "failed" else "" for i in order]
    try:
        return plot_sweep(xs, series, path, xlabel=key, title=f"sweep of {key}",
                          missing={"initiation displacement": "no crack",
                                   "peak force": "no result"}, notes=notes)
    except ImportError as exc:  # pragma: no cover - matplotlib is a core dependency
        log.warning("no sweep plot: %s", exc)
        return None
