"""Paths in a study file mean what they say from the study file's folder, wherever the study
is run from: a controller 'ctl.py:Class' or 'fmu:ctl.fmu', a model or catenary file 'fit.toml'
named in the study file (its cases and its own scenario sections) become absolute. (A plain
scenario file's paths are the working directory's, as for `plant-server run`.)"""
from __future__ import annotations

from pathlib import Path

# (section, key) of the scenario keys that may hold a path; standby entries are handled apart.
PATH_KEYS = (("controller", "name"), ("run", "fallback"), ("plant", "model"), ("plant", "catenary"))


def resolve(value, folder: Path):
    """`value` with a relative file path in it made absolute against `folder`; anything else as is."""
    if not isinstance(value, str):
        return value
    if value.startswith("fmu:"):
        return "fmu:" + _absolute(value.removeprefix("fmu:"), folder)
    target, sep, cls = value.rpartition(":")
    if sep and (target.endswith(".py") or "/" in target):
        return f"{_absolute(target, folder)}:{cls}"
    if value.endswith(".toml"):
        return _absolute(value, folder)
    return value


def resolve_sections(raw: dict, folder: Path) -> None:
    """In place: every path-holding key of a scenario dict written in a study file."""
    for section, key in PATH_KEYS:
        table = raw.get(section)
        if isinstance(table, dict) and key in table:
            table[key] = resolve(table[key], folder)
    for entry in raw.get("standby", []) if isinstance(raw.get("standby"), list) else []:
        if isinstance(entry, dict) and "controller" in entry:
            entry["controller"] = resolve(entry["controller"], folder)


def _absolute(p: str, folder: Path) -> str:
    return p if Path(p).is_absolute() else str((folder / p).resolve())
