"""``gelshell mesh --list`` names each device's sets, and the names it prints are the sets
the device really makes (each device generated on a coarse mesh, under a second)."""

from __future__ import annotations

import re

import pytest

from gelshell.cli.mesh import DEVICE_SETS
from gelshell.geometry import DEVICES, generate

COARSE = {"capsule-eighth": {"size": 0.2}, "capsule-quarter": {"size": 0.2},
          "capsule-full": {"size": 0.3}, "capsule-half": {"size": 0.3},
          "matrix": {"size": 0.25}, "heart": {"size": 4.0, "sensor_size": 2.0},
          "biosensor": {"size": 1.0}, "plate": {"size": 0.25},
          "heart-sensor": {"heart_size": 3.0, "sensor_site_size": 0.5, "sensor_size": 0.5,
                           "snap_tol": 0.01}}


def _listed(text: str) -> dict[str, set[str]]:
    """kind ("vertex", "edge", "triangle") -> names the description lists for it."""
    out: dict[str, set[str]] = {"vertex": set(), "edge": set(), "triangle": set()}
    for group in text.split(";"):
        kinds, _, names = group.partition(":")
        for name in re.sub(r"\([^)]*\)", "", names).split(","):
            for kind in kinds.strip().split("+"):
                if kind in out and name.strip():
                    out[kind].add(name.strip())
    return out


def test_every_device_has_a_set_line():
    assert set(DEVICE_SETS) == set(DEVICES)


@pytest.mark.parametrize("name", sorted(COARSE))
def test_listed_sets_are_the_generated_ones(name):
    mesh = generate(name, **COARSE[name])
    have = mesh.set_names()
    listed = _listed(DEVICE_SETS[name])
    for kind, names in listed.items():
        real = set(have[kind])
        if name == "heart-sensor":  # heart/NAME: the heart's own sets, prefixed
            names = names - {"heart/NAME"}
            real = {n for n in real if not n.startswith("heart/") or n == "heart/NAME"}
        pattern = {n.replace("_k", "_") for n in names if n.endswith("_k")}
        plain = {n for n in names if not n.endswith("_k")}
        assert plain <= real, (kind, plain - real)
        rest = {n for n in real - plain if not any(n.startswith(p) for p in pattern)}
        assert not rest, (kind, rest)  # nothing the line does not mention
    if name == "heart-sensor":
        heart = generate("heart", size=4.0, sensor_size=2.0).set_names()
        assert {n[6:] for n in have["vertex"] if n.startswith("heart/")} \
            == set(heart["vertex"])


def test_mesh_list_prints_the_sets(capsys):
    from gelshell.cli import main

    assert main(["mesh", "--list"]) == 0
    out = capsys.readouterr().out
    assert out.count("sets: ") == len(DEVICES)
    assert "sym_x, sym_y, sym_z" in out
