"""Item 7: a fallback controller that fails (a NaN answer) ends the run as a failure, summary written."""
import signal
from pathlib import Path

import pytest

from tests.kit import wait_for_rows
from tests.plant_server.run_kit import controller, events, serve, summary

pytestmark = pytest.mark.processes

NAN = Path(__file__).parent / "nan_controller.py"


def test_a_nan_fallback_ends_the_run_as_a_failure_with_a_summary(tmp_path):
    out = tmp_path / "nan"
    plant, ep = serve(out, "--set", "run.duration=20", "--set", 'run.on_controller_loss="fallback"',
                      "--set", f'run.fallback="{NAN}:NaNAnswer"')
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", 500, timeout=60)
    c.send_signal(signal.SIGKILL)
    c.wait()
    err = plant.stderr.read()
    assert plant.wait(60) == 1, err
    assert "Traceback" not in err
    assert "fallback" in err and "nan" in err.lower()
    s = summary(out)
    assert s["complete"] is False and "fallback" in s["error"]
    assert any(e["event"] == "fallback" for e in events(out))
