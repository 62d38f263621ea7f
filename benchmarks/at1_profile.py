"""The broken-line profiles of AT2 and AT1 beside their closed forms (docs/img/
phasefield-profiles.png, docs/phasefield.md section 6.6): p across a fully broken vertex
column of the jittered strip of ``gelshell verify phasefield-profile``, h = l/4."""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gelshell.phasefield import PhaseField  # noqa: E402
from gelshell.verify.fracture_cases import _strip, at1_profile  # noqa: E402


def main(out: str = "docs/img/phasefield-profiles.png") -> None:
    l = 0.1
    mesh = _strip(l / 4, 20 * l, 0.5, 0.25, 7)
    x = mesh.points[:, 0]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    xs = np.linspace(-8 * l, 8 * l, 801)
    for model, ref, colour in (("AT2", 1 - np.exp(-np.abs(xs) / (2 * l)), "C0"),
                               ("AT1", at1_profile(xs, l), "C3")):
        pf = PhaseField(mesh, 1.3, l, 1e-3, 0.05, precrack=mesh.vertex_sets["crack"],
                        model=model)
        p = pf.solve(np.zeros(mesh.n_vertices))
        sel = np.abs(x) < 8 * l
        ax.plot(x[sel] / l, p[sel], ".", ms=2.5, color=colour, label=f"{model}, vertices")
        ax.plot(xs / l, ref, "-", lw=1, color=colour, label=f"{model}, closed form")
    ax.axvline(4, color="0.6", lw=0.8, ls=":")
    ax.axvline(-4, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("x / l  (AT1 support edge D = 4 l dotted)")
    ax.set_ylabel("p")
    ax.set_title("fully broken line, jittered mesh h = l/4, the same l")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:])
