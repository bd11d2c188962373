"""The local executor: a process pool on this machine, behind the small interface every
backend has (dask_backend.DaskBackend is the other):

    submit(tid, fn, arg)      run fn(arg) as task `tid`
    poll(timeout) -> [Outcome]  the tasks finished since the last poll (waits up to timeout)
    starts() -> [(tid, worker)] the tasks that began on a worker since the last call
    running() -> int          tasks running now;  workers() -> int  processes that run them
    close(cancel)             stop (cancel: drop what has not finished)

A task whose process dies is started again, up to `retries` times, in a fresh pool; then
its Outcome says so. A pool breaks as a whole, so every task it held gets a try counted.

close(cancel=True) (Ctrl-C, SIGTERM, SIGHUP) leaves no process behind: the pool's stop flag
is set (a queued task that a worker takes after it starts nothing), each worker gets SIGTERM
(a running case ends at its next step boundary and stops its own controller processes), and a
worker still there after CANCEL_WAIT_S is killed.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["Outcome", "LocalBackend", "one_line", "Cancelled"]

CANCEL_WAIT_S = 10.0  # s a cancelled worker has to end its case (a step boundary, its controllers) before a kill
_stop_flag = None     # in a worker: the pool's stop flag (a multiprocessing Event), set by close(cancel=True)


class Cancelled(Exception):
    """A queued task a worker took after the study was cancelled: nothing of it ran."""


@dataclass
class Outcome:
    tid: str
    result: Any = None
    error: str | None = None  # why there is no result
    exc: BaseException | None = None  # what the task raised (None: lost, cancelled or ok)
    lost: bool = False  # the process running it died (more often than allowed)
    attempts: int = 1


def one_line(text: str, limit: int = 400) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _init_worker(cpus: list[int] | None, counter, stop_flag=None) -> None:
    """Pool initializer: Ctrl-C is the parent's to handle (it stops the pool: without this every
    worker printed its own KeyboardInterrupt); this worker (and what it starts) on its own CPU."""
    global _stop_flag
    _stop_flag = stop_flag
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if cpus:
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        try:
            os.sched_setaffinity(0, {cpus[i % len(cpus)]})
        except (AttributeError, OSError):
            pass


def _unless_stopped(fn: Callable, arg: Any):
    """A task as a worker runs it: not at all once the pool was cancelled."""
    if _stop_flag is not None and _stop_flag.is_set():
        raise Cancelled("the study was stopped before this case started")
    return fn(arg)


class LocalBackend:
    def __init__(self, jobs: int, *, retries: int, mp_context=None, pin_cpus: list[int] | None = None):
        self.jobs, self.retries, self.ctx, self.cpus = max(1, jobs), max(0, retries), mp_context, pin_cpus
        self.label = f"local ({self.jobs} process{'es' if self.jobs > 1 else ''})"
        self._pool: cf.ProcessPoolExecutor | None = None
        self._futures: dict[cf.Future, str] = {}
        self._calls: dict[str, tuple[Callable, Any]] = {}
        self._tries: dict[str, int] = {}
        self._stop = None  # the pool's stop flag (made with the first pool)

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        ctx = self.ctx or mp.get_context()
        counter = ctx.Value("i", 0) if self.cpus else None
        if self._stop is None:
            self._stop = ctx.Event()
        self._pool = cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=self.ctx, initializer=_init_worker,
                                            initargs=(self.cpus, counter, self._stop))
        return self._pool

    def submit(self, tid: str, fn: Callable, arg: Any) -> None:
        self._calls[tid] = (fn, arg)
        pool = self._pool or self._new_pool()
        try:
            fut = pool.submit(_unless_stopped, fn, arg)
        except BrokenProcessPool:
            fut = self._new_pool().submit(_unless_stopped, fn, arg)
        self._futures[fut] = tid

    def poll(self, timeout: float) -> list[Outcome]:
        if not self._futures:
            return []
        done, _ = cf.wait(list(self._futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        out = []
        for fut in done:
            tid = self._futures.pop(fut)
            tries = self._tries.get(tid, 0) + 1
            try:
                out.append(Outcome(tid, result=fut.result(), attempts=tries))
            except BrokenProcessPool:
                self._tries[tid] = tries
                if tries <= self.retries:
                    self.submit(tid, *self._calls[tid])
                    continue
                out.append(Outcome(tid, error=f"the worker process died ({tries} times)", lost=True,
                                   attempts=tries))
            except Exception as e:  # noqa: BLE001 - the caller decides what a failed task means
                out.append(Outcome(tid, error=one_line(f"{type(e).__name__}: {e}"), exc=e, attempts=tries))
        for o in out:
            self._calls.pop(o.tid, None)
        return out

    def starts(self) -> list[tuple[str, str]]:
        return []  # the pool does not tell; running() counts what it has handed out

    def running(self) -> int:
        return min(self.jobs, sum(f.running() for f in self._futures))

    def workers(self) -> int:
        return self.jobs

    def close(self, cancel: bool = False) -> None:
        if self._pool is None:
            return
        if not cancel:
            self._pool.shutdown(wait=True)
            self._pool = None
            return
        # Ctrl-C, SIGTERM, SIGHUP: the cases running now are not waited for (their results would
        # be dropped), and nothing queued starts; no worker, and no controller of one, outlives this
        self._stop.set()
        procs = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            try:
                proc.terminate()  # SIGTERM: its run stops at a step boundary and stops its controllers
            except (OSError, ValueError):
                pass
        deadline = time.monotonic() + CANCEL_WAIT_S
        for proc in procs:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        self._pool = None
