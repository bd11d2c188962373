"""Items 14 and 15: Zenoh keeps the guarantees TCP has. A plant whose Zenoh config links out to
another host (connect endpoints, the router set-up) needs the token as one that listens there;
a Zenoh participant that never did the handshake can neither inject into an admitted connection
nor end it."""
import os
import subprocess
import sys

from conftest import ROOT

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
