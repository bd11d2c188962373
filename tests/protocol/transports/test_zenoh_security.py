"""Items 14 and 15: Zenoh keeps the guarantees TCP has. A plant whose Zenoh config links out to
another host (connect endpoints, the router set-up) needs the token as one that listens there;
a Zenoh participant that never did the handshake can neither inject into an admitted connection
nor end it."""
import os
import subprocess
import sys

import pytest

from tests.kit import ROOT
from tests.protocol.transports.zenoh_kit import BASE, OPEN_SESSION

pytestmark = pytest.mark.processes

PASSIVE = ROOT / "scenarios" / "ci" / "passive.toml"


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


@pytest.mark.parametrize("links", [
    'connect: { endpoints: { peer: ["tcp/192.0.2.1:7447"] } }',             # a map per mode (issue 24, 5)
    'connect: { endpoints: { peer: [], router: [] } }, scouting: { multicast: { enabled: true } }',
])
def test_every_form_of_linking_out_needs_the_token(tmp_path, links):
    """Zenoh accepts connect endpoints as a map per mode, and multicast scouting links to
    whoever answers on the network: both count as linking out."""
    config = f'{{ mode: "peer", listen: {{ endpoints: [] }}, {links} }}'
    r = _serve(tmp_path, config, None)
    assert r.returncode == 2, r.stderr
    assert "PANTOCOSIM_TOKEN" in r.stderr and "connect" in r.stderr and "listening on" not in r.stderr


def test_a_map_for_another_mode_is_not_a_link(tmp_path):
    config = f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: {{ router: ["tcp/192.0.2.1:7447"] }} }} }}'
    r = _serve(tmp_path, config, None)
    assert "listening on" in r.stderr, r.stderr


def test_connecting_to_loopback_only_needs_no_token(tmp_path):
    config = f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tcp/127.0.0.1:9"] }} }}'
    r = _serve(tmp_path, config, None)
    assert "listening on" in r.stderr, r.stderr


INJECTOR = OPEN_SESSION + r"""
import json, sys, msgpack
port = sys.argv[1]
s = open_session(connect=[f"tcp/127.0.0.1:{port}"])
seen = {"states": 0}

def on_state(sample):  # every sample to every connection: answer it with 1000 N, first if we can
    seen["states"] += 1     # (they are sealed, so the step is a guess: the count)
    cid = str(sample.key_expr).split("/")[-2]
    s.put(f"pantocosim/{port}/{cid}/c2s", msgpack.packb([6, seen["states"], 1000.0]))
    if seen["states"] == 1500:  # and try to end the connection with a close sample
        s.put(f"pantocosim/{port}/{cid}/c2s", b"", attachment=b"c")

# (A replay of the controller's own samples is not tried here: in this peer topology the plant
# does not forward them to the injector; tests/protocol/transports/test_zenoh_attacks.py checks
# that a replayed sample does not open.)
subs = [s.declare_subscriber(f"pantocosim/{port}/*/s2c", on_state)]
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
    assert seen["states"] > 1500, seen  # it read every connection's samples: it was in position
    rows = (out / "trace.csv").read_text().splitlines()
    u = rows[0].split(",").index(next(h for h in rows[0].split(",") if h.startswith("u_")))
    assert {float(r.split(",")[u]) for r in rows[1:]} == {0.0}  # every force the passive controller's
    assert len(rows) - 1 == 3000
