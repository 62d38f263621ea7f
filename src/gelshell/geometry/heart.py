"""The idealised heart and the hydrogel biosensor glued on it.

Geometry (Land et al. 2015, LV benchmark proportions)
-----------------------------------------------------
The ventricle is the prolate ellipsoid of revolution x^2/a^2 + y^2/a^2 + z^2/c^2 = 1 (long
axis along z, apex at z = -c) truncated at the base plane z = z_base = 5. Land et al. give
the endocardium a/c = 7/17 and the epicardium 10/20; the mid-wall is 8.5/18.5 and the wall
thickness 3.

**The shell mesh is the epicardium (10 / 20) by default.** The sensor is glued to the
epicardium: with the heart's reference surface there, the sensor lies *on* the heart mesh
(zero gap), the tie is a plain node-to-surface constraint, and the sensor feels the strain of
the outer face of the wall, which is what a glued film feels (it differs from the mid-wall
strain by +-t/2 times the curvature change under bending). The wall thickness 3 is a section
property whose reference surface is the outer face, i.e. the section is integrated over
z in [-t, 0] (an offset shell, Abaqus' OFFSET=SPOS) rather than [-t/2, t/2]. A solver that
does not offset places the wall 1.5 further out (15 % of a); ``surface="midwall"`` gives the
mid-wall surface (8.5 / 18.5) for that case, and the sensor then uses the same surface.
Whatever surface is chosen, heart and sensor share one :class:`HeartSurface`.

A great-vessel tube closes the base: a flat annulus in the valve plane z = z_base from the
ellipsoid's basal ring (radius a sqrt(1 - z_base^2/c^2)) down to the vessel radius, and a
cylinder of that radius rising ``vessel_length`` from it, open at its top. The heart is a
topological disc: Euler characteristic 1, one boundary loop (the vessel top).

Construction: the meridian profile (two ellipse arcs apex -> midline -> basal ring, the
annulus line, the tube line) lies in the half-plane y = 0, x <= 0 and is revolved 2 pi about
the z axis by OpenCASCADE. The four faces share their circles, so the mesh is conforming
without a boolean, the surfaces are exact (every node lies on the ellipsoid / cylinder /
plane to rounding), and the faces' seam is the meridian at azimuth pi, opposite the default
sensor site. The midline circle z_mid = (z_apex + z_base) / 2 is a mesh line, so the fixed
region ends exactly there.

Parametrisation (used by the sensor and the tests)
    P(theta, phi) = (a sin(theta) cos(phi), a sin(theta) sin(phi), -c cos(theta)),
    theta in [0, theta_base] the parametric angle from the apex, phi the azimuth.
    (Land et al.'s (u, v) are u = theta - pi, v = phi + pi.)

Named sets of :func:`heart`
    vertex sets: ``apex`` (the vertex at (0, 0, -c)); ``fixed`` the ventricle vertices with
    z <= z_mid (apex to midline, the midline circle included); ``base`` the annulus (valve
    plane) vertices; ``vessel_wall`` the tube vertices (both its rings included), where the
    radial displacement is applied; and one per edge set.
    edge sets: ``midline`` (z = z_mid on the ellipsoid), ``base_ring`` (ellipsoid / annulus),
    ``vessel_root`` (annulus / tube), ``vessel_top`` (the open end, the only boundary).
    triangle sets (and parts 0, 1, 2): ``ventricle``, ``base``, ``vessel_wall``; plus
    ``sensor_site``: the ventricle triangles under the sensor footprint (the bounding box
    of their vertices' sensor coordinates (u, v), below, grown by the triangle's longest
    edge, overlaps the sensor rectangle), inside the refined region.

The sensor footprint
--------------------
A curvilinear rectangle bounded by two meridians and two parallels of the ellipsoid,
centred at (theta_c, phi_c). Footprint coordinates of a point:
    t = S(theta) - S(theta_c)                (meridian arc length, towards the base),
    s = a sin(theta_c) (phi - phi_c)          (arc length along the centre parallel).
The footprint is |s| <= length/2, |t| <= width/2: ``width`` is the exact meridian arc
length, ``length`` the exact arc length of the centre parallel (the other parallels differ
by the factor sin(theta)/sin(theta_c), below 1 % for the default patch). The chart is
orthogonal, so the corners are right angles.

A sensor may be turned on the heart by ``rotation`` (radians): its own coordinates (u, v),
|u| <= length/2, |v| <= width/2, map to the chart by
    s = u cos(rotation) - v sin(rotation),   t = u sin(rotation) + v cos(rotation),
so a positive rotation turns the length axis from the parallel towards the base; for
0 < rotation < pi/2 the corner (u, v) = (length/2, width/2) is the one nearest the base.
The chart's parallels scale by sin(theta)/sin(theta_c), and a turned patch reaches further
along the meridian (+-3.08 instead of +-1.875 for the default patch at 0.5 rad), where
that factor lies within 0.978-1.0005: its corners are right angles to about 1 deg
(tests/test_geometry_heart.py measures 0.95 deg at 0.5 rad).
Why a turn matters: the heart and the vessel's dilation are axisymmetric, so the strain
depends on t only, and an aligned sensor's base-side edge is loaded uniformly along its
length; a turned one has a single corner nearest the base.

:func:`biosensor` meshes the flat rectangle (optionally with rounded corners) in the
sensor's own (u, v) with gmsh, turns them to (s, t) and maps the nodes through the chart:
every sensor vertex lies on the ellipsoid to rounding (1e-15 a), the mesh is oriented with
the heart's outward normal. Default patch 6 x 3.75 at element size 0.1 (l = 1): 5,330
triangles / 2,764 nodes against the seed's 5,242 / 2,732 (the seed's counts imply an area
of ~22.7 and a perimeter of ~20 at h = 0.1).
The patch must keep ``clearance`` (arc length) from the fixed region and from the base.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..mesh import MeshError, SurfaceMesh
from ._gmsh import extract_surface_mesh, gmsh_session

log = logging.getLogger(__name__)

__all__ = ["HeartSurface", "heart_surface", "heart", "biosensor", "heart_with_sensor",
           "LAND_2015", "DEFAULT_HEART_SIZE", "DEFAULT_SENSOR_SITE_SIZE"]

#: Land et al. (2015) LV benchmark: (short radius, long radius) of the named surfaces.
LAND_2015: dict[str, tuple[float, float]] = {
    "endocardium": (7.0, 17.0),
    "midwall": (8.5, 18.5),
    "epicardium": (10.0, 20.0),
}
LAND_2015_BASE_Z = 5.0

#: Global element size of the default heart (epicardium, default vessel and sensor site):
#: calibrated to the seed's 14,485 triangles / 7,594 nodes (gives 14,592 / 7,317).
DEFAULT_HEART_SIZE = 0.63
#: Element size of the heart under the sensor: twice the sensor's (0.1 l). The tie
#: interpolates the heart's piecewise-linear displacement at the sensor nodes, so the heart
#: there must resolve the crack scale l = 1 well, but need not match the sensor's elements.
DEFAULT_SENSOR_SITE_SIZE = 0.2


# ------------------------------------------------------------------- the surface
@dataclass(frozen=True)
class HeartSurface:
    """The heart's parametric surface: a truncated ellipsoid of revolution and the vessel.

    Lengths are nondimensional; the defaults are Land et al.'s epicardium.
    ``short_radius`` a (x, y), ``long_radius`` c (z; apex at z = -c), ``z_base`` the valve
    plane (|z_base| < c), ``vessel_radius`` (< the basal radius) and ``vessel_length`` of the
    great-vessel tube.
    """

    short_radius: float = 10.0
    long_radius: float = 20.0
    z_base: float = LAND_2015_BASE_Z
    vessel_radius: float = 4.0
    vessel_length: float = 5.0

    def __post_init__(self) -> None:
        a, c = self.short_radius, self.long_radius
        if not (a > 0 and c > 0):
            raise ValueError(f"radii must be positive, got {a}, {c}")
        if not -c < self.z_base < c:
            raise ValueError(f"z_base {self.z_base} must lie strictly inside (-{c}, {c})")
        if not 0 < self.vessel_radius < self.base_radius:
            raise ValueError(f"vessel_radius {self.vessel_radius} must be in "
                             f"(0, {self.base_radius:.4g}) (the basal ring's radius)")
        if not self.vessel_length > 0:
            raise ValueError(f"vessel_length must be positive, got {self.vessel_length}")

    # -- derived scalars
    @property
    def z_apex(self) -> float:
        return -self.long_radius

    @property
    def z_mid(self) -> float:
        """The midline: halfway between apex and base; the fixed region is z <= z_mid."""
        return 0.5 * (self.z_apex + self.z_base)

    @property
    def z_top(self) -> float:
        """Height of the vessel tube's open end."""
        return self.z_base + self.vessel_length

    def ring_radius(self, z: float) -> float:
        """Radius of the ellipsoid's parallel at height z."""
        return self.short_radius * float(np.sqrt(max(0.0, 1.0 - (z / self.long_radius) ** 2)))

    @property
    def base_radius(self) -> float:
        return self.ring_radius(self.z_base)

    @property
    def midline_radius(self) -> float:
        return self.ring_radius(self.z_mid)

    def theta_of_z(self, z: float) -> float:
        """Parametric angle of the parallel at height z."""
        return float(np.arccos(np.clip(-z / self.long_radius, -1.0, 1.0)))

    @property
    def theta_base(self) -> float:
        return self.theta_of_z(self.z_base)

    @property
    def theta_mid(self) -> float:
        return self.theta_of_z(self.z_mid)

    # -- parametrisation
    def point(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """(..., 3) points P(theta, phi) on the ellipsoid (broadcast over the inputs)."""
        theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
        a, c = self.short_radius, self.long_radius
        st = np.sin(theta)
        return np.stack([a * st * np.cos(phi), a * st * np.sin(phi), -c * np.cos(theta)],
                        axis=-1)

    def angles(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(theta, phi), each (n,), of points (n, 3) (exact on the surface, radial elsewhere)."""
        p = np.asarray(points, float).reshape(-1, 3)
        rho = np.hypot(p[:, 0], p[:, 1])
        theta = np.arctan2(rho / self.short_radius, -p[:, 2] / self.long_radius)
        return theta, np.arctan2(p[:, 1], p[:, 0])

    def implicit(self, points: np.ndarray) -> np.ndarray:
        """(n,) f = (x^2 + y^2)/a^2 + z^2/c^2 - 1: < 0 inside, 0 on, > 0 outside."""
        p = np.asarray(points, float).reshape(-1, 3)
        a, c = self.short_radius, self.long_radius
        return (p[:, 0] ** 2 + p[:, 1] ** 2) / a ** 2 + p[:, 2] ** 2 / c ** 2 - 1.0

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) gradient of :meth:`implicit`."""
        p = np.asarray(points, float).reshape(-1, 3)
        a, c = self.short_radius, self.long_radius
        return 2.0 * p / np.array([a * a, a * a, c * c])

    def normal(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) outward unit normal of the ellipsoid through the level set at the points."""
        g = self.gradient(points)
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) nearest points on the (untruncated) ellipsoid to points (n, 3).

        Exact to rounding: in the meridian half-plane (rho, z) the foot point solves
        Eberly's one-dimensional root problem, found by bisection (robust inside and out).
        Points on the axis closer to the centre than the evolute have a ring of nearest
        points; the one at the points' azimuth (0 on the axis) is returned.
        """
        p = np.asarray(points, float).reshape(-1, 3)
        rho = np.hypot(p[:, 0], p[:, 1])
        phi = np.arctan2(p[:, 1], p[:, 0])
        a, c = self.short_radius, self.long_radius
        if c >= a:  # major semi-axis along z
            fz, frho = _nearest_on_ellipse(c, a, np.abs(p[:, 2]), rho)
        else:
            frho, fz = _nearest_on_ellipse(a, c, rho, np.abs(p[:, 2]))
        fz = np.copysign(fz, p[:, 2])
        return np.column_stack([frho * np.cos(phi), frho * np.sin(phi), fz])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed Euclidean distance to the ellipsoid (> 0 outside)."""
        p = np.asarray(points, float).reshape(-1, 3)
        d = np.linalg.norm(p - self.project(p), axis=1)
        return np.where(self.implicit(p) < 0, -d, d)

    # -- meridian arc length and the footprint chart
    def meridian_arclength(self, theta: np.ndarray) -> np.ndarray:
        """S(theta): arc length of the meridian from the apex, a E(theta | 1 - c^2/a^2)."""
        from scipy.special import ellipeinc

        a, c = self.short_radius, self.long_radius
        return a * ellipeinc(np.asarray(theta, float), 1.0 - (c / a) ** 2)

    def theta_at_arclength(self, s: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`meridian_arclength` on [0, pi] (Newton from interpolation)."""
        s = np.asarray(s, float)
        grid = np.linspace(0.0, np.pi, 513)
        sg = self.meridian_arclength(grid)
        if np.any(s < -1e-12 * sg[-1]) or np.any(s > sg[-1] * (1 + 1e-12)):
            raise ValueError("arc length outside the meridian [0, S(pi)]")
        theta = np.interp(s, sg, grid)
        a, c = self.short_radius, self.long_radius
        for _ in range(8):
            speed = np.sqrt((a * np.cos(theta)) ** 2 + (c * np.sin(theta)) ** 2)
            theta = np.clip(theta - (self.meridian_arclength(theta) - s) / speed, 0.0, np.pi)
        return theta

    def footprint_centre(self, polar: float | None = None) -> float:
        """Polar angle of a sensor centre: ``polar`` or, if None, the parallel midway (in
        meridian arc length) between the midline and the base."""
        if polar is not None:
            return float(polar)
        s_mid, s_base = self.meridian_arclength(np.array([self.theta_mid, self.theta_base]))
        return float(self.theta_at_arclength(0.5 * (s_mid + s_base)))

    def footprint_to_surface(self, s: np.ndarray, t: np.ndarray, polar: float,
                             azimuth: float, rotation: float = 0.0) -> np.ndarray:
        """(..., 3) points with footprint coordinates (s, t) around (polar, azimuth); with
        a ``rotation``, (s, t) are the turned sensor's own coordinates (u, v)."""
        s, t = _turn(np.asarray(s, float), np.asarray(t, float), rotation)
        s, t = np.broadcast_arrays(s, t)
        rho_c = self.short_radius * np.sin(polar)
        theta = self.theta_at_arclength(self.meridian_arclength(polar) + t)
        return self.point(theta, azimuth + s / rho_c)

    def footprint_coordinates(self, points: np.ndarray, polar: float, azimuth: float,
                              rotation: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(s, t), each (n,), of points (n, 3) (through their parametric angles); with a
        ``rotation``, the turned sensor's own coordinates (u, v) instead."""
        theta, phi = self.angles(points)
        dphi = np.mod(phi - azimuth + np.pi, 2 * np.pi) - np.pi
        s = self.short_radius * np.sin(polar) * dphi
        t = self.meridian_arclength(theta) - self.meridian_arclength(polar)
        return _turn(s, t, -rotation)

    def check_footprint(self, length: float, width: float, polar: float,
                        clearance: float, rotation: float = 0.0) -> None:
        """ValueError unless the footprint (turned by ``rotation``) keeps ``clearance``
        (arc length) from the fixed region (midline) and from the base, and spans less
        than half the parallel."""
        if not (length > 0 and width > 0):
            raise ValueError(f"sensor length and width must be positive, got {length}, {width}")
        if not np.isfinite(rotation):
            raise ValueError(f"sensor rotation must be finite, got {rotation}")
        c, sn = abs(np.cos(rotation)), abs(np.sin(rotation))
        extent_t = length * sn + width * c   # the turned rectangle's extent along t ...
        extent_s = length * c + width * sn   # ... and along s
        s_c = float(self.meridian_arclength(polar))
        s_mid, s_base = (float(v) for v in
                         self.meridian_arclength(np.array([self.theta_mid, self.theta_base])))
        lo, hi = s_c - extent_t / 2, s_c + extent_t / 2
        if lo - s_mid < clearance:
            raise ValueError(f"sensor reaches to {lo - s_mid:.3g} (arc length) from the fixed "
                             f"region (midline z = {self.z_mid:g}); clearance {clearance:g} "
                             f"needed: move it towards the base or make it narrower")
        if s_base - hi < clearance:
            raise ValueError(f"sensor reaches to {s_base - hi:.3g} (arc length) from the base "
                             f"(z = {self.z_base:g}); clearance {clearance:g} needed")
        half = np.pi * self.short_radius * np.sin(polar)
        if extent_s >= half:
            raise ValueError(f"sensor extent along the parallel {extent_s:g} must be below "
                             f"half the parallel ({half:.4g})")

    def enclosed_volume(self) -> float:
        """Volume enclosed by the heart closed at the vessel top (ventricle + tube)."""
        a, c, zb = self.short_radius, self.long_radius, self.z_base
        cap = np.pi * a * a * ((zb + c) - (zb ** 3 + c ** 3) / (3 * c * c))
        return float(cap + np.pi * self.vessel_radius ** 2 * self.vessel_length)


def _nearest_on_ellipse(e0: float, e1: float, y0: np.ndarray,
                        y1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point (x0, x1) >= 0 on x0^2/e0^2 + x1^2/e1^2 = 1 (e0 >= e1) to (y0, y1) >= 0.

    D. Eberly, "Distance from a point to an ellipse, an ellipsoid, or a hyperellipsoid";
    vectorised, with the root of G(s) = (r0 z0/(s + r0))^2 + (z1/(s + 1))^2 - 1 bracketed and
    bisected to the last bit.
    """
    y0 = np.asarray(y0, float)
    y1 = np.asarray(y1, float)
    x0 = np.empty_like(y0)
    x1 = np.empty_like(y1)
    gen = (y1 > 0) & (y0 > 0)
    # generic case
    z0 = y0[gen] / e0
    z1 = y1[gen] / e1
    g = z0 * z0 + z1 * z1 - 1.0
    r0 = (e0 / e1) ** 2
    n0 = r0 * z0
    lo = z1 - 1.0
    hi = np.where(g < 0, 0.0, np.hypot(n0, z1) - 1.0)
    for _ in range(2200):
        mid = 0.5 * (lo + hi)
        active = (mid != lo) & (mid != hi)
        if not active.any():
            break
        gm = (n0 / (mid + r0)) ** 2 + (z1 / (mid + 1.0)) ** 2 - 1.0
        lo = np.where(active & (gm > 0), mid, lo)
        hi = np.where(active & (gm < 0), mid, hi)
        done = gm == 0
        lo = np.where(done, mid, lo)
        hi = np.where(done, mid, hi)
    sbar = np.where(g == 0, 0.0, 0.5 * (lo + hi))
    x0[gen] = r0 * y0[gen] / (sbar + r0)
    x1[gen] = y1[gen] / (sbar + 1.0)
    # on the minor axis (y0 == 0, y1 > 0): the co-vertex
    minor = (y0 <= 0) & (y1 > 0)
    x0[minor] = 0.0
    x1[minor] = e1
    # on the major axis (y1 == 0): the vertex, or the point off the axis inside the evolute
    major = ~(gen | minor)
    num, den = e0 * y0[major], e0 * e0 - e1 * e1
    inside = num < den
    xde = np.where(inside, num / np.where(den > 0, den, 1.0), 1.0)
    x0[major] = np.where(inside, e0 * xde, e0)
    x1[major] = np.where(inside, e1 * np.sqrt(np.clip(1.0 - xde * xde, 0.0, None)), 0.0)
    return x0, x1


def _turn(u: np.ndarray, v: np.ndarray, rotation: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) turned by ``rotation`` radians: (u cos - v sin, u sin + v cos)."""
    if rotation == 0.0:
        return u, v
    c, s = np.cos(rotation), np.sin(rotation)
    return u * c - v * s, u * s + v * c


def heart_surface(surface: str | Sequence[float] | HeartSurface = "epicardium",
                  vessel_radius: float | None = None,
                  vessel_length: float | None = None,
                  z_base: float = LAND_2015_BASE_Z) -> HeartSurface:
    """The heart's parametric surface.

    ``surface``: a Land et al. name ("epicardium" default, "midwall", "endocardium"), a pair
    (short radius, long radius), or a :class:`HeartSurface` (returned with the vessel
    overrides applied). ``vessel_radius`` / ``vessel_length``: None keeps the defaults
    (4.0 / 5.0).
    """
    if isinstance(surface, HeartSurface):
        base = surface
    else:
        if isinstance(surface, str):
            try:
                a, c = LAND_2015[surface]
            except KeyError:
                raise ValueError(f"unknown heart surface {surface!r}; known: "
                                 f"{', '.join(LAND_2015)} or (short, long) radii") from None
        else:
            a, c = (float(v) for v in surface)
        base = HeartSurface(a, c, z_base)
    return HeartSurface(
        base.short_radius, base.long_radius, base.z_base,
        base.vessel_radius if vessel_radius is None else float(vessel_radius),
        base.vessel_length if vessel_length is None else float(vessel_length))


# ------------------------------------------------------------------- meshes
def _orient_outward(points: np.ndarray, triangles: np.ndarray,
                    outward: np.ndarray) -> tuple[np.ndarray, int]:
    """Flip triangles (m, 3) whose normal opposes ``outward`` (m, 3) at their centroid.

    Returns the triangles and the number flipped; RuntimeError if a triangle's normal is
    nearly tangent to the surface (then the sign would be a guess).
    """
    p = points[triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    o = outward / np.linalg.norm(outward, axis=1, keepdims=True)
    dot = np.einsum("ij,ij->i", n, o)
    if np.abs(dot).min() < 0.5:
        k = int(np.argmin(np.abs(dot)))
        raise RuntimeError(f"triangle {k} at {p[k].mean(0).tolist()} is almost perpendicular "
                           f"to the surface (cos = {dot[k]:.3g}): mesh too coarse")
    flip = dot < 0
    out = triangles.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out, int(flip.sum())


def _check_consistent(mesh: SurfaceMesh) -> None:
    """RuntimeError unless every interior edge is traversed once in each direction."""
    d = mesh.triangles[:, [1, 2, 2, 0, 0, 1]].reshape(-1, 2)
    if len(np.unique(d, axis=0)) != len(d):
        raise RuntimeError("generated mesh is not consistently oriented")


def heart(size: float | None = None, sensor_size: float | None = None, *,
          surface: str | Sequence[float] | HeartSurface = "epicardium",
          vessel_radius: float | None = None, vessel_length: float | None = None,
          sensor_length: float = 6.0, sensor_width: float = 3.75,
          sensor_polar: float | None = None, sensor_azimuth: float = 0.0,
          sensor_rotation: float = 0.0, margin: float = 1.0,
          transition: float | None = None, clearance: float = 1.0) -> SurfaceMesh:
    """Mesh of the idealised heart (ventricle + annular base + open vessel tube).

    Parameters
    ----------
    size : global element size; None = :data:`DEFAULT_HEART_SIZE` (the seed's count for
        the default geometry: ~14,485 triangles / 7,594 nodes).
    sensor_size : element size over the sensor footprint grown by ``margin``; None =
        :data:`DEFAULT_SENSOR_SITE_SIZE` (0.2), or ``size`` if that is smaller.
    surface, vessel_radius, vessel_length : see :func:`heart_surface`.
    sensor_length, sensor_width, sensor_polar, sensor_azimuth, sensor_rotation : the
        sensor footprint (see the module docstring; polar None = midway between midline
        and base; rotation in radians, positive turns the length axis towards the base).
    margin : the refined region extends this far (Euclidean) beyond the footprint.
    transition : distance over which the size grows from ``sensor_size`` to ``size``;
        None = 8 (size - sensor_size), a growth of 1/8 per unit length.
    clearance : minimum arc length between the footprint and the fixed region / the base.

    Returns a :class:`SurfaceMesh` with outward normals and the sets of the module
    docstring.
    """
    geo = heart_surface(surface, vessel_radius, vessel_length)
    h = DEFAULT_HEART_SIZE if size is None else float(size)
    hs = min(DEFAULT_SENSOR_SITE_SIZE, h) if sensor_size is None else float(sensor_size)
    if not (h > 0 and hs > 0):
        raise ValueError(f"sizes must be positive, got size={h}, sensor_size={hs}")
    if hs > h:
        raise ValueError(f"sensor_size {hs} must not exceed the global size {h}")
    if margin <= 0:
        raise ValueError(f"margin must be positive, got {margin}")
    polar = geo.footprint_centre(sensor_polar)
    geo.check_footprint(sensor_length, sensor_width, polar, clearance, sensor_rotation)
    trans = 8.0 * (h - hs) if transition is None else float(transition)

    t0 = time.perf_counter()
    with gmsh_session("heart") as gmsh:
        _build_heart(gmsh, geo)
        _heart_size_field(gmsh, geo, h, hs, sensor_length, sensor_width, polar,
                          sensor_azimuth, sensor_rotation, margin, trans)
        gmsh.option.setNumber("Mesh.Algorithm", 6)  # frontal-Delaunay
        gmsh.model.mesh.generate(2)
        raw = extract_surface_mesh(gmsh, part_groups=True)
    mesh = _finish_heart(raw, geo, sensor_length, sensor_width, polar, sensor_azimuth,
                         sensor_rotation)
    log.info("heart: %d vertices, %d triangles in %.2f s (size %g, sensor site %g)",
             mesh.n_vertices, mesh.n_triangles, time.perf_counter() - t0, h, hs)
    return mesh


def _build_heart(gmsh: object, geo: HeartSurface) -> None:
    """Revolve the meridian profile; physical groups for the faces, rings and apex."""
    occ = gmsh.model.occ  # type: ignore[attr-defined]
    c = geo.long_radius
    apex = occ.addPoint(0, 0, -c)
    centre = occ.addPoint(0, 0, 0)
    p_mid = occ.addPoint(-geo.midline_radius, 0, geo.z_mid)
    p_base = occ.addPoint(-geo.base_radius, 0, geo.z_base)
    p_root = occ.addPoint(-geo.vessel_radius, 0, geo.z_base)
    p_top = occ.addPoint(-geo.vessel_radius, 0, geo.z_top)
    if c >= geo.short_radius:
        major = apex
    else:
        major = occ.addPoint(-geo.short_radius, 0, 0)
    arc1 = occ.addEllipseArc(apex, centre, major, p_mid)
    arc2 = occ.addEllipseArc(p_mid, centre, major, p_base)
    annulus = occ.addLine(p_base, p_root)
    tube = occ.addLine(p_root, p_top)
    out = occ.revolve([(1, arc1), (1, arc2), (1, annulus), (1, tube)], 0, 0, 0, 0, 0, 1,
                      2 * np.pi)
    occ.remove([(0, centre)] + ([(0, major)] if major != apex else []))
    occ.synchronize()
    model = gmsh.model  # type: ignore[attr-defined]
    faces = [t for d, t in out if d == 2]
    if len(faces) != 4:
        raise RuntimeError(f"revolving the heart profile gave {len(faces)} faces, not 4")
    f_apical, f_basal, f_annulus, f_tube = faces
    # circles: the images of the profile's end points (found by height and radius)
    rings: dict[str, int] = {}
    want = {"midline": (geo.z_mid, geo.midline_radius),
            "base_ring": (geo.z_base, geo.base_radius),
            "vessel_root": (geo.z_base, geo.vessel_radius),
            "vessel_top": (geo.z_top, geo.vessel_radius)}
    for _, t in model.getEntities(1):
        x0, y0, z0, x1, y1, z1 = model.getBoundingBox(1, t)
        if z1 - z0 > 1e-6 * c:
            continue  # a profile (seam) curve
        for name, (z, r) in want.items():
            if abs(0.5 * (z0 + z1) - z) < 1e-6 * c and abs(0.5 * (x1 - x0) - r) < 1e-6 * c:
                rings[name] = t
    if len(rings) != 4:
        raise RuntimeError(f"could not identify the heart's circles: found {sorted(rings)}")
    model.addPhysicalGroup(2, [f_apical, f_basal], 1, name="ventricle")
    model.addPhysicalGroup(2, [f_annulus], 2, name="base")
    model.addPhysicalGroup(2, [f_tube], 3, name="vessel_wall")
    for i, name in enumerate(want):
        model.addPhysicalGroup(1, [rings[name]], 10 + i, name=name)
    model.addPhysicalGroup(0, [apex], 20, name="apex")


def _heart_size_field(gmsh: object, geo: HeartSurface, h: float, hs: float, length: float,
                      width: float, polar: float, azimuth: float, rotation: float,
                      margin: float, transition: float) -> None:
    """Size ``hs`` within ``margin`` of the footprint, growing linearly to ``h`` over
    ``transition``: a Distance field to points sampling the footprint (spacing <= margin/2,
    so the whole footprint lies within margin of a sample) and a Threshold."""
    model = gmsh.model  # type: ignore[attr-defined]
    opt = gmsh.option  # type: ignore[attr-defined]
    spacing = 0.5 * margin
    ns = max(2, int(np.ceil(length / spacing)) + 1)
    nt = max(2, int(np.ceil(width / spacing)) + 1)
    s, t = np.meshgrid(np.linspace(-length / 2, length / 2, ns),
                       np.linspace(-width / 2, width / 2, nt))
    pts = geo.footprint_to_surface(s.ravel(), t.ravel(), polar, azimuth, rotation)
    occ = model.occ
    ptags = [occ.addPoint(*map(float, q)) for q in pts]
    occ.synchronize()
    fd = model.mesh.field.add("Distance")
    model.mesh.field.setNumbers(fd, "PointsList", ptags)
    ft = model.mesh.field.add("Threshold")
    model.mesh.field.setNumber(ft, "InField", fd)
    model.mesh.field.setNumber(ft, "SizeMin", hs)
    model.mesh.field.setNumber(ft, "SizeMax", h)
    model.mesh.field.setNumber(ft, "DistMin", margin)
    model.mesh.field.setNumber(ft, "DistMax", margin + max(transition, 1e-9))
    model.mesh.field.setAsBackgroundMesh(ft)
    opt.setNumber("Mesh.MeshSizeFromPoints", 0)
    opt.setNumber("Mesh.MeshSizeFromCurvature", 0)
    opt.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    opt.setNumber("Mesh.MeshSizeMax", h)


def _finish_heart(raw: SurfaceMesh, geo: HeartSurface, length: float, width: float,
                  polar: float, azimuth: float, rotation: float) -> SurfaceMesh:
    """Orient outward, check the surfaces, add fixed / base / vessel / sensor-site sets."""
    p = raw.points
    tri = raw.triangles
    part = raw.part  # 0 ventricle, 1 base, 2 vessel_wall (physical group order)
    a = geo.short_radius
    cen = p[tri].mean(axis=1)
    outward = np.zeros_like(cen)
    ven = part == 0
    outward[ven] = geo.gradient(cen[ven])
    outward[part == 1] = [0.0, 0.0, 1.0]
    ves = part == 2
    outward[ves, :2] = cen[ves, :2]
    tri, flipped = _orient_outward(p, tri, outward)
    log.debug("heart: %d triangles flipped to the outward orientation", flipped)

    vs = {k: v for k, v in raw.vertex_sets.items()}
    v_ven = np.unique(tri[ven])
    v_base = np.unique(tri[part == 1])
    v_ves = np.unique(tri[ves])
    # every generated vertex lies on its exact surface (gmsh evaluates the OCC faces)
    dev = np.abs(geo.distance(p[v_ven])).max()
    dev_v = np.abs(np.hypot(p[v_ves, 0], p[v_ves, 1]) - geo.vessel_radius).max()
    dev_b = np.abs(p[v_base, 2] - geo.z_base).max()
    if max(dev, dev_v, dev_b) > 1e-9 * a:
        raise RuntimeError(f"gmsh placed vertices off the heart surface by "
                           f"{max(dev, dev_v, dev_b):.3g}")
    z = p[v_ven, 2]
    fixed = np.union1d(v_ven[z < geo.z_mid], vs["midline"])
    vs.update(fixed=fixed, base=v_base, vessel_wall=v_ves)
    if len(vs.get("apex", ())) != 1:
        raise RuntimeError("the heart mesh has no single apex vertex")

    # sensor site: ventricle triangles whose footprint coordinates (the sensor's own, for a
    # turned one) overlap the footprint: a bounding-box test, so a superset of the
    # triangles under it, which is all the tie needs
    s, t = geo.footprint_coordinates(p, polar, azimuth, rotation)
    ts, tt = s[tri], t[tri]
    _, phi = geo.angles(p)
    near = np.abs(np.mod(phi - azimuth + np.pi, 2 * np.pi) - np.pi)[tri].max(axis=1) < np.pi / 2
    # each box grown by the triangle's longest edge: the chart is nonlinear (and a facet
    # is not the surface), so a triangle whose vertices' box just misses the rectangle
    # can still hold a sensor vertex's projection; the deviation is ~h^2 / a, far below h
    pt = p[tri]
    grow = np.linalg.norm(pt - np.roll(pt, 1, axis=1), axis=2).max(axis=1)
    site = (ven & near & (ts.min(1) - grow <= length / 2) & (ts.max(1) + grow >= -length / 2)
            & (tt.min(1) - grow <= width / 2) & (tt.max(1) + grow >= -width / 2))
    ts_sets = dict(raw.triangle_sets)
    ts_sets["sensor_site"] = np.nonzero(site)[0]
    mesh = SurfaceMesh(p, tri, vertex_sets=vs, edge_sets=raw.edge_sets,
                       triangle_sets=ts_sets, part=part)
    _check_consistent(mesh)
    if mesh.euler_characteristic != 1 or len(mesh.boundary_loops) != 1:
        raise MeshError(f"heart mesh has Euler characteristic {mesh.euler_characteristic} "
                        f"and {len(mesh.boundary_loops)} boundary loops (expected 1 and 1)")
    return mesh


def biosensor(length: float = 6.0, width: float = 3.75, corner_radius: float = 0.0,
              polar: float | None = None, azimuth: float = 0.0, size: float = 0.1, *,
              surface: str | Sequence[float] | HeartSurface = "epicardium",
              clearance: float = 1.0, rotation: float = 0.0) -> SurfaceMesh:
    """Mesh of the rectangular hydrogel sensor patch lying on the heart's ellipsoid.

    Parameters
    ----------
    length : arc length along the parallel (circumferential) through the centre.
    width : meridian arc length (apex-to-base direction).
    corner_radius : 0 for sharp corners, > 0 to round them (in footprint coordinates).
    polar, azimuth : parametric angles of the centre (polar None = midway between the
        midline and the base, see :meth:`HeartSurface.footprint_centre`).
    size : element size (0.1 = 0.1 l for l = 1, the seed's h_ele / l). The default
        6 x 3.75 patch gives 5,330 triangles / 2,764 nodes (seed: 5,242 / 2,732).
    surface : the heart surface (:func:`heart_surface`); must be the heart's.
    clearance : minimum arc length to the fixed region and to the base.
    rotation : turn of the patch on the heart, radians (module docstring); positive turns
        the length axis from the parallel towards the base.

    Sets: ``edge`` (edge + vertex set of the boundary), ``corners`` (vertex set of the 4
    corner vertices; with rounded corners edge + vertex set of the 4 arcs).
    """
    geo = heart_surface(surface)
    pol = geo.footprint_centre(polar)
    geo.check_footprint(length, width, pol, clearance, rotation)
    if not size > 0:
        raise ValueError(f"size must be positive, got {size}")
    if not 0 <= corner_radius < 0.5 * min(length, width):
        raise ValueError(f"corner_radius {corner_radius} must be in [0, {0.5 * min(length, width)})")
    from ..patch import flat_patch

    t0 = time.perf_counter()
    # the flat patch of gelshell.patch (the mechanism of [[patch]]); here mapped by the
    # ellipsoid's own footprint chart (arc lengths along the parallel and the meridian)
    flat = flat_patch("rectangle", length, width, size, corner_radius)
    pts = geo.footprint_to_surface(flat.points[:, 0], flat.points[:, 1], pol, azimuth,
                                   rotation)
    cen = pts[flat.triangles].mean(axis=1)
    tri, flipped = _orient_outward(pts, flat.triangles, geo.gradient(cen))
    if flipped not in (0, len(tri)):
        raise RuntimeError(f"the footprint map folds: {flipped} of {len(tri)} triangles "
                           f"face inwards")
    mesh = SurfaceMesh(pts, tri, vertex_sets=flat.vertex_sets, edge_sets=flat.edge_sets)
    _check_consistent(mesh)
    log.info("biosensor: %d vertices, %d triangles in %.2f s (size %g)",
             mesh.n_vertices, mesh.n_triangles, time.perf_counter() - t0, size)
    return mesh


def heart_with_sensor(heart_size: float | None = None,
                      sensor_site_size: float | None = None,
                      length: float = 6.0, width: float = 3.75, corner_radius: float = 0.0,
                      polar: float | None = None, azimuth: float = 0.0,
                      sensor_size: float = 0.1, *,
                      surface: str | Sequence[float] | HeartSurface = "epicardium",
                      vessel_radius: float | None = None, vessel_length: float | None = None,
                      margin: float = 1.0, clearance: float = 1.0, rotation: float = 0.0
                      ) -> tuple[SurfaceMesh, SurfaceMesh]:
    """(heart, sensor): the heart refined to ``sensor_site_size`` under the sensor, and the
    sensor (element size ``sensor_size``) on the same surface, at the same place."""
    geo = heart_surface(surface, vessel_radius, vessel_length)
    h = heart(heart_size, sensor_site_size, surface=geo, sensor_length=length,
              sensor_width=width, sensor_polar=polar, sensor_azimuth=azimuth,
              sensor_rotation=rotation, margin=margin, clearance=clearance)
    s = biosensor(length, width, corner_radius, polar, azimuth, sensor_size, surface=geo,
                  clearance=clearance, rotation=rotation)
    return h, s
