"""gelshell.tune on a cheap model whose threshold is known semi-analytically.

The model: a homogeneous strip (4 x 1 elements, length 2) pulled in x. On the rising
branch of the stress-stretch curve the strip stays exactly homogeneous (tests/
test_fracture.py), and its uniform phase field is p = 1 / (1 + 4 l (1 - K) H / Gc) with
H = W+(lambda; g(p)). With initiation defined as p < thr, the crack initiates exactly at
the stretch lambda* where p reaches thr, i.e. for

    Gc* = 4 l (1 - K) W+(lambda*; g(thr)) thr / (1 - thr)

(W+ with the lateral and thickness stretches at the degradation g(thr)). Larger Gc
initiates later. The threshold thr = 0.9 keeps lambda* before the stress peak (p = 0.76
there): past the peak the uniform state is unstable and localises (measured: p jumps
from 0.46 to 0.05 in one step at Gc = 0.01), so the homogeneous reference would not hold.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy.optimize import brentq

from gelshell.cli import main
from gelshell.io import write_mesh
from gelshell.materials import uniaxial_tension_hydrogel
from gelshell.recipe import read_recipe
from gelshell.tune import Target, tune
from gelshell.geometry.simple import rectangle

from meshes import strip_config

THR, L_PF, K, LENGTH = 0.9, 0.1, 1e-3, 2.0

CONFIG = strip_config(Gc=0.03, x=1.0, steps=4,
                      tail="[phasefield]\ncrack_threshold = 0.9\n"
                           "[output]\npictures = false\nvtu = false\n")


def gc_star(stretch: float, mu: float = 1.0, chi: float = 2.17) -> float:
    """The Gc whose homogeneous strip reaches p = THR exactly at ``stretch``."""
    g = (1 - K) * THR ** 2 + K
    W = uniaxial_tension_hydrogel(stretch, g, np.array([mu, chi, K]))["Wplus"]
    return 4 * L_PF * (1 - K) * W * THR / (1 - THR)


@pytest.fixture()
def strip(tmp_path):
    write_mesh(tmp_path / "strip.vtu", rectangle(4, 1, LENGTH, 0.5))
    p = tmp_path / "strip.toml"
    p.write_text(CONFIG)
    return p


def test_initiate_at_displacement_finds_known_gc(strip, tmp_path) -> None:
    lam_star = 1.05
    ref = gc_star(lam_star)
    rtol = 2e-3
    res = tune(strip, Target("initiate", displacement=(lam_star - 1) * LENGTH),
               tmp_path / "t1", rtol=rtol)
    assert res.converged, res.reason
    assert res.lam == pytest.approx(0.1)
    assert res.lo < ref < res.hi  # the known threshold is inside the final bracket
    assert res.hi / res.lo - 1 <= rtol
    assert abs(res.value / ref - 1) <= rtol
    assert res.survives_above and res.monotone
    # every evaluation is reported, in the table and in its own folder
    rows = list(csv.DictReader(open(tmp_path / "t1" / "evaluations.csv")))
    assert len(rows) == len(res.evaluations) >= 5
    for e, r in zip(res.evaluations, rows):
        assert float(r["Gc"]) == e.value
        assert r["survived"] == ("yes" if e.value > ref else "no")
        assert (tmp_path / "t1" / e.folder.split("/")[-1] / "manifest.json").exists()
        if not e.survived:  # initiation happened by the target, at most at it
            assert e.initiation_lam <= res.lam * (1 + 1e-12)
    summary = json.loads((tmp_path / "t1" / "tune.json").read_text())
    assert summary["value"] == pytest.approx(res.value)


def test_survive_load_level_with_bracket(strip, tmp_path) -> None:
    """(a) with a given bracket: the smallest surviving Gc, the conservative end."""
    lam_star = 1.03
    ref = gc_star(lam_star)
    res = tune(strip, Target("survive", lam=(lam_star - 1) * LENGTH), tmp_path / "t2",
               bracket=(0.3 * ref, 3 * ref), rtol=0.01)
    assert res.converged, res.reason
    assert res.lo < ref < res.hi and res.value == res.hi
    assert [e.survived for e in res.evaluations[:2]] == [False, True]
    assert "smallest Gc that survives" in res.reason


def test_recipe_water_fraction_threshold(strip, tmp_path) -> None:
    """The water fraction through a recipe table (mu, chi and Gc all change); the known
    threshold solves Gc(w) = Gc*(mu(w), chi(w)) with the same interpolant."""
    table = tmp_path / "recipe.csv"
    table.write_text("water,mu,chi,Gc\n0.70,1.2,2.604,0.020\n0.80,1.0,2.17,0.012\n"
                     "0.90,0.8,1.736,0.004\n")
    rec = read_recipe(table)
    lam_star = 1.05

    def f(w: float) -> float:
        v = rec(water=w)
        return v["Gc"] - gc_star(lam_star, v["mu"], v["chi"])

    w_ref = brentq(f, 0.7, 0.9, xtol=1e-12)
    res = tune(strip, Target("survive", displacement=(lam_star - 1) * LENGTH),
               tmp_path / "t3", parameter="water", recipe=rec, atol=0.004)
    assert res.converged, res.reason
    assert not res.survives_above  # more water: weaker gel, the dry end survives
    assert res.lo < w_ref < res.hi and res.hi - res.lo <= 0.004
    assert res.value == res.lo and "largest water that survives" in res.reason
    # outside the table: no extrapolation, the error names the range
    with pytest.raises(ValueError, match="outside the data"):
        tune(strip, Target("survive", lam=0.1), tmp_path / "t4", parameter="water",
             recipe=rec, bracket=(0.6, 0.9))


def test_target_checks() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        Target("survive")
    with pytest.raises(ValueError, match="kind"):
        Target("explode", lam=1.0)
    with pytest.raises(ValueError, match="only applies"):
        Target("initiate", lam=1.0, criterion="broken")


def test_cli_tune(strip, tmp_path, capsys) -> None:
    ref = gc_star(1.05)
    rc = main(["tune", str(strip), "--target", "initiate", "--displacement", "0.1",
               "--bracket", str(0.5 * ref), str(2 * ref), "--rtol", "0.05",
               "--out", str(tmp_path / "t5")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "answer: Gc at which the crack initiates" in out
    assert "survived" in out.splitlines()[0]
    value = float(out.split("initiates at the target: ")[1].split()[0])
    assert abs(value / ref - 1) < 0.05
