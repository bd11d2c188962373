"""The lockstep serving loop: for every step send STATE to the active controller of every
lane (channel group, lane.py) and to shadows, then wait with a deadline for each CONTROL (so
the groups' controllers compute in parallel), assemble u, record, advance the plant. Between
steps it applies what arrived: new controllers, swap requests, scheduled swaps. It only moves
messages; physics lives in the plant, files in the recorder, membership in the rosters,
what a lost controller leads to in loss.py.
"""
from __future__ import annotations

import threading
import time
import uuid
from array import array
from typing import TYPE_CHECKING, Callable

from protocol import errors as E
from protocol.messages import (
    Bye, ControlSignal, Hello, MsgType, Reject, Signal, Welcome,
)
from protocol.transports.base import AnonymousPeers, Listener

from plant_server.serving.admin import serve_admin
from plant_server.serving.admission import Admission, Admitted
from plant_server.serving.groups import lane_for, lanes_of, plant_groups, roster_for_swap
from plant_server.serving.lane import Lane
from plant_server.serving.loss import LossPolicy
from plant_server.serving.observers import Observers
from plant_server.serving.options import RunFailed, RunOutcome, RunRecorder, RunStopped, ServeOptions
from plant_server.serving.pacing import Pacer
from plant_server.serving.roster import Peer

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
        self.session = uuid.uuid4().hex[:12]
        self.measurements = tuple(Signal(n, u) for n, u in plant.measurements)
        self.controls = tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls)
        self.model = plant.describe()
        self.peer_alive: Callable[[], str | None] | None = None  # says why a spawned controller died
        self.on_hold: Callable[..., None] | None = None  # run: may restart the lost one's process (name, k, group)
        self.stop_reason: str | None = None  # set (by a signal handler) to end the run at the next step boundary
        self.anonymous = isinstance(listener, AnonymousPeers) and listener.anonymous  # raw+tcp: no credentials
        self.observers = Observers(recorder.event)  # feeds: a tuple, replaced whole under its lock
        self._k = 0
        self.lanes: list[Lane] = lanes_of(plant, self.measurements, self.controls, self.model, options, recorder,
                                          lambda: self._k, self._active_changed, threading.Event())
        self.grouped = self.lanes[0].group is not None
        self.group_names = tuple(g.name for g in plant_groups(plant))
        self.active_label = ""  # the trace's controller column: `NAME`, or `lead=NAME;trail=NAME` by group
        first = self.lanes[0]  # a run of one lane: its parts under the names they always had
        self.roster, self._shadows, self._timeline, self.boundaries = (first.roster, first.shadows, first.timeline,
                                                                      first.boundaries)
        self._history = first.history
        for lane in self.lanes[1:]:
            lane.roster.admins = first.roster.admins  # one list: every admin is closed at the end
        self.admission = Admission(
            listener, server_name=options.server_name, token=options.token,
            handshake_timeout=options.handshake_timeout, make_welcome=self._welcome_for,
            on_admit=self._admit, on_event=recorder.event, on_lost=self._welcome_lost,
            tap_for=recorder.tap_for, controller_token=options.controller_token)
        # `fallback`: an in-process controller for on_controller_loss = "fallback" (serving/loss.py)
        self.loss = LossPolicy(options, self.lanes, recorder, anonymous=self.anonymous, fallback=fallback,
                               welcome=self.welcome, await_active=self._await_active,
                               others_wait=self._others_wait, on_hold=lambda: self.on_hold)

    @property
    def timeline(self) -> list[dict]:
        """Who was active from which step so far ([{name, from_step, to_step}], the last open;
        with `group` in a run of one controller per group, the groups' segments one after the other)."""
        return [dict(seg) for lane in self.lanes for seg in lane.timeline.segments]

    def _active_changed(self) -> None:
        """A lane's Timeline opened a segment: from the next row on, the column says so."""
        if self.grouped:
            self.active_label = ";".join(f"{lane.group}={lane.active_name}" for lane in self.lanes)
        else:
            self.active_label = self.lanes[0].active_name
        self.rec.active_controller(self.active_label)

    # --- admission (handshake threads) -------------------------------------------------

    def welcome(self, *, active: bool, start_step: int = 0, lane: Lane | None = None) -> Welcome:
        if lane is None or lane.group is None:  # admins and observers see the whole plant
            return Welcome(
                session=self.session, dt=self.opts.dt, t0=self.opts.t0, n_steps=self.opts.n_steps,
                measurements=self.measurements, controls=self.controls, model=self.model,
                scenario_hash=self.opts.scenario_hash, active=active, start_step=start_step,
                step_deadline=self.opts.step_deadline, params=dict(self.opts.controller_params))
        return Welcome(
            session=self.session, dt=self.opts.dt, t0=self.opts.t0, n_steps=self.opts.n_steps,
            measurements=lane.measurements, controls=lane.controls, model=lane.model,
            scenario_hash=self.opts.scenario_hash, active=active, start_step=start_step,
            step_deadline=self.opts.step_deadline, params=dict(self.opts.group_params.get(lane.group, {})),
            group=lane.group, hold_wait=self._others_wait())

    def _others_wait(self) -> float:
        """SPEC §8: what a group's controller adds to step_deadline while it waits for its next
        STATE: another group's controller may take its first-answer deadline (a swap), and, with
        hold, the plant may wait run.hold_timeout for another group's lost controller."""
        if len(self.lanes) < 2:
            return 0.0
        hold = self.opts.hold_timeout if self.opts.on_controller_loss == "hold" else 0.0
        return self.loss.first_deadline() + hold

    def _welcome_for(self, hello: Hello) -> Welcome | Reject:
        if hello.role == "observer":
            return self.observers.reserve(hello) or self.welcome(active=False)
        if hello.role == "admin":
            return self.welcome(active=False)
        if hello.role != "controller":
            return Reject("role", f"role {hello.role!r} is not served by this plant; "
                          "connect as a controller, an admin or an observer")
        lane = lane_for(hello, self.lanes, self.group_names)
        if isinstance(lane, Reject):
            return lane
        decision = lane.roster.decide(hello)
        if isinstance(decision, Reject) and self.anonymous:
            decision = self._displace(hello) or decision
        if isinstance(decision, Reject):
            return decision
        active, start = decision
        return self.welcome(active=active, start_step=start, lane=lane)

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
            serve_admin(a.channel, a.hello, lambda group: roster_for_swap(group, self.lanes, self.group_names),
                        self.roster.admins, self.rec, self.opts.step_deadline, lambda: self._k)
            return
        if a.hello.role == "observer":
            a.channel.tap = None  # its handshake is in the wire recording; copies of steps are not
            self.observers.add(a.channel, a.hello)
            return
        peer = Peer(a.hello.name, a.channel, a.hello, shadow=a.hello.shadow)
        lane = lane_for(a.hello, self.lanes, self.group_names)  # decided at its WELCOME: the same lane
        lane.roster.admit(peer, active=a.active)

    def _welcome_lost(self, hello: Hello) -> None:
        if hello.role == "observer":
            self.observers.release()
            return
        lane = lane_for(hello, self.lanes, self.group_names)
        if not isinstance(lane, Reject):
            lane.roster.welcome_lost(hello)

    # --- the run -------------------------------------------------------------------------

    def serve(self) -> RunOutcome:
        self.rec.event("listening", address=self.listener.address)  # before any admission can say "connected"
        self.admission.start()
        try:
            self._await_active(0, self.opts.connect_timeout, self.lanes)
            return self._run()
        finally:
            for lane in self.lanes:
                lane.boundaries.refuse_open(self._k)  # admins waiting for a far-off step get their answer now
            for ch in list(self.roster.admins):
                ch.close()  # wakes the admin threads so that admission can join them
            for lane in self.lanes:
                for peer in list(lane.roster.peers.values()):
                    peer.channel.close()
            self.observers.close()
            self.admission.stop()

    def _await_active(self, k: int, timeout: float, lanes: list[Lane]) -> None:
        """Block (deadline) until each of `lanes` has its active controller (at step 0 also every
        controller the run started), applying arrivals."""
        deadline = time.monotonic() + timeout
        arrived = self.lanes[0].roster.arrived  # shared by every lane's roster
        while not all(lane.ready() if k == 0 else lane.roster.active is not None for lane in lanes):
            if self.stop_reason is not None:
                self._stop(k)
            arrived.clear()  # before draining: a later arrival sets it again
            for lane in lanes:  # only those: another group may be in the middle of step k
                lane.boundaries.apply(k)
            if all(lane.ready() if k == 0 else lane.roster.active is not None for lane in lanes):
                return
            if self.peer_alive is not None and (why := self.peer_alive()):
                raise RunFailed(f"no controller connected: {why}")
            left = deadline - time.monotonic()
            if left <= 0:
                missing = [lane.group for lane in lanes if lane.roster.active is None and lane.group is not None]
                which = f" for group(s) {', '.join(missing)}" if missing else ""
                raise RunFailed(f"no controller{which} connected to {self.listener.address} within "
                                f"{timeout:g} s; {how_to_connect(self.listener.address, missing)}")
            arrived.wait(min(0.05, left))

    def _run(self) -> RunOutcome:
        plant, rec, lanes = self.plant, self.rec, self.lanes
        n, deadline = self.opts.n_steps, self.opts.step_deadline
        # One lane of every channel (a single pantograph): u is its controller's answer, and the
        # step is the loop's own few lines (the hot path). Several: every group's STATE first.
        one = lanes[0] if len(lanes) == 1 else None
        times = array("d")
        every = max(1, min(n // 200, 2000)) if n else 1
        clock = time.perf_counter
        pacer = Pacer(self.opts.dt, self.opts.realtime, clock, time.sleep) if self.opts.realtime else None
        wall0 = clock()
        y = plant.reset()
        k = 0
        while k < n:
            self._k = k
            if self.stop_reason is not None:
                self._stop(k)
            for lane in lanes:
                if lane.roster.inbox or (lane.boundaries.pending and lane.boundaries.swap_due(k)):
                    lane.boundaries.apply(k)
            if pacer is not None and pacer.overran(pacer.wait(k)):
                self._overrun(k, pacer)
            t_start = clock()
            if one is not None:
                active, shadows = one.roster.active, one.shadows
                try:
                    active.channel.send_state(k, y)
                    if shadows.feeds:
                        for peer, why in shadows.feed(k, y):
                            one.drop(peer, k, why)
                    # A controller's first answer may include its gain design (python-control, a
                    # Riccati sweep): it gets the start deadline, every later step the step deadline.
                    u = active.channel.recv_step(deadline if active is one.warm else self.loss.first_deadline(),
                                                 CONTROL, step=k).values
                    one.t_got = clock()
                    if one.warm is None and pacer is not None:
                        pacer.anchor(k + 1)  # the schedule starts after the run's first answer
                    one.warm = active
                    active.proven = True
                except (E.TransportError, E.RemoteProtocolError) as e:
                    if self.loss.unproven_gone(one, active, k, e):
                        continue  # a raw peer that never answered (a probe, a squatter): step k waits for the next
                    u = self.loss.recover(one, active, k, y, e, times, t_start)
                    if u is None:
                        continue  # a new controller takes step k again (hold)
                one.history.append((k, y))
            else:
                u = self._step_groups(k, y, t_start, times, pacer)
            rec.step(k, y, u)
            for feed in self.observers.feeds:  # copies to watchers (serving/observers.py), usually none
                feed.put(k, y, u, self.active_label)
            try:
                y = plant.step(u)
            except Exception as e:  # the plant itself failed (e.g. a non-finite state)
                self._plant_failed(k, e)
            times.append(clock() - t_start)
            if self.progress is not None and k % every == 0:
                self.progress(k)
            k += 1
        wall = clock() - wall0
        for lane in lanes:
            lane.timeline.close(n - 1)
        self._say_bye(n, wall)
        if self.progress is not None:
            self.progress(n)
        return RunOutcome(steps=n, wall_s=wall, controllers=self.timeline, step_times=times,
                          realtime=pacer.report() if pacer else None)

    def _answered(self, lane: Lane, active: Peer, k: int, pacer) -> None:
        lane.t_got = time.perf_counter()
        if lane.warm is None and pacer is not None and all(x.warm is not None or x is lane for x in self.lanes):
            pacer.anchor(k + 1)  # the schedule starts after the run's first answer
        lane.warm = active
        active.proven = True

    def _step_groups(self, k: int, y, t_start: float, times, pacer) -> list[float]:
        """Step k of a run with one controller per group: every group's STATE goes out first, so
        their controllers compute in parallel; then each CONTROL is collected (or what that group's
        loss policy gives), and u is assembled in plant order."""
        lanes = self.lanes
        sent, failed = [], []
        for lane in lanes:
            ys, active = lane.slice(y), lane.roster.active
            try:
                active.channel.send_state(k, ys)
                failed.append(None)
            except (E.TransportError, E.RemoteProtocolError) as e:
                failed.append(e)  # its loss is handled where its answer would be collected
            if lane.shadows.feeds:
                for peer, why in lane.shadows.feed(k, ys):
                    lane.drop(peer, k, why)
            sent.append(ys)
        u = [0.0] * len(self.controls)
        for lane, ys, error in zip(lanes, sent, failed):
            got = None
            while got is None:
                active = lane.roster.active
                try:
                    if error is not None:
                        raise error
                    got = active.channel.recv_step(self.opts.step_deadline if active is lane.warm
                                                   else self.loss.first_deadline(), CONTROL, step=k).values
                    self._answered(lane, active, k, pacer)
                except (E.TransportError, E.RemoteProtocolError) as e:
                    got = self.loss.recover(lane, active, k, ys, e, times, t_start)
                    error = None
                    if got is None:  # held: the newcomer gets STATE k, the others have answered it
                        try:
                            lane.roster.active.channel.send_state(k, ys)
                        except (E.TransportError, E.RemoteProtocolError) as e2:
                            error = e2
            for j, v in zip(lane.ctrl_index, got):
                u[j] = v
            lane.history.append((k, ys))
        return u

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

    def _peers(self) -> list[Peer]:
        return [peer for lane in self.lanes for peer in lane.roster.peers.values()]

    def _stop(self, k: int):
        """Told to stop: every row before step k is recorded; tell the controllers and end."""
        why = f"stopped by {self.stop_reason} before step {k}"
        self.rec.event("interrupted", signal=self.stop_reason, step=k)
        for lane in self.lanes:
            lane.timeline.close(k - 1)
        for peer in self._peers():
            try:
                peer.channel.send(Bye("stopped", {"steps": k, "reason": why}))
            except E.PantocosimError:
                pass
        raise RunStopped(why, reason=self.stop_reason, step=k)

    def _plant_failed(self, k: int, e: Exception):
        why = e.message if isinstance(e, E.PantocosimError) else f"{type(e).__name__}: {e}"
        self.rec.event("plant_failed", step=k, error=why)
        for peer in self._peers():
            peer.channel.fail(E.LocalProtocolError(f"the plant failed at step {k}: {why}"))
        raise RunFailed(f"the plant failed at step {k}: {why}", step=k) from e

    def _say_bye(self, n: int, wall: float) -> None:
        self.observers.finish(Bye("finished", {"steps": n, "wall_s": wall}))
        for lane in self.lanes:
            for peer in lane.shadows.finish(max(n - 1, 0)):
                lane.roster.drop(peer)
                peer.channel.close()
        for peer in self._peers():
            try:
                peer.channel.send(Bye("finished", {"steps": n, "wall_s": wall}))
            except E.PantocosimError as e:  # the run is complete; a peer gone at BYE is only noted
                self.rec.event("bye_failed", peer=peer.channel.peer, error=str(e))
            peer.channel.close()


def how_to_connect(address: str, groups: list | tuple = ()) -> str:
    """What a user types to give a waiting plant its controller: a raw+tcp:// plant takes
    Simulink's TCP/IP blocks (bare numbers), never a controller-client (the protocol)."""
    if address.startswith("raw+tcp://"):
        return (f"connect the Simulink model's TCP/IP blocks to {address.removeprefix('raw+tcp://')} "
                f"(`plant-server describe SCENARIO --endpoint {address}` lists their settings; "
                "examples/simulink_like_client.py plays that side)")
    if groups:
        return f"start one per group with 'controller-client NAME --endpoint {address} --group {groups[0]}'"
    return f"start one with 'controller-client NAME --endpoint {address}'"
