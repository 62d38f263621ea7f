"""Fuzzed mesh files and configurations are refused cleanly: no traceback, no hang, bounded
memory.

Seeded mutations (byte flips, insertions, truncations, repeated chunks, numbers replaced by
huge / negative / non-finite ones, lines dropped or repeated, deep nesting) of small valid
files of every mesh format (.vtu .vtk .msh .inp .stl .obj .ply) and of TOML configurations
are read the way ``gelshell info`` and ``gelshell run`` read them (read_mesh + validate;
load_config). Every input must give a mesh or one of the project's one-line errors
(MeshError, ConfigError) whose message names the file; no other exception, no input
taking more than INPUT_SECONDS, and a peak resident memory of the worker process under
1 GB (resource.getrusage; the worker runs in its own process so that its peak is its own).

The default suite runs a few hundred inputs; the slow test 10,000.
"""

from __future__ import annotations

import json
import os
import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
FORMATS = (".vtu", ".vtk", ".msh", ".inp", ".stl", ".obj", ".ply")
INPUT_SECONDS = 10
PEAK_BYTES = 1 << 30
_NUMBERS = [b"2000000000", b"-1", b"0", b"4294967297", b"99999999999999999999", b"1e308",
            b"-1e308", b"1e154", b"nan", b"inf", b"1.5", b"-2147483648", b"18446744073709551615"]


def _mutate(rng: random.Random, data: bytes) -> bytes:
    """One to three random mutations of ``data``."""
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(8)
        n = len(data)
        i = rng.randrange(n + 1)
        if kind == 0 and n:  # flip bytes
            b = bytearray(data)
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(n)] = rng.randrange(256)
            data = bytes(b)
        elif kind == 1:  # insert random bytes
            data = data[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 16))) \
                + data[i:]
        elif kind == 2:  # truncate
            data = data[:i]
        elif kind == 3 and n:  # repeat a chunk
            j = min(n, i + rng.randint(1, 200))
            data = data[:j] + data[i:j] * rng.randint(1, 50) + data[j:]
        elif kind in (4, 5):  # replace a number by a hostile one
            nums = list(re.finditer(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?", data))
            if nums:
                m = rng.choice(nums)
                data = data[:m.start()] + rng.choice(_NUMBERS) + data[m.end():]
        elif kind == 6:  # drop or repeat a line
            lines = data.split(b"\n")
            k = rng.randrange(len(lines))
            if rng.random() < 0.5:
                del lines[k]
            else:
                lines[k:k] = [lines[k]] * rng.randint(1, 5)
            data = b"\n".join(lines)
        else:  # delete a span
            data = data[:i] + data[i + rng.randint(1, 64):]
    return data


def _seeds(folder: Path) -> dict[str, list[bytes]]:
    """Valid files to mutate: a small meshed rectangle with sets in every format, and TOML
    configurations (the tests' strip and a built-in example)."""
    sys.path[:0] = [str(SRC), str(HERE)]
    from gelshell.examples import example_path
    from gelshell.geometry.simple import rectangle
    from gelshell.io import write_mesh
    from meshes import strip_config

    mesh = rectangle(3, 2, 2.0, 1.0)
    out: dict[str, list[bytes]] = {}
    for ext in FORMATS:
        f = folder / f"seed{ext}"
        write_mesh(f, mesh)
        out[ext] = [f.read_bytes()]
    out[".toml"] = [strip_config(Gc=0.01, x=0.5, steps=4).encode(),
                    example_path("notched-plate").read_bytes()]
    return out


def _inputs(folder: Path, n: int, seed: int) -> list[str]:
    """``n`` fuzzed files in ``folder`` (names: index and extension)."""
    rng = random.Random(seed)
    seeds = _seeds(folder)
    kinds = [*FORMATS, ".toml", ".toml"]
    deep = [b"a = " + b"[" * 5000, b"[geometry]\nparams = " + b"{x = " * 3000,
            b"name = 'x'\n" + b"[a]\n" * 5000]
    paths = []
    for i in range(n):
        ext = kinds[i % len(kinds)]
        if ext == ".toml" and i % 97 == 0:
            data = deep[(i // 97) % len(deep)]
        else:
            data = _mutate(rng, rng.choice(seeds[ext]))
        p = folder / f"in{i:05d}{ext}"
        p.write_bytes(data)
        paths.append(str(p))
    (folder / "strip.vtu").write_bytes(seeds[".vtu"][0])  # the configs' mesh
    return paths


def _worker(paths: list[str]) -> dict[str, object]:
    """Read each input as the CLI would; the failures and the peak memory."""
    import signal

    from gelshell.config import load_config
    from gelshell.io import read_mesh
    from gelshell.mesh import MeshError
    from gelshell.schema import ConfigError
    from gelshell.validate import validate

    class Hang(BaseException):  # not an Exception: no reader may turn it into an error
        pass

    def alarm(*_: object) -> None:
        raise Hang

    signal.signal(signal.SIGALRM, alarm)
    failures = []
    counts = {"ok": 0, "refused": 0}
    for p in paths:
        signal.alarm(INPUT_SECONDS)
        try:
            if p.endswith(".toml"):
                load_config(p)
            else:
                validate(read_mesh(p), raise_on_error=False)
            counts["ok"] += 1
        except (MeshError, ConfigError) as exc:
            msg = str(exc)
            if "\n" in msg or Path(p).name not in msg or "too large to read" in msg:
                failures.append([p, type(exc).__name__, msg[:300]])
            counts["refused"] += 1
        except Hang:
            failures.append([p, "hang", f"more than {INPUT_SECONDS} s"])
        except BaseException as exc:  # noqa: BLE001 - what the test is looking for
            failures.append([p, type(exc).__name__, str(exc)[:300]])
        finally:
            signal.alarm(0)
    return {"failures": failures, "counts": counts, "peak": _peak_bytes()}


def _peak_bytes() -> int:
    """This process's peak resident memory. VmHWM (Linux) belongs to the process's own
    address space, which exec starts anew; ru_maxrss does not: after fork + exec it keeps
    the parent's size (a pytest process that has loaded JAX reads as 2 GB here)."""
    import resource

    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux


def _fuzz(tmp_path: Path, n: int, seed: int) -> dict[str, object]:
    paths = _inputs(tmp_path, n, seed)
    listing = tmp_path / "inputs.json"
    listing.write_text(json.dumps(paths))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), str(HERE)])}
    p = subprocess.run([sys.executable, __file__, str(listing)], env=env, capture_output=True,
                       text=True, timeout=INPUT_SECONDS * n + 120)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _problems(res: dict[str, object], n: int) -> list[str]:
    """What is wrong with a fuzz result of n inputs (empty: all good): a traceback, hang or
    unnamed error; an input neither read nor refused; too few refusals (the mutations do
    break files); peak memory over the bound."""
    out = [f"failures: {res['failures'][:10]}"] if res["failures"] else []  # type: ignore[index]
    counts = res["counts"]
    if counts["ok"] + counts["refused"] != n:  # type: ignore[index]
        out.append(f"{counts} do not add up to {n} inputs")
    if not counts["refused"] > n // 4:  # type: ignore[index]
        out.append(f"only {counts['refused']} of {n} refused")  # type: ignore[index]
    if not res["peak"] < PEAK_BYTES:  # type: ignore[operator]
        out.append(f"peak memory {res['peak'] / 2**20:.0f} MiB")  # type: ignore[operator]
    return out


def test_fuzzed_meshes_and_configs_are_refused_cleanly(tmp_path):
    n = 700
    assert _problems(_fuzz(tmp_path, n, seed=18), n) == []


HOSTILE = {
    # the 104-byte .inp that grew past 3.8 GB
    "generate.inp": (b"*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n3, 0, 1, 0\n*ELEMENT, TYPE=S3\n1, 1, 2, 3\n"
                     b"*NSET, NSET=N, GENERATE\n1, 2000000000, 1\n", "GENERATE"),
    # headers claiming 2e9 nodes (44-60 GiB allocations)
    "nodes.msh": (b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n2000000000\n1 0 0 0\n"
                  b"$EndNodes\n", "2000000000 Nodes"),
    "tag.msh": (b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0 0\n2 1 0 0\n"
                b"2000000000 0 1 0\n$EndNodes\n$Elements\n1\n1 2 0 1 2 2000000000\n"
                b"$EndElements\n", "node tag 2000000000"),
    "points.vtk": (b"# vtk DataFile Version 4.2\nx\nASCII\nDATASET UNSTRUCTURED_GRID\n"
                   b"POINTS 2000000000 double\n0 0 0\n", "2000000000 points"),
    "field.vtk": (b"# vtk DataFile Version 4.2\nx\nBINARY\nDATASET UNSTRUCTURED_GRID\n"
                  b"FIELD FieldData 1\nf 12 4294967297 unsigned_char\n", "field-data"),
    "vertex.ply": (b"ply\nformat ascii 1.0\nelement vertex 2000000000\nproperty float x\n"
                   b"property float y\nproperty float z\nend_header\n0 0 0\n",
                   "2000000000 vertex"),
    "no-end.ply": (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n",
                   "end_header"),  # meshio read on for ever
    "count.stl": (b"\0" * 80 + (2000000000).to_bytes(4, "little") + b"\0" * 50,
                  "2000000000 triangles"),
    "points.vtu": (b'<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid"><UnstructuredGrid>'
                   b'<Piece NumberOfPoints="2000000000" NumberOfCells="1"></Piece>'
                   b"</UnstructuredGrid></VTKFile>\n", "2000000000 points"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_headers_are_refused_before_allocating(tmp_path, name):
    """The issue's inputs: declared counts far beyond the file are one-line errors naming
    the file, before any reader allocates (each of these took GiBs or hung)."""
    from gelshell.io import read_mesh
    from gelshell.mesh import MeshError

    data, what = HOSTILE[name]
    f = tmp_path / name
    f.write_bytes(data)
    with pytest.raises(MeshError) as err:
        read_mesh(f)
    msg = str(err.value)
    assert "\n" not in msg and name in msg and what in msg, msg


def test_non_regular_files_and_huge_coordinates_are_refused(tmp_path):
    """A FIFO and a link to /dev/zero are refused at once (``gelshell info`` hung on them);
    coordinates of 1e154 are "out of range" naming the vertex, not an overflow."""
    from gelshell.geometry.simple import rectangle
    from gelshell.io import read_mesh, write_mesh
    from gelshell.mesh import MeshError
    from gelshell.validate import validate

    os.mkfifo(tmp_path / "pipe.vtu")
    with pytest.raises(MeshError, match="pipe.vtu: is a FIFO"):
        read_mesh(tmp_path / "pipe.vtu")
    os.symlink("/dev/zero", tmp_path / "zero.stl")
    with pytest.raises(MeshError, match="zero.stl: is a character device"):
        read_mesh(tmp_path / "zero.stl")
    mesh = rectangle(2, 1, 1.0, 1.0)
    pts = mesh.points.copy()
    pts[3, 0] = 1e154
    write_mesh(tmp_path / "far.vtu", type(mesh)(pts, mesh.triangles))
    _, report = validate(read_mesh(tmp_path / "far.vtu"), raise_on_error=False)
    assert report.first_error_line().startswith("vertex 3 has coordinates out of range")


@pytest.mark.slow
def test_ten_thousand_fuzzed_inputs(tmp_path):
    n = 10_000
    assert _problems(_fuzz(tmp_path, n, seed=1018), n) == []


if __name__ == "__main__":
    import logging
    import warnings

    logging.disable(logging.CRITICAL)
    warnings.simplefilter("ignore")
    print(json.dumps(_worker(json.loads(Path(sys.argv[1]).read_text()))))
