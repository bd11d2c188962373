"""The one rule for a per-step vector (a STATE's measurements, a CONTROL's controls, a
controller's answer, a plant's control input): exactly n values, every one finite.

`fits` is the yes/no (the client's fallback; the step codec, step_codec.py and its compiled
twin, applies the same rule on the hot path, four times a step); `misfit` says what is wrong,
for the error message (lockstep's full path). tests/protocol/test_vectors.py holds all of
them to this one rule.
"""
from __future__ import annotations

from math import isfinite

from . import errors as E


def fits(values, n: int) -> bool:
    """True if `values` holds exactly `n` values and every one is finite."""
    return len(values) == n and all(map(isfinite, values))


def misfit(values, n: int) -> tuple[type[E.RemoteProtocolError], int] | None:
    """None if `values` fits; else (WrongLength, its length) or (NonFiniteValue, the index of
    its first non-finite value): the error class and the number its message names."""
    if len(values) != n:
        return E.WrongLength, len(values)
    for i, v in enumerate(values):
        if not isfinite(v):
            return E.NonFiniteValue, i
    return None


def bad_answer(controller: str, u, k: int, n: int) -> E.LocalProtocolError:
    """The error for a controller (our own code) whose answer to STATE k does not fit: also
    one that is no sequence at all (a bare float where a list of n controls belongs)."""
    try:
        got = list(u)
    except TypeError:
        example = "[" + ", ".join(["0.0"] * n) + "]"
        return E.LocalProtocolError(f"controller {controller!r} returned a {type(u).__name__} ({u!r}) for step {k} "
                                    f"where a sequence of {n} control value(s) is needed: return a list, e.g. "
                                    f"{example}, one finite float per control", step=k)
    return E.LocalProtocolError(f"controller {controller!r} returned {got!r} for step {k}: it must "
                                f"return {n} finite value(s)", step=k)
