"""One Zenoh session and its watchdog thread (recv deadlines, liveliness wake-ups), and
the exit hook that closes sessions left open. Part of the zenoh transport (the package docstring
describes the protocol)."""
from __future__ import annotations

import atexit
import threading
import time
import weakref
from typing import Protocol

from protocol.errors import ConnectError
from protocol.transports.zenoh.config import tidy_error, zenoh_api

RECEIVERS_S = 1.0  # how long a session's close waits for woken recv() calls to leave zenoh


class Watched(Protocol):
    """What the watchdog reads and calls on a connection it tracks (link.ZenohConnection)."""

    recv_deadline: float | None  # of the recv() waiting now, None when none waits
    woken_for: float | None      # the deadline the watchdog last woke it for

    def wake(self) -> None: ...

    def close(self) -> None: ...

    def wait_receivers(self, timeout: float) -> bool: ...


_sessions: "weakref.WeakSet[ZenohSession]" = weakref.WeakSet()


class ZenohSession:
    """A zenoh.Session plus the watchdog thread that enforces recv deadlines and turns
    liveliness losses into wake-ups. Shared by a listener's connections; a client has one
    per connection."""

    def __init__(self, conf, what: str):
        try:
            self.z = zenoh_api().open(conf)
        except Exception as e:
            raise ConnectError(f"{what}: {tidy_error(e)}") from None
        self.zid = str(self.z.zid())
        self._cond = threading.Condition(threading.Lock())
        self._conns: set[Watched] = set()
        self._wake: list[Watched] = []
        self._stopped = False
        self.next_check = float("inf")  # when the watchdog will look next (read lock-free)
        self._thread = threading.Thread(target=self._watch, name="pantocosim-zenoh-watchdog", daemon=True)
        self._thread.start()
        _sessions.add(self)

    # The watchdog only waits on a Python condition and publishes session-local samples:
    # it is never inside a blocking zenoh call, so it cannot hang the interpreter's exit.
    def _watch(self) -> None:
        cond = self._cond
        with cond:
            while not self._stopped:
                self.next_check = float("inf")  # registrations made during the scan poke us
                now = time.monotonic()
                due, nxt = self._wake, float("inf")
                self._wake = []
                for c in self._conns:
                    d = c.recv_deadline
                    if d is None or d == c.woken_for:  # not waiting, or already woken for it
                        continue
                    if d <= now:
                        c.woken_for = d
                        due.append(c)
                    elif d < nxt:
                        nxt = d
                if due:
                    cond.release()
                    try:
                        for c in due:
                            c.wake()
                    finally:
                        cond.acquire()
                    continue  # rescan: time has passed
                self.next_check = nxt
                cond.wait(None if nxt == float("inf") else nxt - now)

    def poke(self, conn: "Watched | None" = None) -> None:
        with self._cond:
            if conn is not None:
                self._wake.append(conn)
            self._cond.notify()

    def track(self, conn: "Watched") -> None:
        with self._cond:
            self._conns.add(conn)

    def untrack(self, conn: "Watched") -> None:
        with self._cond:
            self._conns.discard(conn)

    @property
    def closed(self) -> bool:
        return self._stopped

    def close(self) -> None:
        with self._cond:
            if self._stopped:
                return
            self._stopped = True
            conns = list(self._conns)
            self._cond.notify()
        for c in conns:
            c.close()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        try:
            self.z.close()  # also unblocks any recv() still waiting in this session
        except Exception:
            pass
        # A woken recv() still undeclares its subscriber (a zenoh call): at exit, a thread left
        # inside zenoh when the interpreter finalises aborts the process ("FATAL: exception not
        # rethrown"), so the close waits for them, within one deadline.
        deadline = time.monotonic() + RECEIVERS_S
        for c in conns:
            c.wait_receivers(max(0.0, deadline - time.monotonic()))


def open_sessions() -> list[ZenohSession]:
    """The sessions of this process not closed yet (tests check that none is left behind)."""
    return [s for s in list(_sessions) if not s.closed]


@atexit.register
def _close_all() -> None:
    """Sessions left open at exit: close them while the interpreter is still whole, so no
    thread is left inside a zenoh call during finalisation."""
    for s in list(_sessions):
        s.close()
