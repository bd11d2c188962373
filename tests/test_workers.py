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


PACKAGE_CONFTEST = '''
import pytest
from test_log import log

@pytest.fixture(scope="package")
def wide():
    log("wide")
    return 1
'''
USES_THE_PACKAGE_FIXTURE = '''
import pytest
from test_log import log

@pytest.mark.parametrize("i", range(4))
def test_wide(wide, i):
    log("a")
'''
USES_BOTH = '''
import pytest
from test_log import log

@pytest.fixture(scope="module")
def narrow():
    log("narrow")
    return 1

@pytest.mark.parametrize("i", range(4))
def test_both(narrow, wide, i):  # the module fixture named first
    log("b")

@pytest.mark.parametrize("i", range(4))
def test_narrow_only(narrow, i):
    log("b")
'''
FREE = '''
import pytest
from test_log import log

@pytest.mark.parametrize("i", range(12))
def test_free(i):
    log("free")
'''


def test_a_package_fixture_and_the_module_fixtures_of_its_users_are_built_once(tmp_path):
    """The package fixture's users in two modules, one of which also shares a module fixture
    with tests that do not use the package's: one group, so each fixture is built once."""
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_log.py").write_text(TESTS.split("@pytest.fixture")[0])
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "conftest.py").write_text(PACKAGE_CONFTEST)
    (pkg / "test_a.py").write_text(USES_THE_PACKAGE_FIXTURE)
    (pkg / "test_b.py").write_text(USES_BOTH)
    (tmp_path / "test_c.py").write_text(FREE)
    log = tmp_path / "log.txt"
    env = dict(os.environ, LOG=str(log), PYTHONPATH=f"{ROOT}{os.pathsep}{tmp_path}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--basetemp",
                        str(tmp_path / "basetemp"), "-n", "2", "--dist", "loadgroup", "pkg", "test_c.py"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "24 passed" in r.stdout, r.stdout + r.stderr
    lines = [line.split() for line in log.read_text().splitlines()]
    built = [what for what, _ in lines if what in ("wide", "narrow")]
    assert sorted(built) == ["narrow", "wide"], lines
    assert len({who for what, who in lines if what in ("wide", "narrow", "a", "b")}) == 1, lines
