"""Framing: 4-byte big-endian length + payload, any split of the byte stream."""
import random

import pytest
from hypothesis import given, strategies as st

from protocol import errors as E
from protocol.framing import FrameBuffer, frame

PAYLOADS = [b"a", b"hello", bytes(range(256)) * 3, b"\x00" * 70000, b"z"]
STREAM = b"".join(frame(p) for p in PAYLOADS)


def drain(buf):
    out = []
    while (f := buf.next_frame()) is not None:
        out.append(f)
    return out


def test_header_is_big_endian_length():
    assert frame(b"abc") == b"\x00\x00\x00\x03abc"


def test_fed_one_byte_at_a_time():
    buf, got = FrameBuffer(), []
    for i in range(len(STREAM)):
        buf.feed(STREAM[i:i + 1])
        got += drain(buf)
    assert got == PAYLOADS and buf.pending == 0


@pytest.mark.parametrize("seed", range(20))
def test_fed_in_random_splits(seed):
    rnd = random.Random(seed)
    buf, got, i = FrameBuffer(), [], 0
    while i < len(STREAM):
        n = rnd.randint(1, 9000)
        buf.feed(STREAM[i:i + n])
        i += n
        got += drain(buf)
    assert got == PAYLOADS


@given(st.lists(st.binary(min_size=1, max_size=300), max_size=20), st.data())
def test_any_split_gives_back_the_payloads(payloads, data):
    stream = b"".join(frame(p) for p in payloads)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    buf, got, prev = FrameBuffer(), [], 0
    for c in cuts + [len(stream)]:
        buf.feed(stream[prev:c])
        prev = c
        got += drain(buf)
    assert got == payloads


def test_oversize_announcement_is_rejected_before_the_body_arrives():
    buf = FrameBuffer(max_frame=1024)
    buf.feed((1025).to_bytes(4, "big"))
    with pytest.raises(E.FrameTooLarge, match="1025-byte frame; the limit is 1024"):
        buf.next_frame()


def test_zero_length_frame_is_malformed():
    buf = FrameBuffer()
    buf.feed(b"\x00\x00\x00\x00")
    with pytest.raises(E.MalformedMessage):
        buf.next_frame()


def test_sender_refuses_oversize_frames():
    with pytest.raises(E.LocalProtocolError):
        frame(b"x" * 11, max_frame=10)


def test_partial_frame_is_reported_as_pending():
    buf = FrameBuffer()
    buf.feed(frame(b"abcdef")[:7])
    assert buf.next_frame() is None and buf.pending == 7
