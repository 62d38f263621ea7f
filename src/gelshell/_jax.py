"""One place that configures JAX for gelshell: CPU, float64, and the on-disk kernel cache.

Element kernels call :func:`jax_x64` before they build anything. Doing this in a function
(not at import time) keeps ``import gelshell`` free of global side effects; the first kernel
build switches JAX to double precision, which every kernel needs (single precision loses the
small bending terms of thin shells).

:class:`CachedKernel` is the jitted kernel of gelshell's element loops: a ``jax.jit`` whose
compiled executables are also kept on disk (``GELSHELL_JAX_CACHE/executables``), so a new
process with a warm cache neither traces nor compiles them
(docs/theory.md#kernels-and-linear-solvers).

Known trap (docs/theory.md#kernels-and-linear-solvers): jax 0.10.2 hangs when a vmapped
kernel contains a LAPACK custom call (``jnp.linalg.solve``/``inv``/``eigh``) and the batch is
larger than ~1,500 elements. Kernels therefore write all 2x2 / 3x3 algebra out explicitly.
"""

from __future__ import annotations

import hashlib
import inspect
import logging
import os
import pickle
import tempfile
import threading
from collections import Counter
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

log = logging.getLogger(__name__)

_CONFIGURED = False

#: what the kernels of this process did, per outcome: "traced" (traced, lowered and
#: compiled here: JAX's own persistent cache may still have saved the XLA compilation),
#: "loaded" (an executable read from the disk cache: no tracing, no compilation),
#: "stored" (an executable written to the disk cache), "load failed" (a cache file that
#: could not be used: traced instead), "not cacheable" (traced; kept in memory only)
KERNEL_STATS: Counter[str] = Counter()

#: bump when the file format or what the key covers changes
_FORMAT = "gelshell-executable-1"
_PACKAGE_DIGEST: str | None = None
_HOST: str | None = None


def default_jax_cache() -> str:
    """The persistent compilation cache that the command line and local Dask workers use
    unless ``GELSHELL_JAX_CACHE`` says otherwise (empty: no cache): ``$XDG_CACHE_HOME/
    gelshell/jax`` or ``~/.cache/gelshell/jax``. Compiling the element kernels of a
    seed-size mesh takes about a minute on the 2-core machine; with the cache a second run
    of the same mesh does not compile again. (Only a path: :func:`jax_x64` reads the
    variable, nothing here sets it.)"""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "gelshell" / "jax")


def jax_x64() -> ModuleType:
    """Return the ``jax`` module configured for CPU and float64 (idempotent)."""
    global _CONFIGURED
    os.environ.setdefault("JAX_PLATFORMS", "cpu")  # must precede the first import of jax
    try:
        import jax
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "gelshell's element kernels need JAX: pip install 'jax==0.10.2' 'jaxlib==0.10.2'"
        ) from exc
    if not _CONFIGURED:
        jax.config.update("jax_enable_x64", True)
        cache = os.environ.get("GELSHELL_JAX_CACHE")
        if cache:
            cache_cap()  # a bad GELSHELL_JAX_CACHE_MB fails here, before any compilation
            jax.config.update("jax_compilation_cache_dir", cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        _CONFIGURED = True
    return jax


# ----------------------------------------------------------------------------- disk cache
def _executables_dir() -> Path | None:
    """``GELSHELL_JAX_CACHE/executables``, or None without a cache (a script that did not
    ask for one: nothing is written)."""
    cache = os.environ.get("GELSHELL_JAX_CACHE")
    return Path(cache) / "executables" if cache else None


#: the executables folder's default cap in MB (``GELSHELL_JAX_CACHE_MB`` sets it; 0: none)
CACHE_CAP_MB = 500.0
#: a sweep deletes the least recently used files down to this fraction of the cap, so that
#: the next few writes do not sweep again at once
CACHE_SWEEP_TO = 0.75
#: a temporary file older than this (s) is a killed writer's, not one being written
_STALE_TMP = 3600.0


def cache_cap() -> int:
    """The executables folder's cap in bytes: ``GELSHELL_JAX_CACHE_MB`` (MB, a number;
    0 or less: no cap) or :data:`CACHE_CAP_MB`. A value that is not a number is an
    error naming the variable (a typo must not silently mean "no cap")."""
    text = os.environ.get("GELSHELL_JAX_CACHE_MB", "").strip()
    try:
        mb = float(text) if text else CACHE_CAP_MB
        if mb != mb:
            raise ValueError
    except ValueError:
        raise ValueError(f"GELSHELL_JAX_CACHE_MB={text!r}: must be a number of MB "
                         f"(0: no cap)") from None
    return int(mb * 1e6) if 0 < mb < float("inf") else 0


def sweep_cache(folder: Path, cap: int, keep: tuple[Path, ...] = ()) -> int:
    """Delete the least recently used executables of ``folder`` (and temporary files of
    killed writers) until the rest take at most :data:`CACHE_SWEEP_TO` of ``cap`` bytes,
    if they take more than ``cap``; never the files ``keep`` (the ones just written).
    Returns the bytes deleted. No cap (``cap`` <= 0): nothing.

    "Used" is the file's mtime, which a load refreshes (:meth:`CachedKernel._try_load`)
    and a write sets: not the atime, which the file system may not keep (``noatime``;
    ``relatime``, the Linux default, updates it at most once a day) and which any reader
    (a backup, a grep) moves. Safe with several processes: a file deleted under a reader
    is a failed load, which traces and compiles instead (a cost, never an error); two
    processes sweeping at once may together delete more than one would (the same cost);
    a file that vanished while the folder is listed is skipped."""
    if cap <= 0:
        return 0
    import time

    files: list[tuple[float, int, Path]] = []
    total, now, freed = 0, time.time(), 0
    kept = {k.name for k in keep}
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for e in entries:
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:  # deleted meanwhile
            continue
        if e.name.endswith(".tmp"):
            if now - st.st_mtime > _STALE_TMP:
                freed += _unlink(Path(e.path), st.st_size)
            continue
        if not e.name.endswith(".xla"):
            continue
        total += st.st_size
        if e.name not in kept:
            files.append((st.st_mtime, st.st_size, Path(e.path)))
    if total <= cap:
        return freed
    target = CACHE_SWEEP_TO * cap
    for _, size, path in sorted(files, key=lambda f: f[0]):
        if total <= target:
            break
        got = _unlink(path, size)
        freed += got
        total -= size  # gone, by us or by another process's sweep
    log.debug("executables cache %s: swept %.1f MB (cap %.0f MB)", folder, freed / 1e6,
              cap / 1e6)
    return freed


def _unlink(path: Path, size: int) -> int:
    """``size`` if ``path`` was deleted here, 0 if it was already gone or cannot be."""
    try:
        path.unlink()
    except OSError:
        return 0
    return size


def _package_digest() -> str:
    """sha256 of every source file of the gelshell package (once per process).

    Why the whole package and not the kernel's own functions: a kernel calls into
    kinematics, materials and helpers whose set is not known without tracing, and an
    executable compiled from old code must never be loaded. An installed package does not
    change, so a user's cache stays warm; a developer's edit costs one tracing, as before."""
    global _PACKAGE_DIGEST
    if _PACKAGE_DIGEST is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
        _PACKAGE_DIGEST = h.hexdigest()
    return _PACKAGE_DIGEST


def _host() -> str:
    """What an XLA CPU executable is compiled for: the machine, the CPU model and its
    instruction-set flags (an executable built for AVX-512 would crash, not fail, on a
    CPU without it, e.g. a home folder shared between machines), and XLA's flags."""
    global _HOST
    if _HOST is None:
        import platform

        cpu = ""
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    if line.startswith(("model name", "flags", "Features", "CPU part")):
                        cpu += line
                    if not line.strip() and cpu:
                        break  # the first processor's block is enough
        except OSError:
            cpu = platform.processor()
        _HOST = "\n".join([platform.machine(), platform.system(), cpu,
                           os.environ.get("XLA_FLAGS", "")])
    return _HOST


def source_key(obj: Any) -> str:
    """The identity of a class or function the kernel is built from, for the cache key:
    its qualified name and, when it is defined outside gelshell (a user's own material),
    the sha256 of its module's source; "" when that source cannot be read (then the
    kernel is not cached on disk: an executable of unknown code must not be reused)."""
    name = f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', repr(obj))}"
    if name.startswith("gelshell."):
        return name
    try:
        src = Path(inspect.getfile(obj)).read_bytes()
    except (TypeError, OSError):
        return ""
    return f"{name}@{hashlib.sha256(src).hexdigest()}"


#: XLA options of a :class:`CachedKernel` compilation: XLA's defaults (the executable is
#: the one ``jax.jit`` compiles, bit for bit), but spelt out, so JAX's persistent cache
#: keys them apart from a plain jit's compilation of the same function
FRESH = {"xla_cpu_enable_fast_math": False}


_HOLD = {"depth": 0, "old": None}
_HOLD_LOCK = threading.Lock()


def _compile_fresh(lowered: Any) -> tuple[Any, bool]:
    """(compiled executable, whether XLA compiled it here) of a lowered jit.

    Why fresh: in jaxlib 0.10.2 an executable that JAX's persistent cache returned can
    be serialized, but the copy fails when it runs ("NOT_FOUND: Function
    bitcast_concatenate_fusion not found"); only a freshly compiled one serializes whole.
    So the compilation uses the :data:`FRESH` options (a key no plain jit shares) with
    JAX's cache writes held off (no entry under that key ever exists), and a cache hit
    all the same (``/jax/compilation_cache/cache_hits``) is reported, so that such an
    executable is used but never stored. (The write threshold is JAX's global setting:
    a jit compiled by another thread meanwhile is not written to JAX's cache either.)
    Thread-safe: compilations in several threads (:func:`prepare_in_background`) hold
    the writes off together (the threshold is restored when the last one ends), and a
    hit counts for the thread that compiles (JAX reports it in that thread)."""
    import jax
    import jax.monitoring

    me = threading.get_ident()
    hits: list[str] = []

    def on_event(event: str, **kw: Any) -> None:
        if event == "/jax/compilation_cache/cache_hits" and threading.get_ident() == me:
            hits.append(event)

    key = "jax_persistent_cache_min_compile_time_secs"
    jax.monitoring.register_event_listener(on_event)
    with _HOLD_LOCK:
        if _HOLD["depth"] == 0:
            _HOLD["old"] = getattr(jax.config, key)
            jax.config.update(key, float("inf"))
        _HOLD["depth"] += 1
    try:
        compiled = lowered.compile(compiler_options=dict(FRESH))
    finally:
        with _HOLD_LOCK:
            _HOLD["depth"] -= 1
            if _HOLD["depth"] == 0:
                jax.config.update(key, _HOLD["old"])
        jax.monitoring.unregister_event_listener(on_event)
    return compiled, not hits


class CachedKernel:
    """``jax.jit(fn)`` for positional array arguments, with its executables on disk.

    ``name`` and ``key`` (texts naming everything the traced function depends on beyond
    gelshell's source: material class, quadrature order, variant; see :func:`source_key`)
    identify the kernel. Per argument signature (shapes, dtypes, weak types) the first call
    looks for ``GELSHELL_JAX_CACHE/executables/<sha256>.xla``, the key being the format, the
    jax and jaxlib versions, the backend (platform, version, devices), the host
    (:func:`_host`), gelshell's source (:func:`_package_digest`), ``name``, ``key`` and the
    signature. Found: the executable is loaded (no tracing, no compilation); not found or
    not loadable (any error: logged at DEBUG, never raised): the kernel is traced and
    lowered and looked up by the lowered module (:meth:`_executable`), else compiled
    afresh (:func:`_compile_fresh`) and the executable is written for the next
    process (a temporary file renamed over the target: concurrent processes are safe, a
    kill leaves no partial file under the name). A file per kernel, shape and key
    (0.1-1.5 MB), so every edit of gelshell's sources leaves files behind: after each
    write the folder is kept under a cap (``GELSHELL_JAX_CACHE_MB``, default
    :data:`CACHE_CAP_MB`) by deleting the least recently used files
    (:func:`sweep_cache`).

    Why: JAX's persistent cache is keyed by the lowered module, so a new process still
    traced and lowered every kernel to look its executable up: 3.4 s of tracing, 0.7 s
    of lowering and 0.8 s of retrieval before the quick start's step 1 (2.7 of its 7.5
    CPU s; benchmarks/startup.py). The loaded executable is the one a trace compiles, so
    the results are the same to the bit (tests/test_startup.py). Trust: loading an
    executable runs machine code from the cache folder, as JAX's own cache does; the
    folder is the user's (``~/.cache/gelshell/jax`` by default).
    """

    def __init__(self, fn: Callable[..., Any], name: str, key: tuple[str, ...] = ()) -> None:
        jax = jax_x64()
        self.name = name
        self.key = "|".join(key)
        self.cacheable = all(key)  # a part "": code of unknown source (source_key)
        self._jit = jax.jit(fn)
        self._compiled: dict[tuple, Callable[..., Any]] = {}
        # held while an executable is looked up or compiled: a call in another thread
        # (prepare_in_background) waits for it instead of compiling it a second time
        self._lock = threading.Lock()

    def __call__(self, *args: Any) -> Any:
        fn = self._for(args)
        return self._jit(*args) if fn is None else fn(*args)

    def prepare(self, *args: Any) -> None:
        """Load or compile the executable for the signature of ``args`` (arrays, or
        anything with ``shape`` and ``dtype``) without running it."""
        self._for(args)

    def _for(self, args: tuple) -> Callable[..., Any] | None:
        """The executable of the signature of ``args`` (None: not all arrays, plain jit)."""
        try:
            sig = tuple((a.shape, a.dtype.str, bool(getattr(a, "weak_type", False)))
                        for a in args)
        except AttributeError:
            return None
        fn = self._compiled.get(sig)
        if fn is None:
            with self._lock:
                fn = self._compiled.get(sig)
                if fn is None:
                    fn = self._compiled[sig] = self._executable(sig, args)
        return fn

    # -------------------------------------------------------------- internals
    def _environment(self) -> list[str]:
        """What every executable depends on besides its code: format, versions, backend,
        host."""
        import jax
        import jaxlib

        dev = jax.devices()
        return [_FORMAT, jax.__version__, jaxlib.__version__, dev[0].platform,
                dev[0].client.platform_version, f"{len(dev)} {dev[0].device_kind}", _host()]

    def _digest(self, sig: tuple) -> str:
        text = "\n".join(self._environment() + [_package_digest(), self.name, self.key,
                                                 repr(sig)])
        return hashlib.sha256(text.encode()).hexdigest()

    def _module_digest(self, lowered: Any) -> str:
        """The key of the second level: the lowered module's text itself (as JAX's own
        persistent cache keys it), which an edit elsewhere in gelshell leaves alone."""
        text = "\n".join(self._environment() + ["module", lowered.as_text()])
        return hashlib.sha256(text.encode()).hexdigest()

    def _executable(self, sig: tuple, args: tuple) -> Callable[..., Any]:
        """The executable of ``sig``: loaded by the source key (no tracing); else traced
        and lowered, and loaded by the module key (no compilation); else compiled and
        stored under both keys.

        Why two levels: the source key changes with every edit of gelshell (each commit
        of a developer, each test run of CI), and with it alone every such process
        compiled every kernel again (the default test suite 414 s instead of ~220 s in a
        fresh clone); the module key survives the edits that do not change the kernel,
        at the price of a tracing, as JAX's own cache did."""
        folder = _executables_dir()
        if folder is None or not self.cacheable:
            KERNEL_STATS["not cacheable"] += 1
            return self._jit
        digest = self._digest(sig)
        path = folder / f"{digest}.xla"
        fn = self._try_load(path, digest, args)
        if fn is not None:
            return fn
        lowered = self._jit.lower(*args)
        mdigest = self._module_digest(lowered)
        mpath = folder / f"{mdigest}.xla"
        fn = self._try_load(mpath, mdigest, args)
        if fn is not None:
            KERNEL_STATS["lowered"] += 1
            self._write_cache(folder, lambda: self._keep(path, digest, mpath), path, mpath)
            return fn
        compiled, fresh = _compile_fresh(lowered)
        KERNEL_STATS["traced"] += 1
        if not fresh:  # pragma: no cover - only with a JAX cache entry of FRESH options
            log.debug("kernel %s: compiled executable came from JAX's cache, not stored",
                      self.name)
            return compiled

        def store() -> None:
            self._store(mpath, mdigest, compiled)
            self._keep(path, digest, mpath)
            KERNEL_STATS["stored"] += 1

        self._write_cache(folder, store, path, mpath)
        return compiled

    def _write_cache(self, folder: Path, write: Callable[[], None], *new: Path) -> None:
        """Run ``write`` (files ``new`` into the cache), then keep the folder under its
        cap (:func:`sweep_cache`). Any failure is logged at DEBUG, never raised: a cache
        that cannot be written, or whose file another process's sweep deleted between
        its load and this copy, costs the next process a compilation, not this one an
        error."""
        try:
            write()
        except Exception as exc:  # noqa: BLE001 - see above
            log.debug("kernel %s: executable not cached (%s: %s)", self.name,
                      type(exc).__name__, exc)
        cap = cache_cap()  # a bad GELSHELL_JAX_CACHE_MB is the user's to fix: raised
        try:
            sweep_cache(folder, cap, keep=new)
        except Exception as exc:  # noqa: BLE001 - a cache that cannot be swept: go on
            log.debug("executables cache %s not swept (%s: %s)", folder,
                      type(exc).__name__, exc)

    def _try_load(self, path: Path, digest: str, args: tuple) -> Callable[..., Any] | None:
        """The executable in ``path`` if it is there and loads, else None (logged)."""
        if not path.is_file():
            return None
        try:
            fn = self._load(path, digest, args)
        except Exception as exc:  # noqa: BLE001 - any failure: trace instead
            KERNEL_STATS["load failed"] += 1
            log.debug("kernel %s: cached executable %s not used (%s: %s)", self.name,
                      path.name, type(exc).__name__, exc)
            return None
        KERNEL_STATS["loaded"] += 1
        try:  # "recently used" for the sweep (sweep_cache: mtime, not atime)
            os.utime(path)
        except OSError:  # deleted meanwhile, or a read-only cache: no matter
            pass
        return fn

    def _keep(self, path: Path, digest: str, mpath: Path) -> None:
        """Write the module-keyed record ``mpath`` again under the source key."""
        record = pickle.loads(mpath.read_bytes())
        record["digest"] = digest
        _write_atomically(path, digest, pickle.dumps(record))

    def _load(self, path: Path, digest: str, args: tuple) -> Callable[..., Any]:
        import jax
        from jax.experimental.serialize_executable import deserialize_and_load

        record = pickle.loads(path.read_bytes())
        if record.get("digest") != digest:
            raise ValueError("the file's key differs from its name")
        in_tree = jax.tree_util.tree_structure((tuple(range(len(args))), {}))
        out_tree = jax.tree_util.tree_structure(record["out"])
        return deserialize_and_load(record["executable"], in_tree, out_tree)

    def _store(self, path: Path, digest: str, compiled: Any) -> None:
        import jax
        from jax.experimental.serialize_executable import serialize

        payload, _, out_tree = serialize(compiled)
        out = jax.tree_util.tree_unflatten(out_tree, list(range(out_tree.num_leaves)))
        _write_atomically(path, digest,
                          pickle.dumps({"digest": digest, "executable": payload, "out": out}))


def _write_atomically(path: Path, digest: str, data: bytes) -> None:
    """``data`` into ``path`` through a temporary file renamed over it.

    Not gelshell._atomic: its write events are counted by the crash-consistency tests (a
    cache write must not shift them), and a cache file needs no fsync (a torn one fails to
    load and is compiled again)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{digest[:16]}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


_PREPARING: list[threading.Thread] = []
#: set at exit: the prepare threads stop before their next kernel
_STOP = threading.Event()


def prepare_in_background(calls: list[tuple[CachedKernel, tuple]],
                          after: threading.Thread | None = None) -> threading.Thread:
    """Load or compile the executables of ``calls`` ((kernel, example arguments) pairs,
    in the order given) in a new thread, once the thread ``after`` has ended, and return
    it.

    Why: on a first run each kernel was compiled when first called, one after the
    other in the main thread (the material tangent, ~6.5 CPU s for the quick start,
    after the first energies and gradients); in this thread the tangent compiles while
    the main thread compiles and runs the others (XLA's compiler releases the GIL).
    ``after`` is the numba compilation's thread: run beside it, the JAX tracing (Python,
    holding the GIL) doubled the numba compilation's wall time (docs/theory.md). A call
    in another thread that needs a kernel being prepared waits for it
    (:class:`CachedKernel`'s lock) and finds it compiled; the executable is the one the
    call would have compiled (the same bits). Errors are logged at DEBUG and left to the
    call (which compiles again). At exit (atexit) the thread stops before its next
    kernel and the process waits for the one being compiled (an XLA compilation still
    running while the interpreter tears down could crash the exit), so a run that ends
    early, failed or interrupted, does not wait for work nobody will use."""
    import atexit

    def work() -> None:
        while after is not None and after.is_alive() and not _STOP.is_set():
            after.join(0.05)
        for kernel, args in calls:
            if _STOP.is_set():
                return
            try:
                kernel.prepare(*args)
            except Exception as exc:  # noqa: BLE001 - the call compiles it instead
                log.debug("kernel %s: not prepared in the background (%s: %s)",
                          kernel.name, type(exc).__name__, exc)

    th = threading.Thread(target=work, name="gelshell-jax-prepare", daemon=True)
    if not _PREPARING:
        atexit.register(_stop_preparing)
    _PREPARING.append(th)
    th.start()
    return th


def _stop_preparing() -> None:
    """The atexit handler of :func:`prepare_in_background`: stop its threads after the
    kernel each is compiling, and wait for that."""
    _STOP.set()
    for th in _PREPARING:
        th.join()
