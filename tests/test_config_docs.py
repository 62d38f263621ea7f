"""docs/config.md matches the schema (issue 19 items 1 and 8): its reference is what
:mod:`gelshell.configref` generates from the schema, every schema key has a row in its
table with its default, and the newcomer path it describes (a gmsh tube with a hole, an
own TOML file) runs: the crack starts at the hole and the run stops at the break."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gelshell.config import REQUIRED, schema_keys, toml_value
from gelshell.configref import BEGIN, END, reference_markdown

DOC = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def _doc() -> str:
    return DOC.read_text()


def test_the_reference_is_the_generated_one():
    """Regenerate with ``python -m gelshell.configref docs/config.md`` when this fails."""
    text = _doc()
    body = text[text.index(BEGIN) + len(BEGIN):text.index(END)]
    assert body.strip() == reference_markdown().strip()


def _rows() -> dict[tuple[str, str], list[str]]:
    """(heading path, key) -> cells of each reference row, read back from the document."""
    text = _doc()
    body = text[text.index(BEGIN):text.index(END)]
    out, h3, h4 = {}, "", ""
    for line in body.splitlines():
        if line.startswith("### "):
            h3, h4 = line[4:], ""
        elif line.startswith("#### "):
            h4 = line[5:]
        elif line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            out[(f"{h3} / {h4}", cells[0].strip("`"))] = cells
    return out


def test_every_schema_key_appears_with_its_default():
    """Independent of the generator: each key of :func:`schema_keys` has a row under its
    table's heading whose default cell is the key's default as TOML."""
    rows = _rows()
    assert len(rows) == len(schema_keys())
    for k in schema_keys():
        group, _, what = k.table.partition(":")
        matches = [cells for (where, key), cells in rows.items()
                   if key == k.key and (not what or f'"{what}"' in where.split(" / ")[1])
                   and (group == "" and where.startswith("Top level")
                        or group and f"[{group.split('.')[0]}" in where.replace("[[", "[")
                        and (group.partition(".")[2] in where or "params" in group))]
        assert matches, (k.table, k.key)
        default = matches[0][2]
        if k.default == REQUIRED:
            assert default == "required", k
        elif k.default not in (None, {}, ()):
            assert default == f"`{toml_value(k.default)}`", k


def _blocks() -> tuple[str, str]:
    text = _doc()
    part = text[text.index("### A first device"):text.index("## Reference")]
    py = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    toml = re.search(r"```toml\n(.*?)```", part, re.S).group(1)
    return py, toml


def _newcomer(tmp_path: Path, fine: bool = False):
    from gelshell.config import load_config
    from gelshell.run import run_config

    py, toml = _blocks()
    if fine:
        py = re.sub(r"SIZE, HOLE_SIZE = .*", "SIZE, HOLE_SIZE = 0.3, 0.06", py)
        toml = re.sub(r"(?m)^l = .*", "l = 0.12", toml)
    (tmp_path / "make_tube.py").write_text(py)
    (tmp_path / "tube.toml").write_text(toml)
    subprocess.run([sys.executable, "make_tube.py"], cwd=tmp_path, check=True, timeout=120)
    # started elsewhere: the mesh path is relative to the TOML file
    cfg = load_config(tmp_path / "tube.toml")
    summary = run_config(cfg, tmp_path / "results", quiet=True, pictures=False)
    return cfg, summary


def _newcomer_outcome(cfg, summary) -> dict:
    """What the tube tests check of a newcomer run: its status and reason, the
    initiation point (None: no initiation) and its distance from the hole's rim (hole
    radius 0.3 around (1, 0, 2) on the x = 1 side), the part's l, the steps from the
    initiation to the last row, and the last row's load factor."""
    import csv

    ini = summary.initiation
    rows = list(csv.DictReader(open(summary.folder / "history.csv")))
    x = None if ini is None else np.array(ini["point"])
    return {"status": summary.status, "reason": summary.reason, "point": x,
            "rim": None if x is None else abs(np.hypot(x[1], x[2] - 2.0) - 0.3),
            "l": cfg.parts[0].l,
            "after": None if ini is None else int(rows[-1]["step"]) - ini["step"],
            "lam": float(rows[-1]["lam"])}


@pytest.mark.parametrize("fine", [pytest.param(False, id="coarse"),
                                  pytest.param(True, id="fine", marks=pytest.mark.slow)])
def test_newcomer_path_tube_with_a_hole(tmp_path, fine):
    """The guide's first device run as a newcomer would (the default suite's at the
    guide's mesh, the slow one finer): it breaks from a crack at the hole's side."""
    cfg, summary = _newcomer(tmp_path, fine=fine)
    out = _newcomer_outcome(cfg, summary)
    assert out["status"] == "broken", out["reason"]
    x = out["point"]
    assert x is not None
    # on the hole's rim, within l
    assert x[0] > 0.8 and out["rim"] < out["l"]
    # at the side of the hole (Kirsch: the stress peaks where the rim runs along the load)
    assert abs(x[1]) > 0.2
    # the run stops at the break, within a few increments of the initiation
    assert out["after"] <= 3
    assert out["lam"] < 0.5 * cfg.solver.lam_end


def _examples() -> list[str]:
    from gelshell.examples import example_names

    return example_names()


@pytest.mark.parametrize("name", _examples())
def test_examples_show_explains_every_key(name, capsys):
    """``gelshell examples --show NAME``: every key line carries a comment, and the
    printed text is still the example's configuration (the same TOML)."""
    import tomllib

    from gelshell.cli import main
    from gelshell.examples import example_path

    assert main(["examples", "--show", name]) == 0
    out = capsys.readouterr().out
    assert tomllib.loads(out) == tomllib.loads(example_path(name).read_text())
    keys = [ln for ln in out.splitlines() if re.match(r"\s*[A-Za-z_]\w*\s*=", ln)]
    assert keys and all("#" in ln for ln in keys), [ln for ln in keys if "#" not in ln]
    params = tomllib.loads(out)["geometry"].get("params", {})
    assert all(f"#   params.{k}: " in out for k in params)
