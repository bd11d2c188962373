"""Property tests: the codec, the frame buffer and the state machine never fail in any
way but their own protocol errors, and the hot paths agree with the full checks.

A longer run of the same properties (documented in the issue notes):
    python -m pytest tests/protocol/test_fuzz.py -p no:cacheprovider --hypothesis-profile=fuzz
"""
import math

import msgpack
import pytest
from hypothesis import given, strategies as st

from protocol import errors as E
from protocol.codec import decode, encode
from protocol.framing import FrameBuffer, frame
from protocol.lockstep import Lockstep, Side
from protocol.messages import (
    PROTOCOL, Activate, Bye, Control, ControlSignal, Deactivate, Error, Hello, MsgType, ServerHello,
    Signal, State, Swap, Welcome,
)

from tests.protocol.codec_kit import UNPACKERS

# msgpack values of every kind, nested a little: what a hostile peer could send.
leaf = st.one_of(st.none(), st.booleans(), st.integers(-2**64, 2**64 - 1), st.floats(), st.text(max_size=8),
                 st.binary(max_size=8))
value = st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                   st.dictionaries(st.text(max_size=5), inner, max_size=4)),
                     max_leaves=12)
typed = st.builds(lambda t, rest: [t, *rest], st.integers(0, 14), st.lists(value, max_size=5))


def packable(obj):
    try:
        return msgpack.packb(obj, use_bin_type=True)
    except (OverflowError, TypeError, ValueError):
        return None


@given(st.one_of(typed, value))
def test_decode_of_any_msgpack_value_is_a_message_or_a_protocol_error(obj):
    payload = packable(obj)
    if payload is None:
        return
    try:
        m = decode(payload)
    except E.RemoteProtocolError:
        return
    assert decode(encode(m)) == m  # what decodes, re-encodes to the same message


@given(st.binary(max_size=64), st.integers(1, 64))
def test_frame_buffer_survives_any_bytes(blob, limit):
    buf = FrameBuffer(max_frame=limit)
    try:
        buf.feed(blob)
        while buf.next_frame() is not None:
            pass
    except (E.FrameTooLarge, E.MalformedMessage):
        pass


def machine_pair(n_meas=2, n_ctrl=1):
    srv, cli = Lockstep(Side.SERVER, "c"), Lockstep(Side.CLIENT, "s")
    w = Welcome("s", 0.001, 0.0, 100, tuple(Signal(f"m{i}", "") for i in range(n_meas)),
                tuple(ControlSignal(f"c{i}", "", -1, 1) for i in range(n_ctrl)), {}, "h", True)
    for m, a, b in [(ServerHello(PROTOCOL, "p", b"n"), srv, cli), (Hello(PROTOCOL, "controller", "x"), cli, srv),
                    (w, srv, cli)]:
        a.send(m)
        b.receive(m)
    return srv, cli


steps = st.integers(0, 6)
vec = st.lists(st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf])), max_size=3)
any_message = st.one_of(
    st.builds(State, steps, vec.map(tuple)), st.builds(Control, steps, vec.map(tuple)),
    st.builds(Activate, steps), st.builds(Deactivate, steps), st.builds(Swap, st.text(max_size=3)),
    st.builds(Hello, st.just(PROTOCOL), st.sampled_from(["controller", "admin"]), st.text(max_size=3)),
    st.builds(Bye, st.text(max_size=3)), st.builds(Error, st.text(max_size=3), st.text(max_size=3)),
)


@given(st.lists(st.tuples(st.booleans(), any_message), max_size=25))
def test_the_state_machine_only_ever_raises_protocol_errors(script):
    srv, cli = machine_pair()
    for to_server, m in script:
        target = srv if to_server else cli
        try:
            target.receive(m)
        except E.RemoteProtocolError:
            pass


@pytest.mark.parametrize("unpack_step", UNPACKERS)
@given(script=st.lists(st.tuples(st.sampled_from([MsgType.STATE, MsgType.CONTROL]), steps,
                                 st.lists(st.one_of(st.floats(), st.integers(-3, 3)), max_size=3)), max_size=12))
def test_hot_path_accepts_exactly_what_the_full_checks_accept(unpack_step, script):
    """unpack_step + advance (both codecs) must never accept what decode + receive would
    refuse, and must leave the machine where the full path would."""
    fast_srv, fast_cli = machine_pair()
    slow_srv, slow_cli = machine_pair()
    for code, k, values in script:
        payload = packable([int(code), k, *values])
        fast, slow = (fast_srv, slow_srv) if code == MsgType.CONTROL else (fast_cli, slow_cli)
        try:
            m = decode(payload)
            slow.receive(m)
            slow_ok = True
        except E.RemoteProtocolError:
            slow_ok = False
        n = fast.n_meas if code == MsgType.STATE else fast.n_ctrl
        hit = unpack_step(payload, int(code), n) if payload is not None else None
        fast_ok = hit is not None and fast.advance(int(code), hit[0], fast.peer_side)
        if fast_ok:
            assert slow_ok
        elif slow_ok:  # the hot path may decline; the caller then takes the full path
            fast.receive(decode(payload))
        assert (fast.state, fast.next_k, fast.last_state_k) == (slow.state, slow.next_k, slow.last_state_k)
        if slow.closed:
            break


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=0, max_size=20), st.integers(0, 2**40))
def test_a_framed_state_survives_any_split(values, k):
    data = frame(encode(State(k, tuple(values))))
    for cut in range(0, len(data), max(1, len(data) // 7)):
        buf = FrameBuffer()
        buf.feed(data[:cut])
        assert buf.next_frame() is None or cut >= len(data)
        buf.feed(data[cut:])
        assert decode(buf.next_frame()) == State(k, tuple(values))
