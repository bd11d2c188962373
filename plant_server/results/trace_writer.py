"""The trace writer: a child process that turns binary rows into trace.csv and appends
the wire recording, off the lockstep path.

Formatting floats (repr, exact round trip) costs ~0.35 µs each, the largest single cost
of a lockstep step. The plant hands whole chunks to this process, which runs on another
CPU when there is one, so the step loop only appends to arrays and lists.

Wire (stdin): frames of protocol.framing, each starting with a tag byte (format.py's TAG_*):
  H  JSON header {"dir", "header", "ncols", "t0", "dt", "cpus", "recording": bool}
  R  rows [k, y..., u..., controller index] as native float64
  N  JSON {"names": [...]}: controller names by index (the trace's controller column)
  F  msgpack array of recording records [t_mono, dir, conn, k, payload]
  S  msgpack array of shadow answers [k, name, u...]
EOF ends it, also when the parent dies (even kill -9): everything received is written.
It ignores SIGINT, SIGTERM and SIGHUP: a Ctrl-C reaches the whole process group, and the
plant, which stops at a step boundary, still has rows to hand over; EOF is its end.
A file that cannot be written (disk full: ENOSPC; a size limit: EFBIG) is cut back to its
last whole chunk, so no row is torn, and left alone from then on; the others go on.
On exit it prints {"rows", "sha256", "last_step", "error"} as JSON on stdout.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import sys
from array import array
from pathlib import Path

import msgpack

from plant_server.results.format import (RECORDING_FILE, SHADOW_FILE, TAG_FRAMES, TAG_HEADER, TAG_NAMES, TAG_ROWS,
                                         TAG_SHADOWS, TRACE_FILE, shadow_header)
from protocol.framing import FrameBuffer


def _move_off(cpus: list[int]) -> None:
    try:
        if cpus:
            os.sched_setaffinity(0, set(cpus))
    except (AttributeError, OSError):
        pass


class Writer:
    def __init__(self, header: dict):
        self.h = header
        d = Path(header["dir"])
        self.trace = open(d / TRACE_FILE, "w", newline="")
        self.sha = hashlib.sha256()
        self.names: list[str] = []
        self.rows = 0
        self.last = None
        self.error: str | None = None  # the first write that failed
        try:
            self._text(header["header"] + "\n")
        except _TraceStopped:
            pass
        self.recording = open(d / RECORDING_FILE, "ab") if header.get("recording") else None
        if self.recording is not None and header.get("recording_header") is not None:
            self.recording.write(msgpack.packb(header["recording_header"], use_bin_type=True))
            self.recording.flush()
        self.shadow = None
        self._dir = d

    def _write(self, f, data) -> bool:
        """Write one whole chunk to `f`, or nothing of it (cut back); False once `f` has failed."""
        if f is None or getattr(f, "failed", False):
            return False
        start = f.tell()
        try:
            f.write(data)
            f.flush()
            return True
        except OSError as e:
            f.failed = True  # type: ignore[attr-defined]
            if self.error is None:
                self.error = f"writing {f.name} failed ({e.strerror}); it holds the whole chunks before that"
            try:
                f.truncate(start)  # a torn last row would pass for data
            except (OSError, ValueError):
                pass
            return False

    def _text(self, text: str) -> None:
        if self._write(self.trace, text):
            self.sha.update(text.encode())
            return
        raise _TraceStopped

    def rows_chunk(self, chunk: bytes) -> None:
        values = array("d")
        values.frombytes(chunk)
        ncols, t0, dt, names = self.h["ncols"], self.h["t0"], self.h["dt"], self.names
        lines = []
        for i in range(0, len(values), ncols):
            k = int(values[i])
            who = names[int(values[i + ncols - 1])] if names else ""
            lines.append(f"{k},{t0 + k * dt!r},{','.join(map(repr, values[i + 1:i + ncols - 1]))},{who}\n")
        try:
            self._text("".join(lines))
        except _TraceStopped:
            return
        self.rows += len(lines)
        self.last = k

    def frames_chunk(self, chunk: bytes) -> None:
        if self.recording is None:
            return
        pack = msgpack.Packer(use_bin_type=True).pack
        self._write(self.recording, b"".join(pack(r) for r in msgpack.unpackb(chunk, raw=False)))

    def shadow_chunk(self, chunk: bytes) -> None:
        if self.shadow is None:
            self.shadow = open(self._dir / SHADOW_FILE, "w", newline="")
            self._write(self.shadow, shadow_header(self.h.get("controls", [])) + "\n")
        self._write(self.shadow, "".join(f"{r[0]},{r[1]},{','.join(map(repr, r[2:]))}\n"
                                         for r in msgpack.unpackb(chunk, raw=False)))

    def close(self) -> None:
        for f in (self.trace, self.recording, self.shadow):
            if f is not None:
                try:
                    f.close()
                except OSError:  # its last flush: what it could not write was cut back before
                    pass


class _TraceStopped(Exception):
    """trace.csv can no longer be written."""


def _ignore_stop_signals() -> None:
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)


def main() -> int:
    _ignore_stop_signals()
    stdin = sys.stdin.buffer
    buf = FrameBuffer(max_frame=1 << 30)
    w = None
    while True:
        data = stdin.read1(1 << 20)
        if data:
            buf.feed(data)
        while (frame := buf.next_frame()) is not None:
            tag, body = frame[:1], frame[1:]
            if tag == TAG_HEADER:
                header = json.loads(body)
                _move_off(header.get("cpus", []))
                w = Writer(header)
            elif tag == TAG_ROWS:
                w.rows_chunk(body)
            elif tag == TAG_NAMES:
                w.names = json.loads(body)["names"]
            elif tag == TAG_FRAMES:
                w.frames_chunk(body)
            elif tag == TAG_SHADOWS:
                w.shadow_chunk(body)
        if not data:
            break
    result = {"rows": 0, "sha256": hashlib.sha256().hexdigest(), "last_step": None, "error": None}
    if w is not None:
        w.close()
        result = {"rows": w.rows, "sha256": w.sha.hexdigest(), "last_step": w.last, "error": w.error}
    try:
        sys.stdout.write(json.dumps(result) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # the parent is gone; the files on disk are what matters
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
