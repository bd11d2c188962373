"""Running a scenario over raw+tcp:// as a user would: `plant-server run … --transport raw` as
a process (it prints where it listens), examples/simulink_like_client.py as the other."""
import re
import subprocess
import sys
import time
from pathlib import Path

from tests.kit import ROOT, THESIS, THESIS_SETS  # noqa: F401 (the raw tests' case)

CLIENT = ROOT / "examples" / "simulink_like_client.py"


def wire_order(trace_csv: Path) -> list[str]:
    """The measurement order on the wire: the trace's columns between t and the first u_."""
    header = [h.split(" [")[0] for h in trace_csv.read_text().splitlines()[0].split(",")]
    first_u = next(i for i, h in enumerate(header) if h.startswith("u_"))
    return header[2:first_u]


def start_plant(scenario, out: Path, sets=(), *extra) -> tuple[subprocess.Popen, str]:
    """`plant-server run SCENARIO --transport raw`; returns the process and its endpoint."""
    cmd = [sys.executable, "-m", "plant_server", "run", str(scenario), "--transport", "raw", "--out", str(out),
           "--no-plots", "--quiet", *extra]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        m = re.search(r"listening on (raw\+tcp://\S+)", line)
        if m:
            return proc, m.group(1)
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"the plant did not say where it listens: {proc.stderr.read()}")


def client(endpoint: str, n_y: int, head: int, frame: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(CLIENT), "--endpoint", endpoint, "--n-y", str(n_y),
                             "--head", str(head), "--frame", str(frame), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(plant: subprocess.Popen, *clients: subprocess.Popen, timeout: float = 120) -> str:
    _, err = plant.communicate(timeout=timeout)
    for c in clients:
        c.wait(timeout=30)
    return err
