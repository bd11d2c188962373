"""The per-step codec of the hot path: one call per STATE or CONTROL.

`pack_step(code, k, values, n)` is `codec.encode` of [code, k, *map(float, values)] when the
vector fits the rule (vectors.py: n values, all finite), else None. `unpack_step(payload,
code, n)` is the Step when `payload` is exactly what `codec.decode` reads as that per-step
message with a fitting vector, else None. None is never a verdict: the caller then takes the
full path (the table and vectors.misfit), which accepts or says what is wrong. So the hot
path can only decline, never accept what the full path refuses (tests/protocol/test_fuzz.py).

Two implementations of the same contract: the compiled one (_stepcodec.c, built on install
when a C compiler is there) and the Python one below, which is the fallback and the
reference. PANTOCOSIM_PURE_PYTHON=1 forces the Python one. Both give the same bytes and the
same answers (tests/protocol/test_step_codec.py); the compiled one saves ~2 µs per step and
side (docs/benchmarks.md).
"""
from __future__ import annotations

import os

import msgpack

from .codec import pack_flat
from .messages import Step
from .vectors import fits

_FLOAT = {float}
_step = tuple.__new__  # Step._make without its Python-level length check: _step(Step, (k, values))
_K_LIMIT = 1 << 63     # the compiled packer's range for k; a step index never comes near it


def py_pack_step(code: int, k: int, values, n: int) -> bytes | None:
    if type(code) is not int or type(k) is not int or not 0 <= k < _K_LIMIT or not 0 <= code < 128:
        return None
    try:
        if len(values) != n:  # before converting, as the compiled one does
            return None
        floats = [float(v) for v in values]
    except Exception:  # not a sequence of numbers: the full path says what it is
        return None
    return pack_flat([code, k, *floats]) if fits(floats, n) else None


def py_unpack_step(payload, code: int, n: int) -> Step | None:
    if type(code) is not int or n < 0:  # a code is an exact int (not bool or float), as in C
        return None
    try:
        obj = msgpack.unpackb(payload)
    except Exception:
        return None
    if type(obj) is list and len(obj) == n + 2 and type(obj[0]) is int and obj[0] == code \
            and type(obj[1]) is int and obj[1] >= 0:
        values = obj[2:]
        if _FLOAT.issuperset(map(type, values)) and fits(values, n):
            return _step(Step, (obj[1], values))
    return None


def compiled_codec():
    """The compiled codec (protocol/_stepcodec.c) bound to Step, or None where this install
    did not build it (no C compiler: the Python twin does the same, slower)."""
    try:
        from . import _stepcodec
    except ImportError:
        return None
    _stepcodec.bind(Step)
    return _stepcodec


_c = None if os.environ.get("PANTOCOSIM_PURE_PYTHON") == "1" else compiled_codec()
IMPLEMENTATION = "compiled" if _c is not None else "python"
pack_step = _c.pack_step if _c is not None else py_pack_step
unpack_step = _c.unpack_step if _c is not None else py_unpack_step
