"""Item 3: `plant-server run` gives the controllers it starts a one-time secret, so that nobody
else on the machine can take their place (no token set: the plant listens on loopback)."""
import json
import os
import subprocess
import time
from pathlib import Path

import pytest

from tests.plant_server.run_kit import CI, cmdline, children_of, py, summary

pytestmark = pytest.mark.processes

CTL = Path(__file__).parent / "promise_controllers.py"


def _address(out: Path, plant, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (out / "events.jsonl").exists():
            for line in (out / "events.jsonl").read_text().splitlines():
                e = json.loads(line)
                if e["event"] == "listening":
                    return e["address"]
        assert plant.poll() is None, plant.stderr.read()
        time.sleep(0.01)
    raise AssertionError("the plant never said where it listens")


def test_a_local_stranger_cannot_take_the_spawned_controllers_slot(tmp_path):
    out = tmp_path / "run"
    name = f"{CTL}:Slow"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    plant = subprocess.Popen(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                                "--quiet", "--no-pin", "--set", f'controller.name="{name}"',
                                "--set", "controller.params.delay=3.0"),
                             stderr=subprocess.PIPE, text=True, env=env)
    ep = _address(out, plant)
    thief = subprocess.Popen(py("controller_client", f"{CTL}:Push", "--endpoint", ep, "--name", name, "--quiet",
                                "--set", "force=100.0"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=env)
    thief_err = thief.communicate(timeout=120)[1]
    assert plant.wait(120) == 0, plant.stderr.read()
    assert thief.returncode != 0 and "auth" in thief_err, thief_err
    rows = (out / "trace.csv").read_text().splitlines()
    header = rows[0].split(",")
    u = header.index(next(h for h in header if h.startswith("u_")))
    assert {float(r.split(",")[u]) for r in rows[1:]} == {0.0}  # every step answered by the run's own
    assert summary(out)["controllers"][0]["name"] == name


def test_the_secret_is_not_on_the_command_line(tmp_path):
    out = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    plant = subprocess.Popen(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                                "--quiet", "--no-pin", "--set", f'controller.name="{CTL}:Slow"',
                                "--set", "controller.params.delay=2.0"),
                             stderr=subprocess.PIPE, text=True, env=env)
    _address(out, plant)
    kids = [p for p in children_of(plant.pid) if "controller_client" in cmdline(p)]
    assert kids, "no controller process"
    environ = Path(f"/proc/{kids[0]}/environ").read_bytes().split(b"\0")
    secret = [v.split(b"=", 1)[1] for v in environ if v.startswith(b"PANTOCOSIM_TOKEN=")]
    assert secret and len(secret[0]) >= 32
    assert all(secret[0].decode() not in part for part in cmdline(kids[0]))
    assert plant.wait(120) == 0, plant.stderr.read()
