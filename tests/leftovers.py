"""No files left behind: a pytest plugin (tests/conftest.py registers it).

Every temporary file the suite or a process it starts makes through tempfile (TMPDIR) goes to a
folder of this session, made at the start inside the machine's temporary folder. At the end
that folder must be empty: whatever is still in it is reported with the test during which it
appeared, removed, and the session fails (exit 1). Other sessions on the machine (another
checkout's suite, a user's runs) use their own temporary folders, so nothing of theirs is
counted. pytest's own tmp_path folders stay where they always were (PYTEST_DEBUG_TEMPROOT).

Under pytest-xdist (pyproject's addopts run the suite on workers) every worker is a session of
its own, with its own folder inside the main process's: a worker's exit status does not reach
the main process, so each worker hands its report over (config.workeroutput) and the main
process shows it and fails the run."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

# What a third-party library keeps on purpose between its runs, when it holds no more than
# folders and lock files (Dask's workers' scratch space).
KEPT_EMPTY = {"dask-scratch-space"}

_state: dict = {}
WORKER_KEY = "pantocosim_files_left_behind"
PREFIX = "pantocosim-tests-"


def _entries(folder: Path) -> set[str]:
    try:
        return set(os.listdir(folder))
    except FileNotFoundError:
        return set()


def _left(folder: Path) -> list[str]:
    out = []
    for name in sorted(_entries(folder)):
        p = folder / name
        if name in KEPT_EMPTY and p.is_dir() and all(f.is_dir() or f.suffix == ".lock" for f in p.rglob("*")):
            continue
        if name.startswith(PREFIX) and p.is_dir():  # the folder of an xdist worker that did not finish
            out += [f"{name}/{inner}" for inner in _left(p)]
            continue
        out.append(name)
    return out


def pytest_configure(config):
    machine_tmp = tempfile.gettempdir()
    os.environ.setdefault("PYTEST_DEBUG_TEMPROOT", machine_tmp)
    folder = Path(tempfile.mkdtemp(prefix=PREFIX, dir=machine_tmp))
    _state.update(folder=folder, previous=(os.environ.get("TMPDIR"), tempfile.tempdir), seen={})
    os.environ["TMPDIR"] = tempfile.tempdir = str(folder)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    folder = _state.get("folder")
    before = _entries(folder) if folder else set()
    yield
    if folder:
        for name in _entries(folder) - before:
            _state["seen"].setdefault(name, item.nodeid)


@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session, exitstatus):
    folder = _state.get("folder")
    if folder is None:
        return
    left = _left(folder)
    _state["report"] = [f"{name}  (appeared during {_state['seen'].get(name, 'collection or a session fixture')})"
                        for name in left]
    shutil.rmtree(folder, ignore_errors=True)
    tmpdir, tempfile.tempdir = _state.pop("previous")
    if tmpdir is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = tmpdir
    _state.pop("folder")
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:  # an xdist worker: the main process reports it (pytest_testnodedown)
        workeroutput[WORKER_KEY] = _state.pop("report")
    _state["report"] = _state.get("report", []) + _state.pop("from_workers", [])
    if _state["report"] and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """xdist's main process: a worker ended; keep what it found left behind."""
    found = getattr(node, "workeroutput", {}).get(WORKER_KEY, [])
    _state.setdefault("from_workers", []).extend(found)


def pytest_terminal_summary(terminalreporter):
    if _state.get("report"):
        terminalreporter.section("files left behind", sep="=", red=True, bold=True)
        terminalreporter.line("The suite left these in the temporary folder (removed now); a test must use")
        terminalreporter.line("tmp_path, or clean up what the code under test makes:")
        for line in _state["report"]:
            terminalreporter.line(f"  {line}")
