"""--set KEY=VALUE: a dotted path into a scenario's table and a TOML value, and back."""
from __future__ import annotations

import tomllib
from typing import Any


def parse_value(text: str) -> Any:
    """A TOML value if it parses as one (300, 2.5, true, [1, 2], "x"), else the plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def toml_value(v) -> str:
    """The inverse of parse_value: a Python value as TOML value text (for --set and files)."""
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return repr(float(v)) if isinstance(v, float) else repr(v)


def apply_sets(raw: dict, sets: list[str]) -> list[str]:
    """Apply KEY=VALUE overrides by dotted path; returns problems instead of raising."""
    problems = []
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep or not key:
            problems.append(f"--set {item!r}: expected KEY=VALUE, e.g. --set plant.speed=300")
            continue
        *parents, leaf = key.strip().split(".")
        node = raw
        for i, p in enumerate(parents):
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                problems.append(f"--set {key}: {'.'.join(parents[:i + 1])} is not a table")
                break
            node = nxt
        else:
            node[leaf] = parse_value(value.strip())
    return problems
