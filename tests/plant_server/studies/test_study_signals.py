"""`plant-server study` on the local pool, stopped by SIGTERM (a batch system) or SIGHUP (the
terminal went away): the running cases are cancelled, no queued case starts, and no process of
the study (pool workers, the controllers their runs started) is left alive. Real processes."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.plant_server.run_kit import children_of

pytestmark = pytest.mark.processes

STUDY = """[study]
base = "base.toml"
[[study.case]]
controller = "passive"
model = "thesis-2mass"
speed = [200.0, 220.0, 240.0, 260.0, 280.0, 300.0]
actuator = "frame"
"""
BASE = '[run]\nduration = 300.0\n[plant]\ncatenary = "analytic"\n[controller]\nname = "passive"\n'


def descendants(pid: int) -> set[int]:
    out, todo = set(), [pid]
    while todo:
        for c in children_of(todo.pop()):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, -signal.SIGINT], ids=["SIGTERM", "SIGHUP", "Ctrl-C"])
def test_a_stopped_study_cancels_its_cases_and_leaves_no_process(tmp_path, sig):
    """-SIGINT: a terminal's Ctrl-C, SIGINT to the study's whole process group (its workers and
    everything they started too): still one message and no traceback from anyone."""
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "s.toml").write_text(STUDY)
    runs = tmp_path / "runs"
    study = subprocess.Popen([sys.executable, "-m", "plant_server", "study", str(tmp_path / "s.toml"),
                              "--out", str(tmp_path / "out"), "--runs", str(runs), "--jobs", "2", "--no-pin",
                              "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             cwd=tmp_path, start_new_session=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as from a shell
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # two cases run: each has a plant (a worker) and a controller
            seen |= descendants(study.pid)
            traces = list(runs.glob("*/trace.csv")) if runs.exists() else []
            if len([t for t in traces if t.stat().st_size > 10_000]) >= 2:
                break
            time.sleep(0.1)
        else:
            raise AssertionError("two cases did not start")
        seen |= descendants(study.pid)
        if sig < 0:
            os.killpg(study.pid, -sig)
        else:
            study.send_signal(sig)
        while study.poll() is None and time.monotonic() < deadline + 120:
            seen |= descendants(study.pid)  # a case that started after the signal would show here
            time.sleep(0.05)
        err = study.communicate(timeout=60)[1]
    finally:
        if study.poll() is None:
            os.killpg(study.pid, signal.SIGKILL)
    assert study.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    started = [d for d in runs.iterdir() if d.is_dir()]
    assert len(started) <= 3, started  # the two running (and one a worker had in hand): none after
    deadline = time.monotonic() + 15
    while [p for p in seen if alive(p)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [p for p in seen if alive(p)] == []
