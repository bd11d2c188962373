"""Server side of the handshake: SERVER_HELLO -> HELLO -> WELCOME | REJECT.

Runs on its own thread per connection so that a slow or hostile client never stalls the
stepping loop; what it admits is handed to the loop through `on_admit`.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Callable

from protocol import errors as E
from protocol.auth import NONCE_SIZE, verify
from protocol.channel import Channel
from protocol.lockstep import Side
from protocol.messages import PROTOCOL, ROLES, Hello, Reject, ServerHello, Welcome

from plant_server.serving.limits import MAX_HANDSHAKES, PRE_AUTH_FRAME, RateLimit, name_problem, shown


@dataclass
class Admitted:
    channel: Channel
    hello: Hello
    active: bool = False  # what its WELCOME said


class Admission:
    """Accepts connections from `listener` until stopped, handshaking each on a thread.

    Strangers are bounded (limits.py): at most MAX_HANDSHAKES connections between accept and
    WELCOME/REJECT, started at HANDSHAKE_RATE per second, each reading frames of at most
    PRE_AUTH_FRAME bytes until its WELCOME. An accept() that fails for lack of descriptors or
    buffers is an event and a back-off, never the end of admission."""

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
        self._slots = threading.BoundedSemaphore(MAX_HANDSHAKES)
        self._rate = RateLimit()
        self._acceptor = threading.Thread(target=self._accept_loop, name="pantocosim-accept", daemon=True)

    def start(self) -> None:
        self._acceptor.start()

    def stop(self) -> None:
        self._stop.set()
        self._acceptor.join(timeout=2.0)
        deadline = time.monotonic() + self.handshake_timeout + 1.0  # one deadline for all of them
        for t in self._threads:
            t.join(timeout=max(0.0, deadline - time.monotonic()))

    def _accept_loop(self) -> None:
        failures = 0
        while not self._stop.is_set():
            if not self._slots.acquire(timeout=0.2):
                continue  # MAX_HANDSHAKES strangers are mid-handshake: the rest wait in the backlog
            try:
                conn = self.listener.accept(0.2)
            except E.PeerTimeout:
                self._slots.release()
                continue
            except E.OutOfResources as e:
                self._slots.release()
                if not failures:
                    self.on_event("accept_failed", error=str(e), retry="with back-off, up to 1 s")
                failures += 1
                self._stop.wait(min(1.0, 0.01 * 2 ** min(failures, 7)))
                continue
            except E.TransportError:
                self._slots.release()
                return
            if failures:
                self.on_event("accept_recovered", failed_attempts=failures)
                failures = 0
            t = threading.Thread(target=self._handshake, args=(conn,), name="pantocosim-handshake",
                                 daemon=True)
            self._threads = [x for x in self._threads if x.is_alive()] + [t]
            t.start()
            if not self._rate.wait(self._stop):
                return

    def _handshake(self, conn) -> None:
        try:
            admitted = self._greet(conn)
        finally:
            self._slots.release()  # admitted or not, it is no stranger in the handshake any more
        if admitted is not None:
            self.on_admit(admitted)

    def _greet(self, conn) -> Admitted | None:
        """SERVER_HELLO, HELLO, then the checks in SPEC.md §6.4's order: WELCOME or REJECT."""
        ch = Channel(conn, Side.SERVER)
        limit = getattr(conn, "limit_recv", None)  # framed transports: a HELLO is small
        if limit is not None:
            limit(PRE_AUTH_FRAME)
        nonce = os.urandom(NONCE_SIZE)
        try:
            ch.send(ServerHello(PROTOCOL, self.server_name, nonce))
            hello = ch.recv(self.handshake_timeout)
        except E.VersionMismatch as e:
            return self._refuse(ch, "version", e.message)
        except E.PantocosimError as e:
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            ch.give_up(e)
            return None
        own = self.controller_token is not None and hello.role == "controller"
        if not verify(self.controller_token if own else self.token, nonce, hello.auth):
            what = "no auth" if hello.auth is None else "wrong auth"
            return self._refuse(ch, "auth", f"{what}: this run admits only the controllers it started (plant-server "
                                "run gives them a one-time secret); to bring your own, use plant-server serve" if own else
                                f"{what}: this server needs HMAC-SHA256(token, nonce); "
                                "set PANTOCOSIM_TOKEN (or PANTOCOSIM_TOKEN_FILE) to the server's token")
        if hello.role not in ROLES:
            return self._refuse(ch, "role", f"unknown role {shown(hello.role)}; roles are {', '.join(ROLES)}")
        if (why := name_problem(hello.name)) is not None:
            return self._refuse(ch, "name", f"name {shown(hello.name)} refused: {why}")
        ch.peer = f"{hello.role} {hello.name!r} ({conn.peer})"
        reply = self.make_welcome(hello)
        if isinstance(reply, Reject):
            return self._refuse(ch, reply.code, reply.reason)
        if self.tap_for is not None:
            ch.tap = self.tap_for(hello.name)
        if limit is not None:
            limit(None)
        try:
            ch.send(reply)
        except E.PantocosimError as e:  # incl. a WELCOME too big for the frame limit
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            self.on_lost(hello)
            ch.fail(e)
            return None
        self.on_event("connected", peer=ch.peer, role=hello.role, name=hello.name, active=reply.active)
        return Admitted(ch, hello, reply.active)

    def _refuse(self, ch: Channel, code: str, reason: str) -> None:
        self.on_event("rejected", peer=ch.peer, code=code, reason=reason)
        try:
            ch.send(Reject(code, reason))
        except E.PantocosimError:
            pass
        ch.close()
