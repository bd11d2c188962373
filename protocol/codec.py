"""Message <-> bytes (msgpack). Structural validation only; the lockstep state machine
checks what depends on the session (step index, vector lengths, finiteness).

Layout (SPEC.md §3): a msgpack array whose first element is the message type code.
Per-step messages are flat: [type, k, v1 .. vn] with every v a float64. Every other
message is [type, map]; unknown map keys are ignored so optional fields can be added.
"""
from __future__ import annotations

from typing import Any, Callable

import msgpack

from .errors import MalformedMessage, UnknownMessageType
from .messages import (
    Activate, Bye, Control, ControlSignal, Deactivate, Error, Hello, Message, MsgType, Notice,
    Reject, ServerHello, Signal, State, Swap, SwapResult, Welcome,
)

_STATE = int(MsgType.STATE)
_CONTROL = int(MsgType.CONTROL)
# One Packer for the per-step messages: msgpack.packb builds a new one per call (~1 µs of a
# step). Shared by every thread: packing a list of exact ints and floats runs in C from start
# to end without calling back into Python, so no other thread can run in between.
pack_flat = msgpack.Packer().pack


# --- encoding ------------------------------------------------------------------------


def encode_state(k: int, y) -> bytes:
    """Hot path: STATE without building a dataclass first."""
    return pack_flat([_STATE, k, *map(float, y)])


def encode_control(k: int, u) -> bytes:
    return pack_flat([_CONTROL, k, *map(float, u)])


def _welcome_map(m: Welcome) -> dict[str, Any]:
    return {
        "session": m.session, "dt": m.dt, "t0": m.t0, "n_steps": m.n_steps,
        "measurements": [[s.name, s.unit] for s in m.measurements],
        "controls": [[c.name, c.unit, float(c.lo), float(c.hi)] for c in m.controls],
        "model": m.model, "scenario_hash": m.scenario_hash, "active": m.active,
        "start_step": m.start_step, "step_deadline": m.step_deadline, "params": m.params,
        **({"group": m.group, "hold_wait": m.hold_wait} if m.group is not None else {}),  # v1: as it was
    }


_LEFT_OUT = {"watch": False, "group": None, "timeout": None}  # a default that is never sent


def _optional_left_out(m: Hello | Swap) -> dict[str, Any]:
    return {name: getattr(m, name) for name in m.__dataclass_fields__
            if not (name in _LEFT_OUT and getattr(m, name) == _LEFT_OUT[name])}


def _as_map(m: Message) -> dict[str, Any]:
    if isinstance(m, Welcome):
        return _welcome_map(m)
    if isinstance(m, Activate):
        return {"k": m.k, "history": [list(map(float, row)) for row in m.history]}
    if isinstance(m, (Hello, Swap)):  # the optional keys, sent only when they say something:
        return _optional_left_out(m)    # a v1 HELLO or SWAP stays what it was, byte for byte
    if isinstance(m, ServerHello) and m.revision is None:  # as a server before revision 18 sent it
        return {"protocol": m.protocol, "server": m.server, "nonce": m.nonce}
    return {name: getattr(m, name) for name in m.__dataclass_fields__}


def encode(m: Message) -> bytes:
    """Any message to its payload bytes (framing is added by the stream transports)."""
    if isinstance(m, State):
        return encode_state(m.k, m.y)
    if isinstance(m, Control):
        return encode_control(m.k, m.u)
    try:
        return msgpack.packb([int(m.type), _as_map(m)], use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as e:
        # Only our own data can be unencodable (e.g. a numpy array in a model description).
        from .errors import LocalProtocolError
        raise LocalProtocolError(f"cannot encode {m.type.name}: {e}") from None


# --- decoding ------------------------------------------------------------------------


def _field(d: dict, key: str, kinds: type | tuple[type, ...], what: str, *, default=...):
    if key not in d:
        if default is ...:
            raise MalformedMessage(f"{what} lacks the field {key!r}")
        return default
    v = d[key]
    if isinstance(v, bool) and bool not in (kinds if isinstance(kinds, tuple) else (kinds,)):
        raise MalformedMessage(f"{what}.{key} must be {_names(kinds)}, got a boolean")
    if not isinstance(v, kinds):
        raise MalformedMessage(f"{what}.{key} must be {_names(kinds)}, got {type(v).__name__}")
    return v


def _names(kinds) -> str:
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    return " or ".join({int: "an integer", float: "a number", str: "a string", bytes: "binary",
                        bool: "a boolean", dict: "a map", list: "an array",
                        type(None): "nil"}.get(k, k.__name__) for k in kinds)


_NUM = (int, float)


def _number(d, key, what, **kw) -> float:
    return float(_field(d, key, _NUM, what, **kw))


def _optional_number(d, key, what) -> float | None:
    v = _field(d, key, (*_NUM, type(None)), what, default=None)
    return None if v is None else float(v)


def _server_hello(d):
    return ServerHello(_field(d, "protocol", str, "SERVER_HELLO"), _field(d, "server", str, "SERVER_HELLO"),
                       _field(d, "nonce", bytes, "SERVER_HELLO"),
                       _field(d, "revision", (int, type(None)), "SERVER_HELLO", default=None))


def _hello(d):
    w = "HELLO"
    return Hello(_field(d, "protocol", str, w), _field(d, "role", str, w), _field(d, "name", str, w),
                 _field(d, "auth", (bytes, type(None)), w, default=None),
                 _field(d, "standby", bool, w, default=False), _field(d, "shadow", bool, w, default=False),
                 _field(d, "takeover", bool, w, default=False), _field(d, "watch", bool, w, default=False),
                 _field(d, "group", (str, type(None)), w, default=None))


def _signals(rows, what, width):
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != width or not all(isinstance(s, str) for s in row[:2]):
            raise MalformedMessage(f"WELCOME.{what}[{i}] must be [name, unit{', lo, hi' if width == 4 else ''}]")
        if width == 4:
            if not all(isinstance(v, _NUM) and not isinstance(v, bool) for v in row[2:]):
                raise MalformedMessage(f"WELCOME.{what}[{i}] limits must be numbers")
            out.append(ControlSignal(row[0], row[1], float(row[2]), float(row[3])))
        else:
            out.append(Signal(row[0], row[1]))
    return tuple(out)


def _welcome(d):
    w = "WELCOME"
    return Welcome(
        session=_field(d, "session", str, w), dt=_number(d, "dt", w), t0=_number(d, "t0", w),
        n_steps=_field(d, "n_steps", int, w),
        measurements=_signals(_field(d, "measurements", list, w), "measurements", 2),
        controls=_signals(_field(d, "controls", list, w), "controls", 4),
        model=_field(d, "model", dict, w), scenario_hash=_field(d, "scenario_hash", str, w),
        active=_field(d, "active", bool, w), start_step=_field(d, "start_step", int, w, default=0),
        step_deadline=_number(d, "step_deadline", w, default=5.0),
        params=_field(d, "params", dict, w, default={}),
        group=_field(d, "group", (str, type(None)), w, default=None),
        hold_wait=_number(d, "hold_wait", w, default=0.0),
    )


def _activate(d):
    hist = _field(d, "history", list, "ACTIVATE", default=[])
    rows = []
    for row in hist:
        if not isinstance(row, list) or not all(isinstance(v, float) for v in row):
            raise MalformedMessage("ACTIVATE.history rows must be arrays of float64")
        rows.append(tuple(row))
    return Activate(_field(d, "k", int, "ACTIVATE"), tuple(rows))


def _swap_result(d):
    w = "SWAP_RESULT"
    opt_int = (int, type(None))
    return SwapResult(_field(d, "ok", bool, w), _field(d, "to", str, w),
                      _field(d, "requested_step", opt_int, w, default=None),
                      _field(d, "effective_step", opt_int, w, default=None),
                      _field(d, "reason", str, w, default=""))


_MAP_DECODERS: dict[int, Callable[[dict], Message]] = {
    MsgType.SERVER_HELLO: _server_hello,
    MsgType.HELLO: _hello,
    MsgType.WELCOME: _welcome,
    MsgType.REJECT: lambda d: Reject(_field(d, "code", str, "REJECT"), _field(d, "reason", str, "REJECT")),
    MsgType.SWAP: lambda d: Swap(_field(d, "to", str, "SWAP"),
                                 _field(d, "at_step", (int, type(None)), "SWAP", default=None),
                                 _optional_number(d, "timeout", "SWAP"),
                                 _field(d, "group", (str, type(None)), "SWAP", default=None)),
    MsgType.SWAP_RESULT: _swap_result,
    MsgType.ACTIVATE: _activate,
    MsgType.DEACTIVATE: lambda d: Deactivate(_field(d, "k", int, "DEACTIVATE"),
                                             _field(d, "leave", bool, "DEACTIVATE", default=False)),
    MsgType.BYE: lambda d: Bye(_field(d, "reason", str, "BYE"), _field(d, "summary", dict, "BYE", default={})),
    MsgType.ERROR: lambda d: Error(_field(d, "code", str, "ERROR"), _field(d, "message", str, "ERROR")),
    MsgType.NOTICE: lambda d: Notice(_field(d, "dropped", int, "NOTICE"),
                                     _field(d, "active", (str, type(None)), "NOTICE", default=None)),
}


def _vector(obj: list, name: str) -> Message:
    if len(obj) < 2 or type(obj[1]) is not int or obj[1] < 0:
        raise MalformedMessage(f"{name} must be [type, k, v1..vn] with a non-negative integer step k")
    values = obj[2:]
    for i, v in enumerate(values):
        if type(v) is not float:
            raise MalformedMessage(f"{name} value {i} must be a float64, got {type(v).__name__}",
                                   step=obj[1])
    return (State if obj[0] == _STATE else Control)(obj[1], tuple(values))


class _DuplicateKey(ValueError):
    pass


def _unique_map(pairs: list) -> dict:
    """A map whose keys are all different (SPEC §3.1): a doubled key would let two readers of
    the same bytes see different messages (msgpack keeps the last, another library the first).
    msgpack's C unpacker hands a list, its pure-Python fallback a generator: read it once."""
    pairs = list(pairs)
    d = dict(pairs)
    if len(d) != len(pairs):
        seen = set()
        twice = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise _DuplicateKey(twice)
    return d


def decode(payload: bytes) -> Message:
    """Payload bytes to a message; MalformedMessage / UnknownMessageType on bad input."""
    try:
        obj = msgpack.unpackb(payload, raw=False, use_list=True, strict_map_key=True,
                              object_pairs_hook=_unique_map)
    except _DuplicateKey as e:
        raise MalformedMessage(f"a map holds the key {e.args[0]!r} twice; every key must be unique") from None
    except Exception as e:  # msgpack raises a zoo of types on garbage
        raise MalformedMessage(f"payload is not valid msgpack ({type(e).__name__}: {e})") from None
    if not isinstance(obj, list) or not obj or type(obj[0]) is not int:
        raise MalformedMessage("payload must be a msgpack array starting with an integer message type")
    t = obj[0]
    if t == _STATE:
        return _vector(obj, "STATE")
    if t == _CONTROL:
        return _vector(obj, "CONTROL")
    decoder = _MAP_DECODERS.get(t)
    if decoder is None:
        raise UnknownMessageType(f"unknown message type {t}; protocol v1 knows "
                                 f"{', '.join(f'{int(m)} ({m.name})' for m in MsgType)}")
    if len(obj) != 2 or not isinstance(obj[1], dict):
        raise MalformedMessage(f"{MsgType(t).name} must be [type, map]")
    return decoder(obj[1])
