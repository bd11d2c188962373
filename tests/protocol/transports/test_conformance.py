"""The transport contract, passed by every transport (memory, tcp, zenoh), at the Connection
level: whole messages in order, deadlines, close, several clients, size limits, a killed
peer process; and which optional capabilities each transport has. Through the protocol on
top (handshake and steps, bad CONTROLs refused with their error code, a killed or frozen
controller process): test_conformance_protocol.py; whole scenarios (swap, shadow, the same
trace bit for bit on every transport): test_conformance_scenarios.py."""
from __future__ import annotations

import os
import signal
import socket
import threading
import time
from typing import Protocol

import pytest

from tests.kit import LOAD_SLACK
from protocol import errors as E
from protocol.transports import connect, listen
from protocol.transports import base
from protocol.transports.base import Connection, Listener
from protocol.transports.inline import connect as inline_connect
from tests.protocol.transports.transport_kit import child, endpoint, raises_within

pytestmark = pytest.mark.processes

CHUNK = 16 * 1024  # the zenoh transport's sample size: messages around it are the interesting ones


def open_pair(kind: str, **listen_options):
    lst = listen(endpoint(kind), **listen_options)
    box: dict = {}
    t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
    t.start()
    try:
        c = connect(lst.address, 10.0)
    finally:
        t.join(10.0)
    return lst, box["s"], c


@pytest.fixture
def pair(kind):
    lst, s, c = open_pair(kind)
    yield s, c
    c.close()
    s.close()
    lst.close()


# --- the Connection level ------------------------------------------------------------------


def test_messages_arrive_whole_and_in_order_both_ways(pair):
    s, c = pair
    assert isinstance(s, Connection) and isinstance(c, Connection)
    assert isinstance(s.peer, str) and isinstance(c.peer, str) and s.peer and c.peer
    payloads = [b"\x01", b"a" * (CHUNK - 1), b"b" * CHUNK, b"c" * (CHUNK + 1), os.urandom(300_000),
                bytes(range(256)) * 4, os.urandom(1 << 20)]
    for p in payloads:
        c.send(p)
    assert [s.recv(5.0) for _ in payloads] == payloads
    for p in reversed(payloads):
        s.send(p)
    assert [c.recv(5.0) for _ in payloads] == payloads[::-1]


def test_recv_times_out_on_time_and_the_connection_survives(pair):
    s, c = pair
    _, took = raises_within(E.PeerTimeout, 0.3 + LOAD_SLACK, s.recv, 0.3)
    assert took >= 0.25
    raises_within(E.PeerTimeout, LOAD_SLACK, c.recv, 0.0)
    c.send(b"after the timeout")
    assert s.recv(5.0) == b"after the timeout"
    s.send(b"and back")
    assert c.recv(5.0) == b"and back"


@pytest.mark.parametrize("closer", ["client", "server"])
def test_close_is_peer_closed_after_everything_sent_before_it(pair, closer):
    s, c = pair
    a, b = (c, s) if closer == "client" else (s, c)
    a.send(b"one")
    a.send(b"x" * (3 * CHUNK))
    a.close()
    assert b.recv(5.0) == b"one"
    assert b.recv(5.0) == b"x" * (3 * CHUNK)
    err, _ = raises_within(E.PeerClosed, 10.0 + LOAD_SLACK, b.recv, 10.0)  # closed, not the timeout
    assert err.peer == b.peer


def test_close_from_another_thread_unblocks_a_waiting_recv(pair):
    s, _ = pair
    box: dict = {}

    def wait():
        t0 = time.monotonic()
        try:
            s.recv(20.0)
        except E.PantocosimError as e:
            box["e"], box["t"] = e, time.monotonic() - t0
    t = threading.Thread(target=wait)
    t.start()
    time.sleep(0.2)
    s.close()
    t.join(LOAD_SLACK)  # far inside recv's own 20 s
    assert not t.is_alive(), "recv() still blocked after close()"
    assert isinstance(box["e"], E.TransportError) and not isinstance(box["e"], E.PeerTimeout), box["e"]


def test_accept_has_a_deadline_and_a_closed_listener_refuses(kind, request):
    lst = listen(endpoint(kind))
    assert isinstance(lst, Listener) and lst.address.startswith(f"{kind}://")
    assert all(isinstance(loc, str) for loc in lst.locators)
    try:
        _, took = raises_within(E.PeerTimeout, 0.3 + LOAD_SLACK, lst.accept, 0.3)
        assert took >= 0.25
    finally:
        lst.close()
    err, _ = raises_within(E.TransportError, 30.0 + LOAD_SLACK, lst.accept, 30.0)
    assert not isinstance(err, E.PeerTimeout), err  # refused, not waited out


def test_connect_to_nothing_fails_within_its_timeout(kind):
    if kind == "memory":
        ep = "memory://nobody-listens-here"
    else:
        lst = listen(endpoint(kind))
        ep = lst.address
        lst.close()  # a port that was just free: nothing listens there now
    raises_within(E.ConnectError, 1.0 + LOAD_SLACK, connect, ep, 1.0)


def test_connect_to_a_finished_run_says_that_nothing_listens_any_more(kind):
    """A served run stops listening after its last step: "cannot connect" must say so (it
    asked "is the plant server running?" of a user whose plant had just finished)."""
    if kind == "memory":
        pytest.skip("an in-process endpoint: nothing to start in another terminal")
    lst = listen(endpoint(kind))
    ep = lst.address
    lst.close()
    err, _ = raises_within(E.ConnectError, 1.0 + LOAD_SLACK, connect, ep, 1.0)
    assert "no plant server runs at that endpoint, or its run has finished" in str(err), err
    if kind == "tcp":
        assert "connection refused" in str(err) and f"plant-server serve SCENARIO --endpoint {ep}" in str(err), err


def test_each_client_is_its_own_connection(kind):
    lst = listen(endpoint(kind))
    servers, clients = [], []
    try:
        for i in range(3):
            box: dict = {}
            t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
            t.start()
            clients.append(connect(lst.address, 10.0))
            t.join(10.0)
            servers.append(box["s"])
        for i, c in enumerate(clients):
            c.send(f"client {i}".encode())
        got = [s.recv(5.0) for s in servers]
        assert got == [f"client {i}".encode() for i in range(3)]
        for s, g in zip(servers, got):
            s.send(b"echo " + g)
        assert [c.recv(5.0) for c in clients] == [f"echo client {i}".encode() for i in range(3)]
        clients[1].close()
        raises_within(E.PeerClosed, 10.0 + LOAD_SLACK, servers[1].recv, 10.0)
        clients[0].send(b"still here")  # the others are not affected
        assert servers[0].recv(5.0) == b"still here"
    finally:
        for x in clients + servers:
            x.close()
        lst.close()


def test_the_size_limit_holds_both_ways(kind):
    if kind == "memory":
        pytest.skip("memory passes Python objects: no wire, no size limit")
    lst, s, c = open_pair(kind, max_frame=4096)
    try:
        with pytest.raises(E.LocalProtocolError):
            s.send(b"y" * 4097)
        s.send(b"y" * 4096)
        assert c.recv(5.0) == b"y" * 4096
        c.send(b"z" * (3 * CHUNK + 5))  # the client's limit is the default 1 MiB
        raises_within(E.FrameTooLarge, 5.0 + LOAD_SLACK, s.recv, 5.0)
    finally:
        c.close()
        s.close()
        lst.close()


def test_a_killed_client_process_is_peer_closed_at_once(process_kind):
    lst = listen(endpoint(process_kind))
    p = child("connect", lst.address)
    try:
        s = lst.accept(15.0)
        assert s.recv(10.0) == b"ready"
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        raises_within(E.PeerClosed, 10.0 + LOAD_SLACK, s.recv, 10.0)  # closed, not the timeout
        s.close()
    finally:
        p.kill()
        p.wait(5)
        lst.close()


def test_a_killed_server_process_is_peer_closed_at_once(process_kind):
    p = child("listen", process_kind)
    try:
        address = p.stdout.readline().strip()
        assert address.startswith(f"{process_kind}://"), address + p.stderr.read()
        c = connect(address, 10.0)
        assert c.recv(10.0) == b"ready"
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        raises_within(E.PeerClosed, 10.0 + LOAD_SLACK, c.recv, 10.0)  # closed, not the timeout
        c.close()
    finally:
        p.kill()
        p.wait(5)


# --- the optional capabilities (protocol/transports/base.py): which transport has which ------
CAPABILITIES = {  # a connection's (both ends where both are ours) and its listener's
    "memory": set(),
    "tcp": {"LimitsRecv", "LimitsSendBuffer", "HasDescriptor", "ReportsClosed"},
    "zenoh": {"ReportsClosed", "LinksOut"},
    "raw+tcp": {"TapsWire", "ReportsClosed", "AnonymousPeers"},  # its client is Simulink: a bare socket
    "inline": {"ReportsClosed"},  # accepted by a MemoryListener, which has none
}
CONNECTION_CAPABILITIES = (base.LimitsRecv, base.LimitsSendBuffer, base.HasDescriptor, base.TapsWire,
                           base.ReportsClosed)
LISTENER_CAPABILITIES = (base.LinksOut, base.AnonymousPeers)


def opened(kind: str):
    """(listener, the plant's end, the client's end or None) of one connection on `kind`."""
    if kind == "raw+tcp":
        lst = listen("raw+tcp://127.0.0.1:0")
        client = socket.create_connection(("127.0.0.1", lst.endpoint.port), timeout=10.0)
        s = lst.accept(10.0)
        client.close()
        return lst, s, None
    if kind == "inline":
        lst = listen(f"inline://capabilities-{os.getpid()}")
        c = inline_connect(lst.endpoint, lambda: None)
        return lst, lst.accept(1.0), c
    lst, s, c = open_pair(kind)
    return lst, s, c


def has(obj, capabilities) -> set[str]:
    return {cap.__name__ for cap in capabilities if isinstance(obj, cap)}


@pytest.mark.parametrize("transport", CAPABILITIES)
def test_each_transport_has_the_capabilities_it_is_listed_with(transport):
    lst, s, c = opened(transport)
    try:
        ends = [s] if c is None else [s, c]
        assert all(isinstance(end, Connection) for end in ends) and isinstance(lst, Listener)
        for end in ends:
            assert has(end, CONNECTION_CAPABILITIES) | has(lst, LISTENER_CAPABILITIES) == CAPABILITIES[transport], end
    finally:
        for end in (s, c):
            if end is not None:
                end.close()
        lst.close()
    if isinstance(s, base.ReportsClosed):
        assert s.closed  # what it reports is true: this side closed it


def test_every_capability_in_base_is_in_the_table():
    """A capability added to base.py is listed here with the transports that have it."""
    declared = {name for name, obj in vars(base).items()
                if isinstance(obj, type) and obj.__module__ == base.__name__ and Protocol in obj.__mro__
                and name not in ("Connection", "Listener")}
    assert declared == {cap.__name__ for cap in CONNECTION_CAPABILITIES + LISTENER_CAPABILITIES}
    assert set().union(*CAPABILITIES.values()) == declared  # and each one is had by some transport
