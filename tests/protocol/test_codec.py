"""Codec: golden bytes for every message type, structural rejection, round trips."""
import math

import msgpack
import pytest
from hypothesis import given, strategies as st

from protocol import errors as E
from protocol.codec import decode, encode
from protocol.messages import (
    Activate, Bye, Control, ControlSignal, Deactivate, Error, Hello, MsgType, Notice, Reject, ServerHello,
    Signal, State, Swap, SwapResult, Welcome,
)

WELCOME = Welcome(session="s1", dt=0.001, t0=0.0, n_steps=2, measurements=(Signal("x", "m"),),
                  controls=(ControlSignal("force", "N", -1.0, 1.0),), model={}, scenario_hash="h",
                  active=True, start_step=0, step_deadline=5.0, params={})

# The wire bytes below are the contract (SPEC.md); a change here is a protocol change.
GOLDEN = [
    (ServerHello("pantocosim/1", "p", b"\x00" * 2),
     "9201" "83" "a8" + b"protocol".hex() + "ac" + b"pantocosim/1".hex() + "a6" + b"server".hex() + "a170"
     "a5" + b"nonce".hex() + "c4020000"),
    (State(7, (1.5, -2.0)), "940507" "cb3ff8000000000000" "cbc000000000000000"),
    (Control(7, (0.25,)), "930607" "cb3fd0000000000000"),
    (Reject("auth", "no"), "9204" "82" "a4" + b"code".hex() + "a4" + b"auth".hex() + "a6" + b"reason".hex() + "a26e6f"),
    (Swap("pd", 10), "9207" "82" "a2" + b"to".hex() + "a27064" "a7" + b"at_step".hex() + "0a"),
    (Deactivate(3, False), "920a" "82" "a1" + b"k".hex() + "03" "a5" + b"leave".hex() + "c2"),
    (Bye("done", {}), "920b" "82" "a6" + b"reason".hex() + "a4" + b"done".hex() + "a7" + b"summary".hex() + "80"),
    (Error("wrong-step", "x"), "920c" "82" "a4" + b"code".hex() + "aa" + b"wrong-step".hex() + "a7" + b"message".hex() + "a178"),
    (Notice(2, "pd"), "920d" "82" "a7" + b"dropped".hex() + "02" "a6" + b"active".hex() + "a27064"),  # revision 17
    # Frozen from the codec when protocol v1 was fixed (SPEC.md §9 annotates HELLO and WELCOME).
    (Hello("pantocosim/1", "controller", "pd"),
     "920287a870726f746f636f6cac70616e746f636f73696d2f31a4726f6c65aa636f6e74726f6c6c6572a46e616d65a27064"
     "a461757468c0a77374616e646279c2a6736861646f77c2a874616b656f766572c2"),
    (SwapResult(True, "pd", 5, 5, ""),
     "920885a26f6bc3a2746fa27064ae7265717565737465645f7374657005ae6566666563746976655f7374657005a6726561736f6ea0"),
    (Activate(3, ((3.0, 0.5),)), "920982a16b03a7686973746f72799192cb4008000000000000cb3fe0000000000000"),
    (Welcome("s", 0.001, 0.0, 2, (Signal("x", "m"),), (ControlSignal("f", "N", -1.0, 1.0),), {}, "h", True, 0, 5.0, {}),
     "92038ca773657373696f6ea173a26474cb3f50624dd2f1a9fca27430cb0000000000000000a76e5f737465707302ac6d6561737572"
     "656d656e74739192a178a16da8636f6e74726f6c739194a166a14ecbbff0000000000000cb3ff0000000000000a56d6f64656c80"
     "ad7363656e6172696f5f68617368a168a6616374697665c3aa73746172745f7374657000ad737465705f646561646c696e65cb40"
     "14000000000000a6706172616d7380"),
]


def test_golden_bytes_cover_every_message_type():
    assert {m.type for m, _ in GOLDEN} == set(MsgType)


@pytest.mark.parametrize("msg,hexbytes", GOLDEN, ids=lambda v: type(v).__name__ if not isinstance(v, str) else "")
def test_golden_bytes(msg, hexbytes):
    assert encode(msg).hex() == hexbytes
    assert decode(bytes.fromhex(hexbytes)) == msg


ALL = [
    ServerHello("pantocosim/1", "plant", b"n" * 16),
    Hello("pantocosim/1", "controller", "pd", b"a" * 32, standby=True, shadow=True, takeover=False),
    Hello("pantocosim/1", "admin", "ops"),
    WELCOME,
    Reject("busy", "already active"),
    State(0, (0.0, 1e300, -5e-324)),
    Control(123456789, ()),
    Swap("lqr"), Swap("lqr", 5),
    SwapResult(True, "lqr", 5, 5), SwapResult(False, "x", None, None, "unknown"),
    Activate(9, ((9.0, 1.0),)), Deactivate(9, True),
    Bye("finished", {"steps": 3}), Error("malformed", "bad"),
    Hello("pantocosim/1", "observer", "eye", watch=True), Notice(0), Notice(12, "lqr"),
]


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_every_message_type_round_trips(msg):
    assert decode(encode(msg)) == msg


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_every_message_decodes_with_msgpacks_pure_python_unpacker(msg, monkeypatch):
    """Where msgpack has no compiled extension (no wheel for the platform, MSGPACK_PUREPYTHON)
    its fallback unpacker runs; msgpack 1.0.0's hands object_pairs_hook a generator, not a list
    (this test failed there before codec._unique_map read it once)."""
    import msgpack.fallback
    monkeypatch.setattr(msgpack, "unpackb", msgpack.fallback.unpackb)
    assert decode(encode(msg)) == msg
    with pytest.raises(E.MalformedMessage, match="twice"):
        decode(b"\x92\x0d\x82\xa1a\x01\xa1a\x02")  # [13, {"a": 1, "a": 2}]: a doubled key


def test_every_message_type_is_covered():
    assert {m.type for m in ALL} == set(MsgType)


@pytest.mark.parametrize("payload,err", [
    (b"\xc1", E.MalformedMessage),                       # reserved msgpack byte
    (msgpack.packb({"a": 1}), E.MalformedMessage),       # not an array
    (msgpack.packb([]), E.MalformedMessage),
    (msgpack.packb([99, {}]), E.UnknownMessageType),
    (msgpack.packb([5, "k", 1.0]), E.MalformedMessage),   # step not an integer
    (msgpack.packb([5, 1, 1]), E.MalformedMessage),       # integer where float64 is required
    (msgpack.packb([6, True, 1.0]), E.MalformedMessage),  # a boolean is not a step
    (msgpack.packb([4, {"code": "x"}]), E.MalformedMessage),  # missing field
    (msgpack.packb([2, {"protocol": 1, "role": "controller", "name": "n"}]), E.MalformedMessage),
    (msgpack.packb([1, {}]) + b"\x00", E.MalformedMessage),  # trailing bytes
])
def test_structural_garbage_is_rejected(payload, err):
    with pytest.raises(err):
        decode(payload)


def test_unknown_type_message_lists_known_types():
    with pytest.raises(E.UnknownMessageType, match="STATE"):
        decode(msgpack.packb([42, {}]))


def test_unknown_map_keys_are_ignored_for_forward_compatibility():
    payload = msgpack.packb([12, {"code": "c", "message": "m", "future": [1, 2]}])
    assert decode(payload) == Error("c", "m")


floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
steps = st.integers(min_value=0, max_value=2**62)


@given(steps, st.lists(floats, max_size=40))
def test_state_and_control_round_trip_bit_exactly(k, values):
    for cls in (State, Control):
        m = decode(encode(cls(k, tuple(values))))
        assert m.k == k
        assert [math.copysign(1, v) for v in getattr(m, "y" if cls is State else "u")] == \
               [math.copysign(1, v) for v in values]
        assert list(getattr(m, "y" if cls is State else "u")) == values


text = st.text(max_size=30)


@given(text, text, st.binary(max_size=64), st.sampled_from(["controller", "admin", "observer"]),
       st.booleans(), st.booleans(), st.booleans(), st.one_of(st.none(), st.binary(max_size=32)))
def test_handshake_messages_round_trip(proto, name, nonce, role, sb, sh, to, auth):
    assert decode(encode(ServerHello(proto, name, nonce))) == ServerHello(proto, name, nonce)
    h = Hello(proto, role, name, auth, sb, sh, to)
    assert decode(encode(h)) == h


@given(st.lists(st.tuples(text, text), max_size=5), st.lists(st.tuples(text, text, floats, floats), max_size=3),
       st.dictionaries(text, st.one_of(floats, text, st.lists(floats, max_size=4)), max_size=4),
       st.integers(0, 10**9), st.booleans())
def test_welcome_round_trips(meas, ctrls, model, n, active):
    w = Welcome("s", 0.001, 0.0, n, tuple(Signal(*m) for m in meas), tuple(ControlSignal(*c) for c in ctrls),
                model, "h", active, 0, 5.0, {})
    assert decode(encode(w)) == w


@given(st.binary(max_size=200))
def test_decode_never_raises_anything_but_protocol_errors(blob):
    try:
        decode(blob)
    except E.RemoteProtocolError:
        pass
