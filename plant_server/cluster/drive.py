"""Submit many tasks to a backend and collect every one of them: each job gets exactly one
Outcome (a result, an error, or lost with the reason), handed over as it arrives; the
progress is told what runs and what finished. Ctrl-C (KeyboardInterrupt) leaves through
`opened`, which cancels what has not finished.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable

from plant_server.cluster.backends import LocalBackend, Outcome
from plant_server.cluster.spec import ExecutorSpec

__all__ = ["Job", "open_backend", "opened", "drive", "sigterm_as_interrupt"]


@dataclass
class Job:
    tid: str
    fn: Callable
    arg: Any


def open_backend(spec: ExecutorSpec, *, jobs: int, retries: int, unit: str = "run", mp_context=None,
                 pin_cpus: list[int] | None = None):
    if spec.kind == "local":
        return LocalBackend(jobs, retries=retries, mp_context=mp_context, pin_cpus=pin_cpus)
    from plant_server.cluster.dask_backend import open_dask  # Dask only when asked for
    return open_dask(spec, retries=retries, unit=unit)


@contextmanager
def sigterm_as_interrupt():
    """SIGTERM (`kill`, a batch system's stop) and SIGHUP (the terminal went away) end the runs as
    Ctrl-C does (KeyboardInterrupt): what has finished stays recorded, what runs is cancelled and
    its processes ended, a Dask-local cluster is shut."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    signals = [s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None]
    old = {s: signal.signal(s, interrupt) for s in signals}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def opened(spec: ExecutorSpec, **kw):
    """The backend of `spec`, closed afterwards; cancelling what is left when leaving by an error,
    Ctrl-C or SIGTERM."""
    with sigterm_as_interrupt():
        backend = open_backend(spec, **kw)
        try:
            yield backend
        except BaseException:
            backend.close(cancel=True)
            raise
        backend.close()


def drive(backend, jobs: list[Job], *, on_done: Callable[[Outcome], None],
          on_start: Callable[[str, str], None] | None = None, progress=None, poll_s: float = 0.25) -> None:
    """Every job submitted; on_done(outcome) once per job, as they finish; on_start(tid, worker)
    when a backend tells that a job began (Dask)."""
    for job in jobs:
        backend.submit(job.tid, job.fn, job.arg)
    left = {job.tid for job in jobs}
    while left:
        for tid, worker in backend.starts():
            if on_start and tid in left:
                on_start(tid, worker)
        outcomes = backend.poll(poll_s)
        if progress is not None:
            progress.set_running(backend.running())
        for outcome in outcomes:
            if outcome.tid in left:
                left.discard(outcome.tid)
                on_done(outcome)
