"""One place that configures JAX for gelshell: CPU, float64.

Element kernels call :func:`jax_x64` before they build anything. Doing this in a function
(not at import time) keeps ``import gelshell`` free of global side effects; the first kernel
build switches JAX to double precision, which every kernel needs (single precision loses the
small bending terms of thin shells).

Known trap (docs/theory.md#kernels-and-linear-solvers): jax 0.10.2 hangs when a vmapped
kernel contains a LAPACK custom call (``jnp.linalg.solve``/``inv``/``eigh``) and the batch is
larger than ~1,500 elements. Kernels therefore write all 2x2 / 3x3 algebra out explicitly.
"""

from __future__ import annotations

import os
from types import ModuleType

_CONFIGURED = False


def default_jax_cache() -> str:
    """The persistent compilation cache that the command line and local Dask workers use
    unless ``GELSHELL_JAX_CACHE`` says otherwise (empty: no cache): ``$XDG_CACHE_HOME/
    gelshell/jax`` or ``~/.cache/gelshell/jax``. Compiling the element kernels of a
    seed-size mesh takes about a minute on the 2-core machine; with the cache a second run
    of the same mesh does not compile again. (Only a path: :func:`jax_x64` reads the
    variable, nothing here sets it.)"""
    from pathlib import Path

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
            jax.config.update("jax_compilation_cache_dir", cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        _CONFIGURED = True
    return jax
