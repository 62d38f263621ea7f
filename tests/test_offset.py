"""Shell offset (geometry.offset, gelshell.geometry.offset): a cylinder given by its outer
face is analysed as the cylinder of the mid radius R - t/2.

Closed form: a tube pulled along its axis (nu = 0: chi = 0, so E = 2 mu and no radial
contraction) has the axial stiffness k = E A / L with A = 2 pi R_mid t, which is also the
exact area pi (R_o^2 - R_i^2) of the thick wall: the mid-surface is the one surface whose
membrane gives it. The faceted ring of N segments has the perimeter 2 N R sin(pi / N),
0.16 % short of 2 pi R at N = 32, within the 1 % asked."""

from __future__ import annotations

import numpy as np
import pytest

from gelshell.bcs import Displacement
from gelshell.config import parse_config
from gelshell.geometry.offset import offset_mesh, vertex_thickness
from gelshell.materials import Hydrogel
from gelshell.mesh import MeshError, SurfaceMesh
from gelshell.problem import solve_static
from gelshell.shell.model import Section

R, L, T, MU = 1.0, 1.0, 0.2, 1.0
N_THETA, N_Z = 32, 3


def tube(radius: float = R) -> SurfaceMesh:
    """Open cylinder r = radius, 0 <= z <= L, triangles facing outward, with the end rings
    as vertex sets ``bottom`` and ``top``."""
    th = np.linspace(0, 2 * np.pi, N_THETA, endpoint=False)
    z = np.linspace(0, L, N_Z + 1)
    Z, TH = np.meshgrid(z, th, indexing="ij")
    pts = np.column_stack([radius * np.cos(TH).ravel(), radius * np.sin(TH).ravel(),
                           Z.ravel()])
    idx = np.arange(pts.shape[0]).reshape(N_Z + 1, N_THETA)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), nxt[:-1].ravel(), nxt[1:].ravel(), idx[1:].ravel()
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return SurfaceMesh(pts, tri, vertex_sets={"bottom": idx[0], "top": idx[-1]})


def axial_stiffness(mesh: SurfaceMesh) -> float:
    """Reaction / displacement of the top ring pulled along z (bottom ring held)."""
    u = 1e-3 * L  # strain 1e-3: linear to 0.1 %
    sec = Section(T, Hydrogel(mu=MU, chi=0.0, K=0.0))
    sol = solve_static(mesh, sec, [Displacement.fixed("bottom"),
                                   Displacement.prescribed("top", 0.0, 0.0, u)],
                       n_steps=1, max_cutbacks=0)
    assert sol.path.completed, sol.path.reason
    return float(sol.reaction("top")[2]) / u


def closed_form(radius: float) -> float:
    return 2 * MU * 2 * np.pi * radius * T / L


@pytest.mark.parametrize("offset, r_mid", [("outer", R - T / 2), ("inner", R + T / 2),
                                           (0.05, R - 0.05), ("mid", R)])
def test_offset_moves_the_ring_to_the_mid_radius(offset, r_mid):
    m = offset_mesh(tube(), offset, {0: T})
    assert np.allclose(np.hypot(m.points[:, 0], m.points[:, 1]), r_mid, rtol=1e-12)
    assert np.array_equal(m.points[:, 2], tube().points[:, 2])  # along the normal only


def test_outer_face_gives_the_stiffness_of_the_mid_radius():
    k_mid = axial_stiffness(offset_mesh(tube(), "outer", {0: T}))
    assert k_mid == pytest.approx(closed_form(R - T / 2), rel=0.01)
    # the face's own cylinder is 11 % stiffer, so 1 % tells the two apart (measured on the
    # face without offset: k = 0.9963 closed_form(R), the same faceting error)
    assert abs(k_mid / closed_form(R) - 1) > 0.1


def test_offset_through_the_config_and_its_errors(tmp_path):
    from gelshell.io import write_mesh
    from gelshell.run import build_mesh

    write_mesh(tmp_path / "tube.vtu", tube())
    raw = {"geometry": {"file": str(tmp_path / "tube.vtu"), "offset": "outer"},
           "parts": [{"thickness": T}]}
    m = build_mesh(parse_config(raw))
    assert np.allclose(np.hypot(m.points[:, 0], m.points[:, 1]), R - T / 2)
    assert parse_config(raw).to_dict()["geometry"]["offset"] == "outer"
    assert "offset" not in parse_config({**raw, "geometry": {"file": "x.vtu"}}
                                        ).to_dict()["geometry"]
    with pytest.raises(MeshError, match=r"geometry\.offset: offset .outer. turns triangle"):
        build_mesh(parse_config({**raw, "geometry": {**raw["geometry"], "offset": "outer"},
                                 "parts": [{"thickness": 3.0}]}))


def test_vertex_thickness_is_the_area_weighted_mean_of_the_parts():
    m = tube()
    z = m.points[m.triangles].mean(1)[:, 2]
    m = m.replace(part=(z > L / 2).astype(np.int64))
    t = vertex_thickness(m, {0: 0.1, 1: 0.3})
    zv = m.points[:, 2]
    assert np.allclose(t[zv < L / 3 - 1e-9], 0.1) and np.allclose(t[zv > 2 * L / 3 + 1e-9],
                                                                   0.3)
    # the middle band is split: its (a, b, c) triangles are part 0, its (a, c, d) part 1;
    # of the 6 equal triangles at the ring z = L/3, 1 is part 1, at z = 2L/3, 5 are
    assert np.allclose(t[np.isclose(zv, L / 3)], (5 * 0.1 + 0.3) / 6)
    assert np.allclose(t[np.isclose(zv, 2 * L / 3)], (0.1 + 5 * 0.3) / 6)
