"""Where the test suite's time goes: a pytest plugin that measures each test's CPU time.

    python -m pytest -q -p bench.suite_cpu                       # the whole suite, two workers
    python -m pytest -q -n 0 -p bench.suite_cpu tests/docs       # one folder, in this process
    SUITE_CPU_TOP=60 python -m pytest -q -p bench.suite_cpu      # more lines in the table
    python -m pytest -q -p bench.suite_cpu --suite-cpu-processes # and the CPU per kind of process

A test's CPU is its process's user + system time from its setup to its teardown, plus that of
the processes it started and waited for (getrusage's children: a plant, a controller, a pool,
a Dask cluster torn down with its fixture). A module fixture's cost lands on the first test
that uses it. Unlike wall time it hardly depends on what else runs on the machine, so the
table can be compared between a loaded machine and an idle one; the wall-clock columns say
how the workers were kept busy (a worker's busy time against the run's span: the rest it
idled, waiting for a group or at the end).

At the end of the run the terminal shows the total, each worker's share, the tests with the
most CPU and those that waited most (wall - CPU; SUITE_CPU_TOP lines each, 25 by default).
With --suite-cpu-processes every Python process started below the session logs its argv and
CPU when it ends (bench/suite_cpu_site/sitecustomize.py, through PYTHONPATH), and a second
table groups them by kind: `plant-server run`, `controller-client lqr`, a pytest-xdist worker,
a multiprocessing child. SUITE_CPU_LOG=FILE keeps the log (one JSON line per process). Measured numbers and the command: docs/development.md."""
from __future__ import annotations

import json
import os
import resource
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import pytest

_STARTED = "suite_cpu_started"
_SITE = Path(__file__).with_name("suite_cpu_site")
_MACHINE_TMP = tempfile.gettempdir()  # read at import, before tests/leftovers.py points TMPDIR at the session's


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
        tr.write_line("the tests that waited most (wall - CPU: sleeps, paced runs, deadlines, or a busy machine):")
        tr.write_line(f"{'wait [s]':>8} {'CPU [s]':>9}  worker  test")
        for nodeid, cpu, t0, t1, worker in sorted(rows, key=lambda r: r[1] - (r[3] - r[2]))[:top]:
            tr.write_line(f"{t1 - t0 - cpu:8.1f} {cpu:9.1f}  {worker:6}  {nodeid}")


def process_kind(orig_argv: list[str]) -> str:
    """A process's kind from its full command line (sys.orig_argv): the program and its subcommand."""
    args, i, name = orig_argv[1:], 0, None
    while i < len(args):
        a = args[i]
        if a == "-m" and i + 1 < len(args):
            name, i = args[i + 1].replace("_", "-"), i + 2
            break
        if a == "-c" and i + 1 < len(args):
            code, i = args[i + 1], i + 2
            name = ("multiprocessing child" if "multiprocessing.spawn" in code or "forkserver" in code
                    else "multiprocessing resource tracker" if "resource_tracker" in code
                    else "pytest-xdist worker" if "execnet" in code or "exec(eval(" in code
                    else "python -c")
            break
        if a in ("-X", "-W"):
            i += 2
            continue
        if a.startswith("-"):
            i += 1
            continue
        path = Path(a)
        name, i = (path.parent.name if path.name == "__main__.py" else path.name).replace("_", "-"), i + 1
        break
    if name is None:
        return Path(orig_argv[0]).name if orig_argv else "?"
    for a in args[i:]:
        if not a.startswith("-") and "/" not in a and "." not in a and "=" not in a:
            return f"{name} {a}"
        break
    return name


class Processes:
    """The second table: the CPU of every Python process the session started, by kind."""

    def __init__(self, log: Path, keep: bool):
        self.log, self.keep = log, keep

    def pytest_terminal_summary(self, terminalreporter):
        tr = terminalreporter
        lines = self.log.read_text().splitlines() if self.log.exists() else []
        per: dict[str, list[float]] = defaultdict(list)
        for line in lines:
            p = json.loads(line)
            per[process_kind(p["argv"])].append(p["cpu"])
        own = resource.getrusage(resource.RUSAGE_SELF)
        total = sum(sum(v) for v in per.values())
        tr.write_sep("-", "CPU per kind of process (bench/suite_cpu.py --suite-cpu-processes)")
        tr.write_line(f"{len(lines)} processes logged: {total:.1f} s of CPU; this process "
                      f"{own.ru_utime + own.ru_stime:.1f} s; with all its children "
                      f"{_cpu():.1f} s (what the log misses: SIGKILL, os._exit, not Python)")
        tr.write_line(f"{'CPU [s]':>8} {'count':>6} {'mean [s]':>9}  kind")
        top = int(os.environ.get("SUITE_CPU_TOP", "25"))
        for kind, cpus in sorted(per.items(), key=lambda kv: -sum(kv[1]))[:top]:
            tr.write_line(f"{sum(cpus):8.1f} {len(cpus):6d} {sum(cpus) / len(cpus):9.2f}  {kind}")
        if self.keep:
            tr.write_line(f"the log: {self.log}")
        else:
            self.log.unlink(missing_ok=True)


def pytest_addoption(parser):
    parser.addoption("--suite-cpu-processes", action="store_true",
                     help="log every Python process the session starts, and sum its CPU by kind (bench/suite_cpu.py)")


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # the main process (or -n 0) makes the tables
        return
    config.pluginmanager.register(Table(), "suite_cpu_table")
    if config.getoption("--suite-cpu-processes"):
        keep = "SUITE_CPU_LOG" in os.environ
        if not keep:
            fd, name = tempfile.mkstemp(prefix="suite-cpu-", suffix=".jsonl", dir=_MACHINE_TMP)
            os.close(fd)
            os.environ["SUITE_CPU_LOG"] = name
        os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(_SITE), os.environ.get("PYTHONPATH")) if p)
        config.pluginmanager.register(Processes(Path(os.environ["SUITE_CPU_LOG"]), keep), "suite_cpu_processes")
