"""Overrides by dotted key path: `set_dotted` puts a Python value at `plant.speed` in a
scenario's table, as given. Every way in comes here: the command line's --set KEY=VALUE (the
text read as a TOML value, `parse_value`), a study's `set` tables and `pantocosim.run(set=...)`
(Python values, applied as they are). `toml_value` writes a value back as TOML text."""
from __future__ import annotations

import copy
import tomllib
from typing import Any, Iterable, Mapping

# What a scenario's `sets` may be: command-line text ("plant.speed=300", ...) or a mapping of
# dotted keys to Python values ({"plant.speed": 300}).
Sets = Iterable[str] | Mapping[str, Any]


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


def set_dotted(raw: dict, key: str, value: Any) -> str | None:
    """raw[a][b][c] = a copy of `value` for key "a.b.c", tables made on the way; the problem
    (a part of the path that is not a table) or None."""
    *parents, leaf = key.split(".")
    node = raw
    for i, p in enumerate(parents):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            return f"{key}: {'.'.join(parents[:i + 1])} is not a table"
        node = nxt
    node[leaf] = copy.deepcopy(value)
    return None


def set_pairs(sets: Sets) -> tuple[list[tuple[str, Any]], list[str]]:
    """(key, value) pairs of `sets`, in order, and the problems of the ones that are no override:
    text must read KEY=VALUE (the value a TOML value, else a plain string), a key is never empty."""
    if isinstance(sets, Mapping):
        pairs = [(str(k), v) for k, v in sets.items()]
        return [(k, v) for k, v in pairs if k], [f"set {k!r}: an empty key" for k, _ in pairs if not k]
    pairs, problems = [], []
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            problems.append(f"--set {item!r}: expected KEY=VALUE, e.g. --set plant.speed=300")
        else:
            pairs.append((key.strip(), parse_value(value.strip())))
    return pairs, problems


def apply_sets(raw: dict, sets: Sets) -> tuple[list[str], list[str]]:
    """Apply the overrides to `raw` in order; (the keys set, the problems), never raising."""
    pairs, problems = set_pairs(sets)
    prefix = "set" if isinstance(sets, Mapping) else "--set"
    done = []
    for key, value in pairs:
        if (problem := set_dotted(raw, key, value)) is not None:
            problems.append(f"{prefix} {problem}")
        else:
            done.append(key)
    return done, problems
