"""Skip a rendering test where pyvista is missing or this machine cannot render offscreen
(no EGL or OSMesa library): a probe of pyvista's own sphere in a child process, not
of gelshell's code."""

from __future__ import annotations

import functools

import pytest


@functools.lru_cache(maxsize=1)
def _probe() -> str:
    """gelshell.render's probe, in a child process (VTK crashes without its OpenGL
    library), once per test session."""
    from gelshell import render

    return render._probe()


def require_offscreen() -> None:
    """Skip unless pyvista imports and renders offscreen on this machine."""
    pytest.importorskip("pyvista")
    why = _probe()
    if why:
        pytest.skip(why)
