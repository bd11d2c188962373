"""The controller side of the lockstep: connect, handshake, then answer every STATE with
one CONTROL until the plant says BYE. The mirror of plant_server/serving/server.py.

`Session` is what a controller does with each message once welcomed; `run_controller` waits
for the messages, the inline transport (inline.py) is handed them by the plant's own thread.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from protocol import errors as E
from protocol.channel import Channel, NotAStep
from protocol.handshake import client_handshake as handshake
from protocol.messages import Activate, Bye, Deactivate, Message, MsgType, Welcome
from protocol.transports import connect
from protocol.vectors import bad_answer

from controller_client.controller import ChecksPlant, Closes, Controller, WarmStart

STATE = int(MsgType.STATE)


@dataclass
class ClientResult:
    steps_answered: int
    bye: Bye | None
    welcome: Welcome


class Session:
    """One welcomed controller: answers STATEs, follows ACTIVATE / DEACTIVATE, ends at BYE.
    `wait` is the deadline for the next message: the step deadline while active (a plant that
    stops talking mid-run is dead; in a run with one controller per group, plus WELCOME's
    `hold_wait`, the time the other groups' controllers may take first), `idle_timeout` while standby."""

    def __init__(self, controller: Controller, ch: Channel, welcome: Welcome, name: str, connect_timeout: float,
                 idle_timeout: float):
        self.controller, self.ch, self.welcome, self.name = controller, ch, welcome, name
        self.idle_timeout = idle_timeout
        self.answered = 0
        self.last = None  # the step this controller answered last
        self.active = welcome.active
        cannot = controller.plant_problems(welcome.model or {}) if isinstance(controller, ChecksPlant) else []
        if cannot:  # before reset: said at connect, not when a swap makes it active
            raise E.ConfigError(f"controller {name!r} cannot control this plant: {'; '.join(cannot)}")
        controller.reset(welcome)
        self.step_wait = welcome.step_deadline + welcome.hold_wait  # SPEC §8 "next step"
        # The plant may take a moment between WELCOME and step 0 (other peers, plots).
        self.wait = max(self.step_wait, connect_timeout) if self.active else idle_timeout

    def answer(self, k: int, y) -> None:
        u = self.controller(k, y)
        try:
            self.ch.send_control(k, u)  # the lockstep checks u (length, finite) before sending
        except (E.LocalProtocolError, TypeError):  # TypeError: no sequence at all (a bare float)
            raise bad_answer(self.name, u, k, len(self.welcome.controls)) from None
        self.answered += 1
        self.last = k
        self.wait = self.step_wait if self.active else self.idle_timeout

    def plant_quiet(self, e: E.PeerTimeout) -> E.PeerTimeout:
        """The timeout an active controller reports: the plant side went quiet, not this one."""
        since = f"CONTROL {self.last}" if self.last is not None else "WELCOME"
        return E.PeerTimeout(f"the plant went quiet: no STATE within {self.wait:g} s of {since} (the plant side "
                             "stalled, not this controller)", peer=e.peer)

    def other(self, m: Message) -> ClientResult | None:
        """A message between steps; the result when it ends the session."""
        if isinstance(m, Bye):
            self.ch.close()
            return ClientResult(self.answered, m, self.welcome)
        if isinstance(m, Activate):
            # Bumpless transfer: a controller with memory starts from the recent past.
            if isinstance(self.controller, WarmStart):
                self.controller.warm_start(m.k, m.history)
            self.active, self.wait = True, self.step_wait
        elif isinstance(m, Deactivate):
            if m.leave:
                self.ch.close()
                return ClientResult(self.answered, None, self.welcome)
            self.active, self.wait = False, self.idle_timeout
        return None


def run_controller(controller: Controller, endpoint: str, *, name: str = "controller", token: bytes | None = None,
                   connect_timeout: float = 10.0, idle_timeout: float = 3600.0, standby: bool = False,
                   shadow: bool = False, takeover: bool = False, group: str | None = None,
                   transport_options: dict | None = None,
                   on_welcome: Callable[[Welcome], None] | None = None) -> ClientResult:
    """Serve `controller` (see controller_client/controller.py) to the plant at `endpoint`
    until the run ends, then close it when it has a close() (Closes). Every wait for a STATE
    has a deadline (Session.wait). `on_welcome` is called once the plant has admitted it and
    the controller is reset (the CLI says "connected" then)."""
    conn = connect(endpoint, connect_timeout, token=token, **(transport_options or {}))
    ch = None
    try:
        ch, welcome = handshake(conn, name=name, role="controller", token=token, timeout=connect_timeout,
                                standby=standby, shadow=shadow, takeover=takeover, group=group)
        session = Session(controller, ch, welcome, name, connect_timeout, idle_timeout)
        if on_welcome is not None:
            on_welcome(welcome)
        while True:
            try:
                k, y = ch.recv_step(session.wait, STATE)
            except E.PeerTimeout as e:
                if not session.active:
                    raise
                raise session.plant_quiet(e) from None
            except NotAStep as other:
                if (done := session.other(other.message)) is not None:
                    return done
                continue
            session.answer(k, y)
    except E.Rejected:
        raise
    except BaseException as e:
        give_up(ch, conn, e, name)
        raise
    finally:
        if isinstance(controller, Closes):  # e.g. an FMU: terminate and free it
            controller.close()


def give_up(ch: Channel | None, conn, e: BaseException, name: str) -> None:
    """Tell the plant why (ERROR) when the connection still allows it, then close."""
    error = e if isinstance(e, E.PantocosimError) else E.LocalProtocolError(f"controller {name!r} crashed: {e!r}")
    if ch is not None:
        ch.fail(error)
    else:
        conn.close()
