"""Item 4: a run stopped by a signal (Ctrl-C to the process group, SIGINT, SIGTERM, SIGHUP) stops at
a step boundary, keeps every row it had, writes summary.json (complete: false, the reason) and an
event, stops its controller and writer processes, and exits 128 + the signal, without a traceback."""
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.kit import wait_for_rows
from tests.plant_server.run_kit import CI, children_of, events, py, summary

pytestmark = pytest.mark.processes

CASES = {"ctrl-c": (signal.SIGINT, True, 130), "SIGINT": (signal.SIGINT, False, 130),
         "SIGTERM": (signal.SIGTERM, False, 143), "SIGHUP": (signal.SIGHUP, False, 129)}


@pytest.mark.parametrize("case", CASES)
def test_a_signal_ends_the_run_cleanly_and_keeps_its_results(tmp_path, case):
    sig, to_group, code = CASES[case]
    out = tmp_path / "sig"
    plant = subprocess.Popen(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                                "--quiet", "--no-pin", "--set", "run.duration=120"),
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    wait_for_rows(out / "trace.csv", 2000, timeout=60)
    helpers = children_of(plant.pid)  # the controller and the trace writer
    assert len(helpers) == 2
    seen = (out / "trace.csv").read_text().count("\n") - 1
    if to_group:
        os.killpg(plant.pid, sig)
    else:
        plant.send_signal(sig)
    err = plant.communicate(timeout=120)[1]
    assert plant.returncode == code, err
    assert "Traceback" not in err, err
    assert signal.Signals(sig).name in err
    s = summary(out)
    assert s["complete"] is False and signal.Signals(sig).name in s["error"]
    steps = [int(r.split(",", 1)[0]) for r in (out / "trace.csv").read_text().splitlines()[1:]]
    assert steps == list(range(len(steps))) and len(steps) >= seen
    assert s["last_complete_step"] == steps[-1]  # the last chunk was flushed, nothing cut
    stop = [e for e in events(out) if e["event"] == "interrupted"]
    assert len(stop) == 1 and stop[0]["signal"] == signal.Signals(sig).name
    time.sleep(0.2)
    assert [p for p in helpers if Path(f"/proc/{p}").exists()] == []
