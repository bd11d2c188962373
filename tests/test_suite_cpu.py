"""bench/suite_cpu.py, the plugin that says where the suite's CPU goes: on two workers, a test
that makes a child process burn CPU is charged with it, every test is in the table, one that
sleeps heads the table of waits, and with --suite-cpu-processes the child is counted by kind."""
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

def test_sleeps():
    import time
    time.sleep(0.5)
'''


def test_the_table_charges_a_test_with_its_childrens_cpu(tmp_path):
    (tmp_path / "test_small.py").write_text(TESTS)
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "bench.suite_cpu",
                        "--suite-cpu-processes", "--basetemp", str(tmp_path / "basetemp"), "-n", "2", "test_small.py"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "3 passed" in r.stdout, r.stdout + r.stderr
    assert re.search(r"^3 tests: [\d.]+ s of CPU", r.stdout, re.M), r.stdout
    assert re.search(r"^  gw[01]: \d tests", r.stdout, re.M), r.stdout
    cpu_table, _, wait_table = r.stdout.partition("the tests that waited most")
    assert wait_table, r.stdout

    def rows(table):
        return dict((m.group(2), float(m.group(1))) for m in
                    re.finditer(r"^\s+(-?[\d.]+)\s+[\d.]+\s+gw[01]\s+test_small.py::(\w+)$", table, re.M))
    cpu, waits = rows(cpu_table), rows(wait_table)
    assert set(cpu) == set(waits) == {"test_burns_in_a_child", "test_idle", "test_sleeps"}, r.stdout
    assert cpu["test_burns_in_a_child"] >= 0.1 > cpu["test_idle"], cpu  # the loop: 0.2-0.5 s of CPU
    assert waits["test_sleeps"] >= 0.45 > waits["test_idle"], waits
    # the child, by kind: a `python -c` that lived for its loop
    kinds = dict((m.group(2).strip(), float(m.group(1))) for m in
                 re.finditer(r"^\s+([\d.]+)\s+\d+\s+[\d.]+  (.+)$", r.stdout, re.M))
    assert kinds.get("python -c", 0) >= 0.1 and "pytest-xdist worker" in kinds, r.stdout


@pytest.mark.parametrize("argv, kind", [
    (["/v/bin/python", "-m", "plant_server", "run", "s.toml", "--no-plots"], "plant-server run"),
    (["/v/bin/python3", "/v/bin/plant-server", "serve", "s.toml"], "plant-server serve"),
    (["/v/bin/python", "-m", "controller_client", "lqr", "--endpoint", "tcp://127.0.0.1:1"], "controller-client lqr"),
    (["/v/bin/python", "-m", "controller_client", "--endpoint", "tcp://127.0.0.1:1"], "controller-client"),
    (["/v/bin/python", "-X", "importtime", "-m", "plant_server.results.trace_writer"], "plant-server.results.trace-writer"),
    (["/v/bin/python", "-u", "-c", "import sys;exec(eval(sys.stdin.readline()))"], "pytest-xdist worker"),
    (["/v/bin/python", "-B", "-c", "from multiprocessing.spawn import spawn_main; spawn_main(tracker_fd=4)",
      "--multiprocessing-fork"], "multiprocessing child"),
    (["/v/bin/python", "examples/mass_spring.py", "plant", "--x=1"], "mass-spring.py plant"),
])
def test_a_process_is_known_by_its_program_and_subcommand(argv, kind):
    from bench.suite_cpu import process_kind
    assert process_kind(argv) == kind
