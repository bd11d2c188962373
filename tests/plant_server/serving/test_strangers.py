"""What strangers can take before they authenticate (issue 14, item 2), against a real plant
process over TCP: an accept() that fails for lack of file descriptors (RLIMIT_NOFILE lowered in
the plant's own process) does not end admission; a HELLO is small, so a long frame, a long role
or a long name is refused at once, and the events stay short; handshake churn does not stop the
active run (how much it slows it: bench/churn.py)."""
from __future__ import annotations

import json
import resource
import socket
import subprocess
import threading
import time

import msgpack
import pytest

from tests.kit import LOAD_SLACK, wait_for_rows
from tests.plant_server.run_kit import CI, controller, events, py, trace_steps
from tests.plant_server.serving.peer_kit import Raw, long_run, outcome
from protocol.framing import frame

pytestmark = pytest.mark.processes


def _nofile(n: int):
    def limit():  # runs in the plant's process, before exec
        resource.setrlimit(resource.RLIMIT_NOFILE, (n, n))
    return limit


def test_running_out_of_file_descriptors_does_not_end_admission(tmp_path):
    out = tmp_path / "emfile"
    p = subprocess.Popen(py("plant_server", "serve", str(CI / "passive.toml"), "--endpoint", "tcp://127.0.0.1:0",
                            "--out", str(out), "--no-plots", "--quiet", "--set", "output.flush_every=0.02",
                            "--set", "run.duration=600", "--set", "run.handshake_timeout=2.0"),
                         stderr=subprocess.PIPE, text=True, preexec_fn=_nofile(40))
    try:
        line = p.stderr.readline()
        assert "listening on" in line, line + p.stderr.read()
        ep = line.split("listening on ")[1].split()[0]
        host, port = ep.removeprefix("tcp://").rsplit(":", 1)
        c = controller("passive", ep)
        wait_for_rows(out / "trace.csv", 200, timeout=60)
        strangers = [socket.create_connection((host, int(port)), timeout=10) for _ in range(60)]  # > 40 fds
        deadline = time.monotonic() + 30 + LOAD_SLACK
        while not [e for e in events(out) if e["event"] == "accept_failed"]:
            assert time.monotonic() < deadline, "no accept_failed event"
            time.sleep(0.05)
        failed = [e for e in events(out) if e["event"] == "accept_failed"][0]
        assert "file descriptors" in failed["error"] or "Too many open files" in failed["error"], failed
        for s in strangers:
            s.close()
        # admission goes on: an admin gets in once the strangers are gone (a swap to the active one)
        r = subprocess.run(py("plant_server", "swap", "--endpoint", ep, "--to", "passive", "--timeout", "60"),
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        n = len(trace_steps(out))
        wait_for_rows(out / "trace.csv", n + 200, timeout=30)  # and the run never stopped
        assert p.poll() is None
        assert not [e for e in events(out) if e["event"] == "controller_lost"]
        c.kill()
    finally:
        p.kill()


@pytest.fixture(scope="module")
def victim(tmp_path_factory):
    yield from long_run(tmp_path_factory, 5.0)


def _fds(pid: int) -> int:
    import os
    return len(os.listdir(f"/proc/{pid}/fd"))


def test_an_almost_complete_big_frame_before_auth_is_refused_at_once(victim):
    plant, ep, out = victim
    raw = Raw(ep)
    raw.recv()  # SERVER_HELLO
    raw.send((100_000).to_bytes(4, "big") + b"\x92" * 1000)  # a 100 kB "HELLO", never finished
    raw.sock.settimeout(4.0)  # below the 5 s handshake deadline: the answer must not wait for it
    assert outcome(raw.recv()) == "frame-too-large"


@pytest.mark.parametrize("field, code", [("role", "REJECT:role"), ("name", "REJECT:name")])
def test_a_long_role_or_name_is_rejected_and_the_event_stays_short(victim, field, code):
    plant, ep, out = victim
    before = (out / "events.jsonl").stat().st_size
    for _ in range(20):
        raw = Raw(ep)
        raw.recv()
        hello = {"protocol": "pantocosim/1", "role": "controller", "name": "long", field: "x" * 3000}
        raw.send(frame(msgpack.packb([2, hello])))
        reply = raw.recv()
        assert outcome(reply) == code and len(reply[1]["reason"]) < 400
    grown = (out / "events.jsonl").stat().st_size - before
    assert grown < 20 * 600, grown  # each event names the field's length, not its 3000 characters
    assert plant.poll() is None


@pytest.mark.parametrize("name", ["a,b", "line\nbreak", "", 'say "hi"'])
def test_a_name_that_would_break_the_trace_is_rejected(victim, name):
    plant, ep, out = victim
    _, reply = Raw(ep).hello(name=name, standby=True)
    assert outcome(reply) == "REJECT:name"


def test_idle_strangers_hold_a_bounded_number_of_connections(victim):
    plant, ep, out = victim
    host, port = ep.removeprefix("tcp://").rsplit(":", 1)
    base = _fds(plant.pid)
    strangers = []
    for _ in range(200):
        try:
            strangers.append(socket.create_connection((host, int(port)), timeout=2))
        except OSError:  # the backlog is full: the plant does not take them all
            break
    time.sleep(1.0)
    held = _fds(plant.pid) - base
    for s in strangers:
        s.close()
    assert held <= 64 + 2, held  # the cap on handshakes in flight (admission.MAX_HANDSHAKES)
    n = len(trace_steps(out))
    wait_for_rows(out / "trace.csv", n + 200, timeout=30)


def test_handshake_churn_does_not_starve_the_loop(victim):
    """Four threads open and refuse handshakes as fast as they can: the active run goes on stepping
    while the churn goes on (200 steps and 20 refused handshakes in the same window, on any
    load), and no step is blamed on its controller. How much the churn slows the loop is a
    number for bench/churn.py, not a test."""
    plant, ep, out = victim
    stop, refused = threading.Event(), [0] * 4

    def churn(i):
        while not stop.is_set():
            try:
                Raw(ep).hello(name="churn", role="nobody")
                refused[i] += 1
            except OSError:
                pass

    threads = [threading.Thread(target=churn, args=(i,), daemon=True) for i in range(4)]
    n0 = len(trace_steps(out))
    for t in threads:
        t.start()
    try:
        deadline = time.monotonic() + 30 + LOAD_SLACK
        while not (len(trace_steps(out)) >= n0 + 200 and sum(refused) >= 20):
            assert time.monotonic() < deadline, (len(trace_steps(out)) - n0, sum(refused))
            time.sleep(0.05)
        assert all(t.is_alive() for t in threads)  # the churn went on all through the window
    finally:
        stop.set()
        for t in threads:
            t.join(10)
    assert plant.poll() is None
    blamed = [e for e in events(out) if e["event"] in ("controller_lost", "controller_dropped", "hold", "fallback")]
    assert not blamed, blamed
    rejected = [e for e in events(out) if e["event"] == "rejected"]
    assert rejected and all(len(json.dumps(e)) < 600 for e in rejected)
