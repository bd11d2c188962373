"""Calibration's runs over an executor: `Evaluations.map(fn, cases)` is the map of a
concurrent.futures executor (what calibration/steady.simulate_many calls), with each case
a task of a backend (backends.py, dask_backend.py) and every result written to a manifest
(one line per case: a hash of fn and the case, and the result). With `reuse`, what the
manifest has is taken instead of run again: the fit is deterministic, so a fit restarted
after a crash, a killed worker or Ctrl-C walks the same path and simulates only what is
missing. A case that cannot be run (it raised, or its worker died more often than
allowed) ends the fit: the optimiser cannot go on without it.
"""
from __future__ import annotations

import hashlib
import json
from contextlib import contextmanager
from typing import Any, Callable, Iterable

from plant_server.cluster.backends import Outcome
from plant_server.cluster.drive import Job, drive, opened
from plant_server.cluster.manifest import Manifest
from plant_server.cluster.spec import ExecutorSpec

__all__ = ["Evaluations", "EvaluationFailed", "case_key", "open_evaluations"]


class EvaluationFailed(RuntimeError):
    """A case could not be run: lost with its workers, or no worker to run it."""


def case_key(fn: Callable, case: Any) -> str:
    text = json.dumps({"fn": f"{fn.__module__}.{fn.__qualname__}", "case": case}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


class Evaluations:
    def __init__(self, backend=None, *, manifest: Manifest | None = None, reuse: bool = False, progress=None):
        self.backend, self.manifest, self.progress = backend, manifest, progress
        self.label = "this process"
        self.results: dict[str, Any] = {}
        if reuse and manifest is not None:
            self.results = {k: e["result"] for k, e in manifest.load().items()
                            if e.get("status") == "ok" and "result" in e}
        self.reused = self.ran = 0

    def map(self, fn: Callable, cases: Iterable, chunksize: int = 1) -> list:
        cases = list(cases)
        keys = [case_key(fn, c) for c in cases]
        todo = {k: c for k, c in zip(keys, cases) if k not in self.results}
        for k in set(keys) - set(todo):
            self.reused += 1
            if self.progress:
                self.progress.add_done(True, reused=True)
        if self.backend is None:  # in this process, one after the other
            for k, c in todo.items():
                self._keep(k, fn(c))
        elif todo:
            drive(self.backend, [Job(k, fn, c) for k, c in todo.items()], on_done=self._done,
                  on_start=self._started, progress=self.progress)
        return [self.results[k] for k in keys]

    def _started(self, key: str, worker: str) -> None:
        if self.manifest is not None:
            self.manifest.record(key, "running", worker=worker)

    def _done(self, o: Outcome) -> None:
        if o.error is None:
            self._keep(o.tid, o.result, attempts=o.attempts)
            return
        if self.manifest is not None:
            self.manifest.record(o.tid, "failed", error=o.error, attempts=o.attempts)
        if o.exc is not None:
            raise o.exc  # what the simulation raised, as a local run raises it
        raise EvaluationFailed(o.error)

    def _keep(self, key: str, result: Any, attempts: int = 1) -> None:
        self.results[key] = result
        self.ran += 1
        if self.manifest is not None:
            self.manifest.record(key, "ok", attempts=attempts, result=result)
        if self.progress:
            self.progress.finished(True)

    def shutdown(self, wait: bool = True) -> None:
        if self.manifest is not None:
            self.manifest.close()


@contextmanager
def open_evaluations(spec: ExecutorSpec, *, workers: int, retries: int, manifest: Manifest | None,
                     reuse: bool, progress=None):
    """Evaluations on `spec`'s backend (local: a pool of `workers` processes; one: this process)."""
    if spec.kind == "local" and workers <= 1:
        ev = Evaluations(None, manifest=manifest, reuse=reuse, progress=progress)
        try:
            yield ev
        finally:
            ev.shutdown()
        return
    with opened(spec, jobs=workers, retries=retries, unit="run") as backend:
        ev = Evaluations(backend, manifest=manifest, reuse=reuse, progress=progress)
        ev.label = backend.label
        try:
            yield ev
        finally:
            ev.shutdown()
