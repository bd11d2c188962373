"""Shadow controllers, answered off the stepping loop: a shadow never sets the pace.

The loop hands each shadow every STATE with a queue put (`ShadowFeed.feed`, no I/O); the
shadow's own thread sends them in order, one at a time (the wire allows one open step per
connection), waits for each answer with the step deadline and records it. The loop only looks
at two counters: a shadow that has fallen more than `run.shadow_lag` steps behind, or whose
thread failed, is dropped at the next step. A thread rather than non-blocking polls in the loop:
the shadow's send and receive then run while the loop waits for the active controller anyway
(bench/shadow_cost.py measures both ways).
"""
from __future__ import annotations

import threading
from queue import SimpleQueue
from typing import Callable

from protocol import errors as E
from protocol.messages import MsgType

CONTROL = int(MsgType.CONTROL)


class ShadowFeed:
    """One shadowing peer (roster.Peer). `feed` on the loop thread; the answers on its own."""

    def __init__(self, peer, record: Callable, deadline: float, current_step: Callable[[], int]):
        self.peer = peer
        self._record = record          # RunRecorder.shadow(k, name, u): thread-safe appends
        self._deadline = deadline
        self._now = current_step
        self._queue: SimpleQueue = SimpleQueue()
        self._stopping = False
        self.fed = 0                   # STATEs handed over (loop thread)
        self.answered = 0              # answers recorded (shadow thread)
        self.late = 0                  # answers that came after the plant had left their step
        self.failure: E.PantocosimError | None = None
        self._thread = threading.Thread(target=self._serve, name=f"pantocosim-shadow-{peer.name}", daemon=True)
        self._thread.start()

    def feed(self, k: int, y) -> None:
        self.fed += 1
        self._queue.put((k, y))

    @property
    def behind(self) -> int:
        """STATEs handed over and not answered yet."""
        return self.fed - self.answered

    def stop(self, timeout: float, *, drain: bool = False) -> bool:
        """Stop after the step in hand (`drain`: after every step handed over). True when the
        thread is gone with no step open, so the loop may use the channel again (ACTIVATE,
        BYE); False: the shadow is still busy after `timeout`."""
        self._stopping = self._stopping or not drain
        self._queue.put(None)
        self._thread.join(timeout)
        return not self._thread.is_alive() and self.failure is None

    def abandon(self) -> None:
        """Stop without waiting: the caller closes the channel, which wakes the thread."""
        self._stopping = True
        self._queue.put(None)

    def stats(self) -> dict:
        return {"name": self.peer.name, "fed": self.fed, "answered": self.answered, "late": self.late}

    def _serve(self) -> None:
        ch, name, queue, record = self.peer.channel, self.peer.name, self._queue, self._record
        try:
            while not self._stopping:
                item = queue.get()
                if item is None:
                    return
                k, y = item
                ch.send_state(k, y)
                u = ch.recv_step(self._deadline, CONTROL, step=k).values
                if self._now() > k:
                    self.late += 1
                record(k, name, u)
                self.answered += 1
        except E.PantocosimError as e:
            if not self._stopping:  # a stop closes the channel under it: no failure of the shadow
                self.failure = e
