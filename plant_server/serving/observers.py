"""Observers (SPEC.md §4.13): copies of every step to whoever watches, never slowing the run.

The stepping loop only appends (k, y, u, active name) to an observer's bounded deque; a
thread of the observer's own encodes and sends, and polls the deque (the loop never wakes
it: no lock, no notify on the hot path). When the deque is full the oldest step goes; the
feed sees the gap in k (steps only ever go forward). An observer that asked for NOTICEs
(HELLO watch) is told how many steps it lost before the next one it gets; one that did not is
closed with ERROR too-slow (it cannot be told).
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Callable

from protocol import errors as E
from protocol.channel import Channel
from protocol.messages import Bye, Error, Hello, Notice

QUEUE_STEPS = 2000  # steps an observer may fall behind before it loses some (2 s at 1 ms)
SEND_BUFFER = 1 << 16  # bytes the kernel may hold for an observer (TCP): else MBs of lag hide there
_POLL_S = 0.005     # how often a feed with nothing queued looks again
_FINISH_S = 2.0     # how long the end of a run waits for a feed to send what it holds


class ObserverFeed:
    def __init__(self, channel: Channel, hello: Hello, on_event: Callable[..., None],
                 capacity: int = QUEUE_STEPS):
        self.ch, self.name, self.watch = channel, hello.name, hello.watch
        self.on_event = on_event
        self.queue: deque = deque()
        self.capacity = capacity
        if hasattr(channel.conn, "limit_send_buffer"):
            channel.conn.limit_send_buffer(SEND_BUFFER)
        self.dropped = 0          # steps this observer lost (the feed's thread counts them)
        self._last_k: int | None = None
        self._active: str | None = None
        self._started = False
        self._bye: Bye | None = None
        self.gone = False
        self._thread = threading.Thread(target=self._send_loop, name=f"pantocosim-observer-{hello.name}",
                                        daemon=True)
        self._thread.start()

    # --- the stepping loop's thread ---------------------------------------------------

    def put(self, k: int, y, u, active: str) -> None:
        q = self.queue
        if len(q) >= self.capacity:
            q.popleft()
        q.append((k, y, u, active))

    def finish(self, bye: Bye) -> None:
        """The run is over: send what is queued (within _FINISH_S), then BYE, then close."""
        self._bye = bye
        self._thread.join(_FINISH_S)
        self.ch.close()
        self.on_event("observer_finished", name=self.name, dropped=self.dropped)

    # --- the feed's own thread ---------------------------------------------------------

    def _send_loop(self) -> None:
        q, ch = self.queue, self.ch
        try:
            while True:
                if not q:
                    if self._bye is not None:
                        ch.send(self._bye)
                        return
                    time.sleep(_POLL_S)
                    continue
                k, y, u, active = q.popleft()
                if self._lost_steps(k, active):
                    return
                self._last_k = k
                ch.send_state(k, y)
                if self.watch:
                    ch.send_control(k, u)
        except E.PantocosimError as e:  # the observer went away: the run goes on without it
            self.on_event("observer_lost", name=self.name, error=str(e))
        finally:
            self.gone = True
            ch.close()

    def _lost_steps(self, k: int, active: str) -> bool:
        """Tell a watching observer what changed (NOTICE); True when a plain one lost steps."""
        dropped = 0 if self._last_k is None else k - self._last_k - 1
        self.dropped += dropped
        if not self.watch:
            if dropped:
                self.on_event("observer_dropped", name=self.name, steps=dropped, reason="too-slow")
                self.ch.send(Error("too-slow", f"observer {self.name!r} fell {self.capacity} steps behind and "
                                   "cannot be told of left-out steps; connect with HELLO watch = true"))
                return True
            return False
        if dropped or active != self._active or not self._started:
            self.ch.send(Notice(dropped, active))
            self._active, self._started = active, True
        return False
