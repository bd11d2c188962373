"""What every transport offers the protocol layer: a Listener on the plant's side and a
Connection on both sides; protocol.channel.Channel runs on any Connection. tcp.py, memory.py
and zenoh/ implement these two contracts, `protocol.transports.listen` / `connect` pick one
by the endpoint's scheme, and tests/protocol/transports/test_conformance.py holds every
transport to the text below (SPEC.md §2 is the wire side of it).

Below the two contracts, the optional capabilities: small Protocols that some transports
have and others do not. Code that can use one asks `isinstance(conn, LimitsRecv)`, never
`hasattr`; tests/protocol/transports/test_conformance.py lists which transport has which."""
from __future__ import annotations

from typing import Callable, Protocol, Sequence, runtime_checkable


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

    Optional capabilities (below): LimitsRecv, LimitsSendBuffer, HasDescriptor, TapsWire,
    ReportsClosed.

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


# --- optional capabilities of a Connection ---------------------------------------------------


@runtime_checkable
class LimitsRecv(Protocol):
    """`limit_recv(n)` narrows the frame limit of recv to n bytes (None: back to the configured
    one). The plant's admission uses it before WELCOME, where a HELLO is small; a transport
    without it keeps its configured limit for strangers too. (tcp)"""

    def limit_recv(self, limit: int | None) -> None: ...


@runtime_checkable
class LimitsSendBuffer(Protocol):
    """`limit_send_buffer(nbytes)` caps what the kernel holds for the peer, so that a slow
    reader's lag shows up in our queue, not in megabytes of socket buffer. (tcp)"""

    def limit_send_buffer(self, nbytes: int) -> None: ...


@runtime_checkable
class HasDescriptor(Protocol):
    """`fileno()` is a descriptor that select() can wait on (readable: the peer said something
    or left), so a quiet peer needs no thread of its own. (tcp)"""

    def fileno(self) -> int: ...


@runtime_checkable
class TapsWire(Protocol):
    """A connection that translates (the raw peer speaks no protocol) shows the bytes it really
    moved to `wire_tap(direction, data, step)` when one is set; protocol.channel.Channel sets
    it with its own tap. (raw+tcp)"""

    wire_tap: Callable[[str, bytes, int], None] | None


@runtime_checkable
class ReportsClosed(Protocol):
    """`closed` is True once the connection is closed: by this side, or by the peer as far as
    the transport has seen. (tcp, raw+tcp, zenoh, inline)"""

    closed: bool


# --- optional capabilities of a Listener -----------------------------------------------------


@runtime_checkable
class LinksOut(Protocol):
    """`connects` is every address the listener's session itself connects to (a Zenoh
    session's connect endpoints: a router elsewhere lets whoever reaches the router in); the
    bind check holds them to the rule of `locators`. (zenoh)"""

    connects: Sequence[str]


@runtime_checkable
class AnonymousPeers(Protocol):
    """Its peers carry no credentials (`anonymous` is True): whoever connects first is not
    trusted as the controller until it answered a step. (raw+tcp)"""

    anonymous: bool
