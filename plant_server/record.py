"""Streaming results: trace.csv (a row per step), events.jsonl, run.json, summary.json.

Rows are buffered and flushed in chunks (every `flush_every` steps and at every event),
so a run killed at any point leaves a trace that is complete up to its last flush. The
trace's sha256 is computed as it is written: equal hashes mean bit-identical traces,
since floats are written with repr (shortest exact round trip).
"""
from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from pathlib import Path
from typing import Any


def write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, sort_keys=False, default=_jsonable)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _jsonable(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


class Recorder:
    def __init__(self, out_dir: str | Path, *, measurements, controls, dt: float, t0: float = 0.0,
                 flush_every: int = 1000, run_meta: dict | None = None):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in ("trace.csv", "events.jsonl", "summary.json", "recording.msgpack"):
            (self.dir / stale).unlink(missing_ok=True)
        self.dt, self.t0 = dt, t0
        self.flush_every = max(1, int(flush_every))
        self._sha = hashlib.sha256()
        self._rows: list[str] = []
        self._lock = threading.Lock()  # events arrive from handshake threads too
        self.rows_written = 0
        self.last_step: int | None = None
        self._wall0 = time.time()
        if run_meta is not None:
            write_json_atomic(self.dir / "run.json", run_meta)
        self._trace = open(self.dir / "trace.csv", "w", newline="")
        self._events = open(self.dir / "events.jsonl", "a")
        header = ["k", "t [s]"] + [f"{n} [{u}]" for n, u in measurements] + \
                 [f"u_{c[0]} [{c[1]}]" for c in controls]
        self._write(",".join(header) + "\n")
        self._trace.flush()

    def _write(self, text: str) -> None:
        self._trace.write(text)
        self._sha.update(text.encode())

    def step(self, k: int, y, u) -> None:
        """One row: k, t_k = t0 + k*dt (computed, never accumulated), y_k, u_k."""
        self._rows.append(f"{k},{self.t0 + k * self.dt!r},{','.join(map(repr, y))},{','.join(map(repr, u))}\n")
        self.last_step = k
        if len(self._rows) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        with self._lock:
            rows, self._rows = self._rows, []  # swap first: the stepping thread keeps appending
            if rows:
                self._write("".join(rows))
                self.rows_written += len(rows)
            if not self._trace.closed:
                self._trace.flush()

    def event(self, kind: str, **fields) -> None:
        """Append one event (and flush the trace, so events never run ahead of it)."""
        self.flush()
        rec = {"wall": round(time.time(), 6), "event": kind, "last_step": self.last_step, **fields}
        with self._lock:
            if not self._events.closed:
                self._events.write(json.dumps(rec, default=str) + "\n")
                self._events.flush()

    @property
    def trace_sha256(self) -> str:
        return self._sha.hexdigest()

    def close(self) -> None:
        if self._trace.closed:
            return
        self.flush()
        with self._lock:
            self._trace.close()
            self._events.close()

    def write_summary(self, summary: dict) -> None:
        write_json_atomic(self.dir / "summary.json", summary)
