"""``gelshell mesh DEVICE --out FILE``: generate a built-in geometry and write it."""

from __future__ import annotations

import argparse
import ast
import time
from pathlib import Path
from typing import Any


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    from ..geometry import DEVICES

    p = sub.add_parser(
        "mesh", help="generate a built-in device mesh",
        description="Generate a built-in device mesh and write it (any format gelshell "
                    "writes: .vtu, .msh, .inp, ...). Devices: "
                    + "; ".join(f"{d.name} ({d.description})" for d in DEVICES.values()))
    p.add_argument("device", nargs="?", help="device name (see --list)")
    p.add_argument("--size", type=float, default=None,
                   help="global element size (default: the seed's mesh density)")
    p.add_argument("--refine", type=float, default=None,
                   help="local element size where cracks are expected")
    p.add_argument("-p", "--param", action="append", default=[], metavar="KEY=VALUE",
                   help="any other generator parameter, e.g. -p hole_radius=0.04")
    p.add_argument("--out", "-o", type=Path, help="output file")
    p.add_argument("--list", action="store_true",
                   help="list devices, their parameters and the sets they make")
    p.set_defaults(func=run)


#: the named sets each device makes (what [[bc]] set = "..." can name; ``k``: one per hole /
#: fibre). Written out rather than generated so that ``--list`` needs no gmsh run; the test
#: (tests/test_cli_lists.py) generates each device coarsely and compares.
DEVICE_SETS: dict[str, str] = {
    "capsule-eighth": "edge+vertex: sym_x, sym_y, sym_z (cut planes), holes, hole_k; "
                      "vertex: top (plate cap), pole_top",
    "capsule-quarter": "edge+vertex: sym_y, sym_z (cut planes), holes, hole_k; "
                       "vertex: top (plate cap), pole_top",
    "capsule-full": "edge+vertex: equator (interior line), holes, hole_k; "
                    "vertex: top, bottom (plate caps), pole_top, pole_bottom",
    "capsule-half": "edge+vertex: sym_y (the cut), equator (interior line), holes, hole_k; "
                    "vertex: top, bottom (plate caps), pole_top, pole_bottom",
    "matrix": "edge+vertex: left, right (fixed edges), middle (load line); "
              "triangle: fibre_x_k, fibre_y_k",
    "heart": "edge+vertex: base_ring, midline, vessel_root, vessel_top; "
             "vertex: apex, base, fixed (apex to midline), vessel_wall; "
             "triangle: ventricle, base, vessel_wall, sensor_site (parts 0 ventricle, "
             "1 base, 2 vessel wall)",
    "biosensor": "edge+vertex: edge (the boundary); vertex: corners",
    "plate": "edge+vertex: bottom, top, left, right, notch_lower, notch_upper, ligament; "
             "vertex: tip",
    "heart-sensor": "the heart's sets as heart/NAME; edge+vertex: sensor/edge; "
                    "vertex: sensor/corners; vertex+triangle: heart, sensor "
                    "(parts 0-2 heart, 3 sensor)",
}


def parse_params(items: list[str]) -> dict[str, Any]:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}`` (Python literals where they parse)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--param expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key.strip()] = value
    return out


def run(args: argparse.Namespace) -> int:
    from ..geometry import DEVICES, generate, get_device

    if args.list or not args.device:
        for d in DEVICES.values():
            params = ", ".join(f"{k}={p.default!r}" for k, p in d.parameters().items())
            print(f"{d.name:16s} {d.description}\n{'':16s} parameters: {params}")
            if d.name in DEVICE_SETS:
                print(f"{'':16s} sets: {DEVICE_SETS[d.name]}")
        return 0 if args.list else 2
    if args.out is None:
        raise ValueError("--out FILE is required")
    dev = get_device(args.device)
    params = parse_params(args.param)
    if args.size is not None:
        params["size"] = args.size
    if args.refine is not None:
        if dev.refine is None:
            raise ValueError(f"device {dev.name!r} has no local refinement parameter")
        params[dev.refine] = args.refine
    t0 = time.perf_counter()
    mesh = generate(args.device, **params)
    t1 = time.perf_counter()
    from ..validate import validate

    # generated meshes are exact: no merging (the notched plate's slit has coincident vertices)
    checked, report = validate(mesh, merge=False, raise_on_error=False)
    if checked is None or report.repairs:
        raise RuntimeError(f"generator {dev.name!r} produced an invalid mesh: "
                           f"{report.first_error_line() or report.format()}")
    from ..io import write_mesh

    write_mesh(args.out, mesh)
    s = mesh.summary()
    print(f"{dev.name}: {s['vertices']} vertices, {s['triangles']} triangles, "
          f"{s['edges']} edges, Euler characteristic {s['euler_characteristic']}, "
          f"{s['boundary_loops']} boundary loops ({t1 - t0:.1f} s)")
    for kind in ("vertex_sets", "edge_sets", "triangle_sets"):
        sets = s[kind]
        if sets:
            print(f"{kind.replace('_', ' ')}: "
                  + ", ".join(f"{k} ({v})" for k, v in sets.items()))  # type: ignore[union-attr]
    print(f"written: {args.out}")
    return 0
