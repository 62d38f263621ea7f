"""The docs name what the code has (issue 19 item 8): every built-in device, every
verification case, every example configuration and every sub-command is named in the
README (and the seed devices in docs/seed_devices.md); the README says how long the
default test suite takes; every picture the docs show exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    nxt = text.find("\n## ", start + len(heading))
    return text[start:nxt if nxt > 0 else None]


def test_every_device_is_in_the_readme_device_list():
    from gelshell.geometry import DEVICES

    listing = README[README.index("Built-in devices"):]
    listing = listing[:listing.index("\n\n")]
    missing = [d for d in DEVICES if f"`{d}`" not in listing]
    assert not missing, f"README's device list lacks {missing}"


def test_every_verification_case_is_in_the_readme_table():
    from gelshell.verify import CASES

    table = _section(README, "## Verification")
    rows = {ln.split("|")[1].strip().split(" ")[0] for ln in table.splitlines()
            if ln.startswith("| ") and not ln.startswith("| case")}
    missing = [c for c in CASES if c not in rows]
    assert not missing, f"README's verification table lacks {missing}"


def test_every_example_and_command_is_named():
    from gelshell.cli import SUBCOMMANDS
    from gelshell.examples import example_names

    seed = (ROOT / "docs" / "seed_devices.md").read_text()
    for name in example_names():
        stem = re.sub(r"-gc[\d.]+$", "", name)
        assert f"`gelshell run {name}`" in README or (stem in README and name in
                                                       README + seed), name
    for cmd in SUBCOMMANDS:
        assert f"`gelshell {cmd}" in README, cmd


def test_the_readme_says_how_long_the_default_suite_takes():
    m = re.search(r"default suite[^.]*?(\d+) tests in (\d+)(?:-(\d+))? s", README)
    assert m, "README: the default suite's size and time"
    assert int(m.group(3) or m.group(2)) <= 300  # issue 19's target: at most 5 minutes idle


def test_ci_runs_the_readme_test_command():
    """.ci/run ends with exactly the README's test command (after its install)."""
    command = re.search(r'pip install "\.\[test\]" && (python -m pytest[^\n`]*)', README)
    assert command, "README: the test command"
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    assert lines[-1] == command.group(1).strip()


@pytest.mark.parametrize("doc", ["README.md", "docs/config.md", "docs/seed_devices.md"])
def test_every_picture_a_doc_shows_exists(doc):
    text = (ROOT / doc).read_text()
    for path in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text):
        assert (ROOT / doc).parent.joinpath(path).resolve().is_file(), (doc, path)
