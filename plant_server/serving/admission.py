"""Server side of the handshake: SERVER_HELLO -> HELLO -> WELCOME | REJECT.

Runs on its own thread per connection so that a slow or hostile client never stalls the
stepping loop; what it admits is handed to the loop through `on_admit`.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Callable

from protocol import errors as E
from protocol.auth import NONCE_SIZE, verify
from protocol.channel import Channel
from protocol.lockstep import Side, St
from protocol.messages import PROTOCOL, Hello, Reject, ServerHello, Welcome


@dataclass
class Admitted:
    channel: Channel
    hello: Hello
    active: bool = False  # what its WELCOME said


class Admission:
    """Accepts connections from `listener` until stopped, handshaking each on a thread."""

    def __init__(self, listener, *, server_name: str, token: bytes | None, handshake_timeout: float,
                 make_welcome: Callable[[Hello], Welcome | Reject], on_admit: Callable[[Admitted], None],
                 on_event: Callable[..., None], tap_for: Callable[[str], object] | None = None,
                 on_lost: Callable[[Hello], None] = lambda hello: None, controller_token: bytes | None = None):
        self.listener = listener
        self.server_name = server_name
        self.token = token
        self.controller_token = controller_token  # plant-server run: only the controllers it started know it
        self.handshake_timeout = handshake_timeout
        self.make_welcome = make_welcome
        self.on_admit = on_admit
        self.on_event = on_event
        self.tap_for = tap_for
        self.on_lost = on_lost  # a WELCOME that could not be delivered frees what it promised
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._acceptor = threading.Thread(target=self._accept_loop, name="pantocosim-accept", daemon=True)

    def start(self) -> None:
        self._acceptor.start()

    def stop(self) -> None:
        self._stop.set()
        self._acceptor.join(timeout=2.0)
        for t in self._threads:
            t.join(timeout=self.handshake_timeout + 1.0)

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn = self.listener.accept(0.2)
            except E.PeerTimeout:
                continue
            except E.TransportError:
                return
            t = threading.Thread(target=self._handshake, args=(conn,), name="pantocosim-handshake",
                                 daemon=True)
            self._threads = [x for x in self._threads if x.is_alive()] + [t]
            t.start()

    def _handshake(self, conn) -> None:
        ch = Channel(conn, Side.SERVER)
        nonce = os.urandom(NONCE_SIZE)
        try:
            ch.send(ServerHello(PROTOCOL, self.server_name, nonce))
            hello = ch.recv(self.handshake_timeout)
        except E.VersionMismatch as e:
            self._refuse(ch, "version", e.message)
            return
        except E.PantocosimError as e:
            if isinstance(e, E.RemoteProtocolError) and ch.machine.state is St.AWAIT_WELCOME:
                self._refuse(ch, "role" if "role" in e.message else e.code, e.message)  # an unacceptable HELLO
                return
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            ch.give_up(e)
            return
        own = self.controller_token is not None and hello.role == "controller"
        if not verify(self.controller_token if own else self.token, nonce, hello.auth):
            what = "no auth" if hello.auth is None else "wrong auth"
            self._refuse(ch, "auth", f"{what}: this run admits only the controllers it started (plant-server "
                         "run gives them a one-time secret); to bring your own, use plant-server serve" if own else
                         f"{what}: this server needs HMAC-SHA256(token, nonce); "
                         "set PANTOCOSIM_TOKEN (or PANTOCOSIM_TOKEN_FILE) to the server's token")
            return
        ch.peer = f"{hello.role} {hello.name!r} ({conn.peer})"
        reply = self.make_welcome(hello)
        if isinstance(reply, Reject):
            self._refuse(ch, reply.code, reply.reason)
            return
        if self.tap_for is not None:
            ch.tap = self.tap_for(hello.name)
        try:
            ch.send(reply)
        except E.PantocosimError as e:  # incl. a WELCOME too big for the frame limit
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            self.on_lost(hello)
            ch.fail(e)
            return
        self.on_event("connected", peer=ch.peer, role=hello.role, name=hello.name, active=reply.active)
        self.on_admit(Admitted(ch, hello, reply.active))

    def _refuse(self, ch: Channel, code: str, reason: str) -> None:
        self.on_event("rejected", peer=ch.peer, code=code, reason=reason)
        try:
            ch.send(Reject(code, reason))
        except E.PantocosimError:
            pass
        ch.close()
