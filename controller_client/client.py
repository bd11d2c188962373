"""The controller side of the lockstep: connect, handshake, then answer every STATE with
one CONTROL until the plant says BYE. The mirror of plant_server/serving/server.py."""
from __future__ import annotations

from dataclasses import dataclass

from protocol import errors as E
from protocol.channel import Channel, NotAStep
from protocol.handshake import client_handshake as handshake
from protocol.messages import Activate, Bye, Deactivate, MsgType, Welcome
from protocol.transports import connect
from protocol.vectors import bad_answer

from controller_client.controller import Closes, Controller, WarmStart

STATE = int(MsgType.STATE)


@dataclass
class ClientResult:
    steps_answered: int
    bye: Bye | None
    welcome: Welcome


def run_controller(controller: Controller, endpoint: str, *, name: str = "controller", token: bytes | None = None,
                   connect_timeout: float = 10.0, idle_timeout: float = 3600.0, standby: bool = False,
                   shadow: bool = False, takeover: bool = False,
                   transport_options: dict | None = None) -> ClientResult:
    """Serve `controller` (see controller_client/controller.py) to the plant at `endpoint`
    until the run ends, then close it when it has a close() (Closes).

    The wait for each STATE has a deadline: the plant's step deadline while active (a
    plant that stops talking mid-run is dead), `idle_timeout` while standby.
    """
    conn = connect(endpoint, connect_timeout, **(transport_options or {}))
    ch = None
    answered = 0
    try:
        ch, welcome = handshake(conn, name=name, role="controller", token=token, timeout=connect_timeout,
                                standby=standby, shadow=shadow, takeover=takeover)
        controller.reset(welcome)
        active = welcome.active
        # The plant may take a moment between WELCOME and step 0 (other peers, plots).
        wait = max(welcome.step_deadline, connect_timeout) if active else idle_timeout
        last = None  # the step this controller answered last
        while True:
            try:
                k, y = ch.recv_step(wait, STATE)
            except E.PeerTimeout as e:
                if not active:
                    raise
                since = f"CONTROL {last}" if last is not None else "WELCOME"
                raise E.PeerTimeout(f"the plant went quiet: no STATE within {wait:g} s of {since} (the plant side "
                                    "stalled, not this controller)", peer=e.peer) from None
            except NotAStep as other:
                m = other.message
                if isinstance(m, Bye):
                    ch.close()
                    return ClientResult(answered, m, welcome)
                if isinstance(m, Activate):
                    # Bumpless transfer: a controller with memory starts from the recent past.
                    if isinstance(controller, WarmStart):
                        controller.warm_start(m.k, m.history)
                    active, wait = True, welcome.step_deadline
                elif isinstance(m, Deactivate):
                    if m.leave:
                        ch.close()
                        return ClientResult(answered, None, welcome)
                    active, wait = False, idle_timeout
                continue
            u = controller(k, y)
            try:
                ch.send_control(k, u)  # the lockstep checks u (length, finite) before sending
            except E.LocalProtocolError:
                raise bad_answer(name, u, k, len(welcome.controls)) from None
            answered += 1
            last = k
            wait = welcome.step_deadline if active else idle_timeout
    except E.Rejected:
        raise
    except E.PantocosimError as e:
        _give_up(ch, conn, e)
        raise
    except BaseException as e:
        _give_up(ch, conn, E.LocalProtocolError(f"controller {name!r} crashed: {e!r}"))
        raise
    finally:
        if isinstance(controller, Closes):  # e.g. an FMU: terminate and free it
            controller.close()


def _give_up(ch: Channel | None, conn, error: E.PantocosimError) -> None:
    """Tell the plant why (ERROR) when the connection still allows it, then close."""
    if ch is not None:
        ch.fail(error)
    else:
        conn.close()
