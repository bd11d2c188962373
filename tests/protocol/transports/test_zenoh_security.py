"""Items 14 and 15: Zenoh keeps the guarantees TCP has. A plant whose Zenoh config links out to
another host (connect endpoints, the router set-up) needs the token as one that listens there;
a Zenoh participant that never did the handshake can neither inject into an admitted connection
nor end it."""
import os
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

PASSIVE = ROOT / "scenarios" / "ci" / "passive.toml"
BASE = 'mode: "peer", scouting: { multicast: { enabled: false }, gossip: { enabled: false } }'


def _serve(tmp_path, config: str, token: str | None):
    f = tmp_path / "plant.json5"
    f.write_text(config)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    if token:
        env["PANTOCOSIM_TOKEN"] = token
    return subprocess.run([sys.executable, "-m", "plant_server", "serve", str(PASSIVE), "--endpoint",
                           "zenoh://127.0.0.1:0", "--zenoh-config", str(f), "--out", str(tmp_path / "out"),
                           "--quiet", "--no-plots", "--set", "run.connect_timeout=1"],
                          capture_output=True, text=True, timeout=120, env=env)


def test_a_plant_that_connects_to_another_host_needs_the_token(tmp_path):
    config = f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tcp/192.0.2.1:7447"] }} }}'
    r = _serve(tmp_path, config, None)
    assert r.returncode == 2, r.stderr
    assert "tcp/192.0.2.1:7447" in r.stderr and "PANTOCOSIM_TOKEN" in r.stderr and "connect" in r.stderr
    assert "listening on" not in r.stderr
    r = _serve(tmp_path, config, "s3cret-token")  # with the token it starts (and waits for a controller)
    assert "listening on" in r.stderr, r.stderr


def test_connecting_to_loopback_only_needs_no_token(tmp_path):
    config = f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tcp/127.0.0.1:9"] }} }}'
    r = _serve(tmp_path, config, None)
    assert "listening on" in r.stderr, r.stderr


INJECTOR = r"""
import json, sys, zenoh, msgpack
port = sys.argv[1]
c = zenoh.Config()
for key, value in (("mode", "peer"), ("scouting/multicast/enabled", False), ("scouting/gossip/enabled", False),
                   ("listen/endpoints", []), ("connect/endpoints", [f"tcp/127.0.0.1:{port}"])):
    c.insert_json5(key, json.dumps(value))
s = zenoh.open(c)
seen = {"states": 0, "replayed": 0}

def on_state(sample):  # every STATE of every connection: answer it with 1000 N, first if we can
    m = msgpack.unpackb(sample.payload.to_bytes())
    if isinstance(m, list) and m and m[0] == 5:
        seen["states"] += 1
        cid = str(sample.key_expr).split("/")[-2]
        s.put(f"pantocosim/{port}/{cid}/c2s", msgpack.packb([6, m[1], 1000.0]))
        if seen["states"] == 1500:  # and try to end the connection with a close sample
            s.put(f"pantocosim/{port}/{cid}/c2s", b"", attachment=b"c")

def on_control(sample):  # replay what the real controller sent, attachment and all
    if sample.attachment is not None and seen["replayed"] < 200:
        seen["replayed"] += 1
        s.put(str(sample.key_expr), sample.payload.to_bytes(), attachment=sample.attachment.to_bytes())

subs = [s.declare_subscriber(f"pantocosim/{port}/*/s2c", on_state),
        s.declare_subscriber(f"pantocosim/{port}/*/c2s", on_control)]
print("ready", flush=True)
sys.stdin.read()
print(json.dumps(seen), flush=True)
import os
os._exit(0)  # zenoh's callback threads would keep the interpreter alive
"""


def test_a_zenoh_peer_that_never_did_the_handshake_cannot_drive_or_end_the_run(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    out = tmp_path / "out"
    plant = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(PASSIVE), "--endpoint",
                              "zenoh://127.0.0.1:0", "--out", str(out), "--quiet", "--no-plots"],
                             stderr=subprocess.PIPE, text=True, env=env)
    line = plant.stderr.readline()
    assert "listening on" in line, line + plant.stderr.read()
    ep = line.split("listening on ")[1].split()[0]
    inj = subprocess.Popen([sys.executable, "-c", INJECTOR, ep.rsplit(":", 1)[1]], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert inj.stdout.readline().strip() == "ready"
        ctl = subprocess.run([sys.executable, "-m", "controller_client", "passive", "--endpoint", ep, "--quiet"],
                             capture_output=True, text=True, timeout=180, env=env)
        err = plant.communicate(timeout=120)[1]
        assert plant.returncode == 0, err
        assert ctl.returncode == 0, ctl.stderr
    finally:
        seen = __import__("json").loads(inj.communicate("", timeout=60)[0].strip().splitlines()[-1])
    assert seen["states"] > 1500 and seen["replayed"] > 0  # it read and replayed: it was in position
    rows = (out / "trace.csv").read_text().splitlines()
    u = rows[0].split(",").index(next(h for h in rows[0].split(",") if h.startswith("u_")))
    assert {float(r.split(",")[u]) for r in rows[1:]} == {0.0}  # every force the passive controller's
    assert len(rows) - 1 == 3000


def test_x25519_gives_the_values_of_rfc_7748():
    """The key agreement's function against RFC 7748's own test vectors (§5.2 and §6.1)."""
    from protocol.transports.zenoh.keys import BASE_U, x25519
    h = bytes.fromhex
    assert x25519(h("a546e36bf0527c9d3b16154b82465edd62144c0ac1fc5a18506a2244ba449ac4"),
                  h("e6db6867583030db3594c1a424b15f7c726624ec26b3353b10a903a6d0ab1c4c")) == \
        h("c3da55379de9c6908e94ea4df28d084f32eccf03491c71f754b4075577a28552")
    alice, bob = (h("77076d0a7318a57d3c16c17251b26645df4c2f87ebc0992ab177fba51db92c2a"),
                  h("5dab087e624a8a4b79e17f8b83800ee66f3bb1292618b6fd1c2f8b27ff88e0eb"))
    assert x25519(alice, BASE_U) == h("8520f0098930a754748b7ddcb43ef75a0dbf3a0d26381af4eba4a98eaa9b4e6a")
    assert x25519(bob, BASE_U) == h("de9edb7d7b7dc1b4d35b61c2ece435373f8343c85b78674dadfc7e146f882b4f")
    shared = h("4a5d9d5ba4ce2de1728e3bf480350f25e07e21c947d19e3376f09b3c1e161742")
    assert x25519(alice, x25519(bob, BASE_U)) == x25519(bob, x25519(alice, BASE_U)) == shared
