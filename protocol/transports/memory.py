"""In-process transport: a pair of queues per connection. The reference for determinism
(no bytes leave the process) and the way to run plant and controller in one process."""
from __future__ import annotations

import threading
from collections import deque

from ..endpoints import Endpoint
from ..errors import ConnectError, PeerClosed, PeerTimeout

_listeners: dict[str, "MemoryListener"] = {}
_registry_lock = threading.Lock()


class _Pipe:
    """One direction: a deque guarded by a condition, closable."""

    __slots__ = ("items", "cond", "closed")

    def __init__(self):
        self.items: deque[bytes] = deque()
        self.cond = threading.Condition(threading.Lock())
        self.closed = False


class MemoryConnection:
    def __init__(self, inbox: _Pipe, outbox: _Pipe, peer: str):
        self._in, self._out = inbox, outbox
        self.peer = peer

    def send(self, payload: bytes) -> None:
        out = self._out
        with out.cond:
            if out.closed:
                raise PeerClosed("peer closed the connection", peer=self.peer)
            out.items.append(bytes(payload))
            out.cond.notify()

    def recv(self, timeout: float) -> bytes:
        pipe = self._in
        with pipe.cond:
            if not pipe.items and not pipe.closed:
                pipe.cond.wait_for(lambda: pipe.items or pipe.closed, timeout)
            if pipe.items:
                return pipe.items.popleft()
            if pipe.closed:
                raise PeerClosed("peer closed the connection", peer=self.peer)
            raise PeerTimeout(f"no message within {timeout:g} s", peer=self.peer)

    def close(self) -> None:
        for pipe in (self._in, self._out):
            with pipe.cond:
                pipe.closed = True
                pipe.cond.notify_all()


class MemoryListener:
    def __init__(self, endpoint: Endpoint):
        self.endpoint = endpoint
        self.address = str(endpoint)
        self.locators = ()  # nothing outside this process
        self._pending: deque[MemoryConnection] = deque()
        self._cond = threading.Condition()
        self._closed = False
        with _registry_lock:
            if endpoint.name in _listeners:
                raise ConnectError(f"{endpoint} is already in use in this process")
            _listeners[endpoint.name] = self

    def offer(self, conn: MemoryConnection) -> None:
        """A connection for the next accept (memory.connect and inline.connect make them)."""
        with self._cond:
            if self._closed:
                raise ConnectError(f"{self.address} is closed")
            self._pending.append(conn)
            self._cond.notify()

    def accept(self, timeout: float) -> MemoryConnection:
        with self._cond:
            self._cond.wait_for(lambda: self._pending or self._closed, timeout)
            if self._pending:
                return self._pending.popleft()
            if self._closed:
                raise PeerClosed("listener closed", peer=self.address)
            raise PeerTimeout(f"no connection within {timeout:g} s", peer=self.address)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        with _registry_lock:
            if _listeners.get(self.endpoint.name) is self:
                del _listeners[self.endpoint.name]


def find_listener(endpoint: Endpoint) -> MemoryListener | None:
    """The listener of this process at `endpoint`'s name (memory:// and inline:// share them)."""
    with _registry_lock:
        return _listeners.get(endpoint.name)


def connect(endpoint: Endpoint, timeout: float) -> MemoryConnection:
    listener = find_listener(endpoint)
    if listener is None:
        raise ConnectError(f"nothing listens on {endpoint} in this process")
    a, b = _Pipe(), _Pipe()
    listener.offer(MemoryConnection(b, a, peer=f"client of {endpoint}"))
    return MemoryConnection(a, b, peer=f"server {endpoint}")
