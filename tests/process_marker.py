"""The `processes` marker, kept true: a pytest plugin (tests/conftest.py registers it).

A test marked `processes` may start processes (subprocess, multiprocessing: Dask's LocalCluster
too), open TCP sockets or Zenoh sessions; `python -m pytest -m "not slow and not processes"`
is the inner loop without them. A test that is not marked and still does one of these fails,
saying what it started and how to mark it, so the inner loop stays what it says. Tests that
use a fixture known to start processes (FIXTURES) are marked automatically."""
from __future__ import annotations

import multiprocessing.process
import socket
import subprocess

import pytest

FIXTURES = {"run_cli"}  # tests/conftest.py: a console script as a real process

_now: dict = {"item": None, "used": []}


def _record(what: str) -> None:
    if _now["item"] is not None:
        _now["used"].append(what)


def _wrap(cls, name: str, describe):
    original = getattr(cls, name)

    def wrapper(self, *args, **kw):
        what = describe(self, *args)
        if what:
            _record(what)
        return original(self, *args, **kw)
    wrapper.__wrapped__ = original
    setattr(cls, name, wrapper)


def _inet(verb):
    def describe(sock, address=None, *_):
        return f"a TCP socket ({verb} {address!r})" if sock.family in (socket.AF_INET, socket.AF_INET6) else None
    return describe


def _popen(_, args=None, *__):
    shown = args if isinstance(args, str) else " ".join(map(str, args or ()))
    return f"a process ({shown[:120]})"


def pytest_configure(config):
    _wrap(subprocess.Popen, "__init__", _popen)
    _wrap(multiprocessing.process.BaseProcess, "start", lambda p: f"a process (multiprocessing: {p.name})")
    for verb in ("connect", "connect_ex", "bind"):
        _wrap(socket.socket, verb, _inet(verb))
    try:
        import zenoh
    except ImportError:  # pragma: no cover - a hard dependency
        return
    open_session = zenoh.open

    def zenoh_open(*args, **kw):
        _record("a Zenoh session")
        return open_session(*args, **kw)
    zenoh.open = zenoh_open


def pytest_collection_modifyitems(items):
    for item in items:
        if FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.processes)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    marked = item.get_closest_marker("processes") is not None
    _now.update(item=None if marked else item, used=[])
    yield
    _now.update(item=None, used=[])


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if call.when == "call" and _now["item"] is item and _now["used"] and rep.passed:
        first = list(dict.fromkeys(_now["used"]))[:3]
        rep.outcome = "failed"
        rep.longrepr = (f"{item.nodeid} started {'; '.join(first)} but is not marked `processes`: "
                        "add @pytest.mark.processes (or `pytestmark = pytest.mark.processes` for the "
                        "whole file) so that -m 'not processes' leaves it out")
