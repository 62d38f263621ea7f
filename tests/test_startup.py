"""The first-run and per-process costs (issue 14: the quick start under 30 s, no JAX
recompilation when the cache is warm; docs/theory.md#kernels-and-linear-solvers).

Checked: a kernel whose executable is on disk (``GELSHELL_JAX_CACHE/executables``) is
loaded by a new kernel object without a single JAX trace or compilation
(``jax.monitoring``'s events), and gives the traced kernel's results to the bit; a
damaged cache file is traced instead (same bits); the key separates what must be
separated; the numba kernels compiled ahead (:func:`gelshell.shell.model.fast_kernel_calls`)
have the argument types of a model's real calls (else they would be compiled twice). The
slow test runs two fresh processes on one cache: the second traces nothing and its run
is the first's to the bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections import Counter
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from gelshell import _jax
from gelshell.geometry.simple import rectangle
from gelshell.materials import Hydrogel, Ogden
from gelshell.shell import model as smod
from gelshell.shell.model import Section, ShellModel

_jax.jax_x64()  # JAX's own persistent cache: the suite's (conftest), set before any test
TRACE = "/jax/core/compile/jaxpr_trace_duration"
COMPILE = "/jax/core/compile/backend_compile_duration"


class Events:
    """Counts of JAX's trace and backend-compile events while active."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def __call__(self, event: str, duration: float, **kw: Any) -> None:
        if event in (TRACE, COMPILE):
            self.counts[event] += 1

    def __enter__(self) -> "Events":
        import jax.monitoring

        jax.monitoring.register_event_duration_secs_listener(self)
        return self

    def __exit__(self, *exc: Any) -> None:
        import jax.monitoring

        jax.monitoring.unregister_event_duration_listener(self)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An empty executables cache for this test, and fresh in-memory material kernels."""
    monkeypatch.setenv("GELSHELL_JAX_CACHE", str(tmp_path))
    monkeypatch.setattr(smod, "_MATERIAL_KERNELS", {})
    yield tmp_path / "executables"


def material_args(material: Any = None) -> tuple:
    """The material kernel's arguments for a strained, damaged strip (256 padded
    elements), as ShellModel makes them."""
    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    model = ShellModel(mesh, Section(0.05, material or Hydrogel(1.0, 2.17, 1e-3)))
    rng = np.random.default_rng(3)
    u = 0.02 * rng.normal(size=model.n_dof)
    ch = model._groups[0].chunks[0]
    f, _ = model._chunk_forms(u, ch, jacobian=False)
    p = rng.uniform(0.3, 1.0, mesh.n_triangles)
    return model._material_args(ch, f, p)


def bits(out: Any) -> list[bytes]:
    return [np.asarray(a).tobytes() for a in out]


def test_a_new_kernel_loads_the_executable_without_tracing(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # the suite's cache (conftest): warm but in a fresh clone, where the first call
    # compiles and stores the executable
    assert os.environ.get("GELSHELL_JAX_CACHE")
    monkeypatch.setattr(smod, "_MATERIAL_KERNELS", {})
    args = material_args()
    first = smod._material_kernels(Hydrogel, 4)["value_grad_hess"](*args)
    smod._MATERIAL_KERNELS.clear()  # as a new process: a new jit, nothing in memory
    stats = Counter(_jax.KERNEL_STATS)
    with Events() as ev:
        kernel = smod._material_kernels(Hydrogel, 4)["value_grad_hess"]
        second = kernel(*args)
    assert _jax.KERNEL_STATS["loaded"] - stats["loaded"] == 1
    assert _jax.KERNEL_STATS["traced"] == stats["traced"]
    assert ev.counts == {}
    assert bits(second) == bits(first)
    # the plain jit of the same function (traced here) gives the same bits
    with Events() as ev:
        plain = kernel._jit(*args)
    assert ev.counts[TRACE] >= 1
    assert bits(plain) == bits(second)


def test_a_damaged_cache_file_is_traced_again(cache: Path) -> None:
    import jax.numpy as jnp

    x = np.linspace(0.0, 1.0, 7)
    first = _jax.CachedKernel(lambda v: jnp.sin(v) * 2.0, "test.sin")(x)
    paths = sorted(cache.glob("*.xla"))  # under the source key and the module key
    assert len(paths) == 2
    sizes = [p.stat().st_size for p in paths]
    for p in paths:
        p.write_bytes(p.read_bytes()[:100])  # torn
    stats = Counter(_jax.KERNEL_STATS)
    second = _jax.CachedKernel(lambda v: jnp.sin(v) * 2.0, "test.sin")(x)
    assert _jax.KERNEL_STATS["load failed"] - stats["load failed"] == 2
    assert _jax.KERNEL_STATS["traced"] - stats["traced"] == 1
    assert bits([second]) == bits([first])
    assert [p.stat().st_size for p in paths] == sizes  # written again, whole
    stats = Counter(_jax.KERNEL_STATS)
    third = _jax.CachedKernel(lambda v: jnp.sin(v) * 2.0, "test.sin")(x)
    assert _jax.KERNEL_STATS["loaded"] - stats["loaded"] == 1
    assert bits([third]) == bits([first])


def test_an_edit_elsewhere_costs_a_tracing_not_a_compilation(
        cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """After an edit of gelshell's source (a new source key) an unchanged kernel is
    traced and lowered, and its executable found by the lowered module's key: no XLA
    compilation, the same bits, and the source key written for the next process."""
    import jax.numpy as jnp

    x = np.linspace(0.0, 1.0, 7)
    first = _jax.CachedKernel(lambda v: jnp.cos(v) + 1.0, "test.cos")(x)
    assert len(list(cache.glob("*.xla"))) == 2
    monkeypatch.setattr(_jax, "_PACKAGE_DIGEST", "an edited source")
    stats = Counter(_jax.KERNEL_STATS)
    with Events() as ev:
        second = _jax.CachedKernel(lambda v: jnp.cos(v) + 1.0, "test.cos")(x)
    assert _jax.KERNEL_STATS["lowered"] - stats["lowered"] == 1
    assert _jax.KERNEL_STATS["traced"] == stats["traced"]
    assert ev.counts[TRACE] >= 1 and ev.counts.get(COMPILE, 0) == 0
    assert bits([second]) == bits([first])
    assert len(list(cache.glob("*.xla"))) == 3
    stats = Counter(_jax.KERNEL_STATS)
    with Events() as ev:
        third = _jax.CachedKernel(lambda v: jnp.cos(v) + 1.0, "test.cos")(x)
    assert _jax.KERNEL_STATS["loaded"] - stats["loaded"] == 1
    assert _jax.KERNEL_STATS["lowered"] == stats["lowered"] and ev.counts == {}
    assert bits([third]) == bits([first])


def test_the_key_separates_materials_shapes_and_sources(cache: Path) -> None:
    k_h = smod._material_kernels(Hydrogel, 4)["value"]
    k_h3 = smod._material_kernels(Hydrogel, 3)["value"]
    k_o = smod._material_kernels(Ogden, 4)["value"]
    sig = ((((256, 6), "<f8", False),) * 7)
    other = ((((512, 6), "<f8", False),) * 7)
    digests = {k._digest(s) for k in (k_h, k_h3, k_o) for s in (sig, other)}
    assert len(digests) == 6
    assert _jax.source_key(Hydrogel) == "gelshell.materials.Hydrogel"
    # code outside gelshell: keyed by its file's content; no readable source: no disk cache
    key = _jax.source_key(Events)
    assert key.startswith(f"{__name__}.Events@") and len(key.split("@")[1]) == 64
    exec_ns: dict[str, Any] = {}
    exec("class Unseen:\n    pass\n", exec_ns)  # noqa: S102 - a class without a source file
    assert _jax.source_key(exec_ns["Unseen"]) == ""
    assert not _jax.CachedKernel(lambda x: x, "t", ("", "4")).cacheable


def test_no_cache_folder_no_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GELSHELL_JAX_CACHE", raising=False)
    monkeypatch.setattr(smod, "_MATERIAL_KERNELS", {})
    monkeypatch.chdir(tmp_path)
    args = material_args()  # (builds a model: its own kernels are not the one counted)
    stats = Counter(_jax.KERNEL_STATS)
    smod._material_kernels(Hydrogel, 4)["value"](*args)
    assert _jax.KERNEL_STATS["not cacheable"] - stats["not cacheable"] == 1
    assert list(tmp_path.iterdir()) == []


def test_numba_kernels_are_compiled_ahead_for_the_real_argument_types() -> None:
    ff = pytest.importorskip("gelshell.shell.fastforms")
    import numba as nb

    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    model = ShellModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)))
    seen: dict[str, set] = {}

    class Recorder:
        """fastforms, recording the argument types of every entry-kernel call."""

        def __getattr__(self, name: str) -> Any:
            if name == "entry":
                return lambda kernel: self.record(kernel, ff.entry(kernel))
            return self.record(name, getattr(ff, name)) if name in ff.ENTRY else \
                getattr(ff, name)

        @staticmethod
        def record(name: str, fn: Any) -> Any:
            def call(*args: Any) -> Any:
                seen.setdefault(name, set()).add(tuple(nb.typeof(a) for a in args))
                return fn(*args)
            return call

    model._fast = Recorder()
    u = 0.01 * np.random.default_rng(0).normal(size=model.n_dof)
    p = np.full(mesh.n_triangles, 0.7)
    model.energy(u, p)
    model.energy_gradient(u, p)
    model.energy_gradient_hessian(u, p)
    ahead = {name: {tuple(nb.typeof(a) for a in args)} for name, args in
             smod.fast_kernel_calls()}
    assert set(seen) == set(ff.ENTRY)
    assert seen == ahead


def _njit_helpers(tree: Any) -> set[str]:
    """Names of the functions of a module's syntax tree decorated ``nb.njit(...)`` without
    ``inline="always"`` (numba compiles those as their own functions, per argument types)."""
    import ast

    names = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef):
            continue
        for dec in node.decorator_list:
            if isinstance(dec, ast.Call) and getattr(dec.func, "attr", "") == "njit":
                inline = [k.value.value for k in dec.keywords
                          if k.arg == "inline" and isinstance(k.value, ast.Constant)]
                if inline != ["always"]:
                    names.add(node.name)
    return names


def test_no_numba_helper_is_called_with_a_constant_int_or_bool() -> None:
    """numba types an int or bool constant argument as a literal and compiles the callee
    once per value (measured: ``_edge_q_value`` three times, ``_cross_jac`` and
    ``_element`` twice each, ~3 of the ~22 CPU s of a first compilation): a helper
    compiled on its own must be called with run-time values (or be inlined)."""
    import ast

    ff = pytest.importorskip("gelshell.shell.fastforms")
    tree = ast.parse(Path(ff.__file__).read_text())
    helpers = _njit_helpers(tree)
    assert {"_element", "_edge_q", "_edge_q_value", "_edge_w"} <= helpers
    bad = [f"line {call.lineno}: {call.func.id}(... {ast.unparse(a)} ...)"
           for call in ast.walk(tree) if isinstance(call, ast.Call)
           and isinstance(call.func, ast.Name) and call.func.id in helpers
           for a in call.args if isinstance(a, ast.Constant)
           and isinstance(a.value, (bool, int))]
    assert bad == []


@pytest.mark.slow
def test_a_first_compilation_compiles_each_numba_function_once(tmp_path: Path) -> None:
    """On an empty numba cache, compiling the entry kernels for the model's argument types
    compiles every function of fastforms for one signature only (no second specialisation
    for a literal argument or a read-only array; ~20 s)."""
    pytest.importorskip("numba")
    code = textwrap.dedent("""
        import json
        import numba as nb
        from gelshell.shell import fastforms as ff
        from gelshell.shell.model import fast_kernel_calls
        ff.compile_for(fast_kernel_calls())
        print(json.dumps({name: len(d.overloads) for name, d in vars(ff).items()
                          if isinstance(d, nb.core.registry.CPUDispatcher)}))
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(smod.__file__).parents[2]),
                                                      env.get("PYTHONPATH")]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    assert counts["_element"] == counts["_edge_q"] == counts["forms_jacobian"] == 1
    assert {k: n for k, n in counts.items() if n > 1} == {}


def test_a_kernel_prepared_in_a_thread_is_not_compiled_again(cache: Path) -> None:
    """prepare_in_background compiles (and stores) the executable; the call in the main
    thread then neither traces nor compiles, and gives the plain jit's bits. Two threads
    compiling at once leave JAX's cache-write threshold as it was."""
    import jax
    import jax.numpy as jnp

    x = np.linspace(0.0, 1.0, 9)
    kernels = [_jax.CachedKernel(lambda v, c=c: jnp.sin(v) * c, f"test.prep{c}")
               for c in (2.0, 3.0, 4.0)]
    key = "jax_persistent_cache_min_compile_time_secs"
    before = getattr(jax.config, key)
    stats = Counter(_jax.KERNEL_STATS)
    threads = [_jax.prepare_in_background([(k, (x,))]) for k in kernels[:2]]
    kernels[2].prepare(x)  # a third compilation in this thread meanwhile
    for th in threads:
        th.join()
    assert getattr(jax.config, key) == before
    assert _jax.KERNEL_STATS["traced"] - stats["traced"] == 3
    assert _jax.KERNEL_STATS["stored"] - stats["stored"] == 3
    with Events() as ev:
        out = [k(x) for k in kernels]
    assert ev.counts == {}
    assert _jax.KERNEL_STATS["traced"] - stats["traced"] == 3
    assert bits(out) == bits([k._jit(x) for k in kernels])


def test_the_prepared_kernels_are_the_ones_a_model_calls(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """ShellModel.jax_kernel_calls has the shapes and types of the model's real calls
    (energy, gradient, tangent, point fields): after preparing them (from the suite's
    cache) the calls load, trace and compile nothing."""
    monkeypatch.setattr(smod, "_MATERIAL_KERNELS", {})
    monkeypatch.setattr(smod, "_KERNELS", {})
    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    for kernels in ("auto", "jax"):
        model = ShellModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)), kernels=kernels)
        for kernel, args in model.jax_kernel_calls():
            kernel.prepare(*args)
        u = 0.01 * np.random.default_rng(0).normal(size=model.n_dof)
        p = np.full(mesh.n_triangles, 0.7)
        stats = Counter(_jax.KERNEL_STATS)
        with Events() as ev:
            model.energy(u, p)
            model.energy_gradient(u, p)
            model.energy_gradient_hessian(u, p)
            model.point_fields(u, p)
        assert ev.counts == {}, kernels
        assert _jax.KERNEL_STATS == stats, kernels


def test_the_compile_note_sees_an_empty_numba_cache(tmp_path: Path) -> None:
    """fastforms.cached (the run's "compiling" line): False on an empty numba cache, True
    once the kernels of fast_kernel_calls are compiled."""
    pytest.importorskip("numba")
    code = ("from gelshell.shell import fastforms as ff\n"
            "from gelshell.shell.model import fast_kernel_calls as calls\n"
            "print(ff.cached(calls()))\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(smod.__file__).parents[2]),
                                                      env.get("PYTHONPATH")]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["False"]
    from gelshell.shell import fastforms as ff

    ff.compile_for(smod.fast_kernel_calls())
    assert ff.cached(smod.fast_kernel_calls())


SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import jax.monitoring
    from gelshell import _jax
    from gelshell.bcs import Displacement
    from gelshell.fracture import FractureModel, run_fracture
    from gelshell.geometry.simple import rectangle
    from gelshell.materials import Hydrogel
    from gelshell.phasefield import PhaseFieldParams
    from gelshell.shell.model import Section

    traces = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda e, d, **kw: traces.append(kw.get("fun_name")) if e.endswith("trace_duration")
        else None)
    mesh = rectangle(6, 2, 2.0, 0.5, jitter=0.3, seed=1)
    bcs = [Displacement.fixed("left", "x"), Displacement.fixed("corner", "yz"),
           Displacement.fixed("all", "z"), Displacement.prescribed("right", x=0.6)]
    model = FractureModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)),
                          PhaseFieldParams(0.15, 0.1), bcs)
    res = run_fracture(model, 1.0, 2)
    np.save(sys.argv[1], np.concatenate([res.state.u, res.state.p]))
    print(json.dumps({"traces": traces, "stats": dict(_jax.KERNEL_STATS)}))
""")


@pytest.mark.slow
def test_a_fresh_process_on_a_warm_cache_traces_no_kernel(tmp_path: Path) -> None:
    env = dict(os.environ, GELSHELL_JAX_CACHE=str(tmp_path / "jax"))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(smod.__file__).parents[2]),
                                                      env.get("PYTHONPATH")]))
    runs = []
    for i in range(2):
        out = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / f"{i}.npy")],
                             env=env, capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0]["stats"].get("traced", 0) >= 4 and not runs[0]["stats"].get("loaded")
    assert runs[1]["stats"].get("loaded", 0) == runs[0]["stats"]["traced"]
    assert not runs[1]["stats"].get("traced")
    assert runs[1]["traces"] == [], runs[1]["traces"]  # nothing at all is traced
    assert np.load(tmp_path / "0.npy").tobytes() == np.load(tmp_path / "1.npy").tobytes()


@pytest.mark.slow
def test_the_parallel_twins_give_the_serial_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    ff = pytest.importorskip("gelshell.shell.fastforms")
    mesh = rectangle(12, 6, 2.0, 1.0, jitter=0.3, seed=2)
    model = ShellModel(mesh, Section(0.05, Hydrogel(1.0, 2.17, 1e-3)))
    rng = np.random.default_rng(5)
    u = 0.02 * rng.normal(size=model.n_dof)
    p = rng.uniform(0.3, 1.0, mesh.n_triangles)

    def outputs() -> list[bytes]:
        model._kept_forms = None
        E, g, H = model.energy_gradient_hessian(u, p)
        E1, g1 = model.energy_gradient(u, p)
        return bits([np.float64(E), g, H.data, np.float64(E1), g1, model.element_energies(u, p)])

    serial = outputs()
    monkeypatch.setenv("GELSHELL_KERNEL_THREADS", "2")
    if ff.use_threads() < 2:
        pytest.skip("numba has one thread here")
    assert ff.entry("forms") is ff._PARALLEL["forms"]
    parallel = outputs()
    monkeypatch.delenv("GELSHELL_KERNEL_THREADS")
    ff.use_threads()
    assert parallel == serial


# ---------------------------------------------------------------- the cache's cap
def _sine(v: Any) -> Any:
    import jax.numpy as jnp

    return jnp.sin(v) * 3.0


def _call(n: int) -> Any:
    """A new kernel object (as a new process) called on n points."""
    return _jax.CachedKernel(_sine, "test.cap")(np.linspace(0.0, 1.0, n))


def _source_file(cache: Path, n: int) -> Path:
    k = _jax.CachedKernel(_sine, "test.cap")
    return cache / f"{k._digest(((((n,), '<f8', False),)))}.xla"


def test_the_cache_is_kept_under_its_cap_least_recently_used_first(
        cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Five shapes, two files each, into a cap of about five files: after every write
    the folder is under the cap, and the shape that was loaded again before each write
    (its mtime refreshed) outlives the ones written after it but not used since."""
    import time

    _call(3)
    size = max(p.stat().st_size for p in cache.glob("*.xla"))
    cap = 5 * size
    monkeypatch.setenv("GELSHELL_JAX_CACHE_MB", str(cap / 1e6))
    for n in range(4, 9):
        time.sleep(0.02)  # distinct mtimes
        stats = Counter(_jax.KERNEL_STATS)
        _call(3)  # loaded: used again
        assert _jax.KERNEL_STATS["loaded"] - stats["loaded"] == 1
        time.sleep(0.02)
        _call(n)
        total = sum(p.stat().st_size for p in cache.glob("*.xla"))
        assert total <= cap, (n, total, cap)
    assert _source_file(cache, 3).is_file()
    assert not _source_file(cache, 4).exists()
    assert _source_file(cache, 8).is_file()  # just written: never the one deleted


def test_no_cap_and_stale_temporary_files(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GELSHELL_JAX_CACHE_MB", "0")
    for n in range(3, 6):
        _call(n)
    assert len(list(cache.glob("*.xla"))) == 6  # 0: no cap, nothing deleted
    old, new = cache / ".0123.stale.tmp", cache / ".4567.writing.tmp"
    for p in (old, new):
        p.write_bytes(b"x")
    os.utime(old, (0, os.path.getmtime(new) - 2 * _jax._STALE_TMP))
    assert _jax.sweep_cache(cache, 10**9) == 1  # a killed writer's file only
    assert not old.exists() and new.exists() and len(list(cache.glob("*.xla"))) == 6
    monkeypatch.setenv("GELSHELL_JAX_CACHE_MB", "lots")
    with pytest.raises(ValueError, match="GELSHELL_JAX_CACHE_MB='lots'"):
        _jax.cache_cap()


def test_a_file_swept_by_another_process_costs_a_compilation_not_an_error(
        cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Another process's sweep deletes a file between this one's load and its copy under
    the new source key, or between the listing and the read: the kernel still runs and
    gives the same bits (the next process compiles it again)."""
    x = np.linspace(0.0, 1.0, 5)
    first = _jax.CachedKernel(_sine, "test.swept")(x)
    monkeypatch.setattr(_jax, "_PACKAGE_DIGEST", "an edited source")  # source key misses
    real = _jax.CachedKernel._load

    def swept_after(self: Any, path: Path, digest: str, args: tuple) -> Any:
        fn = real(self, path, digest, args)
        path.unlink()
        return fn

    monkeypatch.setattr(_jax.CachedKernel, "_load", swept_after)
    stats = Counter(_jax.KERNEL_STATS)
    second = _jax.CachedKernel(_sine, "test.swept")(x)  # loaded by the module key
    assert _jax.KERNEL_STATS["lowered"] - stats["lowered"] == 1
    assert bits([second]) == bits([first])

    def swept_before(self: Any, path: Path, digest: str, args: tuple) -> Any:
        path.unlink(missing_ok=True)
        return real(self, path, digest, args)

    _jax.CachedKernel(_sine, "test.swept")(x)  # compiled and stored again
    monkeypatch.setattr(_jax.CachedKernel, "_load", swept_before)
    stats = Counter(_jax.KERNEL_STATS)
    third = _jax.CachedKernel(_sine, "test.swept")(x)
    assert _jax.KERNEL_STATS["load failed"] - stats["load failed"] >= 1
    assert _jax.KERNEL_STATS["traced"] - stats["traced"] == 1
    assert bits([third]) == bits([first])
