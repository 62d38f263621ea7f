"""``gelshell info FILE``: read a mesh file and print its validation report; with
``--config C.toml`` also the mesh that configuration makes of it (its [[set]] sets), the
size of every set and a picture of each."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("info", help="read a mesh file and print its validation report",
                       description="Read any supported mesh file, validate it and print "
                                   "counts, topology, named sets and every finding. With "
                                   "--config, add that configuration's [[set]] sets, print "
                                   "each set's size and draw each set (set_NAME.png). Exit "
                                   "status 1 when the mesh has errors that cannot be repaired.")
    p.add_argument("file", type=Path)
    p.add_argument("--no-merge", action="store_true",
                   help="keep coincident vertices apart (meshes with real slits)")
    p.add_argument("--config", default=None, metavar="NAME|FILE.toml",
                   help="a configuration (a .toml file or a built-in example name) whose "
                        "[[set]] tables are applied to the mesh")
    p.add_argument("--pictures", type=Path, default=None, metavar="DIR",
                   help="folder of the set pictures (default: FILE's name + '_sets', in "
                        "the working folder)")
    p.add_argument("--no-pictures", action="store_true", help="print the sets only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..io import read_mesh
    from ..validate import validate

    cfg = None
    if args.config is not None:
        from ..config import load_config
        from .run import resolve_config

        cfg = load_config(resolve_config(args.config))  # a bad file fails before the mesh
    raw = read_mesh(args.file)
    mesh, report = validate(raw, raise_on_error=False, merge=not args.no_merge)
    print(f"{args.file}:")
    if mesh is None:
        print(f"  {raw.n_vertices} vertices, {raw.n_triangles} triangles (as read; not usable)")
        print(report.format())
        if cfg is not None:
            print(f"sets with {args.config}: not made (the mesh has errors)")
        return 1
    s = mesh.summary()
    print(f"  {s['vertices']} vertices, {s['triangles']} triangles, {s['edges']} edges")
    print(f"  Euler characteristic {s['euler_characteristic']}, {s['components']} "
          f"component(s), {s['boundary_loops']} boundary loop(s), area {s['area']:.6g}")
    print(f"  edge length min/mean/max {s['edge_length_min']:.4g} / "
          f"{s['edge_length_mean']:.4g} / {s['edge_length_max']:.4g}")
    print(f"  parts {s['parts']}")
    for kind in ("vertex_sets", "edge_sets", "triangle_sets"):
        sets = s[kind]
        if sets:
            print(f"  {kind.replace('_', ' ')}: "
                  + ", ".join(f"{k} ({v})" for k, v in sets.items()))  # type: ignore[union-attr]
    print(report.format())
    if cfg is not None and report.ok:
        _config_sets(cfg, mesh, args)
    elif cfg is not None:
        print(f"sets with {args.config}: not made (the mesh has errors)")
    return 0 if report.ok else 1


def _config_sets(cfg: object, mesh: object, args: argparse.Namespace) -> None:
    """The sets of ``mesh`` as the configuration makes them: each with its kind and size
    (the configuration's own marked), and a picture of each unless ``--no-pictures``."""
    import numpy as np

    from ..run import configure_mesh

    out = configure_mesh(cfg, mesh)  # type: ignore[arg-type]
    mine = {d.name for d in cfg.sets}  # type: ignore[attr-defined]
    # the run's mesh can differ from the file's (units, offset, refinement, patches)
    print(f"mesh with {args.config}: {out.n_vertices} vertices, {out.n_triangles} "
          f"triangles, parts {sorted(int(p) for p in np.unique(out.part))}")
    print(f"sets with {args.config}:")
    names: list[str] = []
    for kind, sets in (("vertices", out.vertex_sets), ("edges", out.edge_sets),
                       ("triangles", out.triangle_sets)):
        for name, idx in sets.items():
            tag = "  [[set]]" if name in mine else ""
            print(f"  {name}: {len(idx)} {kind}{tag}")
            names.append(name)
    if args.no_pictures:
        return
    from ..pictures import draw_sets

    folder = args.pictures or Path(f"{Path(args.file).stem}_sets")
    paths = draw_sets(out, list(dict.fromkeys(names)), folder,
                      cfg.units.length or "")  # type: ignore[attr-defined]
    print(f"  pictures: {len(paths)} in {folder}/ (set_NAME.png)")
