"""Real runs for the tests: a plant (`serve`) and its controllers as processes, what they leave in
the results folder, and the processes a plant started (from /proc). Shared by
serving/test_reliability.py and promises/."""
import json
import os
import subprocess
import sys
from pathlib import Path

from tests.kit import ROOT

CI = ROOT / "scenarios" / "ci"


def py(*args):
    return [sys.executable, "-m", *args]


def serve(out: Path, *sets: str, env=None, scenario=CI / "passive.toml"):
    p = subprocess.Popen(py("plant_server", "serve", str(scenario), "--endpoint", "tcp://127.0.0.1:0",
                            "--out", str(out), "--no-plots", "--quiet", "--set", "output.flush_every=0.02", *sets),
                         stderr=subprocess.PIPE, text=True, env=env)
    line = p.stderr.readline()
    assert "listening on" in line, line + p.stderr.read()
    return p, line.split("listening on ")[1].split()[0]


def controller(name, ep, *extra, env=None):
    return subprocess.Popen(py("controller_client", name, "--endpoint", ep, "--quiet", *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def events(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]


def trace_steps(out: Path) -> list[int]:
    return [int(r.split(",", 1)[0]) for r in (out / "trace.csv").read_text().splitlines()[1:]]


def last_step(trace) -> int | None:
    """The step of the trace's last complete row, from its tail (the file grows while it is read)."""
    try:
        with open(trace, "rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 400))
            tail = f.read().decode(errors="replace")
    except OSError:
        return None
    rows = tail.split("\n")[:-1]  # what follows the last newline may be half a row
    try:
        return int(rows[-1].split(",", 1)[0]) if len(rows) > 1 else None
    except ValueError:
        return None


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def children_of(pid: int) -> list[int]:
    """The processes whose parent is `pid` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
    except OSError:
        return []
