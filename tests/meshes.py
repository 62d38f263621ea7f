"""Small hand-made meshes for tests (numpy only, no gmsh)."""

from __future__ import annotations

import numpy as np


def icosphere(level: int = 2, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Outward-oriented subdivided icosahedron: points (n, 3), triangles (m, 3)."""
    t = (1.0 + 5 ** 0.5) / 2.0
    p = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    pts = [tuple(x) for x in p / np.linalg.norm(p, axis=1, keepdims=True)]
    for _ in range(level):
        index = {v: i for i, v in enumerate(pts)}
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = (np.array(pts[a]) + np.array(pts[b])) / 2
                m /= np.linalg.norm(m)
                pts.append(tuple(m))
                cache[key] = len(pts) - 1
            return cache[key]

        new = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = np.array(new)
        del index
    return radius * np.array(pts), np.asarray(f, np.int64)


def grid(nx: int, ny: int, lx: float = 1.0, ly: float = 1.0,
         jitter: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Structured triangulation of [0, lx] x [0, ly] in z = 0 (counter-clockwise), with
    optional interior jitter (a fraction of the spacing) for irregular meshes."""
    x, y = np.meshgrid(np.linspace(0, lx, nx + 1), np.linspace(0, ly, ny + 1), indexing="ij")
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    if jitter:
        rng = np.random.default_rng(seed)
        inner = ((x > 0) & (x < lx) & (y > 0) & (y < ly)).ravel()
        d = rng.uniform(-jitter, jitter, (inner.sum(), 2)) * [lx / nx, ly / ny]
        pts[inner, :2] += d
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return pts, tri


def annulus(n_theta: int = 24, n_r: int = 4, r0: float = 0.5,
            r1: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Annulus in z = 0, counter-clockwise triangles."""
    th = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    r = np.linspace(r0, r1, n_r + 1)
    R, T = np.meshgrid(r, th, indexing="ij")
    pts = np.column_stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(),
                           np.zeros(R.size)])
    idx = np.arange(R.size).reshape(n_r + 1, n_theta)
    nxt = np.roll(idx, -1, axis=1)
    a, b = idx[:-1].ravel(), idx[1:].ravel()
    c, d = nxt[1:].ravel(), nxt[:-1].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return pts, tri


def strip_config(Gc: float, x: float, steps: int, tail: str = "") -> str:
    """TOML of the tests' strip run: the 4 x 1 element strip 2.0 x 0.5 (``strip.vtu``, see
    :func:`write_strip`), t = 0.05, l = 0.1, pulled in x by ``x`` at its right edge, tight
    staggered and Newton tolerances (resumed and uninterrupted runs agree to them);
    ``tail`` adds sections ([phasefield], [output], ...)."""
    return f"""
name = "strip"
[geometry]
file = "strip.vtu"

[[parts]]
thickness = 0.05
mu = 1.0
chi = 2.17
K = 1e-3
Gc = {Gc}
l = 0.1

[[bc]]
type = "fixed"
set = "left"
components = "x"
[[bc]]
type = "fixed"
set = "corner"
components = "y"
[[bc]]
type = "fixed"
set = "all"
components = "z"
[[bc]]
type = "displacement"
set = "right"
x = {x}

[solver]
steps = {steps}
tol_p = 1e-9
tol_r = 1e-9
newton = {{ rtol = 1e-10 }}

{tail}"""


def write_strip(folder, text: str):
    """Write ``strip.vtu`` (the 4 x 1 element strip) and ``strip.toml`` = text into folder;
    returns the TOML path."""
    from gelshell.io import write_mesh
    from gelshell.geometry.simple import rectangle

    write_mesh(folder / "strip.vtu", rectangle(4, 1, 2.0, 0.5))
    p = folder / "strip.toml"
    p.write_text(text)
    return p
