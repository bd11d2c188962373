"""Inline transport: the controller answers inside the plant's own thread. Sending a payload
to the client end calls the client's `on_payload`, which reads it from its end (through its
own Channel: codec and lockstep checks as on any transport) and may send its answer, which
waits in the plant's inbox. No thread, no queue hand-off, no bytes leave the process.

A client on this transport never blocks: it is handed each message (controller_client/
inline.py). So the plant's `recv` never waits either: an answer is there once `send`
returned, or it never comes (PeerTimeout at once, PeerClosed when the client has closed).
Connections are accepted by a MemoryListener (the same registry of in-process listeners).
"""
from __future__ import annotations

from collections import deque
from typing import Callable

from ..endpoints import Endpoint
from ..errors import ConnectError, PeerClosed, PeerTimeout
from .memory import find_listener


class InlineEnd:
    """One end of an inline connection. `send` appends to the other end's inbox and, when that
    end reacts to what it is handed (the controller's: `on_payload`), calls it at once; `recv`
    takes from this end's inbox and never waits."""

    __slots__ = ("other", "inbox", "on_payload", "closed", "peer", "_nothing")

    def __init__(self, peer: str, nothing: str, on_payload: Callable[[], None] | None = None):
        self.other: InlineEnd | None = None
        self.inbox: deque[bytes] = deque()
        self.on_payload = on_payload
        self.closed = False
        self.peer = peer
        self._nothing = nothing  # what an empty inbox means, for PeerTimeout

    def send(self, payload: bytes) -> None:
        other = self.other
        if self.closed or other.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        other.inbox.append(payload)
        if other.on_payload is not None:
            other.on_payload()

    def recv(self, timeout: float) -> bytes:
        if self.inbox:
            return self.inbox.popleft()
        if self.closed or self.other.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        raise PeerTimeout(self._nothing, peer=self.peer)

    def close(self) -> None:
        self.closed = True


def connect(endpoint: Endpoint, on_payload: Callable[[], None]) -> InlineEnd:
    """Offer a connection to the plant listening at `endpoint` in this process; its handshake
    starts when the plant accepts it (on_payload is then called with SERVER_HELLO)."""
    listener = find_listener(endpoint)
    if listener is None:
        raise ConnectError(f"nothing listens on {endpoint} in this process")
    plant = InlineEnd(f"inline client of {endpoint}", "no answer: an inline controller answers while the plant sends")
    client = InlineEnd(f"server {endpoint}", "nothing was handed to this inline client", on_payload)
    plant.other, client.other = client, plant
    listener.offer(plant)
    return client
