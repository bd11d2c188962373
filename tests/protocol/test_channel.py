"""Channel.recv_step has one result type: a Step, from the hot path or the full one; any other
message the table allows where a step was expected is NotAStep (carrying it), anything else
raises. Over the memory transport (real connections, no sockets)."""
import uuid

import pytest

from protocol import errors as E
from protocol.channel import Channel, NotAStep
from protocol.codec import encode_control
from protocol.lockstep import Side
from protocol.messages import (PROTOCOL, Activate, Bye, ControlSignal, Deactivate, Hello, MsgType, ServerHello,
                               Signal, Step, Welcome)
from protocol.transports import connect, listen

STATE, CONTROL = int(MsgType.STATE), int(MsgType.CONTROL)


@pytest.fixture
def pair():
    """(plant channel, controller channel) after the handshake; the controller is active at
    step 0 unless the test says otherwise (see `handshake`)."""
    lst = listen(f"memory://ch-{uuid.uuid4().hex[:8]}")
    c = connect(lst.address, 1.0)
    s = lst.accept(1.0)
    yield Channel(s, Side.SERVER), Channel(c, Side.CLIENT)
    s.close(), c.close(), lst.close()


def handshake(plant, ctl, *, active=True, shadow=False):
    w = Welcome("s", 0.001, 0.0, 100, (Signal("y1", ""), Signal("y2", "")), (ControlSignal("u", "", -1, 1),),
                {}, "h", active)
    for m, tx, rx in ((ServerHello(PROTOCOL, "p", b"n"), plant, ctl),
                      (Hello(PROTOCOL, "controller", "c", shadow=shadow, standby=shadow), ctl, plant), (w, plant, ctl)):
        tx.send(m)
        rx.recv(1.0)


def test_a_step_both_ways_is_a_step(pair):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.send_state(0, [1.0, 2.0])
    got = ctl.recv_step(1.0, STATE)
    assert type(got) is Step and got == Step(0, [1.0, 2.0]) and got.k == 0 and got.values == [1.0, 2.0]
    ctl.send_control(0, [0.5])
    assert plant.recv_step(1.0, CONTROL, step=0) == Step(0, [0.5])


def test_a_shadow_takes_the_full_path_and_still_gets_a_step(pair):
    plant, ctl = pair
    handshake(plant, ctl, active=False, shadow=True)  # no expected step index: not the hot path
    plant.send_state(3, [1.0, 2.0])
    got = ctl.recv_step(1.0, STATE)
    assert type(got) is Step and got == (3, [1.0, 2.0])


@pytest.mark.parametrize("message", [Bye("finished"), Activate(5, ((4.0, 1.0, 2.0),)), Deactivate(5)],
                         ids=lambda m: m.type.name)
def test_another_allowed_message_is_not_a_step_and_carries_it(pair, message):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.send(message)
    with pytest.raises(NotAStep) as ei:
        ctl.recv_step(1.0, STATE)
    assert ei.value.message == message
    assert not isinstance(ei.value, E.PantocosimError)  # not an error: the caller acts on it


def test_what_the_table_forbids_raises_on_either_path(pair):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.send_state(0, [1.0, 2.0])
    ctl.recv_step(1.0, STATE)
    ctl.conn.send(encode_control(1, [0.5]))  # below the channel: the wrong step
    with pytest.raises(E.WrongStep):
        plant.recv_step(1.0, CONTROL, step=0)


def test_an_error_from_the_peer_is_peer_error_not_a_step(pair):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.send_state(0, [1.0, 2.0])
    ctl.recv_step(1.0, STATE)
    ctl.fail(E.LocalProtocolError("controller crashed"))
    with pytest.raises(E.PeerError, match="controller crashed"):
        plant.recv_step(1.0, CONTROL, step=0)


def test_give_up_tells_a_peer_that_broke_the_protocol_and_only_closes_otherwise(pair):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.give_up(E.WrongStep("CONTROL for step 1", step=0))
    with pytest.raises(E.PeerError, match="wrong-step"):
        ctl.recv_step(1.0, STATE)


def test_give_up_over_a_lost_connection_sends_nothing(pair):
    plant, ctl = pair
    handshake(plant, ctl)
    plant.give_up(E.PeerTimeout("no answer", step=0))
    with pytest.raises(E.PeerClosed):
        ctl.recv_step(1.0, STATE)
