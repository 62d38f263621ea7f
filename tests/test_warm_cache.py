"""A warm cache compiles nothing (issue 14: no JAX recompilation when the cache is warm):
a second fracture run on a new model of a mesh whose kernels are compiled traces no JAX
function, compiles no XLA executable and adds no numba signature, with either scheme.
The counts come from ``jax.monitoring``'s duration events (one per trace and per backend
compilation) and the numba dispatchers' signature lists."""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import pytest

from gelshell.bcs import Displacement
from gelshell.fracture import FractureModel, FractureOptions, run_fracture
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel
from gelshell.phasefield import PhaseFieldParams
from gelshell.shell.model import Section

EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
          "/jax/core/compile/backend_compile_duration")


def strip() -> FractureModel:
    """A coarse hydrogel strip pulled in x until it is damaged (built anew per call)."""
    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "yz"),
           Displacement.fixed("all", "z"), Displacement.prescribed("right", x=0.6)]
    return FractureModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)),
                         PhaseFieldParams(0.15, 0.1), bcs)


def numba_signatures() -> int:
    fastforms = pytest.importorskip("gelshell.shell.fastforms")
    return sum(len(v.signatures) for v in vars(fastforms).values()
               if hasattr(v, "signatures"))


@pytest.mark.parametrize("scheme", ["staggered", "monolithic"])
def test_a_second_run_on_a_warm_cache_compiles_nothing(scheme: str) -> None:
    import jax.monitoring

    opts = dataclasses.replace(FractureOptions(), scheme=scheme)
    first = run_fracture(strip(), 1.0, 2, opts)  # compiles what the run needs
    assert first.state.p.min() < 0.95  # the run reached the damage terms
    counts: Counter[str] = Counter()

    def listener(event: str, duration: float, **kw: Any) -> None:
        if event in EVENTS:
            counts[event] += 1

    before = numba_signatures()
    assert before > 0  # the first run compiled the numba kernels: the count can change
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        second = run_fracture(strip(), 1.0, 2, opts)
        seen = dict(counts)
        jax.jit(lambda x: x + 1.0)(1.0)  # the listener sees a new function's trace
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert len(second.history) == len(first.history)
    assert seen == {}
    assert numba_signatures() == before
    assert counts[EVENTS[0]] >= 1 and counts[EVENTS[1]] >= 1
