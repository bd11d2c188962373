"""A one-line progress bar for terminals; silent when the stream is not a TTY."""
from __future__ import annotations

import sys
import time


class ProgressBar:
    def __init__(self, total: int, *, label: str = "", stream=None, width: int = 30):
        self.total = max(1, total)
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0: float | None = None  # set at step 0: start-up is not stepping
        self._last = 0.0

    def __call__(self, k: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now
        if now - self._last < 0.1 and k < self.total:
            return
        self._last = now
        frac = min(1.0, k / self.total)
        rate = k / (now - self._t0) if now > self._t0 else 0.0
        eta = (self.total - k) / rate if rate > 0 else 0.0
        bar = "#" * int(frac * self.width)
        self.stream.write(f"\r{self.label} [{bar:<{self.width}}] {frac * 100:5.1f}% {k}/{self.total} steps "
                          f"{rate:,.0f} steps/s ETA {eta:4.1f} s ")
        if k >= self.total:
            self.stream.write("\n")
        self.stream.flush()
