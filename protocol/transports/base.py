"""What every transport offers the protocol layer: a Listener on the plant's side and a
Connection on both sides; protocol.channel.Channel runs on any Connection. tcp.py, memory.py
and zenoh/ implement these two contracts, `protocol.transports.listen` / `connect` pick one
by the endpoint's scheme, and tests/protocol/transports/test_conformance.py holds every
transport to the text below (SPEC.md §2 is the wire side of it)."""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable


@runtime_checkable
class Connection(Protocol):
    """One link to one peer that carries whole messages, in order, both ways.

    `peer` names the other side (it appears in every error message).

    `send(payload)` hands over one whole payload (the msgpack bytes of SPEC.md §3; a stream
    transport adds and strips its own framing). A payload above this side's frame limit is a
    LocalProtocolError and nothing is sent; a link that is gone is PeerClosed.

    `recv(timeout)` returns the next whole payload. Every wait has its deadline: nothing
    within `timeout` seconds (0 means: only what is already there) is PeerTimeout, and the
    connection survives it (a later recv gets the message). After the peer closed, recv still
    returns everything it sent before, then raises PeerClosed; a peer process that died is
    PeerClosed as soon as the transport can tell, not at the deadline. A frame above the
    limit is FrameTooLarge, raised without reading the announced body.

    Optional: `limit_recv(n)` narrows the frame limit of recv to n bytes (None: back to the
    configured one); the plant's admission uses it before WELCOME, where a HELLO is small
    (tcp.py has it; a transport without it keeps its configured limit for strangers too).

    `close()` may be called any number of times, from any thread, and never raises; a recv
    blocked on another thread wakes with a TransportError. Every error is one of
    protocol.errors (no socket or zenoh exception ever escapes)."""

    peer: str

    def send(self, payload: bytes) -> None: ...

    def recv(self, timeout: float) -> bytes: ...

    def close(self) -> None: ...


@runtime_checkable
class Listener(Protocol):
    """Where a plant waits for its peers: one Connection per client that connects.

    `address` is the endpoint a client connects to, with the real port when port 0 was
    asked for (`tcp://127.0.0.1:40211`). `locators` is every address the transport really
    listens on (a Zenoh configuration file may add interfaces the endpoint does not show):
    the bind check of plant_server/serving/security.py reads it.

    `accept(timeout)` returns the next client's Connection, PeerTimeout when none came within
    `timeout` seconds, and a TransportError once the listener is closed. `close()` stops
    listening (a blocked accept wakes) and never raises. Close the accepted connections
    first: whether they outlive their listener depends on the transport (TCP's and memory's
    do, Zenoh's share the listener's session).
    """

    address: str
    locators: Sequence[str]

    def accept(self, timeout: float) -> Connection: ...

    def close(self) -> None: ...
