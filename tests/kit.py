"""What tests across the suite share: where the checkout is, how much a loaded machine may add
to a wait, a real controller process, and waiting for a trace to grow. Kits of one folder live
beside its tests (tests/plant_server/run_kit.py, ...) and import by their package name."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mass_spring.py"
# The thesis case with an ideal force at the frame; 4 spans keep it short, 1 skipped at each end.
THESIS = ROOT / "scenarios" / "thesis" / "syt7-open-50N.toml"
THESIS_SETS = ["plant.actuator=frame", "run.distance=245.0", "analysis.skip_spans=1"]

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


def rows_without_controller(out: Path) -> list[str]:
    """Every trace row of a results folder but its last field (the controller's name, which
    differs by design between two runs compared bit for bit)."""
    return [line.rpartition(",")[0] for line in (out / "trace.csv").read_text().splitlines()]
