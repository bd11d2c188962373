"""The suite's own check that no test leaves files behind (tests/leftovers.py): a small suite
with the same conftest hooks, run as a real pytest process, fails when one of its tests (or a
process it starts) leaves something in the temporary folder, names the test, and removes it."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

CONFTEST = "from tests import leftovers\n\ndef pytest_configure(config):\n" \
           "    config.pluginmanager.register(leftovers, 'leftovers')\n"
TESTS = '''
import subprocess, sys, tempfile

def test_tidy(tmp_path):
    (tmp_path / "kept").write_text("tmp_path is pytest's")

def test_untidy():
    tempfile.mkdtemp(prefix="replay-x-")

def test_a_child_process_leaves_a_file():
    subprocess.run([sys.executable, "-c", "import tempfile; tempfile.mkstemp(prefix='child-')"], check=True)
'''


def suite(tmp_path, tests: str, *options: str) -> subprocess.CompletedProcess:
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_small.py").write_text(tests)
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--basetemp",
                           str(tmp_path / "basetemp"), *options, "test_small.py"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)


def test_a_file_left_behind_fails_the_session_and_names_the_test(tmp_path):
    before = set(os.listdir(tempfile.gettempdir()))
    r = suite(tmp_path, TESTS)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "3 passed" in r.stdout and "files left behind" in r.stdout
    assert "(appeared during test_small.py::test_untidy)" in r.stdout
    assert "(appeared during test_small.py::test_a_child_process_leaves_a_file)" in r.stdout
    assert "test_tidy" not in r.stdout.split("files left behind")[1]
    assert set(os.listdir(tempfile.gettempdir())) <= before  # removed, not left for the next run


def test_a_tidy_session_passes(tmp_path):
    r = suite(tmp_path, TESTS.split("def test_untidy")[0])
    assert r.returncode == 0 and "1 passed" in r.stdout and "left behind" not in r.stdout, r.stdout


def test_on_xdist_workers_a_file_left_behind_still_fails_the_session(tmp_path):
    """The suite runs on two workers (pyproject's addopts): each worker is a session of its own,
    whose exit status xdist drops, so the main process must collect their findings."""
    before = set(os.listdir(tempfile.gettempdir()))
    r = suite(tmp_path, TESTS, "-n", "2")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "3 passed" in r.stdout and "files left behind" in r.stdout
    assert "(appeared during test_small.py::test_untidy)" in r.stdout
    assert "(appeared during test_small.py::test_a_child_process_leaves_a_file)" in r.stdout
    assert set(os.listdir(tempfile.gettempdir())) <= before
    tidy = suite(tmp_path, TESTS.split("def test_untidy")[0], "-n", "2")
    assert tidy.returncode == 0 and "1 passed" in tidy.stdout and "left behind" not in tidy.stdout, tidy.stdout
