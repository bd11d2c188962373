"""What only the Zenoh transport has to show: loopback only and no scouting by default,
a usable address for port 0, matched before the first message, big messages in pieces,
clean exits, and two real processes from the command line. The user's own config files:
test_zenoh_config.py."""
from __future__ import annotations

import gc
import json
import socket
import subprocess
import sys
import threading
import time

import pytest

from tests.kit import LOAD_SLACK
from protocol import errors as E
from protocol.endpoints import parse_endpoint
from protocol.transports import connect, listen
from protocol.transports.zenoh.link import CHUNK
from protocol.transports.zenoh.config import free_port, zenoh_api
from tests.protocol.transports.transport_kit import ROOT
from tests.protocol.transports.zenoh_kit import LISTEN, my_sockets, pair

pytestmark = pytest.mark.processes

QUICK = ROOT / "scenarios" / "quickstart.toml"




def test_by_default_only_loopback_listens_and_nothing_scouts():
    before = my_sockets()
    lst, s, c = pair()
    try:
        now = my_sockets()
        new = {p: sorted(set(now.get(p, [])) - set(before.get(p, []))) for p in now}
        listening = [a for p in ("tcp", "tcp6") for a, st in new.get(p, []) if st == LISTEN]
        port = parse_endpoint(lst.address).port
        assert port != 0 and listening == [f"127.0.0.1:{port}"], new  # the client listens nowhere
        assert not new.get("udp") and not new.get("udp6"), new        # no multicast scouting socket
    finally:
        c.close()
        s.close()
        lst.close()


def test_port_zero_gives_the_usable_address_and_close_frees_it():
    lst, s, c = pair()
    ep = parse_endpoint(lst.address)
    assert lst.address == f"zenoh://127.0.0.1:{ep.port}" and lst.prefix == f"pantocosim/{ep.port}"
    assert lst.locators == [f"tcp/127.0.0.1:{ep.port}"]
    c.close()
    s.close()
    lst.close()
    with socket.socket() as probe:  # the port is released at close
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(("127.0.0.1", ep.port))


def test_sessions_and_watchdog_threads_are_gone_after_close():
    lst, s, c = pair()
    sessions = [lst.session, c.session]
    c.close()
    s.close()
    lst.close()
    gc.collect()
    assert all(x.closed and x.z.is_closed() for x in sessions)
    assert not [t for t in threading.enumerate() if t.name == "pantocosim-zenoh-watchdog" and t.is_alive()]


def test_a_message_in_pieces_survives_a_timeout_in_its_middle():
    lst, s, c = pair()
    try:
        first, last = b"a" * CHUNK, b"b" * 100
        c.send_piece(first, last=False)  # as send() does, but stopping after one piece
        with pytest.raises(E.PeerTimeout, match=f"{CHUNK} bytes of an unfinished message"):
            s.recv(0.2)
        c.send_piece(last, last=True)
        assert s.recv(5.0) == first + last
        c.send(b"next")
        assert s.recv(5.0) == b"next"
    finally:
        c.close()
        s.close()
        lst.close()


def test_one_sample_over_the_limit_is_frame_too_large():
    lst, s, c = pair(listen={"max_frame": 4096})
    try:
        c.send(b"q" * 5000)  # below CHUNK: one sample, refused whole
        with pytest.raises(E.FrameTooLarge, match="5000-byte message"):
            s.recv(5.0)
    finally:
        c.close()
        s.close()
        lst.close()


def test_nothing_is_lost_right_after_the_handshake():
    """Both sides publish at once, 20 times: the handshake matched them before it returned."""
    lst = listen("zenoh://127.0.0.1:0")
    try:
        for i in range(20):
            box: dict = {}

            def serve():
                s = lst.accept(10.0)
                s.send(b"server first %d" % i)
                box["got"] = s.recv(5.0)
                s.close()
            t = threading.Thread(target=serve)
            t.start()
            c = connect(lst.address, 10.0)
            c.send(b"client first %d" % i)
            assert c.recv(5.0) == b"server first %d" % i
            t.join(10.0)
            assert box["got"] == b"client first %d" % i
            c.close()
    finally:
        lst.close()


def test_a_repeated_announce_gets_the_same_answer_and_no_second_connection():
    import msgpack
    lst, s, c = pair()
    try:
        cid = c.in_key.split("/")[-2]
        announce = msgpack.packb({"v": 3, "cid": cid, "zid": c.session.zid, "x": c.client_x})
        box: dict = {}
        t = threading.Thread(target=lambda: box.setdefault("e", pytest.raises(E.PeerTimeout, lst.accept, 1.0)))
        t.start()
        replies = list(c.session.z.get(f"{lst.prefix}/accept", payload=announce, timeout=5.0,
                                  consolidation=zenoh_api().ConsolidationMode.NONE))
        t.join(5.0)
        assert [msgpack.unpackb(r.ok.payload.to_bytes())["cid"] for r in replies] == [cid]
        assert msgpack.unpackb(replies[0].ok.payload.to_bytes())["x"] == c.server_x == s.server_x
        assert box["e"]  # accept() saw no new connection
        c.send(b"same connection")
        assert s.recv(5.0) == b"same connection"
    finally:
        c.close()
        s.close()
        lst.close()


def test_a_controller_started_before_its_plant_connects_when_the_plant_comes():
    port = free_port("127.0.0.1")
    box: dict = {}

    def client():
        try:
            box["c"] = connect(f"zenoh://127.0.0.1:{port}", 10.0)
        except E.PantocosimError as e:
            box["e"] = e
    t = threading.Thread(target=client)
    t.start()
    time.sleep(0.7)
    lst = listen(f"zenoh://127.0.0.1:{port}")
    try:
        s = lst.accept(10.0)
        t.join(10.0)
        assert "c" in box, box.get("e")
        box["c"].send(b"late but fine")
        assert s.recv(5.0) == b"late but fine"
        box["c"].close()
        s.close()
    finally:
        lst.close()


def test_an_announce_nobody_accepts_ends_at_the_connect_deadline():
    lst = listen("zenoh://127.0.0.1:0")  # nobody calls accept()
    try:
        t0 = time.monotonic()
        with pytest.raises(E.ConnectError, match="within 1 s"):
            connect(lst.address, 1.0)
        assert time.monotonic() - t0 < 1.0 + LOAD_SLACK
    finally:
        lst.close()


EXIT_WITH_BLOCKED_THREADS = """
import threading, time
from protocol.transports import connect, listen
lst = listen("zenoh://127.0.0.1:0")
box = {}
t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
t.start()
c = connect(lst.address, 10.0)
t.join()
threading.Thread(target=lambda: c.recv(60.0), daemon=True).start()
threading.Thread(target=lambda: box["s"].recv(60.0), daemon=True).start()
threading.Thread(target=lambda: lst.accept(60.0), daemon=True).start()
time.sleep(0.3)
print("leaving with three threads blocked and nothing closed", flush=True)
"""


def test_a_process_exits_cleanly_with_threads_blocked_in_recv():
    # timeout=30: the exit does not wait for the threads' 60 s waits (TimeoutExpired otherwise)
    r = subprocess.run([sys.executable, "-c", EXIT_WITH_BLOCKED_THREADS], capture_output=True, text=True,
                       timeout=30, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "leaving" in r.stdout and "FATAL" not in r.stderr and "panicked" not in r.stderr, r.stderr


def test_two_processes_from_the_command_line(tmp_path):
    """plant-server serve on zenoh://127.0.0.1:0 and controller-client on the printed address."""
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(QUICK), "--endpoint",
                              "zenoh://127.0.0.1:0", "--out", str(tmp_path / "z"), "--no-plots", "--quiet",
                              "--set", "run.duration=1.0"], stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = serve.stderr.readline()
        assert "listening on zenoh://127.0.0.1:" in line, line + serve.stderr.read()
        address = line.split("listening on ")[1].split()[0]
        ctl = subprocess.run([sys.executable, "-m", "controller_client", "passive", "--endpoint", address],
                             capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert ctl.returncode == 0, ctl.stderr
        assert "answered 1000 steps" in ctl.stdout
        assert serve.wait(60) == 0, serve.stderr.read()
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
    summary = json.loads((tmp_path / "z" / "summary.json").read_text())
    assert summary["complete"] and summary["steps"] == 1000
