"""Where the test suite's time goes: a pytest plugin that measures each test's CPU time.

    python -m pytest -q -p bench.suite_cpu                       # the whole suite, two workers
    python -m pytest -q -n 0 -p bench.suite_cpu tests/docs       # one folder, in this process
    SUITE_CPU_TOP=60 python -m pytest -q -p bench.suite_cpu      # more lines in the table

A test's CPU is its process's user + system time from its setup to its teardown, plus that of
the processes it started and waited for (getrusage's children: a plant, a controller, a pool,
a Dask cluster torn down with its fixture). A module fixture's cost lands on the first test
that uses it. Unlike wall time it hardly depends on what else runs on the machine, so the
table can be compared between a loaded machine and an idle one; the wall-clock columns say
how the workers were kept busy (a worker's busy time against the run's span: the rest it
idled, waiting for a group or at the end).

At the end of the run the terminal shows the total, each worker's share, and the tests with
the most CPU (SUITE_CPU_TOP, 25 by default). Measured numbers and the command: docs/development.md."""
from __future__ import annotations

import os
import resource
import time
from collections import defaultdict

import pytest

_STARTED = "suite_cpu_started"


def _cpu() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    setattr(item, _STARTED, (_cpu(), time.time()))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    if call.when == "teardown" and hasattr(item, _STARTED):
        cpu0, t0 = getattr(item, _STARTED)
        item.user_properties.append(("suite_cpu", (_cpu() - cpu0, t0, time.time(),
                                                   os.environ.get("PYTEST_XDIST_WORKER", "main"))))
    yield


class Table:
    def __init__(self):
        self.rows: list[tuple[str, float, float, float, str]] = []  # nodeid, cpu, t0, t1, worker

    def pytest_runtest_logreport(self, report):
        if report.when != "teardown":
            return
        for key, value in report.user_properties:
            if key == "suite_cpu":
                cpu, t0, t1, worker = value
                self.rows.append((report.nodeid, cpu, t0, t1, worker))

    def pytest_terminal_summary(self, terminalreporter):
        if not self.rows:
            return
        tr, rows = terminalreporter, self.rows
        start, end = min(r[2] for r in rows), max(r[3] for r in rows)
        tr.write_sep("-", "CPU per test (bench/suite_cpu.py)")
        tr.write_line(f"{len(rows)} tests: {sum(r[1] for r in rows):.1f} s of CPU, "
                      f"{end - start:.1f} s from the first test's start to the last one's end")
        per = defaultdict(list)
        for r in rows:
            per[r[4]].append(r)
        for worker, mine in sorted(per.items()):
            busy = sum(r[3] - r[2] for r in mine)
            last = max(r[3] for r in mine) - start
            tr.write_line(f"  {worker}: {len(mine)} tests, {sum(r[1] for r in mine):.1f} s CPU, "
                          f"busy {busy:.1f} s, its last test ended at {last:.1f} s")
        top = int(os.environ.get("SUITE_CPU_TOP", "25"))
        tr.write_line(f"{'CPU [s]':>8} {'wall [s]':>9}  worker  test")
        for nodeid, cpu, t0, t1, worker in sorted(rows, key=lambda r: -r[1])[:top]:
            tr.write_line(f"{cpu:8.1f} {t1 - t0:9.1f}  {worker:6}  {nodeid}")


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the main process (or -n 0) makes the table
        config.pluginmanager.register(Table(), "suite_cpu_table")
