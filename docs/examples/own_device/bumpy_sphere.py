"""Write bumpy.stl: a bumpy sphere of radius ~10 with an opening at the top, as a plain
triangle surface (no named sets, no parts): the kind of file a scan or another program
gives. Any generator will do; this one needs only numpy and meshio.

    python bumpy_sphere.py [OUT.stl] [N]   (N: rings from the opening to the pole, 18)
"""

import sys

import meshio
import numpy as np

R = 10.0        # mean radius
OPENING = 0.75  # polar angle of the opening's rim, measured from the top (rad)


def bumpy_sphere(rings: int = 18) -> tuple[np.ndarray, np.ndarray]:
    """(points, triangles) of the surface, triangles facing outwards."""
    segments = 2 * rings
    theta = np.linspace(OPENING, np.pi, rings + 1)[:-1]   # the rim down to above the pole
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    r = R * (1 + 0.08 * np.sin(3 * P) * np.sin(T) ** 2 + 0.05 * np.cos(2 * T))
    ring_points = np.stack([r * np.sin(T) * np.cos(P), r * np.sin(T) * np.sin(P),
                            r * np.cos(T)], axis=-1).reshape(-1, 3)
    points = np.vstack([ring_points, [0.0, 0.0, -R * 1.05]])  # the bottom pole
    pole = len(points) - 1

    def v(i: int, j: int) -> int:
        return i * segments + j % segments

    tris = []
    for i in range(rings - 1):
        for j in range(segments):
            tris += [[v(i, j), v(i + 1, j), v(i + 1, j + 1)],
                     [v(i, j), v(i + 1, j + 1), v(i, j + 1)]]
    tris += [[v(rings - 1, j), pole, v(rings - 1, j + 1)] for j in range(segments)]
    return points, np.array(tris)


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "bumpy.stl"
    points, triangles = bumpy_sphere(int(sys.argv[2]) if len(sys.argv) > 2 else 18)
    meshio.write(out, meshio.Mesh(points, [("triangle", triangles)]))
    print(f"{out}: {len(points)} vertices, {len(triangles)} triangles")
