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
import time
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
        self.last_k = -1               # the last step handed over: a held step redone is not sent twice
        self.answered = 0              # answers recorded (shadow thread)
        self.late = 0                  # answers that came after the plant had left their step
        self.failure: E.PantocosimError | None = None
        self._thread = threading.Thread(target=self._serve, name=f"pantocosim-shadow-{peer.name}", daemon=True)
        self._thread.start()

    def feed(self, k: int, y) -> None:
        self.last_k = k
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


class Shadows:
    """Every shadow of a run (loop thread only). The loop drops what `feed` and `activate`
    return as (peer, error): the loop owns the roster and the events of dropping."""

    def __init__(self, rec, deadline: float, lag: int, current_step: Callable[[], int]):
        self._rec, self._deadline, self._lag, self._now = rec, deadline, lag, current_step
        self.feeds: list[ShadowFeed] = []  # the loop tests it every step: a list, no __bool__ call

    def add(self, peer) -> None:
        self.feeds.append(ShadowFeed(peer, self._rec.shadow, self._deadline, self._now))

    def feed(self, k: int, y) -> list[tuple]:
        """Hand STATE k to every shadow; returns those to drop (failed, or too far behind)."""
        drop = []
        for f in self.feeds:
            if f.failure is not None:  # a bad shadow never disturbs the active run
                drop.append((f.peer, f.failure))
            elif f.fed - f.answered > self._lag:
                drop.append((f.peer, E.PeerTimeout(
                    f"shadow fell {f.behind} steps behind (run.shadow_lag = {self._lag}): it answers slower than "
                    "the run steps; give it a faster controller or raise run.shadow_lag", peer=f.peer.channel.peer)))
            elif k > f.last_k:
                f.feed(k, y)
        return drop

    def take(self, peer) -> dict | None:
        """`peer` stops shadowing now (dropped): its counters, or None if it was no shadow."""
        f = next((f for f in self.feeds if f.peer is peer), None)
        if f is None:
            return None
        self.feeds.remove(f)
        f.abandon()
        return {"behind": f.behind, "answered": f.answered, "late": f.late}

    def activate(self, peer, k: int) -> E.PantocosimError | None:
        """`peer` is to become active: it stops after the step in hand. None when its channel
        is free for ACTIVATE (or it was no shadow), else why not (the loop drops it)."""
        f = next((f for f in self.feeds if f.peer is peer), None)
        if f is None:
            return None
        ok = f.stop(self._deadline)
        self._rec.event("shadow_stats", step=k, **f.stats())
        if ok:
            self.feeds.remove(f)
            return None
        return f.failure or E.PeerTimeout(f"no answer to its last shadow step within {self._deadline:g} s",
                                          peer=f.peer.channel.peer)

    def finish(self, k: int) -> list:
        """The run is over: shadows get the step deadline to answer what they were handed.
        Returns the peers that could not (to be closed without BYE)."""
        deadline, unfinished = time.monotonic() + self._deadline, []
        for f in self.feeds:
            done = f.stop(max(0.0, deadline - time.monotonic()), drain=True)
            self._rec.event("shadow_stats", step=k, unanswered=f.behind, **f.stats())
            if not done:
                f.abandon()
                unfinished.append(f.peer)
        self.feeds.clear()
        return unfinished
