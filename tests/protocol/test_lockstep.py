"""The lockstep state machine: one table, both sides; each violation its own error type,
named with the peer and the step."""
import math

import pytest

from protocol import errors as E
from protocol.lockstep import Lockstep, Side, St, TRANSITIONS
from protocol.messages import (
    PROTOCOL, Activate, Bye, Control, ControlSignal, Deactivate, Error, Hello, ServerHello, Signal,
    State, Swap, SwapResult, Welcome,
)


def welcome(active=True, start=0):
    return Welcome("s", 0.001, 0.0, 100, (Signal("a", "m"), Signal("b", "m")),
                   (ControlSignal("force", "N", -1, 1),), {}, "h", active, start)


def pair(role="controller", active=True):
    """Server and client machines driven through a handshake, kept in step."""
    srv, cli = Lockstep(Side.SERVER, "controller 'pd'"), Lockstep(Side.CLIENT, "plant")
    for m, sender, receiver in [
        (ServerHello(PROTOCOL, "p", b"n"), srv, cli),
        (Hello(PROTOCOL, role, "pd"), cli, srv),
        (welcome(active), srv, cli),
    ]:
        sender.send(m)
        receiver.receive(m)
    return srv, cli


def exchange(srv, cli, m):
    sender, receiver = (srv, cli) if isinstance(m, (State, Activate, Deactivate, Bye, SwapResult)) else (cli, srv)
    sender.send(m)
    receiver.receive(m)


def test_handshake_then_steps():
    srv, cli = pair()
    assert srv.state is cli.state is St.IDLE
    for k in range(3):
        exchange(srv, cli, State(k, (1.0, 2.0)))
        assert srv.state is cli.state is St.AWAIT_CONTROL
        exchange(srv, cli, Control(k, (0.5,)))
    exchange(srv, cli, Bye("done"))
    assert srv.closed and cli.closed


def test_table_is_shared_and_has_no_dead_states():
    targets = set(TRANSITIONS.values()) | {St.IDLE, St.ADMIN_IDLE, St.OBSERVING}
    sources = {s for s, _, _ in TRANSITIONS}
    assert targets - sources == {St.CLOSED}


def server_at_step(k=0):
    srv, cli = pair()
    for i in range(k):
        exchange(srv, cli, State(i, (1.0, 2.0)))
        exchange(srv, cli, Control(i, (0.0,)))
    exchange(srv, cli, State(k, (1.0, 2.0)))
    return srv


def test_control_for_wrong_step():
    srv = server_at_step(4)
    with pytest.raises(E.WrongStep) as ei:
        srv.receive(Control(5, (0.0,)))
    assert ei.value.step == 4 and ei.value.peer == "controller 'pd'"
    assert "open step is 4" in str(ei.value)


def test_second_control_for_the_same_step():
    srv = server_at_step(2)
    srv.receive(Control(2, (0.0,)))
    with pytest.raises(E.DuplicateControl, match="step 2"):
        srv.receive(Control(2, (0.0,)))


def test_wrong_vector_length():
    srv = server_at_step(1)
    with pytest.raises(E.WrongLength, match="carries 2 values, the session has 1 controls") as ei:
        srv.receive(Control(1, (0.0, 1.0)))
    assert ei.value.step == 1


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values(bad):
    srv = server_at_step(3)
    with pytest.raises(E.NonFiniteValue, match="value 0") as ei:
        srv.receive(Control(3, (bad,)))
    assert ei.value.step == 3 and "controller 'pd'" in str(ei.value)


def test_version_mismatch_names_both_versions():
    srv = Lockstep(Side.SERVER, "client x")
    srv.send(ServerHello(PROTOCOL, "p", b"n"))
    with pytest.raises(E.VersionMismatch, match="pantocosim/9.*pantocosim/1"):
        srv.receive(Hello("pantocosim/9", "controller", "x"))
    assert srv.state is St.AWAIT_WELCOME  # only REJECT can follow


def test_unknown_role():
    # received: a well-formed HELLO; the server answers REJECT role after its auth check (SPEC §6.4)
    srv = Lockstep(Side.SERVER)
    srv.send(ServerHello(PROTOCOL, "p", b"n"))
    srv.receive(Hello(PROTOCOL, "pilot", "x"))
    assert srv.state is St.AWAIT_WELCOME  # only REJECT can follow
    with pytest.raises(E.LocalProtocolError):
        srv.send(Welcome("s", 0.001, 0.0, 1, (), (), {}, "", False))
    # sent: our own bug, caught before it leaves
    cli = Lockstep(Side.CLIENT)
    cli.receive(ServerHello(PROTOCOL, "p", b"n"))
    with pytest.raises(E.LocalProtocolError, match="unknown role"):
        cli.send(Hello(PROTOCOL, "pilot", "x"))


def test_messages_out_of_order():
    srv, cli = pair()
    with pytest.raises(E.UnexpectedMessage, match="no STATE is waiting"):
        srv.receive(Control(0, (0.0,)))
    with pytest.raises(E.UnexpectedMessage):
        cli.receive(Hello(PROTOCOL, "controller", "x"))
    with pytest.raises(E.UnexpectedMessage):
        srv.receive(Swap("x"))  # only admins swap


def test_state_must_follow_the_step_sequence():
    srv, cli = pair()
    exchange(srv, cli, State(0, (1.0, 2.0)))
    exchange(srv, cli, Control(0, (0.0,)))
    with pytest.raises(E.WrongStep, match="expected step 1"):
        cli.receive(State(2, (1.0, 2.0)))


def test_our_own_mistakes_are_local_errors():
    srv, cli = pair()
    with pytest.raises(E.LocalProtocolError):
        srv.send(State(5, (1.0, 2.0)))
    with pytest.raises(E.LocalProtocolError, match="non-finite"):
        srv.send(State(0, (math.nan, 2.0)))


def test_error_closes_from_any_open_state():
    srv, cli = pair()
    exchange(srv, cli, State(0, (1.0, 2.0)))
    srv.receive(Error("x", "gave up"))
    assert srv.closed
    with pytest.raises(E.UnexpectedMessage, match="closed"):
        srv.receive(Control(0, (0.0,)))


def test_standby_then_activation_starts_at_the_named_step():
    srv, cli = pair(active=False)
    exchange(srv, cli, Activate(40))
    with pytest.raises(E.WrongStep):
        cli.receive(State(41, (1.0, 2.0)))
    exchange(srv, cli, State(40, (1.0, 2.0)))
    exchange(srv, cli, Control(40, (0.0,)))
    exchange(srv, cli, Deactivate(41))
    assert cli.state is St.IDLE


def test_admin_swap_exchange():
    srv, cli = pair(role="admin")
    cli.send(Swap("lqr", 10))
    srv.receive(Swap("lqr", 10))
    srv.send(SwapResult(True, "lqr", 10, 10))
    cli.receive(SwapResult(True, "lqr", 10, 10))
    assert cli.state is St.ADMIN_IDLE
    with pytest.raises(E.UnexpectedMessage):
        cli.receive(State(0, (1.0, 2.0)))


# --- SPEC.md and the machine agree (issue 14, item 16) ------------------------------------


def test_a_doubled_control_is_duplicate_control_also_after_the_next_state():
    # the server sends STATE k+1 as soon as CONTROL k is in: a doubled CONTROL k arrives then
    srv, cli = pair()
    exchange(srv, cli, State(0, (1.0, 2.0)))
    exchange(srv, cli, Control(0, (0.5,)))
    exchange(srv, cli, State(1, (1.0, 2.0)))
    with pytest.raises(E.DuplicateControl, match="second CONTROL for step 0"):
        srv.receive(Control(0, (0.5,)))


def test_deactivate_with_leave_ends_the_connection():
    srv, cli = pair()
    exchange(srv, cli, Deactivate(3, leave=True))
    assert srv.state is St.CLOSED and cli.state is St.CLOSED
    with pytest.raises(E.LocalProtocolError):
        srv.send(State(3, (1.0, 2.0)))


@pytest.mark.parametrize("row, error", [((7.0, 1.0), E.WrongLength), ((7.0, 1.0, 2.0, 3.0), E.WrongLength),
                                        ((7.0, math.nan, 2.0), E.NonFiniteValue), ((9.0, 1.0, 2.0), E.WrongStep)])
def test_activate_history_rows_are_k_and_one_value_per_measurement(row, error):
    srv, cli = pair(active=False)
    with pytest.raises(error):
        cli.receive(Activate(8, ((6.0, 1.0, 2.0), row)))


def test_good_activate_history_is_accepted():
    srv, cli = pair(active=False)
    exchange(srv, cli, Activate(8, ((6.0, 1.0, 2.0), (7.0, 1.5, 2.5))))
    exchange(srv, cli, State(8, (1.0, 2.0)))
