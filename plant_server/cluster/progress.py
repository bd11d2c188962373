"""The client's view of many runs over the whole cluster: done / running / failed and runs
per minute. On a terminal one bar line, redrawn, with each finished run's line printed
above it; on a pipe (a log file, CI) just those lines, each carrying the counters.
"""
from __future__ import annotations

import sys
import time

__all__ = ["RunsProgress"]


class RunsProgress:
    def __init__(self, total: int, *, label: str = "runs", stream=None, tty: bool | None = None, width: int = 24):
        self.total, self.label, self.width = max(0, total), label, width
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.done = self.failed = self.running = self.reused = self.ran = 0
        self.t0 = time.perf_counter()
        self._drawn = 0.0
        self._bar_shown = False

    # --------------------------------------------------------------- counting
    def add_done(self, ok: bool, *, reused: bool = False) -> None:
        """A task that needed no run (taken from an earlier one, or invalid): done, but no work of this one."""
        self.done += 1
        self.reused += reused
        self.failed += not ok

    def finished(self, ok: bool, line: str | None = None) -> None:
        self.done += 1
        self.ran += 1
        self.failed += not ok
        if line:
            self.say(line if self.tty else f"{line}  | {self.counters()}")
        self._draw(force=True)

    def set_running(self, n: int) -> None:
        if n != self.running:
            self.running = n
            self._draw()
        elif self.tty:
            self._draw()

    # --------------------------------------------------------------- text
    def rate(self) -> float:
        """Runs finished per minute by this invocation (reused ones not counted)."""
        dt = time.perf_counter() - self.t0
        return 60.0 * self.ran / dt if dt > 0 else 0.0

    def counters(self) -> str:
        text = f"{self.done}/{self.total} done, {self.running} running, {self.failed} failed"
        if self.reused:
            text += f" ({self.reused} reused)"
        return text + f", {self.rate():.1f} runs/min"

    def summary(self) -> str:
        return f"{self.ran} {self.label} in {time.perf_counter() - self.t0:.0f} s ({self.rate():.1f} per minute)"

    def say(self, line: str) -> None:
        if self.tty and self._bar_shown:
            self.stream.write("\r\033[K")
        self.stream.write(line + "\n")
        self._bar_shown = False
        if self.tty:
            self._draw(force=True)
        self.stream.flush()

    def _draw(self, force: bool = False) -> None:
        if not self.tty:
            return
        now = time.perf_counter()
        if not force and now - self._drawn < 0.2:
            return
        self._drawn = now
        frac = self.done / self.total if self.total else 1.0
        left = self.total - self.done
        eta = f", ETA {left / self.rate():.1f} min" if self.rate() > 0 and left else ""
        bar = "#" * int(frac * self.width)
        self.stream.write(f"\r\033[K{self.label} [{bar:<{self.width}}] {self.counters()}{eta}")
        self.stream.flush()
        self._bar_shown = True

    def close(self) -> None:
        if self.tty and self._bar_shown:
            self.stream.write("\n")
            self.stream.flush()
            self._bar_shown = False
