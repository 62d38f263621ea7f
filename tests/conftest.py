"""Test configuration: make tests/ importable for shared helpers, share JAX's compile cache."""

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
# JAX compiles once per array shape; a persistent cache makes repeated runs cheap.
os.environ.setdefault("GELSHELL_JAX_CACHE", str(Path(tempfile.gettempdir()) / "gelshell-jax-cache"))
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
