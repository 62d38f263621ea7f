"""Checks shared by everything that reads a configuration table (config, BCs, loads,
materials): one-line :class:`ConfigError` messages naming the dotted path, the bad value and
what is allowed, e.g. ``parts[1].thickness = -0.1: must be > 0``.

Low level on purpose (no gelshell imports), so that every class that owns its TOML keys can
validate them here without importing :mod:`gelshell.config`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["ConfigError", "config_relative"]


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the field and the value."""


# --------------------------------------------------------------------------- checks
def _fmt(v: Any) -> str:
    return repr(v) if isinstance(v, str) else str(v)


def _num(path: str, v: Any, *, gt: float | None = None, ge: float | None = None,
         lt: float | None = None, le: float | None = None, integer: bool = False) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{path} = {_fmt(v)}: must be {kind}")
    if integer and not float(v).is_integer():
        raise ConfigError(f"{path} = {_fmt(v)}: must be an integer")
    if v != v or v in (float("inf"), float("-inf")):
        raise ConfigError(f"{path} = {_fmt(v)}: must be finite")
    for bound, ok, word in ((gt, lambda b: v > b, ">"), (ge, lambda b: v >= b, ">="),
                            (lt, lambda b: v < b, "<"), (le, lambda b: v <= b, "<=")):
        if bound is not None and not ok(bound):
            raise ConfigError(f"{path} = {_fmt(v)}: must be {word} {bound}")
    return int(v) if integer else float(v)


def _str(path: str, v: Any, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{path} = {_fmt(v)}: must be a non-empty string")
    if choices is not None and v not in choices:
        raise ConfigError(f"{path} = {_fmt(v)}: must be one of {', '.join(choices)}")
    return v


def _vec3(path: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise ConfigError(f"{path} = {_fmt(v)}: must be a list of 3 numbers")
    return tuple(_num(f"{path}[{i}]", x) for i, x in enumerate(v))  # type: ignore[return-value]


def _table(path: str, v: Any) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ConfigError(f"{path}: must be a table, got {_fmt(v)}")
    return v


def _keys(path: str, table: Mapping[str, Any], allowed: set[str],
          required: set[str] = frozenset()) -> None:  # type: ignore[assignment]
    unknown = sorted(set(table) - allowed)
    if unknown:
        where = f"in [{path}]" if path else "at the top level"
        raise ConfigError(f"unknown key {unknown[0]!r} {where}; allowed: "
                          f"{', '.join(sorted(allowed))}")
    missing = sorted(required - set(table))
    if missing:
        where = f"[{path}]" if path else "the configuration"
        raise ConfigError(f"{where} needs {missing[0]!r}")


def _unique_names(key: str, names: Sequence[str]) -> None:
    """ConfigError naming ``key[i].name`` for the first name given twice in a list of
    tables ([[set]], [[patch]], [[obstacle]]: each names what the others refer to)."""
    for i, n in enumerate(names):
        if n in names[:i]:
            raise ConfigError(f"{key}[{i}].name = {n!r}: given twice")


# --------------------------------------------------------------------------- file names
def config_relative(name: str, folder: str | Path) -> str:
    """The file ``name`` of a configuration in ``folder``: an absolute name as given, a
    relative one relative to ``folder`` (the configuration file's), made absolute. Why one
    rule for every file a configuration names ([geometry] file, [[patch]] file, a field
    BC's files): the run's manifest records the configuration, and a copy of it read from
    another folder must still name the same files."""
    if Path(name).is_absolute():
        return name
    return str(Path(folder).resolve() / name)
