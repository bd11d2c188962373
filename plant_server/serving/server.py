"""The lockstep serving loop: for every step send STATE to the active controller (and to
shadows), wait with a deadline for its CONTROL, record, advance the plant. Between steps
it applies what arrived: new controllers, swap requests, scheduled swaps. It only moves
messages; physics lives in the plant, files in the recorder, membership in the roster.
"""
from __future__ import annotations

import time
import uuid
from array import array
from collections import deque
from typing import TYPE_CHECKING, Callable

from protocol import errors as E
from protocol.messages import (
    Bye, ControlSignal, Hello, MsgType, Reject, Signal, Welcome,
)
from protocol.transports.base import AnonymousPeers, Listener

from plant_server.serving.admin import serve_admin
from plant_server.serving.admission import Admission, Admitted
from plant_server.serving.boundaries import StepBoundaries
from plant_server.serving.observers import Observers
from plant_server.serving.options import RunFailed, RunOutcome, RunRecorder, RunStopped, ServeOptions, history_rows
from plant_server.serving.pacing import Pacer
from plant_server.serving.roster import Peer, Roster
from plant_server.serving.shadows import Shadows
from plant_server.serving.timeline import Timeline

if TYPE_CHECKING:  # the contract only: plants/ imports the models, which serving does not need
    from plant_server.plants.base import Plant

CONTROL = int(MsgType.CONTROL)
UNPROVEN_HOLD_S = 1.0  # raw+tcp: how long a connection that never answered holds the controller's place


class PlantServer:
    """Serves one plant over one listener. `progress(k)` is called now and then."""

    def __init__(self, plant: Plant, listener: Listener, options: ServeOptions, recorder: RunRecorder,
                 progress: Callable[[int], None] | None = None, fallback=None):
        self.plant = plant
        self.listener = listener
        self.opts = options
        self.rec = recorder
        self.progress = progress
        self.fallback = fallback  # an in-process controller for on_controller_loss = "fallback"
        self.session = uuid.uuid4().hex[:12]
        self.measurements = tuple(Signal(n, u) for n, u in plant.measurements)
        self.controls = tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls)
        self.model = plant.describe()
        self.roster = Roster()
        self.peer_alive: Callable[[], str | None] | None = None  # says why a spawned controller died
        self.on_hold: Callable[[str, int], None] | None = None  # run: may restart the lost one's process
        self.stop_reason: str | None = None  # set (by a signal handler) to end the run at the next step boundary
        self.anonymous = isinstance(listener, AnonymousPeers) and listener.anonymous  # raw+tcp: no credentials
        self._shadows = Shadows(recorder, options.step_deadline, options.shadow_lag, lambda: self._k)
        self.observers = Observers(recorder.event)  # feeds: a tuple, replaced whole under its lock
        self._history: deque = deque(maxlen=history_rows(options.history, options.dt, len(self.measurements)))
        self._timeline = Timeline(recorder.active_controller)
        self.boundaries = StepBoundaries(self.roster, self._shadows, self._timeline, options, self._history,
                                         self._drop, recorder.event)
        self._k = 0
        self.admission = Admission(
            listener, server_name=options.server_name, token=options.token,
            handshake_timeout=options.handshake_timeout, make_welcome=self._welcome_for,
            on_admit=self._admit, on_event=recorder.event, on_lost=self._welcome_lost,
            tap_for=recorder.tap_for, controller_token=options.controller_token)

    @property
    def timeline(self) -> list[dict]:
        """Who was active from which step so far ([{name, from_step, to_step}], the last open)."""
        return self._timeline.copy()

    # --- admission (handshake threads) -------------------------------------------------

    def welcome(self, *, active: bool, start_step: int = 0) -> Welcome:
        return Welcome(
            session=self.session, dt=self.opts.dt, t0=self.opts.t0, n_steps=self.opts.n_steps,
            measurements=self.measurements, controls=self.controls, model=self.model,
            scenario_hash=self.opts.scenario_hash, active=active, start_step=start_step,
            step_deadline=self.opts.step_deadline, params=dict(self.opts.controller_params))

    def _welcome_for(self, hello: Hello) -> Welcome | Reject:
        if hello.role == "observer":
            return self.observers.reserve(hello) or self.welcome(active=False)
        if hello.role == "admin":
            return self.welcome(active=False)
        if hello.role != "controller":
            return Reject("role", f"role {hello.role!r} is not served by this plant; "
                          "connect as a controller, an admin or an observer")
        decision = self.roster.decide(hello)
        if isinstance(decision, Reject) and self.anonymous:
            decision = self._displace(hello) or decision
        if isinstance(decision, Reject):
            return decision
        active, start = decision
        return self.welcome(active=active, start_step=start)

    def _displace(self, hello: Hello) -> tuple[bool, int] | None:
        """raw+tcp: peers have no credentials, so whoever connects first is not the controller
        until it answers. A newcomer replaces an active one that has said nothing for
        UNPROVEN_HOLD_S (a silent squatter); a port probe that closed is dropped by the loop."""
        got = self.roster.displace_unproven(hello, UNPROVEN_HOLD_S)
        if got is None:
            return None
        old, _ = got
        self.rec.event("controller_displaced", name=old.name, peer=old.channel.peer,
                       reason=f"it had not answered in {UNPROVEN_HOLD_S:g} s when another raw peer connected")
        old.channel.close()  # wakes the loop, which waits for its first answer
        return True, self._k

    def _admit(self, a: Admitted) -> None:
        if a.hello.role == "admin":
            serve_admin(a.channel, a.hello, self.roster, self.rec, self.opts.step_deadline,
                        lambda: self._k)
            return
        if a.hello.role == "observer":
            a.channel.tap = None  # its handshake is in the wire recording; copies of steps are not
            self.observers.add(a.channel, a.hello)
            return
        peer = Peer(a.hello.name, a.channel, a.hello, shadow=a.hello.shadow)
        self.roster.admit(peer, active=a.active)

    def _welcome_lost(self, hello: Hello) -> None:
        if hello.role == "observer":
            self.observers.release()
        else:
            self.roster.welcome_lost(hello)

    # --- the run -------------------------------------------------------------------------

    def serve(self) -> RunOutcome:
        self.rec.event("listening", address=self.listener.address)  # before any admission can say "connected"
        self.admission.start()
        try:
            self._await_active(0, self.opts.connect_timeout)
            return self._run()
        finally:
            self.boundaries.refuse_open(self._k)  # admins waiting for a far-off step get their answer now
            for ch in list(self.roster.admins):
                ch.close()  # wakes the admin threads so that admission can join them
            for peer in list(self.roster.peers.values()):
                peer.channel.close()
            self.observers.close()
            self.admission.stop()

    def _await_active(self, k: int, timeout: float) -> None:
        """Block (deadline) until an active controller is there, applying arrivals."""
        deadline = time.monotonic() + timeout
        wanted = set(self.opts.wait_for) if k == 0 else set()
        while self.roster.active is None or not wanted <= set(self.roster.peers):
            if self.stop_reason is not None:
                self._stop(k)
            self.roster.arrived.clear()  # before draining: a later arrival sets it again
            self.boundaries.apply(k)
            if self.roster.active is not None and wanted <= set(self.roster.peers):
                return
            if self.peer_alive is not None and (why := self.peer_alive()):
                raise RunFailed(f"no controller connected: {why}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise RunFailed(f"no controller connected to {self.listener.address} within "
                                f"{timeout:g} s; {how_to_connect(self.listener.address)}")
            self.roster.arrived.wait(min(0.05, left))

    def _run(self) -> RunOutcome:
        plant, rec, roster, shadows, boundaries = self.plant, self.rec, self.roster, self._shadows, self.boundaries
        n, deadline = self.opts.n_steps, self.opts.step_deadline
        times = array("d")
        hist = self._history
        every = max(1, min(n // 200, 2000)) if n else 1
        clock = time.perf_counter
        pacer = Pacer(self.opts.dt, self.opts.realtime, clock, time.sleep) if self.opts.realtime else None
        wall0 = clock()
        y = plant.reset()
        k = 0
        t_got = None  # when the last CONTROL came: the plant's own gap to the next STATE is on us
        warm = None  # the active peer that has answered at least once
        while k < n:
            self._k = k
            if self.stop_reason is not None:
                self._stop(k)
            if roster.inbox or (boundaries.pending and boundaries.swap_due(k)):
                boundaries.apply(k)
            if pacer is not None and pacer.overran(pacer.wait(k)):
                self._overrun(k, pacer)
            t_start = clock()
            active = roster.active
            try:
                active.channel.send_state(k, y)
                if shadows.feeds:
                    for peer, why in shadows.feed(k, y):
                        self._drop(peer, k, why)
                # A controller's first answer may include its gain design (python-control, a
                # Riccati sweep): it gets the start deadline, every later step the step deadline.
                u = active.channel.recv_step(deadline if active is warm else self._first_deadline(),
                                             CONTROL, step=k).values
                t_got = clock()
                if warm is None and pacer is not None:
                    pacer.anchor(k + 1)  # the schedule starts after the run's first answer
                warm = active
                active.proven = True
            except (E.TransportError, E.RemoteProtocolError) as e:
                if self._unproven_gone(active, k, e):
                    continue  # a raw peer that never answered (a probe, a squatter): step k waits for the next
                quiet = t_start - t_got if active is warm and t_got is not None else 0.0  # its wait, not a newcomer's
                u = self._lost(active, k, y, e, times, quiet)
                if u is None:
                    continue  # a new controller takes step k again (hold)
                for peer, why in shadows.feed(k, y):  # fallback: shadows still get step k (once)
                    self._drop(peer, k, why)
            rec.step(k, y, u)
            hist.append((k, y))
            for feed in self.observers.feeds:  # copies to watchers (serving/observers.py), usually none
                feed.put(k, y, u, roster.active.name)
            try:
                y = plant.step(u)
            except Exception as e:  # the plant itself failed (e.g. a non-finite state)
                self._plant_failed(k, e)
            times.append(clock() - t_start)
            if self.progress is not None and k % every == 0:
                self.progress(k)
            k += 1
        wall = clock() - wall0
        self._timeline.close(n - 1)
        self._say_bye(n, wall)
        if self.progress is not None:
            self.progress(n)
        return RunOutcome(steps=n, wall_s=wall, controllers=self._timeline.segments, step_times=times,
                          realtime=pacer.report() if pacer else None)

    def _overrun(self, k: int, pacer: Pacer) -> None:
        """A paced step started a period or more late: the first is an event; abort stops there."""
        late_ms, period_ms = pacer.lateness[-1] * 1e3, pacer.period * 1e3
        if pacer.overruns == 1:
            self.rec.event("realtime_overrun", step=k, late_ms=round(late_ms, 3), period_ms=period_ms,
                           policy=self.opts.overrun)
        if self.opts.overrun == "abort":
            raise RunFailed(f"real time lost at step {k}: it started {late_ms:.2f} ms late, the period is "
                            f"{period_ms:g} ms (realtime factor {pacer.factor:g}); run.overrun = \"warn\" goes on, "
                            "a smaller factor leaves each step more time", step=k)

    def _unproven_gone(self, peer: Peer, k: int, error) -> bool:
        """raw+tcp: a peer that closed or was displaced before it ever answered was not the
        controller (a port probe, a silent squatter): drop it and wait for the next one, with the
        start deadline, instead of ending the run over it."""
        if peer.proven or not self.anonymous or isinstance(error, E.RemoteProtocolError):
            return False
        if not peer.displaced and isinstance(error, E.PeerTimeout):
            return False  # it held the place for the whole start deadline and nobody came
        self.rec.event("controller_unproven", name=peer.name, peer=peer.channel.peer, step=k,
                       error=str(error), displaced=peer.displaced)
        self.roster.drop(peer)
        peer.channel.close()
        self._timeline.forget_unstarted(peer.name, k)  # it never controlled a step
        if not peer.displaced:
            self.roster.open_vacancy(k)
        self._await_active(k, self._first_deadline())
        return True

    def _first_deadline(self) -> float:
        return max(self.opts.step_deadline, self.opts.start_deadline)

    # --- shadows (shadows.py: each answers on its own thread) -------------------------------

    def _drop(self, peer: Peer, k: int, error: E.PantocosimError) -> None:
        fields = self._shadows.take(peer) or {}
        self.rec.event("controller_dropped", name=peer.name, step=k, error=str(error), **fields)
        self.roster.drop(peer)
        peer.channel.give_up(error)  # ERROR only for a protocol error, and then its thread is gone

    # --- losing the active controller ---------------------------------------------------------

    def _lost(self, peer: Peer, k: int, y, error, times, quiet: float = 0.0):
        """The active controller is gone or broke the protocol: record it, tell it, then apply
        the loss policy. Returns the u for step k (fallback), None to redo step k (hold).
        `quiet`: the plant's own time from the last CONTROL to STATE k; longer than the step
        deadline (which the controller waits for each STATE), and the plant side is to blame."""
        detail = error.message
        if isinstance(error, E.PeerTimeout) and times:
            p99 = sorted(times)[int(0.99 * (len(times) - 1))]
            detail += f" (deadline {self.opts.step_deadline:g} s; p99 step time so far {p99 * 1e6:.0f} µs)"
        blame = "plant" if quiet > self.opts.step_deadline else "controller"
        self.rec.event("controller_lost", peer=peer.channel.peer, name=peer.name, step=k, error=detail,
                       error_code=error.code, error_type=type(error).__name__, policy=self.opts.on_controller_loss,
                       blame=blame, plant_quiet_s=round(quiet, 6))
        if blame == "plant":
            detail = (f"the plant side stalled: {quiet:.3g} s passed between CONTROL {k - 1} and STATE {k} (a slow "
                      f"plant step, the recording, or an overloaded machine), longer than the step deadline of "
                      f"{self.opts.step_deadline:g} s that controller {peer.name!r} waits for each STATE, so it gave "
                      f"up [{error.code}: {error.message}]. This is not the controller's fault: find what held the "
                      "plant, or raise run.step_deadline")
        self.roster.drop(peer)
        peer.channel.give_up(error)
        self._timeline.close(k - 1)
        policy = self.opts.on_controller_loss
        if policy == "fallback" and self.fallback is not None:
            return self._fall_back(peer, k, y)
        if policy == "hold":
            return self._hold(peer, k, detail)
        if blame == "plant":
            raise RunFailed(f"run stopped at step {k}: {detail}", step=k) from None
        lost = RunFailed(f"controller {peer.name!r} lost at step {k} [{error.code}]: {detail} "
                         f"({peer.channel.peer})", step=k)
        lost.peer_said = isinstance(error, E.PeerError)
        raise lost from None

    def _fall_back(self, lost: Peer, k: int, y):
        from plant_server.serving.fallback import InProcessPeer
        peer = InProcessPeer(self.fallback, self.welcome(active=True, start_step=k), k)
        self.roster.take_active(peer)
        self._timeline.open(peer.name, k)
        self.rec.event("fallback", lost=lost.name, to=peer.name, step=k)
        return peer.answer(k, y)

    def _hold(self, lost: Peer, k: int, detail: str):
        self.roster.open_vacancy(k)  # before the event: whoever it wakes finds the vacancy open
        self.rec.event("hold", lost=lost.name, step=k, timeout_s=self.opts.hold_timeout)
        if self.on_hold is not None:
            self.on_hold(lost.name, k)
        t0 = time.monotonic()
        try:
            self._await_active(k, self.opts.hold_timeout)
        except RunFailed as e:  # what ended the wait: the timeout, or the process it waited for
            raise RunFailed(f"controller {lost.name!r} lost at step {k} ({detail}); held "
                            f"{time.monotonic() - t0:.1f} s (run.hold_timeout = {self.opts.hold_timeout:g} s) "
                            f"and no controller came back: {e.message}", step=k) from None
        self.rec.event("resume", name=self.roster.active.name, step=k)
        return None

    def _stop(self, k: int):
        """Told to stop: every row before step k is recorded; tell the controllers and end."""
        why = f"stopped by {self.stop_reason} before step {k}"
        self.rec.event("interrupted", signal=self.stop_reason, step=k)
        self._timeline.close(k - 1)
        for peer in list(self.roster.peers.values()):
            try:
                peer.channel.send(Bye("stopped", {"steps": k, "reason": why}))
            except E.PantocosimError:
                pass
        raise RunStopped(why, reason=self.stop_reason, step=k)

    def _plant_failed(self, k: int, e: Exception):
        why = e.message if isinstance(e, E.PantocosimError) else f"{type(e).__name__}: {e}"
        self.rec.event("plant_failed", step=k, error=why)
        for peer in list(self.roster.peers.values()):
            peer.channel.fail(E.LocalProtocolError(f"the plant failed at step {k}: {why}"))
        raise RunFailed(f"the plant failed at step {k}: {why}", step=k) from e

    def _say_bye(self, n: int, wall: float) -> None:
        self.observers.finish(Bye("finished", {"steps": n, "wall_s": wall}))
        for peer in self._shadows.finish(max(n - 1, 0)):
            self.roster.drop(peer)
            peer.channel.close()
        for peer in list(self.roster.peers.values()):
            try:
                peer.channel.send(Bye("finished", {"steps": n, "wall_s": wall}))
            except E.PantocosimError as e:  # the run is complete; a peer gone at BYE is only noted
                self.rec.event("bye_failed", peer=peer.channel.peer, error=str(e))
            peer.channel.close()


def how_to_connect(address: str) -> str:
    """What a user types to give a waiting plant its controller: a raw+tcp:// plant takes
    Simulink's TCP/IP blocks (bare numbers), never a controller-client (the protocol)."""
    if address.startswith("raw+tcp://"):
        return (f"connect the Simulink model's TCP/IP blocks to {address.removeprefix('raw+tcp://')} "
                f"(`plant-server describe SCENARIO --endpoint {address}` lists their settings; "
                "examples/simulink_like_client.py plays that side)")
    return f"start one with 'controller-client NAME --endpoint {address}'"
