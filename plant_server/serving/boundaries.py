"""The serving loop's step boundaries: what arrived between two steps (a new controller, a
swap request) is applied there and only there, so the common step needs one check (the
roster's inbox, then `pending`: both empty almost always). The boundaries own the swaps not
yet applied (the scenario's, an admin's, a takeover's) and the Timeline of who was active
when; PlantServer (server.py) composes one and calls `apply(k)` when there is something to
apply.
"""
from __future__ import annotations

import time
from collections import deque
from typing import Callable

from protocol import errors as E
from protocol.messages import Activate, Deactivate, SwapResult

from plant_server.serving.options import RunFailed, ServeOptions
from plant_server.serving.roster import Peer, Roster, SwapRequest
from plant_server.serving.shadows import Shadows
from plant_server.serving.timeline import Timeline

Drop = Callable[[Peer, int, E.PantocosimError], None]  # PlantServer's: record, leave the roster, tell it


class StepBoundaries:
    """Arrivals and swaps, applied at the boundary before step k (on the loop's thread).

    `history`: the rows ACTIVATE carries (the loop appends (k, y) to it); `drop`: how a
    controller that failed at a swap leaves the run."""

    def __init__(self, roster: Roster, shadows: Shadows, timeline: Timeline, options: ServeOptions,
                 history: deque, drop: Drop, event: Callable[..., None], group: str | None = None):
        self.roster, self.shadows, self.timeline, self.opts = roster, shadows, timeline, options
        self.history, self.drop, self.event = history, drop, event
        self.pending: list[SwapRequest] = [
            SwapRequest(s.to, s.step, "scenario", scheduled=True)
            for s in sorted(options.swaps, key=lambda s: s.step) if s.group == group]  # this lane's only
        self.group = group

    def apply(self, k: int) -> None:
        self._drain(k)
        while self.pending and self.swap_due(k):
            req = self.pending[0]
            if req.to not in self.roster.peers and req.scheduled:
                self._await_controller(req, k)
            self.pending.pop(0)
            if req.claim():  # else its admin withdrew it: it never happens
                self._swap(req, k)

    def refuse_open(self, k: int) -> None:
        """The run ended at step k: every swap still waiting (admins' too) gets its answer now."""
        reqs = self.pending + [item[1] for item in list(self.roster.inbox) if item[0] == "swap"]
        for req in reqs:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"the run ended at step {k}"))
        self.pending.clear()

    def swap_due(self, k: int) -> bool:
        """The first pending swap is for step k or before (call it only with swaps pending)."""
        first = self.pending[0]
        return first.at_step is None or first.at_step <= k

    def _drain(self, k: int) -> None:
        inbox = self.roster.inbox
        while inbox:
            item = inbox.popleft()
            if item[0] == "peer":
                self._arrive(item[1], item[2], k)
            else:
                self._queue_swap(item[1], k)

    def _arrive(self, peer: Peer, active: bool, k: int) -> None:
        if active:
            self.roster.take_active(peer)
            self.timeline.open(peer.name, k)
            self.roster.close_vacancy()
            return
        self.roster.add_standby(peer)
        if peer.shadow:
            self.shadows.add(peer)
        if peer.hello.takeover:
            self._queue_swap(SwapRequest(peer.name, None, f"takeover by {peer.name!r}"), k)

    def _queue_swap(self, req: SwapRequest, k: int) -> None:
        if req.at_step is not None and req.at_step >= self.opts.n_steps:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"step {req.at_step} is beyond the run's "
                                  f"last step {self.opts.n_steps - 1}"))
            return
        if req.at_step is not None and req.at_step < k:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"step {req.at_step} has passed (now {k})"))
            return
        if req.to not in self.roster.peers and not req.scheduled:
            known = ", ".join(sorted(self.roster.peers)) or "none"
            req.finish(SwapResult(False, req.to, req.at_step, None,
                                  f"no controller named {req.to!r} is connected (connected: {known})"))
            return
        self.pending.append(req)
        self.pending.sort(key=lambda r: -1 if r.at_step is None else r.at_step)

    def _await_controller(self, req: SwapRequest, k: int) -> None:
        """A scheduled swap waits for its controller: the swap step is part of the scenario."""
        deadline = time.monotonic() + self.opts.connect_timeout
        while req.to not in self.roster.peers:
            if time.monotonic() > deadline:
                of = f" of group {self.group!r}" if self.group is not None else ""
                raise RunFailed(f"scheduled swap to {req.to!r}{of} at step {k}: no controller of that name "
                                f"connected within {self.opts.connect_timeout:g} s")
            self.roster.arrived.wait(0.02)
            self.roster.arrived.clear()
            self._drain(k)

    def _swap(self, req: SwapRequest, k: int) -> None:
        new, old = self.roster.peers.get(req.to), self.roster.active
        if new is None:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"{req.to!r} left before step {k}"))
            return
        if new is old:  # already the active one: nothing to send, and the answer says so
            req.finish(SwapResult(True, req.to, req.at_step, k, f"{req.to!r} is already active"))
            return
        if (why := self.shadows.activate(new, k)) is not None:
            self.drop(new, k, why)
            req.finish(SwapResult(False, req.to, req.at_step, None,
                                  f"shadow {req.to!r} did not finish its last step within "
                                  f"{self.opts.step_deadline:g} s"))
            return
        try:
            history = tuple((float(j), *row) for j, row in self.history)
            new.channel.send(Activate(k, history))
        except E.PantocosimError as e:
            self.drop(new, k, e)
            req.finish(SwapResult(False, req.to, req.at_step, None, f"could not activate: {e.message}"))
            return
        if old is not None:
            try:
                old.channel.send(Deactivate(k))
            except E.PantocosimError as e:
                self.drop(old, k, e)
        if old is not None and old.shadow and old in self.roster.peers.values():
            self.shadows.add(old)
        self.roster.take_active(new)
        self.timeline.close(k - 1)
        self.timeline.open(new.name, k)
        took_ms = (time.perf_counter() - req.t_request) * 1e3
        self.event("swap", requested_by=req.requested_by, to=req.to, previous=old.name if old else None,
                   requested_step=req.at_step, effective_step=k, took_ms=round(took_ms, 3))
        req.finish(SwapResult(True, req.to, req.at_step, k))
