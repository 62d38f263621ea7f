"""Test configuration: make tests/ importable for shared helpers, share JAX's compile cache,
find MKL once for every PARDISO handle."""

import ctypes
import glob
import importlib.util
import os
import site
import sys
import tempfile
from ctypes.util import find_library
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
# JAX compiles once per array shape; a persistent cache makes repeated runs cheap.
os.environ.setdefault("GELSHELL_JAX_CACHE", str(Path(tempfile.gettempdir()) / "gelshell-jax-cache"))
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _mkl_rt() -> str | None:
    """The MKL runtime that pypardiso would load, found the way pypardiso 0.4 finds it
    (the loader's search, else the shortest loadable match of a recursive search of the
    environment's lib folders, then the user site's), or None.

    Why: pypardiso repeats that search for every solver handle unless PYPARDISO_MKL_RT
    names the library; in a pip-installed environment the loader does not know MKL, and
    the recursive search of site-packages costs 0.2-0.3 s of CPU per handle - every run,
    static solve and sweep task of the suite makes one (and each ``gelshell`` subprocess
    inherits the variable). The same library file is loaded either way."""
    if importlib.util.find_spec("pypardiso") is None:
        return None
    found = find_library("mkl_rt") or find_library("mkl_rt.1")
    if found:
        return None  # pypardiso's own first step finds it cheaply
    for base in (sys.prefix, site.USER_BASE):
        paths = sorted(glob.glob(f"{base}/[Ll]ib*/**/*mkl_rt*", recursive=True), key=len)
        if paths:  # pypardiso searches the user site only when the environment has none
            for path in paths:
                try:
                    ctypes.CDLL(path)
                except OSError:
                    continue
                return path
            return None
    return None


if "PYPARDISO_MKL_RT" not in os.environ:
    _path = _mkl_rt()
    if _path is not None:
        os.environ["PYPARDISO_MKL_RT"] = _path
