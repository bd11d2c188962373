"""Observers under attack, with real plant processes and real sockets on 127.0.0.1: churn
(connect, WELCOME, close) and many slow observers cost the run a bounded number of threads and
never its completion; observers admitted at the same moment each get their feed; one that left
is dropped at once; one admitted after the last step gets BYE. Nothing here asserts a speed: what
is asserted holds on any machine (the run completes, is not blamed on the plant, the count of
observers and of the plant's threads stays bounded)."""
import json
import os
import socket
import subprocess
import sys
import threading
import time

import msgpack
import pytest

from tests.kit import ROOT, wait_for_rows
from tests.plant_server.run_kit import controller, events, last_step, serve, summary
from protocol import errors as E
from protocol.handshake import client_handshake
from protocol.messages import Bye, State
from protocol.transports import connect
from plant_server.serving.limits import MAX_HANDSHAKES, MAX_OBSERVERS

pytestmark = pytest.mark.processes

CI = ROOT / "scenarios" / "ci"
FIXED_THREADS = 16  # the plant's own: main, accept, recorder, … (generous: the bound is what matters)


def threads_of(pid: int) -> int:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def observe(ep: str, name: str, *, watch=True):
    """An observer's channel after WELCOME, or the Rejected it got."""
    try:
        ch, _ = client_handshake(connect(ep, 10.0), name=name, role="observer", token=None, timeout=10.0,
                                 watch=watch)
        return ch
    except E.Rejected as e:
        return e


def start_run(out, *sets, scenario=CI / "passive.toml"):
    """`plant-server run` (it spawns its controller) as a process; returns it and its endpoint
    (from the run's "listening" event)."""
    p = subprocess.Popen([sys.executable, "-m", "plant_server", "run", str(scenario), "--out", str(out),
                          "--no-plots", "--quiet", "--set", "output.flush_every=0.02",
                          *[x for s in sets for x in ("--set", s)]],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and p.poll() is None:
        if (out / "events.jsonl").exists():
            for line in (out / "events.jsonl").read_text().splitlines():
                if '"listening"' in line and line.endswith("}"):
                    return p, json.loads(line)["address"]
        time.sleep(0.01)
    p.kill()
    raise AssertionError(f"the plant did not say where it listens: {p.communicate()[1]}")


def most_observers_at_once(evs) -> int:
    """From the events: the most observer feeds alive at one time."""
    alive = most = 0
    for e in evs:
        if e["event"] == "connected" and e.get("role") == "observer":
            alive += 1
            most = max(most, alive)
        elif e["event"] in ("observer_left", "observer_lost", "observer_finished"):
            alive -= 1
        elif e["event"] == "observer_dropped":  # too-slow: its feed ends with that
            alive -= 1
    return most


def test_observer_churn_neither_aborts_nor_grows_the_run(tmp_path):
    out = tmp_path / "churn"
    plant, ep = start_run(out, "run.duration=30")
    stop = threading.Event()
    done = []
    most_threads = [0]

    failed = []

    def churn():
        while not stop.is_set() and len(done) < 1500:  # bounded in count ...
            try:
                got = observe(ep, "churn")
            except Exception as e:  # noqa: BLE001 -- the run ending under a handshake is expected
                try:
                    plant.wait(10)
                except subprocess.TimeoutExpired:
                    failed.append(repr(e))  # the plant still runs: a real failure, said below
                return
            if not isinstance(got, E.Rejected):
                got.close()
            done.append(1)

    def watch_threads():
        while not stop.is_set():
            most_threads[0] = max(most_threads[0], threads_of(plant.pid))
            time.sleep(0.05)

    workers = [threading.Thread(target=churn, daemon=True) for _ in range(4)]
    workers.append(threading.Thread(target=watch_threads, daemon=True))
    for t in workers:
        t.start()
    try:
        rc = plant.wait(300)  # ... and in time: the run ends them
    finally:
        stop.set()
        for t in workers:
            t.join(30)
    err = plant.stderr.read()
    assert rc == 0, err
    assert failed == [], failed
    s = summary(out)
    assert s["complete"] and s["steps"] == 30000
    evs = events(out)
    assert not [e for e in evs if e["event"] == "controller_lost"]
    assert len(done) > MAX_OBSERVERS  # churn did happen while the run went on
    assert most_observers_at_once(evs) <= MAX_OBSERVERS
    assert most_threads[0] <= FIXED_THREADS + MAX_HANDSHAKES + MAX_OBSERVERS, most_threads[0]


@pytest.fixture(scope="module")
def long_plant(tmp_path_factory):
    out = tmp_path_factory.mktemp("obs") / "obs"
    # paced: unpaced, 600 s of simulated time end within a minute on a quiet machine, before the
    # module's last test; at real time the plant outlives the module (and is killed after it)
    plant, ep = serve(out, "--set", "run.duration=600", "--realtime", "1")
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", 200, timeout=60)
    yield plant, ep, out
    plant.kill(), c.kill()
    plant.wait(30), c.wait(30)


def first_state(ch, timeout=20.0):
    """The first STATE an observer gets (NOTICEs come before it), or what ended the feed."""
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            m = ch.recv(max(0.01, deadline - time.monotonic()))
            if isinstance(m, State):
                return m
    except E.PantocosimError as e:
        return e
    return None


def test_observers_admitted_at_the_same_moment_each_get_their_feed(long_plant):
    plant, ep, out = long_plant
    for round_ in range(6):
        barrier = threading.Barrier(4)
        got = {}

        def one(i):
            barrier.wait(10)
            ch = observe(ep, f"eye-{round_}-{i}")
            got[i] = first_state(ch) if not isinstance(ch, E.Rejected) else ch
            if not isinstance(ch, E.Rejected):
                ch.close()

        ts = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(4)]
        for t in ts:
            t.start()
        for t in ts:
            t.join(60)
        assert all(isinstance(got.get(i), State) for i in range(4)), (round_, got)
    assert plant.poll() is None


def test_observers_are_bounded_and_one_that_leaves_frees_its_place_at_once(long_plant):
    plant, ep, out = long_plant
    held = [observe(ep, f"hold-{i}") for i in range(MAX_OBSERVERS + 3)]
    try:
        admitted = [c for c in held if not isinstance(c, E.Rejected)]
        refused = [c for c in held if isinstance(c, E.Rejected)]
        assert len(admitted) == MAX_OBSERVERS and len(refused) == 3
        assert all("[busy]" in str(r) and "observers" in str(r) for r in refused)
        admitted[0].close()  # it leaves: its place is free again (no send has to fail first)
        deadline = time.monotonic() + 20
        while True:
            again = observe(ep, "again")
            if not isinstance(again, E.Rejected) or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert not isinstance(again, E.Rejected), again
        assert isinstance(first_state(again), State)
        held.append(again)
    finally:
        for c in held:
            if not isinstance(c, E.Rejected):
                c.close()
    assert any(e["event"] == "observer_left" for e in events(out))
    assert plant.poll() is None


def test_fifty_slow_observers_cost_the_run_nothing_but_their_own_feeds(tmp_path):
    out = tmp_path / "slow"
    plant, ep = start_run(out, "run.duration=20")
    stop = threading.Event()
    socks, most_threads = [], [0]

    def slow_reader(i):
        ch = observe(ep, f"slow-{i}")
        if isinstance(ch, E.Rejected):
            return
        fd = ch.conn.fileno()  # read 200 B every 0.2 s, as the finding's observers did
        socks.append(ch)
        try:
            while not stop.is_set():
                if not os.read(fd, 200):
                    return
                time.sleep(0.2)
        except OSError:
            return
        finally:
            ch.close()

    readers = [threading.Thread(target=slow_reader, args=(i,), daemon=True) for i in range(50)]
    for t in readers:
        t.start()
    try:
        while plant.poll() is None:
            most_threads[0] = max(most_threads[0], threads_of(plant.pid))
            # the last step is in the trace: the readers leave, so that the run's end does not
            # wait the 2 s it gives each of its 16 stalled feeds (32 s) to send what it holds
            if not stop.is_set() and last_step(out / "trace.csv") == 20000 - 1:
                stop.set()
            time.sleep(0.05)
        rc = plant.wait(300)
    finally:
        stop.set()
        for t in readers:
            t.join(10)
        for ch in socks:
            ch.close()
    assert rc == 0, plant.stderr.read()
    s = summary(out)
    assert s["complete"] and s["steps"] == 20000
    evs = events(out)
    assert not [e for e in evs if e["event"] == "controller_lost"]
    assert most_observers_at_once(evs) <= MAX_OBSERVERS
    assert sum(1 for e in evs if e["event"] == "rejected" and e["code"] == "busy") >= 50 - MAX_OBSERVERS
    assert most_threads[0] <= FIXED_THREADS + MAX_HANDSHAKES + MAX_OBSERVERS, most_threads[0]


def test_an_observer_admitted_after_the_last_step_gets_bye(tmp_path):
    out = tmp_path / "late"
    plant, ep = serve(out, "--set", "run.duration=3")
    # three observers that never read: at the end the plant gives each up to 2 s to take what it
    # holds, a window in which the run is over and admission still open
    stalled = [observe(ep, f"stalled-{i}") for i in range(3)]
    c = controller("passive", ep)
    try:
        wait_for_rows(out / "trace.csv", 3000, timeout=120)
        late = observe(ep, "late")
        assert not isinstance(late, E.Rejected), late
        m = late.recv(20.0)
        while not isinstance(m, Bye):  # a STATE of the last steps may still come first
            m = late.recv(20.0)
        assert m.reason == "finished"
        late.close()
        assert plant.wait(60) == 0
    finally:
        for s in stalled:
            s.close()
        plant.kill(), c.kill()
        c.wait(30)


# --- admission slots are not held by silence (TCP) ---------------------------------------------

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_silent_connections_do_not_keep_the_spawned_controller_out(tmp_path):
    """Another local user holds 900 connections that read SERVER_HELLO and say nothing (each one
    the plant closes is opened again): the controller `plant-server run` starts still gets in."""
    port = free_port()
    stop = threading.Event()
    opened, tried = [0], set()

    def squat(n):
        socks = []
        while not stop.is_set() and opened[0] < 40000:  # bounded in count, and in time by the run
            socks = [s for s in socks if not _closed_by_plant(s)]
            while len(socks) < n and not stop.is_set():
                try:
                    socks.append(socket.create_connection(("127.0.0.1", port), timeout=0.5))
                    opened[0] += 1
                except OSError:
                    time.sleep(0.01)
                    break
                finally:
                    tried.add(threading.get_ident())
            time.sleep(0.01)
        for s in socks:
            s.close()

    squatters = [threading.Thread(target=squat, args=(50,), daemon=True) for _ in range(18)]
    for t in squatters:
        t.start()
    try:
        deadline = time.monotonic() + 30
        # they are ready before the plant listens: each has tried to connect (refused: nothing
        # listens yet), so each tries again within 10 ms of the plant's listen
        while len(tried) < len(squatters) and time.monotonic() < deadline:
            time.sleep(0.01)
        out = tmp_path / "locked"
        r = subprocess.run([sys.executable, "-m", "plant_server", "run", str(CI / "passive.toml"), "--out", str(out),
                            "--no-plots", "--quiet", "--set", "run.duration=1",
                            # below the 10 s handshake deadline: the controller cannot wait for the
                            # squatters' handshakes to time out, silence must free the places
                            "--set", "run.connect_timeout=8",
                            "--set", f'transport.endpoint="tcp://127.0.0.1:{port}"'],
                           capture_output=True, text=True, timeout=300)
    finally:
        stop.set()
        for t in squatters:
            t.join(30)
    assert r.returncode == 0, r.stderr
    assert summary(out)["complete"]
    assert opened[0] > MAX_HANDSHAKES  # the squatters did hold the slots and came back


def _closed_by_plant(s: socket.socket) -> bool:
    """Read what came (SERVER_HELLO); True once the plant closed it."""
    try:
        s.setblocking(False)
        while True:
            data = s.recv(4096)
            if not data:
                s.close()
                return True
    except BlockingIOError:
        return False
    except OSError:
        s.close()
        return True


def test_the_server_announces_its_revision(long_plant):
    plant, ep, out = long_plant
    host, port = ep.removeprefix("tcp://").rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=10) as s:
        buf = b""
        while len(buf) < 4 or len(buf) < 4 + int.from_bytes(buf[:4], "big"):
            buf += s.recv(4096)
    kind, fields = msgpack.unpackb(buf[4:4 + int.from_bytes(buf[:4], "big")], raw=False)
    # 18 added the announcement itself; 19 channel groups (HELLO/WELCOME/SWAP `group`, SPEC §11)
    assert kind == 1 and fields["revision"] == 19 and fields["protocol"] == "pantocosim/1"


def test_silent_connections_holding_every_place_make_room_for_one_that_speaks(long_plant):
    """MAX_HANDSHAKES + 16 connections that say nothing take every handshake place (and the
    backlog behind them); a client that speaks is still answered, long before their 10 s
    handshake deadline would have freed a place."""
    plant, ep, out = long_plant
    host, port = ep.removeprefix("tcp://").rsplit(":", 1)
    silent = []
    try:
        for _ in range(MAX_HANDSHAKES + 16):
            silent.append(socket.create_connection((host, int(port)), timeout=5))
        time.sleep(1.0)  # all of them silent for longer than the eviction age
        t0 = time.monotonic()
        try:
            ch, _ = client_handshake(connect(ep, 5.0), name="speaks", role="observer", token=None,
                                     timeout=5.0, watch=True)  # below the silent ones' 10 s deadline
        except E.PantocosimError as e:
            raise AssertionError(f"a client that speaks was kept out by silent connections: {e} "
                                 f"(after {time.monotonic() - t0:.1f} s)") from None
        assert isinstance(first_state(ch), State)
        ch.close()
    finally:
        for s in silent:
            s.close()
    assert plant.poll() is None
