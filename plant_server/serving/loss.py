"""What happens when a lane's active controller is lost (run.on_controller_loss): who is to
blame (the controller, or a plant side that stalled longer than the controller waits), then
abort, fall back to an in-process controller, or hold the step until another one connects.
Also the raw+tcp rule that a peer which never answered was never the controller.

The serving loop (server.py) owns the lanes and the waiting; it hands this object what a
policy needs, explicitly: the options, the lanes, how to build a WELCOME and how to wait for
an active controller."""
from __future__ import annotations

import copy
import time
from typing import Callable

from protocol import errors as E

from plant_server.serving.lane import Lane
from plant_server.serving.options import RunFailed, ServeOptions
from plant_server.serving.roster import Peer


class LossPolicy:
    """The run's answer to a lost active controller, lane by lane.

    `rec` is the run's recorder (lane events go to the lane's own), `anonymous` says the
    peers have no credentials (raw+tcp), `fallback` is the in-process controller of
    on_controller_loss = "fallback" (the first lane's; every other lane gets a copy),
    `welcome(active=, start_step=, lane=)` builds a lane's WELCOME (for a fallback),
    `await_active(k, timeout, lanes)` blocks until those lanes have an active controller,
    `others_wait()` is what a group's controller adds to step_deadline per STATE (SPEC §8),
    `on_hold()` returns the run's hook to restart a lost controller's process (or None),
    asked at the moment of the hold: the run sets it after the server is built."""

    def __init__(self, options: ServeOptions, lanes: list[Lane], rec, *, anonymous: bool, fallback,
                 welcome: Callable, await_active: Callable[[int, float, list[Lane]], None],
                 others_wait: Callable[[], float], on_hold: Callable[[], Callable | None]):
        self.opts, self.lanes, self.rec = options, lanes, rec
        self.anonymous, self.fallback = anonymous, fallback
        self._welcome, self._await_active = welcome, await_active
        self._others_wait, self._on_hold = others_wait, on_hold

    def first_deadline(self) -> float:
        """A controller's first answer may include its gain design: the start deadline."""
        return max(self.opts.step_deadline, self.opts.start_deadline)

    def recover(self, lane: Lane, active: Peer, k: int, ys, error, times, t_start: float):
        """The lane's active controller is lost at step k: its policy's answer for step k (fallback),
        or None after a hold (a new controller is active and takes step k again)."""
        quiet = t_start - lane.t_got if active is lane.warm and lane.t_got is not None else 0.0  # its wait
        u = self._lost(lane, active, k, ys, error, times, quiet)
        if u is not None:
            for peer, why in lane.shadows.feed(k, ys):  # fallback: shadows still get step k (once)
                lane.drop(peer, k, why)
            return u
        now = time.perf_counter()  # the hold is nobody's quiet: the others' wait starts again now
        for other in self.lanes:
            if other.t_got is not None:
                other.t_got = now
        return None

    def unproven_gone(self, lane: Lane, peer: Peer, k: int, error) -> bool:
        """raw+tcp: a peer that closed or was displaced before it ever answered was not the
        controller (a port probe, a silent squatter): drop it and wait for the next one, with the
        start deadline, instead of ending the run over it."""
        if peer.proven or not self.anonymous or isinstance(error, E.RemoteProtocolError):
            return False
        if not peer.displaced and isinstance(error, E.PeerTimeout):
            return False  # it held the place for the whole start deadline and nobody came
        self.rec.event("controller_unproven", name=peer.name, peer=peer.channel.peer, step=k,
                       error=str(error), displaced=peer.displaced)
        lane.roster.drop(peer)
        peer.channel.close()
        lane.timeline.forget_unstarted(peer.name, k)  # it never controlled a step
        if not peer.displaced:
            lane.roster.open_vacancy(k)
        self._await_active(k, self.first_deadline(), [lane])
        return True

    def blame(self, quiet: float) -> tuple[str, float]:
        """Who is to blame and what the controller waits per STATE: `quiet` is the plant's own
        time from the last CONTROL to STATE k; longer than that wait, and it is the plant side."""
        wait = self.opts.step_deadline + self._others_wait()  # 0 with one lane
        return ("plant" if quiet > wait else "controller"), wait

    def _lost(self, lane: Lane, peer: Peer, k: int, y, error, times, quiet: float = 0.0):
        """A lane's active controller is gone or broke the protocol: record it, tell it, then apply
        the loss policy. Returns the u for step k (fallback), None to redo step k (hold).
        Only this lane's controller is blamed: another group's is neither named nor dropped."""
        detail = error.message
        if isinstance(error, E.PeerTimeout) and times:
            p99 = sorted(times)[int(0.99 * (len(times) - 1))]
            detail += f" (deadline {self.opts.step_deadline:g} s; p99 step time so far {p99 * 1e6:.0f} µs)"
        blame, wait = self.blame(quiet)
        lane.rec.event("controller_lost", peer=peer.channel.peer, name=peer.name, step=k, error=detail,
                       error_code=error.code, error_type=type(error).__name__,
                       policy=self.opts.on_controller_loss, blame=blame, plant_quiet_s=round(quiet, 6))
        who = f"controller {peer.name!r}" + (f" of group {lane.group!r}" if lane.group is not None else "")
        if blame == "plant":
            detail = (f"the plant side stalled: {quiet:.3g} s passed between CONTROL {k - 1} and STATE {k} (a slow "
                      f"plant step, the recording, or an overloaded machine), longer than the {wait:g} s that "
                      f"{who} waits for each STATE, so it gave up [{error.code}: {error.message}]. This is not "
                      "the controller's fault: find what held the plant, or raise run.step_deadline")
        lane.roster.drop(peer)
        peer.channel.give_up(error)
        lane.timeline.close(k - 1)
        policy = self.opts.on_controller_loss
        if policy == "fallback" and self.fallback is not None:
            return self._fall_back(lane, peer, k, y)
        if policy == "hold":
            return self._hold(lane, peer, k, detail, who)
        if blame == "plant":
            raise RunFailed(f"run stopped at step {k}: {detail}", step=k) from None
        lost = RunFailed(f"{who} lost at step {k} [{error.code}]: {detail} ({peer.channel.peer})", step=k)
        lost.peer_said = isinstance(error, E.PeerError)
        lost.group = lane.group
        raise lost from None

    def _fall_back(self, lane: Lane, lost: Peer, k: int, y):
        from plant_server.serving.fallback import InProcessPeer
        # every group falls back to a controller of its own: the run's one is a template, never shared
        controller = self.fallback if lane is self.lanes[0] else copy.deepcopy(self.fallback)
        peer = InProcessPeer(controller, self._welcome(active=True, start_step=k, lane=lane), k)
        lane.roster.take_active(peer)
        lane.timeline.open(peer.name, k)
        lane.rec.event("fallback", lost=lost.name, to=peer.name, step=k)
        return peer.answer(k, y)

    def _hold(self, lane: Lane, lost: Peer, k: int, detail: str, who: str):
        lane.roster.open_vacancy(k)  # before the event: whoever it wakes finds the vacancy open
        lane.rec.event("hold", lost=lost.name, step=k, timeout_s=self.opts.hold_timeout)
        restart = self._on_hold()
        if restart is not None:
            restart(lost.name, k, lane.group)
        t0 = time.monotonic()
        try:
            self._await_active(k, self.opts.hold_timeout, [lane])
        except RunFailed as e:  # what ended the wait: the timeout, or the process it waited for
            failed = RunFailed(f"{who} lost at step {k} ({detail}); held "
                               f"{time.monotonic() - t0:.1f} s (run.hold_timeout = {self.opts.hold_timeout:g} s) "
                               f"and no controller came back: {e.message}", step=k)
            failed.group = lane.group
            raise failed from None
        lane.rec.event("resume", name=lane.roster.active.name, step=k)
        return None
