"""Blame the side that went quiet (issue 14, item 9): when the plant stalls — a step that takes
seconds, a plant process frozen — the controller's message says the plant went quiet
and the plant's says the plant side stalled, never "controller lost" as if the controller were
at fault. Real controller processes over TCP; the plant in this process (a step made slow on
purpose) and in its own process (the plant process stopped with SIGSTOP)."""
from __future__ import annotations

import os
import signal
import time

import pytest

from tests.kit import LOAD_SLACK, spawn_controller, wait_for_rows
from tests.plant_server.run_kit import CI, events, serve

pytestmark = pytest.mark.processes


class SlowAt:
    """The quickstart plant, but step `at` takes `seconds` (a plant-side stall)."""

    def __init__(self, plant, at: int, seconds: float):
        self._p, self.at, self.seconds, self.k = plant, at, seconds, 0
        self.dt, self.measurements, self.controls = plant.dt, plant.measurements, plant.controls

    def reset(self):
        self.k = 0
        return self._p.reset()

    def describe(self):
        return self._p.describe()

    def step(self, u):
        if self.k == self.at:
            time.sleep(self.seconds)
        self.k += 1
        return self._p.step(u)


def test_a_slow_plant_step_is_blamed_on_the_plant_on_both_sides(tmp_path):
    from plant_server.api import serve_plant
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import build_plant
    from plant_server.serving.options import RunFailed
    plant = SlowAt(build_plant(load_scenario(CI / "passive.toml")), at=100, seconds=2.5)
    procs = []

    def start(ep):
        procs.append(spawn_controller("passive", ep))

    with pytest.raises(RunFailed) as ei:
        serve_plant(plant, n_steps=1000, out_dir=tmp_path, step_deadline=0.5, on_listening=start)
    msg = str(ei.value)
    assert "plant side stalled" in msg and "step 101" in msg, msg
    assert "not the controller" in msg, msg
    c = procs[0]
    c.wait(30)
    err = c.stderr.read()
    assert "plant went quiet" in err and "not this controller" in err, err
    lost = [e for e in events(tmp_path) if e["event"] == "controller_lost"]
    assert lost and lost[0]["blame"] == "plant" and lost[0]["plant_quiet_s"] >= 2.0


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(x) for x in f.read().split()]


def test_a_stopped_plant_process_is_blamed_on_the_plant(tmp_path):
    """The plant process frozen (SIGSTOP) past the step deadline: the controller says the plant
    went quiet, the plant, woken, says it stalled itself. (A stopped trace writer no longer
    stalls the loop: a pump thread feeds its pipe, issue 17.)"""
    out = tmp_path / "frozen"
    plant, ep = serve(out, "--set", "run.duration=600", "--set", "run.step_deadline=1.0")
    c = spawn_controller("passive", ep)
    try:
        wait_for_rows(out / "trace.csv", 500, timeout=60)
        os.kill(plant.pid, signal.SIGSTOP)
        assert c.wait(60 + LOAD_SLACK) == 1
        os.kill(plant.pid, signal.SIGCONT)
        assert plant.wait(60 + LOAD_SLACK) == 1
        err = plant.stderr.read()
        # by its own clock (frozen between a CONTROL and the next STATE) or in the controller's words
        # (frozen after taking the time for the next step), relayed: the plant side stalled
        assert "plant side stalled" in err and ("not the controller" in err or "not this controller" in err), err
        assert "plant went quiet" in c.stderr.read()
    finally:
        for p in (c, plant):
            p.kill()
