"""bench/suite_cpu.py, the plugin that says where the suite's CPU goes: on two workers, a test
that makes a child process burn CPU is charged with it, and every test is in the table."""
from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

TESTS = '''
import subprocess, sys

def test_burns_in_a_child():
    subprocess.run([sys.executable, "-c", "x = 0\\nfor i in range(3_000_000): x += i"], check=True)

def test_idle():
    pass
'''


def test_the_table_charges_a_test_with_its_childrens_cpu(tmp_path):
    (tmp_path / "test_small.py").write_text(TESTS)
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "bench.suite_cpu",
                        "--basetemp", str(tmp_path / "basetemp"), "-n", "2", "test_small.py"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "2 passed" in r.stdout, r.stdout + r.stderr
    assert re.search(r"^2 tests: [\d.]+ s of CPU", r.stdout, re.M), r.stdout
    assert re.search(r"^  gw[01]: \d tests", r.stdout, re.M), r.stdout
    rows = dict((m.group(2), float(m.group(1))) for m in
                re.finditer(r"^\s+([\d.]+)\s+[\d.]+\s+gw[01]\s+test_small.py::(\w+)$", r.stdout, re.M))
    assert set(rows) == {"test_burns_in_a_child", "test_idle"}, r.stdout
    assert rows["test_burns_in_a_child"] >= 0.1 > rows["test_idle"], rows  # the loop: 0.2-0.5 s of CPU
