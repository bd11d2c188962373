"""The `processes` marker is kept true (tests/process_marker.py): in a small suite run as a real
pytest process, an unmarked test that starts a process, opens a TCP socket or uses `run_cli`
(marked automatically) is caught; marked ones and in-process ones pass."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

CONFTEST = '''
from tests import process_marker
from tests.conftest import run_cli  # noqa: F401

def pytest_configure(config):
    config.pluginmanager.register(process_marker, "process_marker")
'''
TESTS = '''
import socket, subprocess, sys, threading
import pytest

def test_in_process():
    a, b = socket.socketpair()  # no TCP: not a process test
    a.close(), b.close()

def test_unmarked_process():
    subprocess.run([sys.executable, "-c", "pass"], check=True)

def test_unmarked_socket_in_a_thread():
    def listen():
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.close()
    t = threading.Thread(target=listen)
    t.start(), t.join()

@pytest.mark.processes
def test_marked():
    subprocess.run([sys.executable, "-c", "pass"], check=True)

def test_run_cli_is_marked_by_its_fixture(run_cli, request):
    assert request.node.get_closest_marker("processes")
    assert run_cli("json.tool", "--help").returncode == 0
'''


# in this process, and on two xdist workers as pyproject's addopts run the suite
@pytest.mark.parametrize("workers", [(), ("-n", "2")], ids=["one-process", "xdist"])
def test_an_unmarked_test_that_starts_a_process_or_a_socket_fails(tmp_path, workers):
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_small.py").write_text(TESTS)
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", "--basetemp",
                        str(tmp_path / "basetemp"), *workers, "test_small.py"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    failed = sorted(line.split("::")[1].split()[0] for line in r.stdout.splitlines() if line.startswith("FAILED"))
    assert failed == ["test_unmarked_process", "test_unmarked_socket_in_a_thread"], r.stdout + r.stderr
    assert "started a process (" in r.stdout and "started a TCP socket (bind ('127.0.0.1', 0))" in r.stdout
    assert "not marked `processes`" in r.stdout and "3 passed" in r.stdout
