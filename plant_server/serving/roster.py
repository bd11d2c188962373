"""Who is connected to the plant, and who is active.

Handshake threads ask the roster whether to admit a HELLO (and as what); the stepping
loop owns every change of the active controller. The only thing the two share is this
object's lock and its inbox, which the loop drains at step boundaries.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field

from protocol.channel import Channel
from protocol.messages import Hello, Reject, SwapResult


@dataclass(eq=False)
class Peer:
    name: str
    channel: Channel
    hello: Hello
    shadow: bool = False
    proven: bool = False      # it has answered a STATE (the loop sets it)
    displaced: bool = False   # a peer without credentials that never answered, replaced by a newcomer
    since: float = field(default_factory=time.monotonic)


@dataclass(eq=False)
class SwapRequest:
    to: str
    at_step: int | None          # None: at the next step boundary
    requested_by: str
    scheduled: bool = False      # from the scenario's [[swap]]: waits for its controller
    t_request: float = field(default_factory=time.perf_counter)
    done: threading.Event = field(default_factory=threading.Event)
    result: SwapResult | None = None
    _claimed: bool = False
    _withdrawn: bool = False
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def finish(self, result: SwapResult) -> None:
        if self.result is None:
            self.result = result
        self.done.set()

    def claim(self) -> bool:
        """The loop is about to apply it: False when its admin withdrew it first."""
        with self._lock:
            self._claimed = not self._withdrawn
            return self._claimed

    def withdraw(self, why: str) -> bool:
        """The admin stops waiting: True if the swap will now never be applied (else the loop
        has it in hand, and `done` follows at once)."""
        with self._lock:
            if self._claimed:
                return False
            self._withdrawn = True
        self.finish(SwapResult(False, self.to, self.at_step, None, why))
        return True


class Roster:
    """`arrived`: the event set on every arrival; the lanes of a grouped run share one, so the
    loop waiting for several groups' controllers wakes for any of them."""

    def __init__(self, arrived: threading.Event | None = None):
        self._lock = threading.Lock()
        self.peers: dict[str, Peer] = {}   # every admitted controller by name (loop-owned)
        self.active: Peer | None = None
        self._claimed: str | None = None   # the name a pending active WELCOME was promised to
        self.vacancy_step: int | None = 0  # step a new active controller starts at (None: taken)
        self.inbox: deque = deque()        # ("peer", Peer) | ("swap", SwapRequest), drained by the loop
        self.arrived = arrived or threading.Event()
        self.admins: list[Channel] = []    # admin connections, closed when the run ends

    # --- handshake threads -----------------------------------------------------------

    def decide(self, hello: Hello) -> tuple[bool, int] | Reject:
        """(active, start_step) for an acceptable controller HELLO, else the REJECT."""
        with self._lock:
            taken = hello.name in self.peers or hello.name == self._claimed
            if taken:
                return Reject("name", f"a controller named {hello.name!r} is already connected; "
                              "give this one another name (--name)")
            wants_active = not (hello.standby or hello.shadow or hello.takeover)
            if wants_active:
                if self.vacancy_step is None or self._claimed is not None:
                    return Reject("busy", "this plant already has its active controller; connect with "
                                  "--standby (or --shadow) and swap, or with --takeover")
                self._claimed = hello.name
                return True, self.vacancy_step
            return False, 0

    def displace_unproven(self, hello: Hello, older_than: float) -> tuple[Peer, int] | None:
        """For peers without credentials (raw+tcp): a controller HELLO finds the active place taken
        by a connection that has not answered in `older_than` s (a silent squatter): the newcomer
        gets the place, and the old one is returned (with the step the newcomer starts at) to be
        closed. None when the active one has answered, is young, or a WELCOME is already promised."""
        with self._lock:
            old = self.active
            if (old is None or old.proven or self._claimed is not None or old.name != hello.name
                    or time.monotonic() - old.since < older_than):
                return None
            old.displaced = True
            del self.peers[old.name]
            self.active = None
            self._claimed = hello.name
            return old, self.vacancy_step if self.vacancy_step is not None else 0

    def admit(self, peer: Peer, active: bool) -> None:
        self.inbox.append(("peer", peer, active))
        self.arrived.set()

    def welcome_lost(self, hello: Hello) -> None:
        with self._lock:
            if self._claimed == hello.name:
                self._claimed = None

    def request_swap(self, req: SwapRequest) -> None:
        self.inbox.append(("swap", req))
        self.arrived.set()

    # --- the stepping loop -----------------------------------------------------------

    def take_active(self, peer: Peer) -> None:
        with self._lock:
            self.peers[peer.name] = peer
            self.active = peer
            self._claimed = None
            self.vacancy_step = None

    def add_standby(self, peer: Peer) -> None:
        with self._lock:
            self.peers[peer.name] = peer

    def drop(self, peer: Peer) -> None:
        with self._lock:
            if self.peers.get(peer.name) is peer:
                del self.peers[peer.name]
            if self.active is peer:
                self.active = None

    def open_vacancy(self, step: int) -> None:
        """The active controller is gone: a new one may connect and start at `step`."""
        with self._lock:
            self.active = None
            self.vacancy_step = step

    def close_vacancy(self) -> None:
        with self._lock:
            self.vacancy_step = None
