"""What the cluster tests share: a real Dask LocalCluster (worker processes, one thread each,
the scheduler in this process: the `dask_cluster` fixture in conftest.py here), the command
run as a real process, the manifest read back."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.plant_server.studies.study_kit import CI_STUDY, table

__all__ = ["CI_STUDY", "ALLOWED_FAILURES", "start", "finish", "entries", "wait_for", "table", "kill_worker"]

ALLOWED_FAILURES = 2  # the test cluster restarts a case twice after its worker died


def start(*args: str, cwd: Path) -> subprocess.Popen:
    """`python -m plant_server ARGS` as a process whose SIGINT acts as Ctrl-C (a shell's
    background job would inherit SIGINT ignored). Its temporary files, Dask's scratch space of
    dask-local:N among them (worker folders a Ctrl-C leaves for Dask to purge), stay in `cwd`."""
    scratch = cwd / ".tmp"
    scratch.mkdir(exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "plant_server", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, TMPDIR=str(scratch)),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def finish(proc: subprocess.Popen, timeout: float = 600.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"the command did not end within {timeout} s:\n{err[-3000:]}")
    return proc.returncode, out, err


def entries(manifest: Path) -> list[dict]:
    if not manifest.exists():
        return []
    out = []
    for line in manifest.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass
    return out


def wait_for(what, timeout: float, proc: subprocess.Popen | None = None, poll: float = 0.02):
    """what() until it is truthy; fails after `timeout` s or when `proc` ended first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = what()
        if got:
            return got
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the command ended ({proc.returncode}) first:\n{proc.stderr.read()[-3000:]}")
        time.sleep(poll)
    raise AssertionError(f"not within {timeout} s")


def kill_worker(client, address: str) -> int:
    """SIGKILL the worker process at `address` (its nanny starts a new one); its pid."""
    pid = client.run(os.getpid)[address]
    os.kill(pid, signal.SIGKILL)
    return pid
