"""``gelshell calibrate``: Gc for a chosen l from a uniaxial tensile test of a gel strip."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("calibrate", help="Gc from a tensile test (homogeneous split model)",
                       description="Infer Gc for the length scale l from a uniaxial "
                                   "tensile test: the measured fracture stretch (stretch at "
                                   "peak nominal stress) and/or peak stress, or a whole "
                                   "curve, through the homogeneous solution of the split "
                                   "neo-Hookean phase-field model (docs/tuning.md).")
    p.add_argument("--l", type=float, required=True, help="phase-field length scale")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--stretch", type=float, help="measured stretch at peak stress")
    src.add_argument("--curve", type=Path, metavar="CSV",
                     help="tensile curve: columns stretch|strain|displacement and "
                          "stress|force (header row)")
    src.add_argument("--stress", type=float, help="measured peak nominal stress alone")
    p.add_argument("--peak-stress", type=float, default=None,
                   help="with --stretch: the measured peak nominal stress too (reported "
                        "as misfit, or used with --by stress)")
    p.add_argument("--by", choices=("stretch", "stress"), default=None,
                   help="condition to invert (default: stretch when known)")
    p.add_argument("--mu", type=float, help="shear modulus (default: fitted to the curve)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--chi", type=float, help="Lame constant chi (needs --mu)")
    g.add_argument("--chi-over-mu", type=float, default=None,
                   help="chi / mu (default 2.17, the seed's)")
    p.add_argument("--K", type=float, default=1e-3, help="residual stiffness (default 1e-3)")
    p.add_argument("--length", type=float, help="gauge length (displacement column)")
    p.add_argument("--area", type=float, help="cross-section area (force column)")
    p.add_argument("--slope-fraction", type=float, default=0.25,
                   help="fit mu to the curve points below this fraction of the peak")
    p.add_argument("--confirm", action="store_true",
                   help="confirm by a 4 x 1 element strip simulation")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from ..calibrate import calibrate_gc, confirm_with_strip, read_curve

    kw = dict(mu=args.mu, chi=args.chi, chi_over_mu=args.chi_over_mu, K=args.K, by=args.by,
              slope_fraction=args.slope_fraction)
    if args.curve is not None:
        cal = calibrate_gc(args.l, curve=read_curve(args.curve, args.length, args.area), **kw)
    else:
        cal = calibrate_gc(args.l, stretch=args.stretch,
                           stress=args.stress if args.stress is not None else args.peak_stress,
                           **kw)
    if args.confirm:
        cal = dataclasses.replace(cal, strip=confirm_with_strip(cal))
    if args.json:
        from ..results import to_json

        print(to_json(cal.to_dict()), end="")  # strict JSON: NaN and inf as null
        return 0
    print(f"Gc = {cal.Gc:.6g}   (l = {cal.l:g}, by {cal.by}; "
          f"beta = Gc / (4 l (1 - K) mu) = {cal.beta:.6g})")
    print(f"  mu = {cal.mu:.6g} ({cal.mu_source}), chi = {cal.chi:.6g}, K = {cal.K:g}, "
          f"E = {cal.young_modulus:.6g}")
    ms = "-" if cal.measured_stretch is None else f"{cal.measured_stretch:.6g}"
    mp = "-" if cal.measured_stress is None else f"{cal.measured_stress:.6g}"
    print(f"  model:    stretch at peak {cal.stretch_at_peak:.6g}, peak stress "
          f"{cal.peak_stress:.6g}")
    print(f"  measured: stretch at peak {ms}, peak stress {mp}")
    if cal.misfit is not None:
        what = "peak stress" if cal.by == "stretch" else "peak strain"
        print(f"  misfit of the {what} not used: {100 * cal.misfit:+.2f} %")
    if cal.strip is not None:
        s = cal.strip
        print(f"  strip simulation ({s.steps} steps, {s.wall:.1f} s): stress "
              f"{s.stress_simulated:.6g} at stretch {s.stretch:.6g} vs model "
              f"{s.stress_model:.6g} ({100 * s.error:.2e} %)")
    return 0
