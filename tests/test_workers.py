"""The suite on xdist workers (tests/workers.py): a small suite with the same conftest hook, run
as a real pytest process on two workers, builds a module fixture once, not once per worker,
and hands the `slow` tests out first."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

CONFTEST = "from tests import workers\n\ndef pytest_configure(config):\n" \
           "    config.pluginmanager.register(workers, 'workers')\n" \
           "    config.addinivalue_line('markers', 'slow: long')\n"
TESTS = '''
import os
import pytest

def log(what):
    with open(os.environ["LOG"], "a") as f:
        f.write(f"{what} {os.environ.get('PYTEST_XDIST_WORKER', 'main')}\\n")

@pytest.fixture(scope="module")
def expensive():
    log("setup")
    return 1

@pytest.mark.parametrize("i", range(8))
def test_shares_the_module_fixture(expensive, i):
    log("shared")

@pytest.mark.parametrize("i", range(8))
def test_free(i):
    log("free")

@pytest.mark.slow
def test_last_in_the_file_but_slow():
    log("slow")
'''


def run(tmp_path, *options: str) -> tuple[subprocess.CompletedProcess, list[list[str]]]:
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_small.py").write_text(TESTS)
    log = tmp_path / "log.txt"
    log.unlink(missing_ok=True)
    env = dict(os.environ, LOG=str(log), PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--basetemp",
                        str(tmp_path / "basetemp"), *options, "test_small.py"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    return r, [line.split() for line in log.read_text().splitlines()]


def test_a_module_fixture_is_built_once_on_two_workers(tmp_path):
    r, log = run(tmp_path, "-n", "2", "--dist", "loadgroup")
    assert r.returncode == 0 and "17 passed" in r.stdout, r.stdout + r.stderr
    setups = [who for what, who in log if what == "setup"]
    assert len(setups) == 1, log
    assert {who for what, who in log if what == "shared"} == set(setups)  # all on the fixture's worker
    first = {who: next(what for what, w in log if w == who) for _, who in log}
    assert "slow" in first.values(), log  # a worker began with the slow test


def test_in_one_process_the_order_is_the_files_own(tmp_path):
    r, log = run(tmp_path, "-n", "0")
    assert r.returncode == 0 and "17 passed" in r.stdout, r.stdout + r.stderr
    assert [what for what, _ in log] == ["setup", *["shared"] * 8, *["free"] * 8, "slow"]
