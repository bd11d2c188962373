"""Admin SWAPs keep their promises (issue 14, item 12), against real plant, controller and
`plant-server swap` processes: a step beyond the run is refused at once (no traceback), admins
never hold up the plant's exit, and the CLI reports success exactly when the swap took effect —
a swap it gave up waiting for is withdrawn, not applied later."""
from __future__ import annotations

import subprocess
import time

import pytest

from tests.kit import LOAD_SLACK, wait_for_rows
from tests.plant_server.run_kit import controller, events, py, serve, trace_steps

pytestmark = pytest.mark.processes


def swap(ep, *args, timeout=120):
    return subprocess.run(py("plant_server", "swap", "--endpoint", ep, *args), capture_output=True, text=True,
                          timeout=timeout)


HANDSHAKE = 120.0  # s: run.handshake_timeout of the run below


def test_a_swap_beyond_the_run_is_refused_and_admins_never_delay_the_exit(tmp_path):
    out = tmp_path / "far"
    plant, ep = serve(out, "--set", "run.duration=6", "--set", f"run.handshake_timeout={HANDSHAKE}")
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", 100, timeout=60)
    admins = [subprocess.Popen(py("plant_server", "swap", "--endpoint", ep, "--to", "passive", "--at-step", str(k)),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
              for k in (2 ** 62, 2 ** 63 - 1, 10 ** 9, 6000)]
    results = [a.communicate(timeout=60 + LOAD_SLACK) for a in admins]
    for a, (_, err) in zip(admins, results):
        assert a.returncode == 1 and "beyond the run's last step 5999" in err, err
    assert plant.wait(60 + LOAD_SLACK) == 0
    ended = time.time()
    err = plant.stderr.read()
    assert "Traceback" not in err and "OverflowError" not in err, err
    last = events(out)[-1]["wall"]
    # An admin that held the exit would hold it about a handshake timeout (4 x 121 s when this was
    # a bug); half of one tells the two apart on any load, it is not a speed.
    assert ended - last < HANDSHAKE / 2, ended - last
    c.kill()


def test_the_cli_reports_success_exactly_when_the_swap_took_effect(tmp_path):
    out = tmp_path / "cli"
    # paced to 5,000 steps/s at most: "60,000 steps ahead" is then 12 s or more however fast the machine
    plant, ep = serve(out, "--set", "run.duration=600", "--realtime", "5")
    a = controller("passive", ep)
    b = controller("passive", ep, "--name", "other", "--standby")
    try:
        wait_for_rows(out / "trace.csv", 200, timeout=60)
        # 1. far enough ahead that a 3 s wait cannot see it: withdrawn, and then never applied
        at = len(trace_steps(out)) + 60000
        r = swap(ep, "--to", "other", "--at-step", str(at), "--timeout", "3")
        assert r.returncode == 1 and "withdrawn" in r.stderr, r.stderr
        # 2. just after it: the CLI waits for it and says when it took effect; the one swap the
        # run then made is this one (the withdrawn one, 1000 steps earlier, was never applied:
        # had it been, 'other' would be active and this one "already active")
        later = at + 1000
        r = swap(ep, "--to", "other", "--at-step", str(later), "--timeout", str(120 + LOAD_SLACK))
        assert r.returncode == 0 and f"swapped to 'other' at step {later}" in r.stdout, r.stderr
        sw = [e for e in events(out) if e["event"] == "swap"]
        assert len(sw) == 1 and sw[0]["effective_step"] == later, sw
        # 3. to the controller that is already active: nothing to do, and it says so
        r = swap(ep, "--to", "other")
        assert r.returncode == 0 and "already active" in r.stdout, r.stdout
    finally:
        for p in (a, b, plant):
            p.kill()
