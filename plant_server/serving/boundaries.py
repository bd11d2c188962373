"""The serving loop's step boundaries: what arrived between two steps (a new controller, a
swap request) is applied there and only there, so the common step needs one check of the
inbox. A part of PlantServer (server.py) kept in a file of its own: it uses the server's
roster, recorder, options and timeline, and the loop calls `_boundary(k)` when the inbox or a
due swap says so.
"""
from __future__ import annotations

import time

from protocol import errors as E
from protocol.messages import Activate, Deactivate, SwapResult

from plant_server.serving.options import RunFailed
from plant_server.serving.roster import Peer, SwapRequest


class StepBoundaries:
    """Arrivals and swaps, applied at the boundary before step k (mixed into PlantServer)."""

    def _due(self, k: int) -> bool:
        first = self._pending[0]
        return first.at_step is None or first.at_step <= k

    def _drain(self, k: int) -> None:
        inbox = self.roster.inbox
        while inbox:
            item = inbox.popleft()
            if item[0] == "peer":
                self._arrive(item[1], item[2], k)
            else:
                self._queue_swap(item[1], k)

    def _boundary(self, k: int) -> None:
        self._drain(k)
        while self._pending and self._due(k):
            req = self._pending[0]
            if req.to not in self.roster.peers and req.scheduled:
                self._await_controller(req, k)
            self._pending.pop(0)
            if req.claim():  # else its admin withdrew it: it never happens
                self._swap(req, k)

    def _arrive(self, peer: Peer, active: bool, k: int) -> None:
        if active:
            self.roster.take_active(peer)
            self._open_timeline(peer.name, k)
            self.roster.close_vacancy()
            return
        self.roster.add_standby(peer)
        if peer.shadow:
            self._shadows.add(peer)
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
        self._pending.append(req)
        self._pending.sort(key=lambda r: -1 if r.at_step is None else r.at_step)

    def _await_controller(self, req: SwapRequest, k: int) -> None:
        """A scheduled swap waits for its controller: the swap step is part of the scenario."""
        deadline = time.monotonic() + self.opts.connect_timeout
        while req.to not in self.roster.peers:
            if time.monotonic() > deadline:
                raise RunFailed(f"scheduled swap to {req.to!r} at step {k}: no controller of that name "
                                f"connected within {self.opts.connect_timeout:g} s")
            self.roster.arrived.wait(0.02)
            self.roster.arrived.clear()
            self._drain(k)

    def _swap(self, req: SwapRequest, k: int) -> None:
        new, old = self.roster.peers.get(req.to), self.roster.active
        if new is None:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"{req.to!r} left before step {k}"))
            return
        if new is not old:
            if (why := self._shadows.activate(new, k)) is not None:
                self._drop(new, k, why)
                req.finish(SwapResult(False, req.to, req.at_step, None,
                                      f"shadow {req.to!r} did not finish its last step within "
                                      f"{self.opts.step_deadline:g} s"))
                return
            try:
                history = tuple((float(j), *row) for j, row in self._history)
                new.channel.send(Activate(k, history))
            except E.PantocosimError as e:
                self._drop(new, k, e)
                req.finish(SwapResult(False, req.to, req.at_step, None, f"could not activate: {e.message}"))
                return
            if old is not None:
                try:
                    old.channel.send(Deactivate(k))
                except E.PantocosimError as e:
                    self._drop(old, k, e)
            if old is not None and old.shadow and old in self.roster.peers.values():
                self._shadows.add(old)
            self.roster.take_active(new)
            self._close_timeline(k - 1)
            self._open_timeline(new.name, k)
        else:  # already the active one: nothing to send, and the answer says so
            req.finish(SwapResult(True, req.to, req.at_step, k, f"{req.to!r} is already active"))
            return
        took_ms = (time.perf_counter() - req.t_request) * 1e3
        self.rec.event("swap", requested_by=req.requested_by, to=req.to, previous=old.name if old else None,
                       requested_step=req.at_step, effective_step=k, took_ms=round(took_ms, 3))
        req.finish(SwapResult(True, req.to, req.at_step, k))

    def _refuse_open_swaps(self) -> None:
        reqs = self._pending + [item[1] for item in list(self.roster.inbox) if item[0] == "swap"]
        for req in reqs:
            req.finish(SwapResult(False, req.to, req.at_step, None, f"the run ended at step {self._k}"))
        self._pending.clear()

    def _open_timeline(self, name: str, k: int) -> None:
        self._timeline.append({"name": name, "from_step": k, "to_step": None})
        self.rec.active_controller(name)

    def _close_timeline(self, k: int) -> None:
        if self._timeline and self._timeline[-1]["to_step"] is None:
            self._timeline[-1]["to_step"] = k
