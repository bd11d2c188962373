"""A controller's parameters against its class's signature, before anything is built: a key it
does not take (with the nearest it does), a required one missing, a value of the wrong type
where the signature says the type (float, int, str, bool, None and their unions; anything
else is left to the class). Only the wrong parameters are named.
"""
from __future__ import annotations

import datetime
import difflib
import inspect
import types
import typing

__all__ = ["parameter_problems"]

_KINDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string", type(None): "nothing"}


def parameter_problems(cls: type, params: dict) -> list[tuple[str, str]]:
    """What is wrong with `params` for `cls(**params)`: (parameter, why) per wrong one ([] = nothing)."""
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return []
    fields = {n: p for n, p in sig.parameters.items() if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
    open_ended = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    takes = ", ".join(fields) or "none"
    hints = _hints(cls)
    problems = []
    for key, value in params.items():
        if key not in fields or fields[key].kind is inspect.Parameter.POSITIONAL_ONLY:
            if not open_ended:
                close = difflib.get_close_matches(key, list(fields), n=1)
                problems.append((key, f"unknown parameter {key!r}" + (f" (did you mean {close[0]!r}?)" if close
                                                                           else "") + f"; it takes: {takes}"))
            continue
        want = hints.get(key)
        if want is not None and _accepts(want, value) is False:
            problems.append((key, f"parameter {key!r}: expected {_describe(want)}, got {_kind(value)} {value!r}"))
    for name, p in fields.items():
        if p.default is inspect.Parameter.empty and name not in params:
            problems.append((name, f"parameter {name!r} is required; it takes: {takes}"))
    return problems


def _hints(cls: type) -> dict:
    try:
        return typing.get_type_hints(cls.__init__)
    except Exception:  # an annotation that does not resolve: no type checks, the class decides
        return {}


def _options(want) -> tuple | None:
    """The plain types a hint allows, or None when it is something we leave to the class."""
    if want in _KINDS:
        return (want,)
    if typing.get_origin(want) in (typing.Union, types.UnionType):
        opts = typing.get_args(want)
        return opts if all(o in _KINDS for o in opts) else None
    return None


def _accepts(want, value) -> bool | None:
    opts = _options(want)
    if opts is None:
        return None
    for o in opts:
        if o is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return True
        if o is int and isinstance(value, int) and not isinstance(value, bool):
            return True
        if o in (str, bool, type(None)) and isinstance(value, o):
            return True
    return False


def _describe(want) -> str:
    """What to give: None is the default, never written (TOML has no null)."""
    return " or ".join(_KINDS[o] for o in _options(want) if o is not type(None)) or "nothing"


def _kind(v) -> str:
    if isinstance(v, (datetime.date, datetime.time)):
        return "a TOML date/time"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(v), type(v).__name__)
