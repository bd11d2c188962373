"""Server side of the handshake: SERVER_HELLO -> HELLO -> WELCOME | REJECT.

Runs on its own thread per connection so that a slow or hostile client never stalls the
stepping loop; what it admits is handed to the loop through `on_admit`.
"""
from __future__ import annotations

import os
import selectors
import threading
import time
from dataclasses import dataclass
from typing import Callable

from protocol import errors as E
from protocol.auth import NONCE_SIZE, verify
from protocol.channel import Channel
from protocol.lockstep import Side
from protocol.messages import PROTOCOL, REVISION, ROLES, Hello, Reject, ServerHello, Welcome
from protocol.transports.base import HasDescriptor, LimitsRecv

from plant_server.serving.limits import (
    FIRST_BYTES_S, MAX_HANDSHAKES, PRE_AUTH_FRAME, SILENT_EVICT_S, RateLimit, name_problem, shown,
)


@dataclass
class Admitted:
    channel: Channel
    hello: Hello
    active: bool = False  # what its WELCOME said


class Admission:
    """Accepts connections from `listener` until stopped, handshaking each on a thread.

    Strangers are bounded (limits.py): at most MAX_HANDSHAKES connections between accept and
    WELCOME/REJECT, each reading frames of at most PRE_AUTH_FRAME bytes until its WELCOME.
    Silence holds nothing: a connection that can be waited on (TCP) gets SERVER_HELLO at once
    and then waits, without a thread, for its first bytes: FIRST_BYTES_S at most, and when
    every slot is taken the oldest silent one (silent SILENT_EVICT_S or longer) makes room for
    the next. Only a connection that has spoken gets a handshake thread, started at
    HANDSHAKE_RATE per second. An accept() that fails for lack of descriptors or buffers is an
    event and a back-off, never the end of admission."""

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
        self._quiet_lock = threading.Lock()
        self._quiet: dict[int, tuple] = {}  # fd -> (channel, nonce, conn, since): greeted, not yet spoken
        self._selector = selectors.DefaultSelector()
        self._silent = 0                     # connections closed for silence since the last event
        self._silent_said = time.monotonic()
        self._watcher = threading.Thread(target=self._watch_quiet, name="pantocosim-preauth", daemon=True)

    def start(self) -> None:
        self._acceptor.start()
        self._watcher.start()

    def stop(self) -> None:
        self._stop.set()
        self._acceptor.join(timeout=2.0)
        self._watcher.join(timeout=2.0)
        with self._quiet_lock:
            quiet, self._quiet = list(self._quiet.values()), {}
        for ch, *_ in quiet:
            ch.close()
        self._selector.close()
        self._say_silent(force=True)
        deadline = time.monotonic() + self.handshake_timeout + 1.0  # one deadline for all of them
        for t in self._threads:
            t.join(timeout=max(0.0, deadline - time.monotonic()))

    def _accept_loop(self) -> None:
        failures = 0
        while not self._stop.is_set():
            if not self._slots.acquire(timeout=0.05):
                self._evict_silent()  # MAX_HANDSHAKES in flight: silence makes room, else the rest wait
                continue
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
            if isinstance(conn, HasDescriptor):
                self._greet_quietly(conn)  # no thread until it speaks
                continue
            self._start_thread(self._handshake, conn)
            if not self._rate.wait(self._stop):
                return

    def _start_thread(self, target, *args) -> None:
        t = threading.Thread(target=target, args=args, name="pantocosim-handshake", daemon=True)
        self._threads = [x for x in self._threads if x.is_alive()] + [t]
        t.start()

    def _handshake(self, conn) -> None:
        try:
            admitted = self._greet(conn)
        finally:
            self._slots.release()  # admitted or not, it is no stranger in the handshake any more
        if admitted is not None:
            self.on_admit(admitted)

    # --- before the first bytes: no thread, a deadline, room made by the oldest silent one -----

    def _greet_quietly(self, conn) -> None:
        ch, nonce = self._open(conn)
        try:
            ch.send(ServerHello(PROTOCOL, self.server_name, nonce, REVISION))
            fd = conn.fileno()
            with self._quiet_lock:
                self._quiet[fd] = (ch, nonce, conn, time.monotonic())
                self._selector.register(fd, selectors.EVENT_READ)
        except (E.PantocosimError, OSError, ValueError) as e:
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            ch.close()
            self._slots.release()

    def _take_quiet(self, fd: int):
        with self._quiet_lock:
            entry = self._quiet.pop(fd, None)
            if entry is not None:
                try:
                    self._selector.unregister(fd)
                except (KeyError, ValueError, OSError):
                    pass
        return entry

    def _watch_quiet(self) -> None:
        while not self._stop.is_set():
            try:
                ready = self._selector.select(0.05)
            except (OSError, ValueError):  # closed at stop
                return
            for key, _ in ready:
                entry = self._take_quiet(key.fd)
                if entry is None:
                    continue
                if not self._rate.wait(self._stop):
                    entry[0].close()
                    self._slots.release()
                    return
                self._start_thread(self._answered, *entry[:3])
            now = time.monotonic()
            with self._quiet_lock:
                expired = [fd for fd, e in self._quiet.items() if now - e[3] >= self._first_bytes_s]
            for fd in expired:
                if (entry := self._take_quiet(fd)) is not None:
                    self._close_silent(entry)
            self._say_silent()

    def _evict_silent(self) -> None:
        """Every slot is taken: close the oldest connection that has said nothing for SILENT_EVICT_S."""
        now = time.monotonic()
        with self._quiet_lock:
            old = [(e[3], fd) for fd, e in self._quiet.items() if now - e[3] >= SILENT_EVICT_S]
        if old and (entry := self._take_quiet(min(old)[1])) is not None:
            self._close_silent(entry)

    def _close_silent(self, entry) -> None:
        entry[0].close()
        self._silent += 1
        self._slots.release()

    def _say_silent(self, force: bool = False) -> None:
        """One event now and then for the connections closed for silence (not one each: a flood of them)."""
        if self._silent and (force or time.monotonic() - self._silent_said >= 10.0):
            self.on_event("silent_connections_closed", count=self._silent,
                          rule=f"a connection must start its HELLO within {self._first_bytes_s:g} s of SERVER_HELLO; "
                               f"when all {MAX_HANDSHAKES} handshake slots are taken, one silent for "
                               f"{SILENT_EVICT_S:g} s makes room")
            self._silent, self._silent_said = 0, time.monotonic()

    @property
    def _first_bytes_s(self) -> float:
        return min(FIRST_BYTES_S, self.handshake_timeout)

    def _answered(self, ch: Channel, nonce: bytes, conn) -> None:
        try:
            admitted = self._after_server_hello(ch, nonce, conn)
        finally:
            self._slots.release()
        if admitted is not None:
            self.on_admit(admitted)

    # --- the handshake ----------------------------------------------------------------------

    def _open(self, conn) -> tuple[Channel, bytes]:
        ch = Channel(conn, Side.SERVER)
        if isinstance(conn, LimitsRecv):  # framed transports: a HELLO is small
            conn.limit_recv(PRE_AUTH_FRAME)
        return ch, os.urandom(NONCE_SIZE)

    def _greet(self, conn) -> Admitted | None:
        """SERVER_HELLO, HELLO, then the checks in SPEC.md §6.4's order: WELCOME or REJECT."""
        ch, nonce = self._open(conn)
        try:
            ch.send(ServerHello(PROTOCOL, self.server_name, nonce, REVISION))
        except E.PantocosimError as e:
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            ch.give_up(e)
            return None
        return self._after_server_hello(ch, nonce, conn)

    def _after_server_hello(self, ch: Channel, nonce: bytes, conn) -> Admitted | None:
        try:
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
        if isinstance(conn, LimitsRecv):
            conn.limit_recv(None)  # admitted: back to the configured frame limit
        try:
            ch.send(reply)
        except E.PantocosimError as e:  # incl. a WELCOME too big for the frame limit
            self.on_event("bad_handshake", peer=ch.peer, error=str(e))
            self.on_lost(hello)
            ch.fail(e)
            return None
        group = {} if reply.group is None else {"group": reply.group}  # one pantograph's controller
        self.on_event("connected", peer=ch.peer, role=hello.role, name=hello.name, active=reply.active, **group)
        return Admitted(ch, hello, reply.active)

    def _refuse(self, ch: Channel, code: str, reason: str) -> None:
        self.on_event("rejected", peer=ch.peer, code=code, reason=reason)
        try:
            ch.send(Reject(code, reason))
        except E.PantocosimError:
            pass
        ch.close()
