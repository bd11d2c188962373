import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# The long fuzz run: python -m pytest tests/protocol/test_fuzz.py --hypothesis-profile=fuzz
settings.register_profile("fuzz", max_examples=20_000, deadline=None, suppress_health_check=list(HealthCheck))
# Hypothesis' own clocks are wall-clock limits too (200 ms per example, "input generation is
# slow"): on a loaded 2-core machine they fail tests that are right. The default has none.
settings.register_profile("default", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mass_spring.py"
sys.path.insert(0, str(ROOT / "examples"))
# Helper modules the tests of a folder and its subfolders import by name (no __init__.py here).
sys.path.insert(0, str(ROOT / "tests" / "controller_client"))
sys.path.insert(0, str(ROOT / "tests" / "protocol" / "transports"))  # transport_kit: TinyPlant, Gain
sys.path.insert(0, str(ROOT / "tests" / "protocol"))  # codec_kit: both step codecs
sys.path.insert(0, str(ROOT / "tests" / "plant_server" / "models"))  # model_kit: kicked_plant, reference
sys.path.insert(0, str(ROOT / "tests" / "plant_server"))  # run_kit: serve, controller, events, summary

# What a loaded 2-core machine may add to a wait that honours its timeout. An upper bound in a
# test is `timeout + LOAD_SLACK`: it tells a wait that honours its timeout from one that ignores
# it (or waits for a far longer one), never how fast the machine is (speed is in bench/).
LOAD_SLACK = 10.0


def spawn_controller(spec: str, endpoint: str, *extra: str, **kw) -> subprocess.Popen:
    """A real controller process: `python -m controller_client SPEC --endpoint …`."""
    return subprocess.Popen([sys.executable, "-m", "controller_client", spec, "--endpoint", endpoint,
                             "--quiet", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def wait_for_rows(path: Path, n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count("\n") > n:
            return
        time.sleep(0.01)
    raise AssertionError(f"{path} did not reach {n} rows in {timeout} s")


@pytest.fixture
def run_cli(tmp_path):
    """Run a console script as a real process; returns the CompletedProcess."""
    def run(*args: str, timeout: float = 120.0, env: dict | None = None) -> subprocess.CompletedProcess:
        e = dict(os.environ, **(env or {}))
        return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                              timeout=timeout, cwd=tmp_path, env=e)
    return run
