"""The roller support (gelshell.bcs.roller): n . u = 0 on a set, tangential motion free."""

import numpy as np
import pytest

from gelshell.bcs import Displacement, Roller, build_constraints
from gelshell.config import ConfigError, parse_config
from gelshell.materials import Hydrogel
from gelshell.mesh import MeshError, SurfaceMesh
from gelshell.loads import PointForce
from gelshell.problem import solve_static
from gelshell.shell.model import Section

THETA = np.radians(30.0)
ROT = np.array([[np.cos(THETA), -np.sin(THETA), 0.0], [np.sin(THETA), np.cos(THETA), 0.0],
                [0.0, 0.0, 1.0]])
NORMAL = ROT @ [0.0, 1.0, 0.0]  # the plane the bottom edge rests on (oblique in x, y)


def _plate(nx: int = 6, ny: int = 3, lx: float = 2.0, ly: float = 1.0) -> SurfaceMesh:
    """[0, lx] x [0, ly] rotated by THETA about z, with sets bottom, top (edges), corner."""
    x, y = np.meshgrid(np.linspace(0, lx, nx + 1), np.linspace(0, ly, ny + 1), indexing="ij")
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)]) @ ROT.T
    idx = np.arange(len(p)).reshape(nx + 1, ny + 1)
    a, b, c, d = (idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(),
                  idx[:-1, 1:].ravel())
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    edges = {k: np.column_stack([v[:-1], v[1:]]) for k, v in
             (("bottom", idx[:, 0]), ("top", idx[:, -1]))}
    verts = {k: np.unique(v) for k, v in edges.items()}
    verts |= {"all": np.arange(len(p)), "corner": np.array([idx[0, 0]])}
    return SurfaceMesh(p, tri, vertex_sets=verts, edge_sets=edges)


def test_plate_on_a_roller_slides_along_the_plane_and_carries_the_load_along_n():
    """A plate resting with its bottom edge on an oblique roller plane, pulled at the top
    edge along the plane normal (z held everywhere, one corner held along x): the bottom
    vertices stay on the plane to round-off but slide along it (Poisson contraction), and
    the roller's reaction is normal to the plane and balances the applied load."""
    mesh = _plate()
    F = 2e-3
    bcs = [Roller("bottom", tuple(NORMAL)), Displacement.fixed("all", "z"),
           Displacement.fixed("corner", "x")]
    sol = solve_static(mesh, Section(0.01, Hydrogel()), bcs,
                       [PointForce("top", tuple(F * NORMAL), total=True)], n_steps=2)
    u = sol.displacements()
    bottom = mesh.vertex_sets["bottom"]
    scale = np.abs(u).max()
    assert scale > 1e-3  # the plate did stretch
    assert np.abs(u[bottom] @ NORMAL).max() < 1e-12 * scale  # on the plane
    tangent = ROT @ [1.0, 0.0, 0.0]
    slide = u[bottom] @ tangent
    assert np.ptp(slide) > 0.1 * scale  # free to slide: a fixed edge would give 0
    # the reaction on a related DOF is the unreduced residual there (AffineMap.reactions
    # would pass it on to the free masters, where it cancels)
    r = sol.problem.residual(sol.u(), sol.path.steps[-1].lam)
    R = sol.model.dofs.displacements(r)[bottom].sum(axis=0)
    assert np.linalg.norm(R - (R @ NORMAL) * NORMAL) < 1e-6 * F  # normal to the plane
    assert R @ NORMAL == pytest.approx(-F, rel=1e-6)  # equilibrium with the load


def test_roller_constraint_map_holds_n_dot_u_and_frees_the_rest():
    """Every vector of the affine map's range has n . u_v = 0 on the set; two directions
    per vertex stay free, and the edge angles are untouched."""
    mesh = _plate(3, 2)
    _, amap = build_constraints(mesh, [Roller("bottom", tuple(2.0 * NORMAL))])
    y = np.random.default_rng(0).normal(size=amap.n_free)
    u = amap.expand(y, 1.0)
    d = u[:3 * mesh.n_vertices].reshape(-1, 3)
    bottom = mesh.vertex_sets["bottom"]
    assert np.abs(d[bottom] @ NORMAL).max() < 1e-14 * np.abs(d).max()
    assert amap.n_free == amap.n - len(bottom)  # one relation per vertex, nothing else
    # the tangential and out-of-plane directions of each vertex move freely
    t = np.linalg.svd(NORMAL[None, :])[2][1:]  # (2, 3)
    assert np.linalg.matrix_rank(d[bottom] @ t.T) == 2


def test_roller_off_its_plane_is_an_error():
    mesh = _plate(3, 2)
    with pytest.raises(MeshError, match=r"roller on 'top': vertex \d+ .* off the plane"):
        build_constraints(mesh, [Roller("top", tuple(NORMAL))])


def test_roller_config_parses_and_rejects_unknown_keys():
    base = {"geometry": {"device": "plate"}, "parts": [{"thickness": 0.01}]}
    cfg = parse_config({**base, "bc": [{"type": "roller", "set": "bottom",
                                        "normal": [0, 1, 0], "point": [0, -1, 0]}]})
    (bc,) = cfg.bcs
    assert bc == Roller("bottom", (0.0, 1.0, 0.0), (0.0, -1.0, 0.0)) and bc.type == "roller"
    assert parse_config({**base, "bc": [bc.to_config()]}).bcs == (bc,)
    with pytest.raises(ConfigError, match=r"unknown key 'axis' in \[bc\[0\]\]; allowed: "
                                          r"normal, point, set, type"):
        parse_config({**base, "bc": [{"type": "roller", "set": "bottom",
                                      "normal": [0, 1, 0], "axis": [0, 0, 1]}]})
    with pytest.raises(ConfigError, match=r"\[bc\[0\]\] needs 'normal'"):
        parse_config({**base, "bc": [{"type": "roller", "set": "bottom"}]})
    with pytest.raises(ConfigError, match=r"bc\[0\].normal = \[0.0, 0.0, 0.0\]: must be "
                                          r"non-zero"):
        parse_config({**base, "bc": [{"type": "roller", "set": "bottom",
                                      "normal": [0, 0, 0]}]})
