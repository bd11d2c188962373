"""Issue 24, findings 2-4: a Zenoh session without the token, on the plant's own Zenoh network,
can neither stall the plant's session, nor stand in the middle, nor keep controllers out.
Real sessions on 127.0.0.1 (a Python router process stands in for zenohd)."""
import json
import os
import subprocess
import sys
import threading

import msgpack
import pytest

import protocol.errors as E
from protocol.transports import connect, listen
from protocol.transports.zenoh.config import free_port, zenoh_api
from tests.kit import ROOT
from tests.protocol.transports.zenoh_kit import OPEN_SESSION, ROUTER, open_session

pytestmark = pytest.mark.processes

PASSIVE = ROOT / "scenarios" / "ci" / "passive.toml"
TOKEN = "attack-test-token-8f2c"


def _env(token: str | None):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN") and k != "ZENOH_RUNTIME"}
    if token:
        env["PANTOCOSIM_TOKEN"] = token
    return env


def _stranger(connect_to: str, mode: str = "peer"):
    """A bare Zenoh session of our own: what anyone who reaches the port can open."""
    return open_session(mode, connect=[connect_to])


# --- finding 2: junk on a connection's key nobody reads ---------------------------------------


UNREAD = OPEN_SESSION + r"""
import json, sys, threading, zenoh
from protocol.transports import connect, listen
lst = listen("zenoh://127.0.0.1:0")  # no token: the stranger's session links
conns = []
for _ in range(2):
    box = {}
    t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
    t.start()
    c = connect(lst.address, 10.0)
    t.join(10.0)
    conns.append((box["s"], c))
(unread, c1), (s2, c2) = conns
stranger = open_session(connect=[f"tcp/{lst.address.split('//')[1]}"])
junk = stranger.declare_publisher(unread.in_key)
for i in range(3000):
    junk.put(b"junk %d" % i)
for i in range(50):  # the other connection's traffic goes through the same plant session
    c2.send(b"ping %d" % i)
    assert s2.recv(5.0) == b"ping %d" % i
    s2.send(b"pong %d" % i)
    assert c2.recv(5.0) == b"pong %d" % i
c1.send(b"after the flood")
assert unread.recv(5.0) == b"after the flood"
print(json.dumps({"ok": True, "dropped": unread.forged}), flush=True)
stranger.close()
for s, c in conns:
    c.close()
    s.close()
lst.close()
"""


def test_junk_on_an_unread_connection_does_not_stall_the_plants_session():
    """Two connections on one plant session; nobody reads the first (an observer's c2s). A
    stranger puts 3000 samples on it: the second still talks, and the first still works when
    it is read at last (the junk was dropped, not queued without bound). In a child process:
    a stalled Zenoh session would stall its whole process (this one's fixture included)."""
    try:
        r = subprocess.run([sys.executable, "-c", UNREAD], capture_output=True, text=True, timeout=90,
                           env={**_env(None), "PYTHONPATH": str(ROOT)})
    except subprocess.TimeoutExpired:
        pytest.fail("the plant's Zenoh session stalled: the exchange on the read connection never finished")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["ok"]


FLOODER = OPEN_SESSION + r"""
import json, sys, time, zenoh
port = sys.argv[1]
s = open_session(connect=[f"tcp/127.0.0.1:{port}"])
seen, flooded = set(), []
def on_token(sample):
    if sample.kind == zenoh.SampleKind.PUT:
        seen.add(str(sample.key_expr).split("/")[-3])
sub = s.liveliness().declare_subscriber(f"pantocosim/{port}/*/alive/plant", on_token, history=True)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    for cid in sorted(seen - set(flooded)):
        for i in range(2000):
            s.put(f"pantocosim/{port}/{cid}/c2s", b"junk %d" % i)
        flooded.append(cid)
    time.sleep(0.01)
print(json.dumps({"flooded": len(flooded), "links": len(list(s.info.peers_zid()))}), flush=True)
import os
os._exit(0)
"""


def test_a_stranger_flooding_every_connection_of_a_run_with_a_token_changes_nothing(tmp_path):
    """The issue's set-up: plant, controller and a `watch` observer with the token; a session
    without it puts 2000 samples on every c2s key it learns of. The run completes with the
    real controller (Zenoh's own user/password from the token keeps the stranger off)."""
    out = tmp_path / "out"
    plant = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(PASSIVE), "--endpoint",
                              "zenoh://127.0.0.1:0", "--out", str(out), "--quiet", "--no-plots",
                              "--set", "run.realtime=1.0"], stderr=subprocess.PIPE, text=True, env=_env(TOKEN))
    flooder = watcher = None
    try:
        line = plant.stderr.readline()
        assert "listening on" in line, line + plant.stderr.read()
        ep = line.split("listening on ")[1].split()[0]
        flooder = subprocess.Popen([sys.executable, "-c", FLOODER, ep.rsplit(":", 1)[1], "8"],
                                   stdout=subprocess.PIPE, text=True, env=_env(None))
        assert flooder.stdout.readline().strip() == "ready"
        watcher = subprocess.Popen([sys.executable, "-m", "plant_server", "watch", "--endpoint", ep],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env(TOKEN))
        ctl = subprocess.run([sys.executable, "-m", "controller_client", "passive", "--endpoint", ep, "--quiet"],
                             capture_output=True, text=True, timeout=120, env=_env(TOKEN))
        err = plant.communicate(timeout=120)[1]
        assert plant.returncode == 0, err
        assert ctl.returncode == 0, ctl.stderr
        watcher.wait(60)
    finally:
        for p in (plant, watcher):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        report = json.loads(flooder.communicate(timeout=60)[0].strip().splitlines()[-1]) if flooder else {}
    rows = (out / "trace.csv").read_text().splitlines()
    assert len(rows) - 1 == 3000
    assert report == {"flooded": 0, "links": 0}  # Zenoh refused its session: it never got in


# --- finding 3: a party in the middle without the token ----------------------------------------


MIDDLE = OPEN_SESSION + r"""
import json, sys, os, zenoh, msgpack
from protocol.transports.zenoh import announce as L, keys as K
port = sys.argv[1]
s = open_session("client", connect=[f"tcp/127.0.0.1:{port}"])
P = f"pantocosim/{port}"
kept, answered = [], [0]

def on_announce(q):  # answer first, with our own key, as the plant would (we lack the token)
    try:
        hello = msgpack.unpackb(q.payload.to_bytes())
        cid, mine = hello["cid"], K.Ephemeral()
        kept.extend([s.declare_subscriber(f"{P}/{cid}/c2s", lambda x: None),
                     s.liveliness().declare_token(f"{P}/{cid}/alive/plant")])
        reply = {"v": L.ANNOUNCE_VERSION, "cid": cid, "zid": str(s.zid()), "x": mine.public}
        if hasattr(mine, "keys"):  # the best a party without the token can confirm
            reply["ok"] = mine.keys(hello["x"], None, P, cid, hello["x"], mine.public).confirm
        q.reply(f"{P}/accept", msgpack.packb(reply))
        answered[0] += 1
    finally:
        q.drop()

qbl = s.declare_queryable(f"{P}/accept", zenoh.handlers.Callback(on_announce, indirect=False))
print("ready", flush=True)
sys.stdin.read()
print(json.dumps({"answered": answered[0]}), flush=True)
os._exit(0)
"""


def test_a_session_without_the_token_that_answers_the_announce_first_is_ignored(tmp_path):
    """docs/zenoh.md's router set-up, plant and controller with the token; a session without
    it answers every announce at once with its own key (the first step of the issue's man in
    the middle). The controller keeps to the plant that proves the token: the run completes."""
    port = free_port("127.0.0.1")
    router = subprocess.Popen([sys.executable, "-c", ROUTER, str(port)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=_env(None))
    base = 'scouting: { multicast: { enabled: false }, gossip: { enabled: false } }'
    (tmp_path / "plant.json5").write_text(
        f'{{ mode: "peer", {base}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tcp/127.0.0.1:{port}"] }} }}')
    (tmp_path / "ctl.json5").write_text(f'{{ mode: "client", {base} }}')
    out = tmp_path / "out"
    middle = plant = None
    try:
        assert router.stdout.readline().strip() == "router up"
        middle = subprocess.Popen([sys.executable, "-c", MIDDLE, str(port)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env={**_env(None), "PYTHONPATH": str(ROOT)})
        assert middle.stdout.readline().strip() == "ready"
        plant = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(PASSIVE), "--endpoint",
                                  f"zenoh://127.0.0.1:{port}", "--zenoh-config", str(tmp_path / "plant.json5"),
                                  "--out", str(out), "--quiet", "--no-plots", "--set", "run.connect_timeout=20"],
                                 stderr=subprocess.PIPE, text=True, env=_env(TOKEN))
        line = plant.stderr.readline()
        assert "listening on" in line, line + plant.stderr.read()
        ctl = subprocess.run([sys.executable, "-m", "controller_client", "passive", "--endpoint",
                              f"zenoh://127.0.0.1:{port}", "--zenoh-config", str(tmp_path / "ctl.json5"), "--quiet",
                              "--connect-timeout", "15"], capture_output=True, text=True, timeout=120, env=_env(TOKEN))
        err = plant.communicate(timeout=120)[1]
        assert ctl.returncode == 0, ctl.stderr
        assert plant.returncode == 0, err
    finally:
        if plant is not None and plant.poll() is None:
            plant.kill()
            plant.wait(10)
        report = json.loads(middle.communicate("", timeout=60)[0].strip().splitlines()[-1]) if middle else {}
        router.stdin.close()
        router.wait(10)
    assert report["answered"] >= 1  # it was in position: the controller's announce reached it
    rows = (out / "trace.csv").read_text().splitlines()
    u = rows[0].split(",").index(next(h for h in rows[0].split(",") if h.startswith("u_")))
    assert len(rows) - 1 == 3000 and {float(r.split(",")[u]) for r in rows[1:]} == {0.0}


def test_keys_are_bound_to_the_token():
    """The same exchange gives other keys under another token (or none), and both ends agree."""
    from protocol.transports.zenoh.keys import Ephemeral, opened, seal
    a, b = Ephemeral(), Ephemeral()
    args = ("pantocosim/1", "c1d2e3f4a5b6c7d8", a.public, b.public)
    ka, kb = a.keys(b.public, b"tok", *args), b.keys(a.public, b"tok", *args)
    assert ka.confirm == kb.confirm
    assert opened(kb.c2s, seal(ka.c2s, 0, b"d", b"hello"), 0) == (0, b"d", b"hello")
    assert opened(kb.s2c, seal(ka.c2s, 0, b"d", b"hello"), 0) is None  # the other direction's key
    assert opened(kb.c2s, seal(ka.c2s, 0, b"d", b"hello"), 1) is None  # a replay
    for other in (None, b"tok2"):
        assert a.keys(b.public, other, *args).confirm != ka.confirm
    with pytest.raises(ValueError):
        a.keys(bytes(32), b"tok", *args)  # a low-order point gives no secret


# --- finding 4: announces that never become connections -----------------------------------------


def test_a_flood_of_announces_that_never_complete_does_not_keep_a_controller_out():
    """A stranger sends 300 announces with fresh ids and no liveliness token (each used to
    hold the accept thread for 2 s, queued without bound); a real controller then connects."""
    lst = listen("zenoh://127.0.0.1:0")
    stranger = None
    box: dict = {}

    def accept_loop():
        while "c" not in box:
            try:
                box.setdefault("s", lst.accept(1.0))
            except E.PeerTimeout:
                continue
            except E.PantocosimError:
                return
    t = threading.Thread(target=accept_loop)
    try:
        stranger = _stranger(f"tcp/{lst.address.split('//')[1]}")
        from protocol.transports.zenoh.keys import Ephemeral
        from protocol.transports.zenoh.announce import ANNOUNCE_VERSION
        handles = [stranger.get(f"{lst.prefix}/accept", payload=msgpack.packb(
            {"v": ANNOUNCE_VERSION, "cid": os.urandom(8).hex(), "zid": "x", "x": Ephemeral().public}), timeout=30.0,
            handler=zenoh_api().handlers.RingChannel(1))  # its replies must not block this process's runtime
            for _ in range(300)]
        t.start()
        c = connect(lst.address, 10.0)
        box["c"] = c
        t.join(10.0)
        c.send(b"in despite the flood")
        assert box["s"].recv(5.0) == b"in despite the flood"
        pending, half = lst.backlog()
        assert pending <= 256 and half <= 64
        del handles
        c.close()
        box["s"].close()
    finally:
        box.setdefault("c", None)
        if stranger is not None:
            stranger.close()
        lst.close()
        t.join(5.0) if t.is_alive() else None


def test_with_a_token_an_announce_without_it_is_refused_at_once():
    lst = listen("zenoh://127.0.0.1:0", token=b"tok")
    try:
        with pytest.raises(E.ConnectError, match="PANTOCOSIM_TOKEN"):
            connect(lst.address, 1.5)  # no token: Zenoh's own authentication refuses the session
        box: dict = {}
        t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
        t.start()
        c = connect(lst.address, 10.0, token=b"tok")
        t.join(10.0)
        c.send(b"with the token")
        assert box["s"].recv(5.0) == b"with the token"
        c.close()
        box["s"].close()
    finally:
        lst.close()
