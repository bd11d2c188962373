"""The one vector rule (protocol/vectors.py): `fits` and `misfit` say the same thing about
any vector, and the verdicts on a STATE or a CONTROL, hot path (each step codec) and full
path, are exactly that rule."""
import math
from unittest import mock

import msgpack
import pytest
from hypothesis import given, strategies as st

from tests.protocol.codec_kit import PACKERS, UNPACKERS
from protocol import channel as channel_module
from protocol.channel import Channel

from protocol import errors as E
from protocol.lockstep import Lockstep, Side
from protocol.messages import PROTOCOL, Control, ControlSignal, Hello, ServerHello, Signal, State, Welcome
from protocol.vectors import bad_answer, fits, misfit

CODECS = [pytest.param((p.values[0], u.values[0]), id=p.id, marks=p.marks) for p, u in zip(PACKERS, UNPACKERS)]
numbers = st.one_of(st.floats(), st.integers(-5, 5), st.sampled_from([math.nan, math.inf, -math.inf]))


@given(st.lists(numbers, max_size=4), st.integers(0, 4))
def test_fits_and_misfit_agree(v, n):
    bad = misfit(v, n)
    assert fits(v, n) is (bad is None)
    if bad is None:
        return
    cls, i = bad
    if cls is E.WrongLength:
        assert i == len(v) != n
    else:
        assert cls is E.NonFiniteValue and len(v) == n and not math.isfinite(v[i])
        assert all(math.isfinite(x) for x in v[:i])


def session(side: Side, *, state_sent: bool) -> Lockstep:
    """A machine of `side` in a session with 2 measurements and 2 controls, before STATE 0 or
    (state_sent) with step 0 open."""
    m = Lockstep(side, "peer")
    w = Welcome("s", 0.001, 0.0, 10, (Signal("y1", ""), Signal("y2", "")),
                (ControlSignal("c1", "", -1.0, 1.0), ControlSignal("c2", "", -1.0, 1.0)), {}, "h", True)
    mine, theirs = (m.send, m.receive) if side is Side.SERVER else (m.receive, m.send)
    mine(ServerHello(PROTOCOL, "p", b"n"))
    theirs(Hello(PROTOCOL, "controller", "x"))
    mine(w)
    if state_sent:
        mine(State(0, (0.0, 0.0)))
    return m


vectors = st.lists(st.one_of(st.floats(), st.sampled_from([math.nan, math.inf])), max_size=3)


class _Wire:
    """A connection that keeps what is sent and hands back the payload it was given."""
    peer = "peer"

    def __init__(self, payload: bytes | None = None):
        self.sent, self.payload = [], payload

    def send(self, payload: bytes) -> None:
        self.sent.append(payload)

    def recv(self, timeout: float) -> bytes:
        return self.payload

    def close(self) -> None:
        pass


def channel(side: Side, *, state_sent: bool, payload: bytes | None = None) -> Channel:
    ch = Channel(_Wire(payload), side)
    ch.machine = session(side, state_sent=state_sent)
    return ch


@pytest.mark.parametrize("codec", CODECS)
@given(v=vectors)
def test_the_machine_takes_a_vector_exactly_when_the_rule_does_on_every_path(codec, v):
    """Both sides, both ways, hot path (a Channel's send_state, send_control and recv_step:
    the step codec, then Lockstep.advance) and full path (receive, and the fallbacks): a vector
    gets through iff it fits; else the rule's error."""
    bad = misfit(v, 2)
    control, state = msgpack.packb([6, 0, *v]), msgpack.packb([5, 0, *v])
    with mock.patch.object(channel_module, "pack_step", codec[0]), \
            mock.patch.object(channel_module, "unpack_step", codec[1]):
        for side, state_sent, ours, act in [
            (Side.SERVER, True, False, lambda m: m.receive(Control(0, tuple(v)))),
            (Side.CLIENT, False, False, lambda m: m.receive(State(0, tuple(v)))),
            (Side.SERVER, True, False, lambda m: channel(m.side, state_sent=True, payload=control).recv_step(1, 6)),
            (Side.CLIENT, False, False, lambda m: channel(m.side, state_sent=False, payload=state).recv_step(1, 5)),
            (Side.SERVER, False, True, lambda m: channel(m.side, state_sent=False).send_state(0, v)),
            (Side.CLIENT, True, True, lambda m: channel(m.side, state_sent=True).send_control(0, v)),
        ]:
            m = session(side, state_sent=state_sent)
            if bad is None:
                act(m)
            elif ours:  # we were about to send it: our bug, named with the rule's code
                with pytest.raises(E.LocalProtocolError, match=rf"\[{bad[0].code}\]"):
                    act(m)
            else:
                with pytest.raises(bad[0]):
                    act(m)


def test_a_bad_answer_names_the_controller_the_step_and_what_is_needed():
    e = bad_answer("pd", [1.0, float("nan")], 7, 1)
    assert isinstance(e, E.LocalProtocolError) and e.step == 7
    assert "controller 'pd' returned [1.0, nan] for step 7: it must return 1 finite value(s)" in str(e)
