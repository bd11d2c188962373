"""Ending a run on a signal (Ctrl-C, SIGINT, SIGTERM, SIGHUP) without losing it: the handler only
notes which signal came; the serving loop stops at its next step boundary (server.stop_reason),
so every row so far is recorded, the summary written and the controllers told. The exit status is
then 128 + the signal, as a shell expects of a process a signal ended.

Only the main thread may set handlers: from another thread (a library caller) nothing is set.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

STOP_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s)


class StopSignals:
    """What came: `signum` (None: none)."""

    def __init__(self):
        self.signum: int | None = None
        self.targets: list = []  # objects with a stop_reason attribute (the serving loop)

    @property
    def exit_status(self) -> int | None:
        return None if self.signum is None else 128 + self.signum

    def watch(self, target) -> None:
        """`target.stop_reason` is set when a signal comes (at once if one came already)."""
        self.targets.append(target)
        if self.signum is not None:
            target.stop_reason = signal.Signals(self.signum).name

    def _handle(self, signum, frame) -> None:
        if self.signum is None:  # a second Ctrl-C while stopping changes nothing
            self.signum = signum
        for t in self.targets:
            t.stop_reason = signal.Signals(self.signum).name


@contextmanager
def stop_on_signals():
    """Within: STOP_SIGNALS set a StopSignals' targets' stop_reason; the old handlers after."""
    stops = StopSignals()
    if threading.current_thread() is not threading.main_thread():
        yield stops
        return
    old = {s: signal.signal(s, stops._handle) for s in STOP_SIGNALS}
    try:
        yield stops
    finally:
        for s, h in old.items():
            signal.signal(s, h)
