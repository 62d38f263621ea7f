"""The package's public names (gelshell/__init__.py) and the example script of
docs/scripting.md: the script uses nothing else, and it runs."""

from __future__ import annotations

import ast
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

import gelshell

SCRIPT = Path(__file__).parents[1] / "docs" / "examples" / "notched_plate.py"


def test_every_exported_name_resolves():
    for name in gelshell.__all__:
        assert getattr(gelshell, name) is not None, name


def test_import_loads_nothing_heavy():
    code = ("import sys, gelshell; heavy = [m for m in ('jax', 'gmsh', 'meshio', 'scipy') "
            "if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == ""


def test_unknown_name_is_an_attribute_error():
    try:
        gelshell.NoSuchThing  # noqa: B018
    except AttributeError as exc:
        assert "NoSuchThing" in str(exc)
    else:
        raise AssertionError("no AttributeError")


def test_example_script_uses_only_the_public_names():
    tree = ast.parse(SCRIPT.read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                for a in n.names}
    assert imported <= {"annotations", "argparse", "gelshell"}, imported
    used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name) and n.value.id == "gs"}
    assert used and used <= set(gelshell.__all__), used - set(gelshell.__all__)


def test_example_script_runs_and_its_small_strain_response_is_linear(capsys):
    """A small travel (strain ~ 0.3 %) on a coarse mesh: no crack, and the force grows in
    proportion to the load factor (linear elasticity; the small-strain neo-Hookean and the
    AT2 damage at this load change the secant stiffness by far less than 1 %)."""
    ns = runpy.run_path(str(SCRIPT))
    res = ns["main"](["--size", "0.2", "--steps", "2", "--travel", "0.003"])
    assert res.completed and res.initiation is None
    lam, force = res.column("lam")[1:], res.column("force")[1:]
    assert len(lam) >= 2 and np.all(force > 0)
    secant = force / lam
    np.testing.assert_allclose(secant, secant[0], rtol=5e-3)
    assert "peak force" in capsys.readouterr().out
