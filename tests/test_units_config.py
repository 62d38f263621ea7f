"""[units] and geometry.unit (docs/config.md#units): the same run written in mm and in m
(the mesh file in mm both times) gives the same results, scaled, to round-off; the results
say their units; lengths that differ by orders of magnitude are a warning naming them."""

from __future__ import annotations

import csv
import json
import logging

import numpy as np
import pytest

from gelshell.config import ConfigError, load_config, parse_config
from gelshell.run import run_config

from meshes import strip_config, write_strip


def _in_metres(text: str) -> str:
    """The strip's configuration (lengths in mm) with every length in m instead: t, l,
    the displacement; Gc (stress x length) by 1e-3; the mesh stays in mm."""
    out = (text.replace("thickness = 0.05", "thickness = 5e-05")
           .replace("l = 0.1", "l = 1e-04").replace("Gc = 0.003", "Gc = 3e-06")
           .replace("x = 0.8", "x = 8e-04").replace("x = 0.1", "x = 1e-04")
           .replace('file = "strip.vtu"', 'file = "strip.vtu"\nunit = "mm"'))
    return out.replace("[units]\nlength = \"mm\"", "[units]\nlength = \"m\"")


def _history(folder):
    with open(folder / "history.csv") as fh:
        return list(csv.DictReader(fh))


def _runs_in_mm_and_m(tmp_path, x: float, steps: int):
    """The strip pulled by x mm in ``steps`` steps, written in mm and in m: (mm config,
    m config, run summaries (mm, m), histories (mm, m), the m run's manifest units)."""
    tail = '[units]\nlength = "mm"\nstress = "kPa"\n[output]\npictures = false\nvtu = false\n'
    mm = strip_config(Gc=0.003, x=x, steps=steps, tail=tail)
    m = _in_metres(mm)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    ra = run_config(load_config(write_strip(tmp_path / "a", mm)), tmp_path / "a" / "out",
                    quiet=True)
    rb = run_config(load_config(write_strip(tmp_path / "b", m)), tmp_path / "b" / "out",
                    quiet=True)
    ha, hb = _history(tmp_path / "a" / "out"), _history(tmp_path / "b" / "out")
    units = json.loads((tmp_path / "b" / "out" / "manifest.json").read_text())["units"]
    return m, (ra, rb), (ha, hb), units


#: history columns and their scale from mm to m: lengths 1e-3, forces 1e-6 (kPa*m^2
#: against kPa*mm^2), energies 1e-9, the load factor and the phase field equal
SCALES = (("lam", 1.0), ("displacement", 1e-3), ("force", 1e-6), ("strain_energy", 1e-9),
          ("crack_energy", 1e-9), ("min_p", 1.0))
M_UNITS = {"length": "m", "stress": "kPa", "force": "kPa*m^2", "energy": "kPa*m^3",
           "Gc": "kPa*m"}


def _unscaled(ha, hb) -> list[str]:
    """The columns of SCALES where the m history is not the mm one scaled (rtol 1e-7)."""
    out = []
    for col, scale in SCALES:
        a = np.array([float(r[col]) for r in ha])
        b = np.array([float(r[col]) for r in hb])
        if not np.allclose(b, scale * a, rtol=1e-7, atol=1e-12 * scale * np.abs(a).max()):
            out.append(col)
    return out


@pytest.mark.parametrize("lam_end, steps, rows", [
    pytest.param(0.1, 1, 2, id="one-step"),  # before the crack (the default suite's version)
    pytest.param(0.8, 2, 3, id="cracking", marks=pytest.mark.slow),  # the phase field too
])
def test_the_same_run_in_mm_and_in_m(tmp_path, lam_end, steps, rows):
    """The run in mm and in m: one step before the crack (default suite), or two steps to
    the crack (slow: the phase field's solution scales too)."""
    m, (ra, rb), (ha, hb), units = _runs_in_mm_and_m(tmp_path, lam_end, steps)
    assert m.count("e-0") == 4 and 'length = "m"' in m
    assert ra.status == rb.status
    assert len(ha) == len(hb) >= rows
    assert _unscaled(ha, hb) == []
    assert units == M_UNITS


def test_the_pictures_and_the_progress_name_the_units():
    from gelshell.pictures import _curve
    from gelshell.run import Progress

    units = {"length": "mm", "stress": "kPa", "force": "kPa*mm^2", "energy": "kPa*mm^3",
             "Gc": "kPa*mm"}
    rows = [{"displacement": "0", "force": "0"}, {"displacement": "1", "force": "2"}]
    mon = {"set": "right", "direction": [1, 0, 0]}
    assert _curve(rows, mon, units)[2:] == ("displacement u_x of right [mm]",
                                            "force F_x on right [kPa*mm^2]")
    assert _curve(rows, mon)[3] == "force F_x on right [mu x length^2]"  # no [units]
    head = Progress(1.0, monitor=mon, units=units).header_lines()[0]
    assert "(1, 0, 0) [mm]; force: its reaction along (1, 0, 0) [kPa*mm^2]" in head


def test_unit_errors_and_the_scale_warning(tmp_path, caplog):
    raw = {"geometry": {"file": "strip.vtu", "unit": "mm"}, "parts": [{"thickness": 0.05}]}
    with pytest.raises(ConfigError, match=r"geometry\.unit = 'mm': give \[units\] length"):
        parse_config(raw)
    with pytest.raises(ConfigError, match=r"geometry\.unit = 'inch': must be one of"):
        parse_config({**raw, "geometry": {"file": "x.vtu", "unit": "inch"}})
    with pytest.raises(ConfigError, match=r"geometry\.unit: only for a mesh file"):
        parse_config({**raw, "geometry": {"device": "plate", "unit": "mm"}})
    # a thickness in mm on a mesh converted to m: 50 mm on a 2 mm strip
    from gelshell.run import build_mesh

    write_strip(tmp_path, "")
    cfg = parse_config({"geometry": {"file": str(tmp_path / "strip.vtu"), "unit": "mm"},
                        "units": {"length": "m"},
                        "parts": [{"thickness": 0.05, "Gc": 1.0, "l": 1.0}]})
    with caplog.at_level(logging.WARNING, logger="gelshell.run"):
        mesh = build_mesh(cfg)
    assert mesh.points[:, 0].max() == pytest.approx(2e-3)
    text = caplog.text
    assert "parts[0].thickness = 0.05 m but the mesh is 0.002062 m across" in text
    assert "parts[0].l = 1 m but the mean edge length is 0.0005487 m" in text
