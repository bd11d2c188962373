"""The transport contract, passed by every transport (memory, tcp, zenoh): first at the
Connection level (whole messages in order, deadlines, close, several clients, size
limits, a killed peer process), then through the protocol on top (handshake and steps,
rejection of bad CONTROLs with the right error code, a killed or frozen controller
process, swap, shadow, and the same trace bit for bit on every transport)."""
from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Protocol

import msgpack
import pytest

from tests.kit import LOAD_SLACK
from controller_client.client import handshake, run_controller
from plant_server.api import serve_plant
from plant_server.serving.options import RunFailed
from protocol import errors as E
from protocol.codec import decode, encode_control
from protocol.messages import Error, MsgType
from protocol.transports import connect, listen
from protocol.transports import base
from protocol.transports.base import Connection, Listener
from protocol.transports.inline import connect as inline_connect
from tests.protocol.transports.transport_kit import KIT, ROOT, Gain, TinyPlant, child, endpoint, spawn

pytestmark = pytest.mark.processes

QUICK = ROOT / "scenarios" / "quickstart.toml"
CI = ROOT / "scenarios" / "ci"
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


def raises_within(exc, seconds: float, fn, *args):
    """`fn(*args)` raises `exc` within `seconds` (a deadline: a call that blocks for good fails
    the test instead of hanging it). Returns (the error, seconds it took)."""
    box: dict = {}

    def call():
        t0 = time.monotonic()
        try:
            fn(*args)
        except BaseException as e:  # noqa: BLE001 - checked below, in the test's thread
            box["e"] = e
        box["took"] = time.monotonic() - t0
    t = threading.Thread(target=call, daemon=True)
    t.start()
    t.join(seconds)
    assert "took" in box, f"{getattr(fn, '__name__', fn)} still blocked after {seconds} s (expected {exc.__name__})"
    assert isinstance(box.get("e"), exc), f"expected {exc.__name__}, got {box.get('e')!r}"
    return box["e"], box["took"]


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


# --- through the protocol ---------------------------------------------------------------------


def serve_with_thread_controller(kind: str, out: Path, n: int = 400) -> dict:
    box: dict = {}

    def start(address):
        def target():
            box["client"] = run_controller(Gain(), address, name="gain", connect_timeout=10.0)
        box["t"] = threading.Thread(target=target)
        box["t"].start()
    summary = serve_plant(TinyPlant(), n_steps=n, endpoint=endpoint(kind), out_dir=out, on_listening=start,
                          step_deadline=5.0, connect_timeout=20.0)
    box["t"].join(10.0)
    assert box["client"].steps_answered == n and box["client"].bye.reason == "finished"
    return summary


@pytest.fixture(scope="module")
def memory_tiny(tmp_path_factory):
    return serve_with_thread_controller("memory", tmp_path_factory.mktemp("tiny") / "memory")


def test_handshake_and_steps_give_the_memory_trace(kind, tmp_path, memory_tiny):
    s = serve_with_thread_controller(kind, tmp_path / kind)
    assert s["complete"] and s["steps"] == 400 and s["transport"] == kind
    assert s["trace_sha256"] == memory_tiny["trace_sha256"]


BAD_CONTROLS = {  # payload sent for step 0 -> the ERROR code the plant answers with
    "wrong-step": encode_control(1, [0.5]),
    "wrong-length": encode_control(0, [0.5, 0.5]),
    "non-finite": encode_control(0, [math.nan]),
    "malformed": msgpack.packb([int(MsgType.CONTROL), 0, 1]),  # an integer where a float64 must be
    "malformed-bytes": b"\xc1",                                 # not msgpack at all
    "malformed-empty": b"",
}


@pytest.mark.parametrize("case", list(BAD_CONTROLS))
def test_a_bad_control_is_refused_with_its_error_code(kind, case, tmp_path):
    code = case.split("-")[0] if case.startswith("malformed") else case
    box: dict = {}

    def serve():
        try:
            serve_plant(TinyPlant(), n_steps=100, endpoint=endpoint(kind), out_dir=tmp_path / "plant",
                        on_listening=lambda a: box.setdefault("address", a), step_deadline=5.0,
                        connect_timeout=20.0)
        except RunFailed as e:
            box["failed"] = e
    t = threading.Thread(target=serve)
    t.start()
    deadline = time.monotonic() + 10
    while "address" not in box and time.monotonic() < deadline:
        time.sleep(0.01)
    conn = connect(box["address"], 10.0)
    try:
        handshake(conn, name="bad", role="controller", token=None, timeout=10.0)
        state = decode(conn.recv(5.0))
        assert state.type is MsgType.STATE and state.k == 0
        conn.send(BAD_CONTROLS[case])
        answer = decode(conn.recv(5.0))  # refused with its own code at once, not at the step deadline
        assert isinstance(answer, Error) and answer.code == code, answer
        raises_within(E.PeerClosed, 5.0 + LOAD_SLACK, conn.recv, 5.0)
    finally:
        conn.close()
        t.join(120.0 + LOAD_SLACK)  # the plant then closes its results (the trace writer has 120 s)
    assert not t.is_alive(), "the plant did not finish after refusing the CONTROL"
    err = box["failed"]
    assert f"[{code}]" in str(err) and "'bad'" in str(err) and err.step == 0


def run_with_process(kind, tmp_path, hurt, *, deadline: float):
    """serve_plant with a SlowGain controller process; `hurt(proc)` once 300 steps are done.
    Returns (RunFailed, seconds from the hurt to the failure)."""
    procs: list[subprocess.Popen] = []
    marks: dict = {}

    def progress(k):
        if k >= 300 and "hurt" not in marks:
            marks["hurt"] = time.monotonic()
            hurt(procs[0])

    try:
        with pytest.raises(RunFailed) as ei:
            serve_plant(TinyPlant(), n_steps=20_000, endpoint=endpoint(kind), out_dir=tmp_path / "plant",
                        step_deadline=deadline, connect_timeout=20.0, progress=progress,
                        on_listening=lambda a: procs.append(spawn(f"{KIT}:SlowGain", a, "victim")))
        return ei.value, time.monotonic() - marks["hurt"]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.kill()
            p.wait(10)


def test_a_killed_controller_process_fails_the_run_at_once(process_kind, tmp_path):
    """At once: by the closed connection ([closed]), long before the step deadline could."""
    err, took = run_with_process(process_kind, tmp_path, lambda p: p.send_signal(signal.SIGKILL), deadline=60.0)
    assert took < 60.0, f"noticed {took:.2f} s after the kill (step deadline 60 s)"
    assert "'victim'" in str(err) and "[closed]" in str(err) and err.step >= 300


def test_a_frozen_controller_process_runs_into_the_step_deadline(process_kind, tmp_path):
    """The step deadline (1 s), not the start deadline (60 s) nor never."""
    err, took = run_with_process(process_kind, tmp_path, lambda p: p.send_signal(signal.SIGSTOP), deadline=1.0)
    assert 0.9 <= took < 1.0 + LOAD_SLACK, f"gave up {took:.2f} s after the freeze (step deadline 1 s)"
    assert "'victim'" in str(err) and "[timeout]" in str(err)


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
