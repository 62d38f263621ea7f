"""Design questions answered by simulation: bracketing, then bisection on full runs.

Why: the seed's point is tunable fracture. A designer asks

(a) ``survive``: the smallest Gc (or, through a recipe table, the water fraction) for which
    the device survives a load level: no crack initiation up to it (``criterion =
    "initiation"``, default) or not broken up to it (``criterion = "broken"``);
(b) ``initiate``: the Gc at which fracture initiates at a given displacement.

Both are the boundary of one yes/no outcome of a run to the target load lam*: "the run
reaches lam* without initiation (without breaking)". Each evaluation is a full run
(:func:`gelshell.run.run_config` with ``parts[i].Gc`` overridden, or mu, chi, Gc from the
recipe) that ends exactly at lam* (``solver.lam_end`` = lam*: the stepping lands on it), so
the outcome is that of the converged state at the target, not of the step grid. Initiation
is the solver's definition (min p below ``phasefield.crack_threshold``; see
:mod:`gelshell.fracture`). For (b), an initiation at a displacement u* means the boundary
Gc between "initiated by u*" and "not yet": larger Gc initiates later, so it is the same
search with lam* = u* / |u_prescribed| (the monitored displacement is lam times the norm
of the first prescribed displacement).

Search (assumes the outcome is monotone in the parameter; a violation seen among the
evaluations is reported):

* Gc: in ln Gc. From a start (the configuration's Gc, or ``start``) step by ``factor``
  (default 4) towards the other outcome until the two differ, or evaluate a given
  ``bracket``; then shrink the bracket until hi / lo - 1 <= ``rtol``.
* a recipe input (e.g. ``water``): linear; the bracket is the table's data range (or
  given) and both ends must differ (a table does not extrapolate); shrink until
  hi - lo <= ``atol``.
* with an executor of k workers (Dask) every round evaluates k points (k-section: the
  bracket shrinks by k + 1 per round); serially that is bisection.

Every evaluation is reported (table ``evaluations.csv`` in the tune folder, rewritten after
every round, and ``tune.json`` at the end); each run has its own results folder there.
The answer of (a) is the surviving end of the final bracket (conservative), of (b) its
midpoint (geometric for Gc).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["Target", "Evaluation", "TuneResult", "tune", "target_load_factor",
           "EVALUATION_COLUMNS"]

EVALUATION_COLUMNS = ("index", "round", "value", "survived", "status", "initiation_lam",
                      "initiation_displacement", "peak_force", "final_lam", "wall",
                      "error", "folder")


@dataclass(frozen=True)
class Target:
    """The design question: ``kind`` "survive" or "initiate", at a load factor ``lam`` or a
    monitored ``displacement`` (exactly one); ``criterion`` of survival: "initiation" (no
    crack) or "broken" (not broken; only for "survive")."""

    kind: str
    lam: float | None = None
    displacement: float | None = None
    criterion: str = "initiation"

    def __post_init__(self) -> None:
        if self.kind not in ("survive", "initiate"):
            raise ValueError(f"target kind must be 'survive' or 'initiate', got {self.kind!r}")
        if (self.lam is None) == (self.displacement is None):
            raise ValueError("target: give exactly one of a load factor (lam) or a "
                             "displacement")
        v = self.lam if self.lam is not None else self.displacement
        if not (v is not None and math.isfinite(v) and v != 0):
            raise ValueError(f"target load must be finite and non-zero, got {v!r}")
        if self.criterion not in ("initiation", "broken"):
            raise ValueError(f"criterion must be 'initiation' or 'broken', got "
                             f"{self.criterion!r}")
        if self.kind == "initiate" and self.criterion != "initiation":
            raise ValueError("target 'initiate' is about crack initiation; criterion "
                             "'broken' only applies to 'survive'")


@dataclass
class Evaluation:
    """One run of the search."""

    index: int
    round: int
    value: float
    survived: bool | None  # None: the run failed or stopped early, outcome unknown
    status: str
    initiation_lam: float
    initiation_displacement: float
    peak_force: float
    final_lam: float
    wall: float
    error: str
    folder: str


@dataclass
class TuneResult:
    """The answer (``value``), the final bracket [lo, hi] with the outcome at each end,
    all evaluations, and whether the tolerance was met."""

    parameter: str
    target: Target
    lam: float
    value: float | None
    lo: float | None
    hi: float | None
    survives_above: bool | None   # True: larger values survive (the usual case for Gc)
    converged: bool
    reason: str
    evaluations: list[Evaluation] = field(default_factory=list)
    monotone: bool = True
    folder: Path | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["folder"] = str(self.folder) if self.folder else None
        return d


def target_load_factor(cfg: Any, target: Target) -> float:
    """lam* of the target: its load factor, or displacement / |first prescribed
    displacement| of the configuration."""
    if target.lam is not None:
        return float(target.lam)
    for b in cfg.bcs:
        if b.type == "displacement":
            v = np.array([c or 0.0 for c in b.scaled], float)
            n = float(np.linalg.norm(v))
            if n > 0:
                return float(target.displacement) / n  # type: ignore[arg-type]
    raise ValueError("target displacement: the configuration has no prescribed "
                     "(non-zero) displacement to convert it to a load factor")


def _survived(row: Mapping[str, Any], target: Target, lam: float) -> bool | None:
    status = row.get("status")
    if status == "failed":
        return None
    initiated = math.isfinite(float(row.get("initiation_lam", math.nan)))
    reached = abs(float(row.get("final_lam", math.nan)) - lam) <= 1e-9 * max(abs(lam), 1.0)
    if target.criterion == "initiation":
        if initiated:
            return False
        return True if (reached and status == "completed") else None
    if status == "broken":
        return False
    return True if (reached and status == "completed") else None


def tune(config: str | Path, target: Target, folder: str | Path, parameter: str = "Gc",
         parts: Sequence[int] | None = None, recipe: Any = None,
         fixed: Mapping[str, float] | None = None, start: float | None = None,
         bracket: tuple[float, float] | None = None, rtol: float = 0.01,
         atol: float | None = None, factor: float = 4.0, max_runs: int = 40,
         executor: Any = None, retries: int = 1, overrides: Sequence[str] = (),
         pictures: bool = False,
         progress: Callable[[dict[str, Any], int, int], None] | None = None) -> TuneResult:
    """Search the parameter for the target's boundary (see the module docstring).

    ``parameter``: "Gc" (``parts[i].Gc`` of ``parts``, default every part with a Gc) or an
    input of ``recipe`` (a :class:`gelshell.recipe.Recipe`; its other inputs from
    ``fixed``). ``overrides`` apply to every run. ``folder`` must be new or empty.
    ``progress(row, done, max_runs)`` is called as each run ends (its summary row with
    ``name``), for a line per run on the terminal.
    """
    from .config import apply_overrides, parse_config, read_toml
    from .sweep import SerialExecutor, Task, run_tasks

    t_start = time.perf_counter()
    executor = executor or SerialExecutor()
    config = Path(config).resolve()
    raw = read_toml(config)
    base = list(overrides)
    cfg = parse_config(apply_overrides(raw, base), source=str(config))
    lam = target_load_factor(cfg, target)
    base.append(f"solver.lam_end={lam!r}")
    folder = Path(folder)
    if folder.exists() and any(folder.iterdir()):
        raise FileExistsError(f"{folder} is not empty; choose a new tune folder")
    if parts is None:
        parts = [i for i, p in enumerate(cfg.parts) if p.Gc is not None]
    if not parts:
        raise ValueError("tune: no part with a Gc (a fracturing hydrogel part) to tune")
    fixed = dict(fixed or {})
    log_space = parameter == "Gc"
    if not log_space:
        if recipe is None or parameter not in recipe.names:
            raise ValueError(f"tune parameter {parameter!r}: give 'Gc' or an input of the "
                             f"recipe table ({', '.join(recipe.names) if recipe else 'none'})")
        others = [n for n in recipe.names if n != parameter]
        missing = [n for n in others if n not in fixed]
        if missing:
            raise ValueError(f"tune: the recipe also needs {missing[0]!r} (--fix "
                             f"{missing[0]}=VALUE)")
        rng = recipe.range(parameter)
        if bracket is None:
            bracket = rng
        if atol is None:
            atol = 1e-3 * (rng[1] - rng[0])
        recipe(**{parameter: bracket[0], **fixed})  # range errors before any run
        recipe(**{parameter: bracket[1], **fixed})
    else:
        if start is None:
            start = float(cfg.parts[parts[0]].Gc)  # type: ignore[arg-type]
        if not rtol > 0:
            raise ValueError(f"rtol must be > 0, got {rtol!r}")
    if bracket is not None and not bracket[0] < bracket[1]:
        raise ValueError(f"bracket must be (lo, hi) with lo < hi, got {bracket}")
    if log_space and bracket is not None and bracket[0] <= 0:
        raise ValueError("a Gc bracket must be positive")
    tol = math.log1p(rtol) if log_space else float(atol)  # type: ignore[arg-type]

    def to_x(v: float) -> float:
        return math.log(v) if log_space else v

    def to_v(x: float) -> float:
        return math.exp(x) if log_space else x

    def param_overrides(v: float) -> list[str]:
        if log_space:
            return [f"parts[{i}].Gc={v!r}" for i in parts]  # type: ignore[union-attr]
        return recipe.overrides(parts, **{parameter: v, **fixed})

    evals: list[Evaluation] = []
    known: dict[float, bool | None] = {}
    folder.mkdir(parents=True, exist_ok=True)
    rnd = [0]

    def evaluate(values: Sequence[float]) -> list[bool | None]:
        rnd[0] += 1
        tasks = []
        for v in values:
            n = len(evals) + len(tasks)
            name = f"{n:03d}-{parameter}={v:.6g}"
            tasks.append(Task(name, raw, str(config), tuple(base + param_overrides(v)),
                              str(folder / name), {parameter: v}, pictures))
        done0 = len(evals)
        outs = run_tasks(tasks, executor, retries, on_outcome=None if progress is None else
                         lambda oc, done, _: progress({"name": oc.task.name, **oc.row},
                                                      done0 + done, max_runs))
        res = []
        for v, oc in zip(values, outs):
            row = oc.row
            ok = _survived(row, target, lam)
            evals.append(Evaluation(
                index=len(evals), round=rnd[0], value=float(v), survived=ok,
                status=str(row.get("status")),
                initiation_lam=float(row.get("initiation_lam", math.nan)),
                initiation_displacement=float(row.get("initiation_displacement", math.nan)),
                peak_force=float(row.get("peak_force", math.nan)),
                final_lam=float(row.get("final_lam", math.nan)),
                wall=float(row.get("wall", math.nan)), error=str(row.get("error", "")),
                folder=str(row.get("folder", ""))))
            known[float(v)] = ok
            log.info("tune %s = %.6g: %s (%s)", parameter, v,
                     {True: "survives", False: "fails", None: "unknown"}[ok], row.get("status"))
            res.append(ok)
        _write_evaluations(folder, evals, parameter)
        return res

    def finish(value: float | None, lo: float | None, hi: float | None,
               above: bool | None, converged: bool, reason: str) -> TuneResult:
        mono = _monotone(known)
        res = TuneResult(parameter, target, lam, value, lo, hi, above, converged, reason,
                         evals, mono, folder)
        if not mono:
            log.warning("tune: outcomes are not monotone in %s; the answer is one of "
                        "several boundaries", parameter)
        from .results import atomic_write_text, to_json

        d = res.to_dict()
        d["wall"] = time.perf_counter() - t_start
        atomic_write_text(folder / "tune.json", to_json(d))
        return res

    def unknown(v: float) -> TuneResult:
        e = [x for x in evals if x.value == v][-1]
        why = e.error or f"run {e.status} at lam = {e.final_lam:.6g} before the target"
        return finish(None, None, None, None, False,
                      f"{parameter} = {v:.6g}: outcome unknown ({why})")

    # ---- bracketing: two values with different outcomes
    if bracket is not None:
        a, b = bracket
        oa, ob = evaluate([a, b])
        for v, o in ((a, oa), (b, ob)):
            if o is None:
                return unknown(v)
        if oa == ob and not log_space:
            word = "survives" if oa else "fails"
            return finish(None, a, b, None, False,
                          f"the device {word} over the whole range {parameter} = "
                          f"{a:g} .. {b:g}; no threshold inside the table's data")
        lo, hi, olo, ohi = a, b, oa, ob
        while olo == ohi:  # Gc only: expand the bracket away from the common outcome
            if len(evals) >= max_runs:
                return finish(None, lo, hi, None, False,
                              f"no bracket within {max_runs} runs")
            if olo:  # both survive: go lower
                lo = lo / factor
                olo = evaluate([lo])[0]
                if olo is None:
                    return unknown(lo)
            else:
                hi = hi * factor
                ohi = evaluate([hi])[0]
                if ohi is None:
                    return unknown(hi)
    else:
        assert start is not None
        o0 = evaluate([start])[0]
        if o0 is None:
            return unknown(start)
        lo = hi = start
        olo = ohi = o0
        k = max(int(getattr(executor, "workers", 1)), 1)
        step = 1.0 / factor if o0 else factor  # survives: look lower; fails: higher
        cur = start
        found = False
        while not found:
            if len(evals) >= max_runs:
                return finish(None, None, None, None, False,
                              f"no bracket within {max_runs} runs (last {parameter} = "
                              f"{cur:.6g} still {'survives' if o0 else 'fails'})")
            vals = [cur * step ** (j + 1) for j in range(k)]
            outs = evaluate(vals)
            prev = cur
            for v, o in zip(vals, outs):
                if o is None:
                    return unknown(v)
                if o != o0:
                    a, b = sorted((prev, v))
                    lo, hi = a, b
                    olo, ohi = known[a], known[b]
                    found = True
                    break
                prev = v
            cur = vals[-1]
    above = bool(ohi)  # the high end survives
    # ---- k-section
    k = max(int(getattr(executor, "workers", 1)), 1)
    reason = ""
    while to_x(hi) - to_x(lo) > tol:
        if len(evals) >= max_runs:
            reason = f"stopped after {max_runs} runs"
            break
        xl, xh = to_x(lo), to_x(hi)
        vals = [to_v(xl + (xh - xl) * (j + 1) / (k + 1)) for j in range(k)]
        outs = evaluate(vals)
        pts = [(lo, olo)] + list(zip(vals, outs)) + [(hi, ohi)]
        for v, o in pts:
            if o is None:
                return unknown(v)
        # the first change of outcome seen from the low end
        for (v1, o1), (v2, o2) in zip(pts[:-1], pts[1:]):
            if o1 != o2:
                lo, olo, hi, ohi = v1, o1, v2, o2
                break
    converged = to_x(hi) - to_x(lo) <= tol
    surv = hi if above else lo
    if target.kind == "survive":
        value = surv
        what = (f"smallest {parameter} that survives" if above else
                f"largest {parameter} that survives")
    else:
        value = to_v(0.5 * (to_x(lo) + to_x(hi)))
        what = f"{parameter} at which the crack initiates at the target"
    if not reason:
        reason = (f"{what}: {value:.6g} (bracket {lo:.6g} .. {hi:.6g}, "
                  f"{len(evals)} runs)")
    return finish(value, lo, hi, above, converged, reason)


def _monotone(known: Mapping[float, bool | None]) -> bool:
    """True if the known outcomes change at most once along the parameter."""
    seq = [o for _, o in sorted(known.items()) if o is not None]
    return sum(a != b for a, b in zip(seq[:-1], seq[1:])) <= 1


def _write_evaluations(folder: Path, evals: Sequence[Evaluation], parameter: str) -> None:
    from .sweep import write_summary

    rows = []
    for e in evals:
        d = asdict(e)
        d[parameter] = d.pop("value")
        d["survived"] = "" if e.survived is None else ("yes" if e.survived else "no")
        rows.append(d)
    cols = [parameter if c == "value" else c for c in EVALUATION_COLUMNS]
    write_summary(folder / "evaluations.csv", rows, cols)
