"""The Dask executor: the runs as tasks on a Dask cluster (`--executor dask://HOST:PORT`, or
`dask-local:N` for a LocalCluster of N worker processes here, one thread each).

Futures directly (Client.submit), not Client.get_executor(): every submission gets its own
key ("pantocosim-<unit>-<uuid>"), so identical calls are never deduplicated (the key is
what `pure=False` would draw), the start events name the task, Ctrl-C cancels exactly our
tasks, and KilledWorker (a task whose workers died more often than the scheduler's
allowed-failures) is told apart from a task that raised.

A task whose worker dies is rescheduled by the Dask scheduler on another worker, up to
`distributed.scheduler.allowed-failures` times (dask-local: set from --retries); then
its Outcome is `lost` with Dask's reason. With no worker at all for NO_WORKER_S seconds
every task left ends with that reason: a study never waits for ever.
"""
from __future__ import annotations

import collections
import logging
import time
from asyncio import CancelledError
import uuid
from typing import Any, Callable

from plant_server.cluster.backends import Outcome, one_line
from plant_server.cluster.on_worker import TOPIC, call, fingerprint
from plant_server.cluster.spec import ClusterError, ExecutorSpec

__all__ = ["DaskBackend", "open_dask", "local_security", "ClusterError", "NO_WORKER_S", "CONNECT_S"]

NO_WORKER_S = 120.0  # s without any worker before the tasks left are given up
CONNECT_S = 30.0  # s to reach the scheduler
INSTALL = "pip install 'pantocosim[cluster]'"


def local_security():
    """Dask's own mutual TLS for a dask-local cluster: a CA and certificate made for this one
    cluster, in memory, handed to its scheduler, workers and client only. Its ports are on
    loopback, but any local user could reach them; a client or worker without this
    certificate is refused before it can send a task (a pickled function) or a result (a
    pickle this process would load)."""
    from distributed.security import Security
    return Security.temporary()


def open_dask(spec: ExecutorSpec, *, retries: int, unit: str = "run") -> "DaskBackend":
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError(f"--executor {spec.text} needs Dask distributed: {INSTALL}") from None
    cluster = None
    try:
        if spec.kind == "dask-local":
            # one thread per worker: a run is the plant here plus its controller process. No
            # statistical profiler: sampling every thread's stack each 10 ms holds the GIL the
            # plant's lockstep loop needs (docs/cluster.md, measured)
            import dask
            security = local_security()
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                # silence_logs: the workers' and nannies' own warnings are about Dask's life, not
                # the study's (a Ctrl-C made four: cancelled tasks, workers killed at close); what
                # a case did is in its row, what went wrong in an ERROR line
                cluster = LocalCluster(n_workers=spec.workers, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", protocol="tls://", security=security,
                                       dashboard_address="127.0.0.1:0", scheduler_kwargs={"allowed_failures": retries},
                                       silence_logs=logging.ERROR)
            client = Client(cluster, security=security, timeout=CONNECT_S)
            from plant_server.cluster.worker_plugin import IgnoreSigint
            client.register_plugin(IgnoreSigint())  # Ctrl-C is the client's to handle
        else:
            client = Client(spec.address, timeout=CONNECT_S)
    except (OSError, RuntimeError) as e:  # TimeoutError is an OSError
        if cluster is not None:
            cluster.close()
        if spec.kind == "dask-local":
            raise ClusterError(f"--executor {spec.text}: could not start {spec.workers} Dask worker process(es) "
                               f"here: {one_line(e, 300)}") from None
        raise ClusterError(f"--executor {spec.text}: cannot reach the Dask scheduler at {spec.address} "
                           f"within {CONNECT_S:g} s ({one_line(e, 200)}); is `dask scheduler` running there "
                           "and its port open to this host?") from None
    backend = DaskBackend(client, cluster, spec=spec, unit=unit)
    try:
        backend.check_workers()
    except BaseException:
        backend.close(cancel=True)
        raise
    return backend


def _reason(exc: BaseException) -> str:
    from distributed import KilledWorker
    if isinstance(exc, KilledWorker):
        n = exc.allowed_failures + 1
        return (f"lost: the Dask worker running it died, {n} time{'s' if n > 1 else ''} (last "
                f"{exc.last_worker.address}; distributed.scheduler.allowed-failures = {exc.allowed_failures})")
    return one_line(f"{type(exc).__name__}: {exc}")


class DaskBackend:
    def __init__(self, client, cluster=None, *, spec: ExecutorSpec, unit: str = "run"):
        self.client, self.cluster, self.spec, self.unit = client, cluster, spec, unit
        self._futures: dict[Any, str] = {}  # dask future -> tid
        self._live: set[str] = set()  # the tids of those futures
        self._events: collections.deque = collections.deque()
        self._where: dict[str, str] = {}  # tid -> the worker it last began on
        self._tries: collections.Counter = collections.Counter()
        self._workers: set[str] = set()
        self._seen_workers = time.monotonic()
        self._checked = 0.0
        client.subscribe_topic(TOPIC, self._events.append)  # before any submission: no start is missed
        self._refresh()
        self.label = f"{spec.text} ({self._describe()})"

    # --------------------------------------------------------------- the cluster
    def _refresh(self) -> None:
        info = self.client.scheduler_info()
        self._workers = set(info.get("workers", {}))
        self._threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        if self._workers:
            self._seen_workers = time.monotonic()
        self._checked = time.monotonic()

    def _describe(self) -> str:
        n = len(self._workers)
        return f"{n} worker{'s' if n != 1 else ''}, {self._threads} thread{'s' if self._threads != 1 else ''}"

    def check_workers(self) -> None:
        """Every worker runs the code this client runs (else its results would not be ours)."""
        if not self._workers:
            return  # they may join later; poll() gives up after NO_WORKER_S
        mine = fingerprint()
        try:
            theirs = self.client.run(fingerprint)
        except ImportError as e:
            raise ClusterError(f"--executor {self.spec.text}: a worker cannot import pantocosim ({e}): install "
                               "pantocosim[cluster] on every worker host, in the environment `dask worker` runs "
                               "in") from None
        other = sorted(w for w, fp in theirs.items() if fp != mine)
        if other:
            raise ClusterError(f"--executor {self.spec.text}: worker(s) {', '.join(other)} run other pantocosim "
                               f"code than this client (source fingerprint {theirs[other[0]]} vs {mine}): install "
                               "the same version (the same commit) on every host, with pantocosim[cluster]")

    def workers(self) -> int:
        return len(self._workers)

    # --------------------------------------------------------------- tasks
    def submit(self, tid: str, fn: Callable, arg: Any) -> None:
        key = f"pantocosim-{self.unit}-{uuid.uuid4().hex}"
        fut = self.client.submit(call, fn, arg, tid, key=key, pure=False)
        self._futures[fut] = tid
        self._live.add(tid)

    def starts(self) -> list[tuple[str, str]]:
        out = []
        while self._events:
            _, msg = self._events.popleft()
            tid = msg.get("tid")
            if tid in self._live:
                self._where[tid] = msg.get("worker", "?")
                self._tries[tid] += 1
                out.append((tid, self._where[tid]))
        return out

    def running(self) -> int:
        return sum(1 for tid, w in self._where.items() if tid in self._live and w in self._workers)

    def poll(self, timeout: float) -> list[Outcome]:
        deadline = time.monotonic() + timeout
        while True:
            done = [f for f in self._futures if f.done()]
            if done or time.monotonic() >= deadline:
                break
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        out = [self._outcome(f) for f in done]
        if time.monotonic() - self._checked > 2.0:
            self._refresh()
        if self._futures and not self._workers and time.monotonic() - self._seen_workers > NO_WORKER_S:
            reason = f"no Dask worker at {self.spec.text} for {NO_WORKER_S:g} s"
            for f, tid in list(self._futures.items()):
                f.cancel()
                out.append(Outcome(tid, error=reason, lost=True, attempts=self._tries[tid]))
            self._futures.clear()
            self._live.clear()
        return out

    def _outcome(self, fut) -> Outcome:
        tid = self._futures.pop(fut)
        self._live.discard(tid)
        tries = max(1, self._tries[tid])
        try:
            return Outcome(tid, result=fut.result(), attempts=tries)
        except (Exception, CancelledError) as e:  # noqa: BLE001 - KilledWorker, cancelled, what the task raised
            from distributed import KilledWorker
            lost = isinstance(e, KilledWorker) or fut.status in ("cancelled", "lost")
            return Outcome(tid, error=_reason(e), exc=None if lost else e, lost=lost, attempts=tries)
        finally:
            fut.release()

    def close(self, cancel: bool = False) -> None:
        """Cancel what is left (cancel) and let go of the cluster; each step tried, none may hide
        why we close (Ctrl-C can come in the middle of a call to the scheduler)."""
        steps = [lambda: self.client.cancel(list(self._futures), force=True)] if cancel and self._futures else []
        steps += [lambda: self.client.unsubscribe_topic(TOPIC), self.client.close]
        steps += [self.cluster.close] if self.cluster is not None else []
        for step in steps:
            try:
                step()
            except Exception:  # noqa: BLE001
                pass
        self._futures.clear()
        self._live.clear()
