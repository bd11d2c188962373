"""Observers (SPEC.md §4.13): copies of every step to whoever watches, never slowing the run.

The stepping loop only appends (k, y, u, active name) to an observer's bounded deque; a
thread of the observer's own encodes and sends, and polls the deque (the loop never wakes
it: no lock, no notify on the hot path). When the deque is full the oldest step goes; the
feed sees the gap in k (steps only ever go forward). An observer that asked for NOTICEs
(HELLO watch) is told how many steps it lost before the next one it gets; one that did not is
closed with ERROR too-slow (it cannot be told).

An observer sends nothing after HELLO, so anything it sends (its close, mostly) means it
left: while idle, a feed waits on its socket instead of sleeping, and a feed that ends takes
itself out of the run's `Observers` at once. At most MAX_OBSERVERS feeds exist at a time
(limits.py); a HELLO beyond that is refused with REJECT busy, so churning observers cost the
run a bounded number of threads, and a slow one costs only its own thread.
"""
from __future__ import annotations

import select
import threading
import time
from collections import deque
from typing import Callable

from protocol import errors as E
from protocol.channel import Channel
from protocol.messages import Bye, Error, Hello, Notice, Reject
from protocol.transports.base import HasDescriptor, LimitsSendBuffer, ReportsClosed

from plant_server.serving.limits import MAX_OBSERVERS

QUEUE_STEPS = 2000  # steps an observer may fall behind before it loses some (2 s at 1 ms)
SEND_BUFFER = 1 << 16  # bytes the kernel may hold for an observer (TCP): else MBs of lag hide there
_POLL_S = 0.005     # how often a feed with nothing queued looks again
_FINISH_S = 2.0     # how long the end of a run waits for a feed to send what it holds


class ObserverFeed:
    def __init__(self, channel: Channel, hello: Hello, on_event: Callable[..., None],
                 capacity: int = QUEUE_STEPS, on_end: Callable[["ObserverFeed"], None] = lambda feed: None):
        self.ch, self.name, self.watch = channel, hello.name, hello.watch
        self.on_event = on_event
        self.on_end = on_end  # the feed's thread is ending: whoever holds the feed lets go of it
        self._fd = channel.conn.fileno() if isinstance(channel.conn, HasDescriptor) else None
        self.queue: deque = deque()
        self.capacity = capacity
        if isinstance(channel.conn, LimitsSendBuffer):
            channel.conn.limit_send_buffer(SEND_BUFFER)
        self.dropped = 0          # steps this observer lost (the feed's thread counts them)
        self._last_k: int | None = None
        self._active: str | None = None
        self._started = False
        self._bye: Bye | None = None
        self.gone = False
        self._thread = threading.Thread(target=self._send_loop, name="pantocosim-observer", daemon=True)

    def start(self) -> None:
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
                    if self._left():
                        self.on_event("observer_left", name=self.name, dropped=self.dropped)
                        return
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
            self.on_end(self)

    def _left(self) -> bool:
        """Wait up to _POLL_S for the observer to say something: it only ever leaves (a close,
        an ERROR). Without a socket to wait on (Zenoh, memory) this is a plain sleep."""
        if self._fd is None:
            time.sleep(_POLL_S)
            return self.ch.conn.closed if isinstance(self.ch.conn, ReportsClosed) else False
        try:
            return bool(select.select([self._fd], [], [], _POLL_S)[0])
        except (OSError, ValueError):  # closed under us (the end of the run)
            return True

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


class Observers:
    """The run's observer feeds. Handshake threads reserve a place (`reserve`, before WELCOME)
    and add the feed (`add`); a feed that ends removes itself; the stepping loop reads `feeds`
    (a tuple, replaced whole under the lock, so the loop needs no lock to iterate it)."""

    def __init__(self, on_event: Callable[..., None], limit: int = MAX_OBSERVERS):
        self.on_event, self.limit = on_event, limit
        self.feeds: tuple[ObserverFeed, ...] = ()
        self._lock = threading.Lock()
        self._reserved = 0
        self._bye: Bye | None = None  # the run is complete: a feed admitted now gets this at once
        self._closed = False          # the run ended otherwise: a feed admitted now is closed

    def reserve(self, hello: Hello) -> Reject | None:
        with self._lock:
            if len(self.feeds) + self._reserved >= self.limit:
                return Reject("busy", f"this run already has {self.limit} observers (the most it serves at once); "
                              "try again when one has left")
            self._reserved += 1
            return None

    def release(self) -> None:
        """A reserved place whose WELCOME could not be delivered."""
        with self._lock:
            self._reserved = max(0, self._reserved - 1)

    def add(self, channel: Channel, hello: Hello) -> None:
        feed = ObserverFeed(channel, hello, self.on_event, on_end=self._remove)
        with self._lock:
            self._reserved = max(0, self._reserved - 1)
            bye, late = self._bye, self._bye is not None or self._closed
            if not late:  # started under the lock: finish() and close() join only started threads
                feed.start()
                self.feeds = self.feeds + (feed,)
        if late:
            if bye is not None:  # admitted after the last step: the run's BYE, not a bare close
                try:
                    channel.send(bye)
                except E.PantocosimError:
                    pass
            channel.close()

    def _remove(self, feed: ObserverFeed) -> None:
        with self._lock:
            self.feeds = tuple(f for f in self.feeds if f is not feed)

    def finish(self, bye: Bye) -> None:
        """The run is complete: every feed sends what it holds, then BYE; later ones get BYE at once."""
        with self._lock:
            self._bye = bye
            feeds = self.feeds
        for feed in feeds:
            if not feed.gone:
                feed.finish(bye)

    def close(self) -> None:
        """The run is over, however it ended: close every feed and wait (one deadline) for their threads."""
        with self._lock:
            self._closed = True
            feeds = self.feeds
        for feed in feeds:
            feed.ch.close()
        deadline = time.monotonic() + _FINISH_S
        for feed in feeds:
            feed._thread.join(max(0.0, deadline - time.monotonic()))
