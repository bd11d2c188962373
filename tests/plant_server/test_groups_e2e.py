"""One controller process per channel group, end to end (examples/two_mass_springs.py): over
real TCP with two controller processes, over Zenoh, and in one process (memory, inline) the
same trace; a live swap of one group's controller gives the trace of the same swap scheduled,
bit for bit, while the other group's process runs on untouched; a killed group controller is
handled by the policy, and only its group is blamed."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading

import pytest

from mass_spring import PDController
from two_mass_springs import TwoMassSprings

from controller_client.client import run_controller
from controller_client.inline import InlineController
from plant_server.api import serve_plant
from plant_server.serving.options import RunFailed, ScheduledSwap
from tests.kit import EXAMPLE, ROOT, spawn_controller, wait_for_rows
from tests.plant_server.run_kit import events

pytestmark = pytest.mark.processes

PD = f"{EXAMPLE}:PDController"
N = 1200
GAINS = {"lead": ["--set", "kp=200.0"], "trail": ["--set", "kp=60.0", "--set", "kd=4.0"]}


def controllers(ep: str, *, soft: bool = False) -> dict[str, subprocess.Popen]:
    procs = {g: spawn_controller(PD, ep, "--name", "pd", "--group", g, *GAINS[g]) for g in GAINS}
    if soft:
        procs["soft"] = spawn_controller(PD, ep, "--name", "soft", "--group", "trail", "--standby", "--set", "kp=20.0")
    return procs


def finish(procs: dict[str, subprocess.Popen]) -> dict[str, int]:
    out = {}
    for name, p in procs.items():
        try:
            p.communicate(timeout=60)
        finally:
            p.kill()
        out[name] = p.returncode
    return out


def serve(out, ep: str, start, **kw) -> dict:
    return serve_plant(TwoMassSprings(), n_steps=kw.pop("n_steps", N), endpoint=ep, per_group=True, out_dir=out,
                       connect_timeout=60.0, on_listening=start, **kw)


def test_two_controller_processes_give_the_in_process_trace_over_tcp_zenoh_memory_and_inline(tmp_path):
    procs = {}
    serve(tmp_path / "tcp", "tcp://127.0.0.1:0", lambda a: procs.update(controllers(a)))
    assert finish(procs) == {"lead": 0, "trail": 0}
    zen = {}
    serve(tmp_path / "zenoh", "zenoh://127.0.0.1:0", lambda a: zen.update(controllers(a)))
    assert finish(zen) == {"lead": 0, "trail": 0}
    threads = []

    def memory(a):
        for g, kw in (("lead", {"kp": 200.0}), ("trail", {"kp": 60.0, "kd": 4.0})):
            t = threading.Thread(target=run_controller, args=(PDController(**kw), a),
                                 kwargs={"name": "pd", "group": g}, daemon=True)
            t.start()
            threads.append(t)
    serve(tmp_path / "memory", "memory://groups-e2e", memory)
    inline = []
    serve(tmp_path / "inline", "inline://groups-e2e", lambda a: inline.extend(
        InlineController(PDController(**kw), a, name="pd", group=g)
        for g, kw in (("lead", {"kp": 200.0}), ("trail", {"kp": 60.0, "kd": 4.0}))))
    assert all(c.error is None and c.result.steps_answered == N for c in inline)
    ref = (tmp_path / "memory" / "trace.csv").read_text()
    assert ref.splitlines()[1].endswith("lead=pd;trail=pd") and len(ref.splitlines()) == N + 1
    for kind in ("tcp", "zenoh", "inline"):
        assert (tmp_path / kind / "trace.csv").read_text() == ref, kind


def test_a_live_swap_of_one_group_is_the_scheduled_swap_bit_for_bit_and_the_other_runs_on(tmp_path):
    n, at = 6000, 4500
    procs = {}
    serve(tmp_path / "scheduled", "tcp://127.0.0.1:0", lambda a: procs.update(controllers(a, soft=True)),
          n_steps=n, swaps=(ScheduledSwap(at, "soft", "trail"),))
    assert finish(procs) == {"lead": 0, "trail": 0, "soft": 0}
    live, swapped = {}, {}

    def start(a):
        live.update(controllers(a, soft=True))
        live["lead_pid"] = live["lead"].pid

        def ask():
            wait_for_rows(tmp_path / "live" / "trace.csv", 200, timeout=60)
            swapped["cli"] = subprocess.run(
                [sys.executable, "-m", "plant_server", "swap", "--endpoint", a, "--group", "trail", "--to", "soft",
                 "--at-step", str(at), "--timeout", "60"], capture_output=True, text=True, timeout=120, cwd=ROOT)
        threading.Thread(target=ask, daemon=True).start()
    # paced to the wall clock (1x: 6 s) so that step 4500 is ahead when the swap is asked for
    serve(tmp_path / "live", "tcp://127.0.0.1:0", start, n_steps=n, realtime=1.0)
    pid = live.pop("lead_pid")
    assert finish(live) == {"lead": 0, "trail": 0, "soft": 0}
    cli = swapped["cli"]
    assert cli.returncode == 0 and f"swapped to 'soft' for group 'trail' at step {at}" in cli.stdout, cli.stderr
    trace = (tmp_path / "live" / "trace.csv").read_text()
    assert trace == (tmp_path / "scheduled" / "trace.csv").read_text()
    assert trace.splitlines()[at + 1].endswith("lead=pd;trail=soft")
    ev = events(tmp_path / "live")
    lead_connects = [e for e in ev if e["event"] == "connected" and e.get("group") == "lead"]
    assert len(lead_connects) == 1 and not [e for e in ev if e["event"] in ("controller_lost", "controller_dropped")]
    assert pid == live["lead"].pid  # the same process answered every step of lead


def _kill_trail_midway(tmp_path, name, **kw):
    procs = {}

    def start(a):
        procs.update(controllers(a))

        def kill():
            wait_for_rows(tmp_path / name / "trace.csv", 300, timeout=60)
            procs["trail"].send_signal(signal.SIGKILL)
            if kw.get("on_controller_loss") == "hold":  # a new process for trail, the same lead
                procs["trail2"] = spawn_controller(PD, a, "--name", "pd-2", "--group", "trail", *GAINS["trail"])
        threading.Thread(target=kill, daemon=True).start()
    try:
        summary = serve(tmp_path / name, "tcp://127.0.0.1:0", start, n_steps=4000, realtime=1.0, **kw)
    except RunFailed as e:
        summary = e
    return summary, procs


@pytest.mark.parametrize("policy", ["abort", "hold", "fallback"])
def test_a_killed_group_controller_is_its_groups_loss_only(tmp_path, policy):
    kw = {"on_controller_loss": policy, "hold_timeout": 60.0}
    if policy == "fallback":
        kw["fallback"] = PDController(kp=10.0)
    summary, procs = _kill_trail_midway(tmp_path, policy, **kw)
    codes = finish(procs)
    ev = events(tmp_path / policy)
    lost = [e for e in ev if e["event"] == "controller_lost"]
    assert [(e["group"], e["name"]) for e in lost] == [("trail", "pd")], lost
    assert not [e for e in ev if e["event"] == "controller_dropped"]
    if policy == "abort":
        assert isinstance(summary, RunFailed) and "controller 'pd' of group 'trail' lost at step" in summary.message
        assert "group 'lead'" not in summary.message
    else:
        assert not isinstance(summary, RunFailed), summary
        assert codes["lead"] == 0  # the same lead process, never dropped, answered every step
        kind = "resume" if policy == "hold" else "fallback"
        assert [e["group"] for e in ev if e["event"] == kind] == ["trail"]
