"""Writing to the trace writer's pipe from a thread of its own: the stepping loop hands a
chunk over and goes on. On one CPU the writer process may get no CPU for a while; a full
pipe then blocks whoever writes to it, and that must not be the loop (a 75 ms step where
the p50 is 0.1 ms, measured before this existed: docs/benchmarks.md)."""
from __future__ import annotations

import queue
import threading
from typing import BinaryIO, Callable

from protocol.framing import frame

MAX_CHUNK = 1 << 30


class PipePump:
    def __init__(self, stream: BinaryIO):
        self._stream = stream
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="pantocosim-trace-pipe", daemon=True)
        self._thread.start()

    def send(self, payload: bytes | Callable[[], bytes]) -> None:
        """Queue one frame; a callable is called on the pump's thread (to build it there)."""
        self._queue.put(payload)

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            if self.error is not None:
                continue  # the writer is gone: drop, close() reports it
            try:
                self._stream.write(frame(item() if callable(item) else item, MAX_CHUNK))
                self._stream.flush()
            except (OSError, ValueError) as e:
                self.error = e

    def close(self, timeout: float = 120.0) -> None:
        """Wait until every queued frame is in the pipe (or the writer is known gone)."""
        self._queue.put(None)
        self._thread.join(timeout)
