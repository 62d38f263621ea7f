"""A notched hydrogel plate pulled to fracture, written with gelshell's public names only.

    python docs/examples/notched_plate.py [--size 0.05] [--steps 20] [--travel 0.08]

The same run as ``gelshell run notched-plate``, as a script: a 1 x 1 plate, thickness 0.01,
with an edge slit to mid-width; the bottom edge held, the top edge pulled in y. See
docs/scripting.md.
"""

from __future__ import annotations

import argparse

import gelshell as gs


def main(argv: list[str] | None = None) -> "gs.FractureResult":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=float, default=0.05, help="element size away from the slit")
    ap.add_argument("--steps", type=int, default=20, help="first increment = travel / steps")
    ap.add_argument("--travel", type=float, default=0.08, help="top-edge displacement")
    args = ap.parse_args(argv)

    mesh = gs.generate("plate", size=args.size, refine_size=args.size / 4)
    gel = gs.Section(thickness=0.01, material=gs.Hydrogel(mu=1.0, chi=2.17, K=1e-3))
    crack = gs.PhaseFieldParams(Gc=1e-3, l=0.025)
    bcs = [gs.Displacement.fixed("bottom"),
           gs.Displacement.prescribed("top", x=0.0, y=args.travel, z=0.0)]
    model = gs.FractureModel(mesh, gel, crack, bcs)
    result = gs.run_fracture(model, lam_end=1.0, n_steps=args.steps)

    peak = result.peak
    print(f"{mesh.n_triangles} triangles, {len(result.history) - 1} steps: {result.reason}")
    print(f"peak force {peak.force:.4g} at top displacement {peak.displacement_monitor:.4g}")
    if result.initiation is not None:
        ini = result.initiation
        print(f"crack initiation at step {ini.step}, point {ini.point.round(4).tolist()}")
    print(f"dissipated crack energy {result.dissipated:.4g} (Gc t b = {1e-3 * 0.01 * 0.5:.4g})")
    return result


if __name__ == "__main__":
    main()
