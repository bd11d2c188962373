"""Small typed accessors for a TOML tree that collect problems instead of raising.

Every accessor returns a usable default when the value is wrong, so one pass over a
scenario finds all of its problems, each reported with its dotted key path.
"""
from __future__ import annotations

import datetime
import difflib
from pathlib import PurePath, PureWindowsPath
from typing import Any


def _kind(v: Any) -> str:
    if isinstance(v, (datetime.date, datetime.time)):
        return "a TOML date/time"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def _suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class Entry:
    """Accessors for one table at `path`; unknown keys are reported on creation."""

    def __init__(self, path: str, table: dict, allowed, problems: list[str]):
        self.path, self.t, self.problems = path, table, problems
        for key in table:
            if key not in allowed:
                problems.append(f"{self.key_path(key)}: unknown key{_suggest(key, allowed)}; "
                                f"allowed here: {', '.join(allowed)}")

    def key_path(self, key: str) -> str:
        """`key` in this table as the dotted path a message names (`run.dt`)."""
        return f"{self.path}.{key}" if self.path else key

    def _bad(self, key, v, want) -> None:
        self.problems.append(f"{self.key_path(key)}: expected {want}, got {_kind(v)} {v!r}")

    def number(self, key, default, *, lo=None, hi=None, lo_open=False, unit=""):
        if key not in self.t:
            return default
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self._bad(key, v, f"a number{f' ({unit})' if unit else ''}")
            return default
        v = float(v)
        u = f" {unit}" if unit else ""
        if v != v or v in (float("inf"), float("-inf")):
            self.problems.append(f"{self.key_path(key)}: must be finite, got {v}")
            return default
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.problems.append(f"{self.key_path(key)}: {v:g}{u} is out of range; it must be "
                                 f"{'>' if lo_open else '>='} {lo:g}{u}")
            return default
        if hi is not None and v > hi:
            self.problems.append(f"{self.key_path(key)}: {v:g}{u} is out of range; it must be <= {hi:g}{u}")
            return default
        return v

    def integer(self, key, default, *, lo=None, hi=None):
        if key not in self.t:
            return default
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self._bad(key, v, "an integer")
            return default
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            self.problems.append(f"{self.key_path(key)}: {v} is out of range; it must be {rng}")
            return default
        return v

    def string(self, key, default, *, required=False):
        if key not in self.t:
            if required:
                self.problems.append(f"{self.key_path(key)}: missing")
            return default
        v = self.t[key]
        if not isinstance(v, str) or not v:
            self._bad(key, v, "a non-empty string")
            return default
        return v

    def folder_below(self, key, default):
        """A relative folder that stays below the working folder: a scenario file decides where
        its results go only there (a file from someone else must not write elsewhere); the
        user's own --out (or out=) goes anywhere."""
        v = self.string(key, default)
        parts = PurePath(v).parts if v else ()
        if v and (PurePath(v).is_absolute() or PureWindowsPath(v).anchor or ".." in parts):
            self.problems.append(f"{self.key_path(key)}: {v!r} leaves the working folder; a scenario's results go "
                                 "below it (e.g. \"results/{scenario}\"): give --out DIR for a folder elsewhere")
            return default
        return v

    def choice(self, key, default, choices):
        v = self.string(key, default)
        if v is not None and v not in choices:
            self.problems.append(f"{self.key_path(key)}: {v!r} is not one of {', '.join(map(repr, choices))}"
                                 f"{_suggest(v, choices)}")
            return default
        return v

    def boolean(self, key, default):
        if key not in self.t:
            return default
        v = self.t[key]
        if not isinstance(v, bool):
            self._bad(key, v, "true or false")
            return default
        return v

    def table(self, key) -> dict:
        v = self.t.get(key, {})
        if not isinstance(v, dict):
            self._bad(key, v, "a table")
            return {}
        return dict(v)

    def number_table(self, key) -> dict[str, float]:
        out = {}
        for name, v in self.table(key).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self._bad(f"{key}.{name}", v, "a number")
            else:
                out[name] = float(v)
        return out

    def profile(self, key):
        """[[t_s, v_kmh], ...] with increasing t and speeds >= 0."""
        if key not in self.t:
            return None
        v = self.t[key]
        ok = isinstance(v, list) and len(v) >= 2 and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        for x in p) for p in v)
        if not ok:
            self._bad(key, v, "an array of at least two [t_s, v_kmh] pairs")
            return None
        pts = tuple((float(a), float(b)) for a, b in v)
        if any(b[0] <= a[0] for a, b in zip(pts, pts[1:])):
            self.problems.append(f"{self.key_path(key)}: times must increase strictly")
            return None
        if any(p[1] < 0 for p in pts):
            self.problems.append(f"{self.key_path(key)}: speeds must be >= 0 km/h")
            return None
        return pts


class Checker:
    """The whole tree: sections, arrays of tables, free-form tables."""

    def __init__(self, raw: dict, problems: list[str]):
        self.raw, self.problems = raw, problems

    def problem(self, text: str) -> None:
        self.problems.append(text)

    def allow_sections(self, *names: str) -> None:
        Entry("", self.raw, names, self.problems)

    def section(self, name: str, allowed) -> Entry:
        t = self.raw.get(name, {})
        if not isinstance(t, dict):
            self.problems.append(f"{name}: expected a table [{name}], got {_kind(t)}")
            t = {}
        return Entry(name, t, allowed, self.problems)

    def entry(self, path: str, table: dict, allowed) -> Entry:
        return Entry(path, table if isinstance(table, dict) else {}, allowed, self.problems)

    def table_at(self, name: str) -> dict:
        t = self.raw.get(name, {})
        if not isinstance(t, dict):
            self.problems.append(f"{name}: expected a table, got {_kind(t)}")
            return {}
        return t

    def array_of_tables(self, name: str) -> list:
        v = self.raw.get(name, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            self.problems.append(f"{name}: expected [[{name}]] entries (an array of tables)")
            return []
        return v
