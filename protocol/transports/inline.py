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


class InlinePlantEnd:
    """The plant's end: `send` runs the client's reaction, `recv` takes what it answered."""

    __slots__ = ("client", "inbox", "closed", "peer")

    def __init__(self, peer: str):
        self.client: InlineClientEnd | None = None
        self.inbox: deque[bytes] = deque()
        self.closed = False
        self.peer = peer

    def send(self, payload: bytes) -> None:
        client = self.client
        if self.closed or client.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        client.slot.append(payload)
        client.on_payload()

    def recv(self, timeout: float) -> bytes:
        if self.inbox:
            return self.inbox.popleft()
        if self.closed or self.client.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        raise PeerTimeout("no answer: an inline controller answers while the plant sends", peer=self.peer)

    def close(self) -> None:
        self.closed = True


class InlineClientEnd:
    """The controller's end: `on_payload()` is called with each payload waiting in `slot`."""

    __slots__ = ("plant", "slot", "on_payload", "closed", "peer")

    def __init__(self, plant: InlinePlantEnd, on_payload: Callable[[], None], peer: str):
        self.plant = plant
        self.slot: deque[bytes] = deque()
        self.on_payload = on_payload
        self.closed = False
        self.peer = peer

    def send(self, payload: bytes) -> None:
        if self.closed or self.plant.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        self.plant.inbox.append(payload)

    def recv(self, timeout: float) -> bytes:
        if self.slot:
            return self.slot.popleft()
        if self.closed or self.plant.closed:
            raise PeerClosed("peer closed the connection", peer=self.peer)
        raise PeerTimeout("nothing was handed to this inline client", peer=self.peer)

    def close(self) -> None:
        self.closed = True


def connect(endpoint: Endpoint, on_payload: Callable[[], None]) -> InlineClientEnd:
    """Offer a connection to the plant listening at `endpoint` in this process; its handshake
    starts when the plant accepts it (on_payload is then called with SERVER_HELLO)."""
    listener = find_listener(endpoint)
    if listener is None:
        raise ConnectError(f"nothing listens on {endpoint} in this process")
    plant = InlinePlantEnd(peer=f"inline client of {endpoint}")
    client = InlineClientEnd(plant, on_payload, peer=f"server {endpoint}")
    plant.client = client
    listener._offer(plant)
    return client
