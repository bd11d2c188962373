"""Streaming results: trace.csv (a row per step), events.jsonl, run.json, summary.json.

Rows are handed to the trace writer in chunks (every `flush_every` steps and at every
event), so a run killed at any point leaves a trace complete up to its last chunk. The
trace's sha256 is computed as it is written: equal hashes mean bit-identical traces,
since floats are written with repr (shortest exact round trip).
"""
from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack

from plant_server.results.format import (EVENTS_FILE, RECORDING_KIND, RECORDING_VERSION, RESULT_FILES, RUN_FILE,
                                         SUMMARY_FILE, TAG_FRAMES, TAG_HEADER, TAG_NAMES, TAG_ROWS, TAG_SHADOWS,
                                         TRACE_FILE, trace_header)
from plant_server.results.json_file import json_default, write_json_atomic
from plant_server.results.pipe_pump import PipePump
from plant_server.results.wire_records import take, tap_into


class Recorder:
    """Results of one run. The hot path, `step`, only packs a row's floats into bytes (one C
    call, no lock); rows are formatted by the trace-writer process (trace_writer.py) chunk by
    chunk."""

    def __init__(self, out_dir: str | Path, *, measurements, controls, dt: float, t0: float = 0.0,
                 flush_every: int = 1000, run_meta: dict | None = None, recording: bool = True,
                 trace_every: int = 1):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in RESULT_FILES:  # a previous run's files in this folder would pass for ours
            (self.dir / stale).unlink(missing_ok=True)
        self.dt, self.t0 = dt, t0
        self.flush_every = max(1, int(flush_every))
        self.trace_every = max(1, int(trace_every))  # only steps k % trace_every == 0 get a row
        self.ncols = 1 + len(measurements) + len(controls) + 1  # k, y, u, controller index
        # A row is one bytes object of native float64 (what the writer reads): packing it is one
        # call, and appending it to the list is atomic, so `step` needs no lock against a flush
        # on a handshake thread (which takes rows in place, as for shadows).
        self._row = struct.Struct(f"={self.ncols}d").pack
        self._rows: list[bytes] = []
        self._frames = bytearray()    # wire recording records (wire_records.py), handed over at flush
        self._shadows: list = []      # shadow controllers' answers
        self._names: list[str] = []   # controller names; the trace's last column indexes them
        self._ctrl = 0.0
        self.recording = recording
        self._lock = threading.Lock()  # flushes and events: events arrive from handshake threads too
        self.events_error: str | None = None
        self.rows_written = 0
        self.last_step: int | None = None
        self._result: dict | None = None
        if run_meta is not None:
            write_json_atomic(self.dir / RUN_FILE, run_meta)
        header = trace_header(measurements, controls)
        self._writer = subprocess.Popen(
            [sys.executable, "-m", "plant_server.results.trace_writer"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, cwd=os.getcwd(), env=_child_env(),
            process_group=0)  # a terminal's Ctrl-C is the run's to handle (even while this imports); EOF ends it
        _widen_pipe(self._writer.stdin.fileno())
        self._pump = PipePump(self._writer.stdin)
        rec_header = {"kind": RECORDING_KIND, "version": RECORDING_VERSION, "dt": dt, "t0": t0,
                      "measurements": [list(m) for m in measurements], "controls": [list(c) for c in controls],
                      "run": run_meta or {}}
        self._send(TAG_HEADER + json.dumps({
            "dir": str(self.dir.resolve()), "header": ",".join(header), "ncols": self.ncols, "t0": t0,
            "dt": dt, "cpus": _other_cpus(), "recording": recording, "recording_header": rec_header,
            "controls": [c[0] for c in controls]}, default=json_default).encode())
        self._events = open(self.dir / EVENTS_FILE, "a")

    def _send(self, payload) -> None:
        self._pump.send(payload)  # never blocks: a thread of its own writes to the pipe

    def step(self, k: int, y, u) -> None:
        """One row: k, y_k, u_k (the writer adds t_k = t0 + k*dt, computed, never accumulated)."""
        self.last_step = k
        if k % self.trace_every:
            return
        rows = self._rows
        rows.append(self._row(k, *y, *u, self._ctrl))
        if len(rows) >= self.flush_every:
            self.flush()

    def active_controller(self, name: str) -> None:
        """From the next row on, the trace's controller column says `name`."""
        with self._lock:
            if name not in self._names:
                self._names.append(name)
                self._send(TAG_NAMES + json.dumps({"names": self._names}).encode())
        self._ctrl = float(self._names.index(name))

    def tap_for(self, conn: str):
        """A channel tap that records every frame of connection `conn`, both ways."""
        if not self.recording:
            return None
        return tap_into(self._frames, conn)

    def shadow(self, k: int, name: str, u) -> None:
        self._shadows.append([k, name, *u])

    def flush(self) -> None:
        with self._lock:
            if not (self._writer.stdin and not self._writer.stdin.closed):
                return
            n = len(self._rows)  # taken in place: the loop may append meanwhile, never half a row
            if n:
                rows = self._rows[:n]
                del self._rows[:n]
                self.rows_written += n
                self._send(lambda: TAG_ROWS + b"".join(rows))
            if self._frames:
                self._send(TAG_FRAMES + take(self._frames))
            n = len(self._shadows)  # taken in place: the loop appends, only between flushes
            if n:
                chunk = self._shadows[:n]
                del self._shadows[:n]
                self._send(lambda: TAG_SHADOWS + msgpack.packb(chunk, use_bin_type=True))

    def event(self, kind: str, **fields) -> None:
        """Append one event, after handing the writer every row so far."""
        self.flush()
        rec = {"wall": round(time.time(), 6), "event": kind, "last_step": self.last_step, **fields}
        with self._lock:
            if not self._events.closed:
                try:
                    self._events.write(json.dumps(rec, default=str) + "\n")
                    self._events.flush()
                except OSError as e:  # disk full: the run goes on, its summary says so
                    self.events_error = self.events_error or f"writing {EVENTS_FILE} failed ({e.strerror})"

    @property
    def trace_sha256(self) -> str:
        if self._result is None:
            raise RuntimeError("the trace hash is known once the recorder is closed")
        return self._result["sha256"]

    def close(self) -> None:
        if self._result is not None:
            return
        self.flush()
        self._pump.close()
        with self._lock:
            try:
                self._events.close()
            except OSError:
                pass
            out, _ = self._writer.communicate(timeout=120)
        try:
            self._result = json.loads(out.decode().strip().splitlines()[-1])
        except (ValueError, IndexError):
            raise RuntimeError(f"the trace writer failed (exit {self._writer.returncode}); "
                               f"{self.dir / TRACE_FILE} may be incomplete") from None

    @property
    def write_error(self) -> str | None:
        """What could not be written (disk full, a size limit), once closed; None: everything was."""
        return (self._result or {}).get("error") or self.events_error

    @property
    def written_last_step(self) -> int | None:
        """The last step trace.csv holds, once closed (before `last_step` when writing failed)."""
        return (self._result or {}).get("last_step", self.last_step)

    def write_summary(self, summary: dict) -> None:
        write_json_atomic(self.dir / SUMMARY_FILE, summary)


def _widen_pipe(fd: int) -> None:
    """A 1 MiB pipe holds several chunks: the stepping loop hands one over and goes on,
    instead of waiting while the writer formats the previous one (64 KiB by default)."""
    try:
        import fcntl
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
    except (ImportError, OSError):
        pass  # a smaller pipe only costs speed


def _other_cpus() -> list[int]:
    """CPUs this (pinned) process does not use: the writer's place, if there is one."""
    try:
        mine = os.sched_getaffinity(0)
        every = set(range(os.cpu_count() or 1))
        return sorted(every - mine)
    except (AttributeError, OSError):
        return []


def _child_env() -> dict:
    """The child must import this very package, also when it is run from a source tree."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env
