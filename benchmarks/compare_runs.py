"""Compare the history.csv of two results folders, column by column.

    python benchmarks/compare_runs.py BEFORE_DIR AFTER_DIR [--rtol 1e-9]

For a change that must not change behaviour (a restructuring, a faster kernel that should
give the same numbers): run the same configuration with the old and the new code into two
folders (``gelshell run NAME --out DIR``) and compare. Every column but ``wall`` is
compared to ``rtol`` relative (``residual`` and ``dp`` relative to max(|value|, 1e-12));
text columns must be equal. Prints one line per mismatch (at most 15), then a verdict:
SAME or DIFFERENT, with the worst relative difference. Exit status 1 when different.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def _rows(folder: str) -> list[dict[str, str]]:
    with open(Path(folder) / "history.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def compare(a: list[dict[str, str]], b: list[dict[str, str]], rtol: float
            ) -> tuple[list[str], float]:
    """(mismatch messages, worst relative difference) of two histories."""
    bad: list[str] = []
    if len(a) != len(b):
        bad.append(f"row count differs: {len(a)} vs {len(b)}")
    if a and b and set(a[0]) != set(b[0]):
        bad.append(f"columns differ: {sorted(set(a[0]) ^ set(b[0]))}")
    worst = 0.0
    for i, (ra, rb) in enumerate(zip(a, b)):
        for key, x in ra.items():
            if key == "wall" or key not in rb:
                continue
            y = rb[key]
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                if x != y:
                    bad.append(f"row {i} {key}: {x!r} vs {y!r}")
                continue
            if math.isnan(fx) and math.isnan(fy):
                continue
            floor = 1e-12 if key in ("residual", "dp") else 1e-300
            err = abs(fx - fy) / max(abs(fx), abs(fy), floor)
            worst = max(worst, err)
            if not err <= rtol:
                bad.append(f"row {i} {key}: {x} vs {y} (relative {err:.2e})")
    return bad, worst


def main() -> None:
    ap = argparse.ArgumentParser(description="compare two runs' history.csv")
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rtol", type=float, default=1e-9)
    args = ap.parse_args()
    a, b = _rows(args.before), _rows(args.after)
    bad, worst = compare(a, b, args.rtol)
    for line in bad[:15]:
        print(line)
    verdict = "DIFFERENT" if bad else "SAME"
    print(f"{verdict}: {len(a)} / {len(b)} rows, worst relative difference {worst:.2e}, "
          f"{len(bad)} mismatches")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
