"""The trace writer: a child process that turns binary rows into trace.csv.

Formatting floats (repr, exact round trip) costs ~0.35 µs each, the largest single cost
of a lockstep step. The plant hands whole chunks of float64 rows to this process, which
runs on another CPU when there is one, so the step loop only appends to an array.

Wire (stdin): frames of protocol.framing; the first is the JSON header
{"path", "header", "ncols", "t0", "dt", "cpus"}, each following one is a chunk of rows
[k, y..., u...] as native float64, and EOF ends it. When the parent dies (even kill -9),
EOF arrives too and everything received is written. On exit it prints
{"rows", "sha256", "last_step"} as JSON on stdout.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from array import array

from protocol.framing import FrameBuffer


def _move_off(cpus: list[int]) -> None:
    try:
        if cpus:
            os.sched_setaffinity(0, set(cpus))
    except (AttributeError, OSError):
        pass


def write_rows(out, sha, chunk: bytes, ncols: int, t0: float, dt: float) -> tuple[int, int | None]:
    values = array("d")
    values.frombytes(chunk)
    lines = []
    last = None
    for i in range(0, len(values), ncols):
        k = int(values[i])
        lines.append(f"{k},{t0 + k * dt!r},{','.join(map(repr, values[i + 1:i + ncols]))}\n")
        last = k
    text = "".join(lines)
    out.write(text)
    out.flush()
    sha.update(text.encode())
    return len(lines), last


def main() -> int:
    stdin = sys.stdin.buffer
    buf = FrameBuffer(max_frame=1 << 30)
    header = None
    out = None
    sha = hashlib.sha256()
    rows, last = 0, None
    while True:
        data = stdin.read1(1 << 20)
        if data:
            buf.feed(data)
        while (frame := buf.next_frame()) is not None:
            if header is None:
                header = json.loads(frame)
                _move_off(header.get("cpus", []))
                out = open(header["path"], "w", newline="")
                text = header["header"] + "\n"
                out.write(text)
                out.flush()
                sha.update(text.encode())
            else:
                n, k = write_rows(out, sha, frame, header["ncols"], header["t0"], header["dt"])
                rows += n
                last = k if k is not None else last
        if not data:
            break
    if out is not None:
        out.close()
    try:
        sys.stdout.write(json.dumps({"rows": rows, "sha256": sha.hexdigest(), "last_step": last}) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # the parent is gone; the trace on disk is what matters
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
