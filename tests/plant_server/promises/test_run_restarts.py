"""Item 6: under on_controller_loss = "hold", `plant-server run` restarts the controller process it
started (same name, up to run.max_restarts) and the run resumes at the same step; when it cannot,
the message says how long it really held."""
import os
import signal
import subprocess
import time

import pytest

from tests.kit import wait_for_rows
from tests.plant_server.run_kit import CI, children_of, cmdline, events, py, summary

pytestmark = pytest.mark.processes


def _controllers(pid: int) -> list[int]:
    return [p for p in children_of(pid) if "controller_client" in cmdline(p)]


def _kill_controller(plant) -> int:
    deadline = time.monotonic() + 60
    while not (kids := _controllers(plant.pid)):
        assert time.monotonic() < deadline and plant.poll() is None
        time.sleep(0.01)
    os.kill(kids[0], signal.SIGKILL)
    return kids[0]


def _run(out, *sets):
    return subprocess.Popen(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                               "--quiet", "--no-pin", "--set", "output.flush_every=0.02",
                               "--set", 'run.on_controller_loss="hold"', *sets),
                            stderr=subprocess.PIPE, text=True)


def test_run_restarts_its_killed_controller_and_loses_no_step(tmp_path):
    out = tmp_path / "hold"
    plant = _run(out, "--set", "run.duration=8")
    wait_for_rows(out / "trace.csv", 1500, timeout=60)
    first = _kill_controller(plant)
    wait_for_rows(out / "trace.csv", 4000, timeout=60)  # resumed with the restarted one
    second = _kill_controller(plant)
    assert second != first
    err = plant.communicate(timeout=120)[1]
    assert plant.returncode == 0, err
    steps = [int(r.split(",", 1)[0]) for r in (out / "trace.csv").read_text().splitlines()[1:]]
    assert steps == list(range(8000))
    ev = events(out)
    restarts = [e for e in ev if e["event"] == "restart"]
    assert [r["attempt"] for r in restarts] == [1, 2] and {r["name"] for r in restarts} == {"passive"}
    assert sum(e["event"] == "resume" for e in ev) == 2
    assert summary(out)["complete"] is True


def test_with_no_restarts_left_the_message_tells_the_time_really_held(tmp_path):
    out = tmp_path / "hold0"
    plant = _run(out, "--set", "run.duration=20", "--set", "run.max_restarts=0", "--set", "run.hold_timeout=300")
    wait_for_rows(out / "trace.csv", 500, timeout=60)
    t_kill = time.monotonic()
    _kill_controller(plant)
    err = plant.communicate(timeout=120)[1]
    took = time.monotonic() - t_kill
    assert plant.returncode == 1, err
    assert "held for 300 s" not in err and "max_restarts = 0" in err, err
    held = float(err.split("held ")[1].split(" s")[0])
    assert 0 <= held <= took
