"""The lockstep serving loop: admit controllers, then for every step send STATE to the
active controller, wait (with a deadline) for its CONTROL, record, and advance the plant.
The loop only moves messages; physics lives in the plant, files in the recorder.
"""
from __future__ import annotations

import threading
import time
import uuid
from array import array
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

from protocol import errors as E
from protocol.messages import (
    PROTOCOL, Bye, ControlSignal, Hello, MsgType, Reject, Signal, Welcome,
)

from .admission import Admission, Admitted

CONTROL = int(MsgType.CONTROL)


@dataclass(frozen=True)
class ServeOptions:
    n_steps: int
    dt: float
    t0: float = 0.0
    step_deadline: float = 5.0
    handshake_timeout: float = 10.0
    connect_timeout: float = 30.0
    token: bytes | None = None
    server_name: str = "pantocosim plant"
    scenario_hash: str = ""
    controller_params: dict[str, Any] = field(default_factory=dict)
    transport: str = "tcp"


class RunFailed(E.PantocosimError):
    """The run could not finish (controller lost, protocol violation, plant failure)."""

    code = "run-failed"

    def _render(self) -> str:  # the message already names the controller and the step
        return self.message


@dataclass
class RunOutcome:
    steps: int
    wall_s: float
    controllers: list[dict]
    step_times: array  # wall seconds per step, round trip + plant


class PlantServer:
    """Serves one plant over one listener. `progress(k)` is called now and then."""

    def __init__(self, plant, listener, options: ServeOptions, recorder,
                 progress: Callable[[int], None] | None = None):
        self.plant = plant
        self.listener = listener
        self.opts = options
        self.rec = recorder
        self.progress = progress
        self.session = uuid.uuid4().hex[:12]
        self.measurements = tuple(Signal(n, u) for n, u in plant.measurements)
        self.controls = tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls)
        self.model = plant.describe()
        self._lock = threading.Lock()
        self._arrivals: deque[Admitted] = deque()
        self._arrived = threading.Event()
        self._active_claimed = False
        self.peer_alive: Callable[[], str | None] | None = None  # says why a spawned controller died
        self.admission = Admission(
            listener, server_name=options.server_name, token=options.token,
            handshake_timeout=options.handshake_timeout, make_welcome=self._welcome_for,
            on_admit=self._admit, on_event=self.rec.event, on_lost=self._welcome_lost)

    # --- admission (runs on handshake threads) -----------------------------------------

    def _welcome_for(self, hello: Hello) -> Welcome | Reject:
        if hello.role != "controller":
            return Reject("role", f"role {hello.role!r} is not served by this plant yet; connect as a controller")
        with self._lock:
            if self._active_claimed:
                return Reject("busy", "this plant already has its active controller")
            self._active_claimed = True
        return Welcome(
            session=self.session, dt=self.opts.dt, t0=self.opts.t0, n_steps=self.opts.n_steps,
            measurements=self.measurements, controls=self.controls, model=self.model,
            scenario_hash=self.opts.scenario_hash, active=True, start_step=0,
            step_deadline=self.opts.step_deadline, params=dict(self.opts.controller_params))

    def _welcome_lost(self, hello: Hello) -> None:
        with self._lock:
            self._active_claimed = False

    def _admit(self, a: Admitted) -> None:
        self._arrivals.append(a)
        self._arrived.set()

    # --- the run -------------------------------------------------------------------------

    def serve(self) -> RunOutcome:
        self.admission.start()
        try:
            active = self._wait_for_controller()
            return self._run(active)
        finally:
            self.admission.stop()
            for a in self._arrivals:
                a.channel.close()

    def _wait_for_controller(self) -> Admitted:
        self.rec.event("listening", address=self.listener.address, protocol=PROTOCOL)
        deadline = time.monotonic() + self.opts.connect_timeout
        while not self._arrived.wait(min(0.05, max(0.0, deadline - time.monotonic()))):
            if self.peer_alive is not None and (why := self.peer_alive()):
                raise RunFailed(f"no controller connected: {why}")
            if time.monotonic() < deadline:
                continue
            raise RunFailed(f"no controller connected to {self.listener.address} within "
                            f"{self.opts.connect_timeout:g} s; start one with "
                            f"'controller-client NAME --endpoint {self.listener.address}'")
        return self._arrivals.popleft()

    def _run(self, active: Admitted) -> RunOutcome:
        plant, rec, ch = self.plant, self.rec, active.channel
        n, deadline = self.opts.n_steps, self.opts.step_deadline
        name = active.hello.name
        times = array("d")
        every = max(1, min(n // 200, 2000)) if n else 1
        clock = time.perf_counter
        wall0 = clock()
        k = 0
        try:
            y = plant.reset()
            for k in range(n):
                t_start = clock()
                ch.send_state(k, y)
                got = ch.recv_step(deadline, CONTROL, step=k)
                if type(got) is not tuple:  # the table allows nothing else here
                    raise E.UnexpectedMessage(f"{got.type.name} instead of CONTROL", peer=ch.peer, step=k)
                u = got[1]
                rec.step(k, y, u)
                y = plant.step(u)
                times.append(clock() - t_start)
                if self.progress is not None and k % every == 0:
                    self.progress(k)
        except E.PeerTimeout as e:
            self._lose(ch, name, k, e, times, timeout=True)
        except (E.TransportError, E.RemoteProtocolError) as e:
            self._lose(ch, name, k, e, times)
        except Exception as e:  # the plant itself failed (e.g. a non-finite state): say so, both ways
            why = e.message if isinstance(e, E.PantocosimError) else f"{type(e).__name__}: {e}"
            self.rec.event("plant_failed", step=k, error=why)
            ch.fail(E.LocalProtocolError(f"the plant failed at step {k}: {why}"))
            raise RunFailed(f"the plant failed at step {k}: {why}", step=k) from e
        wall = clock() - wall0
        timeline = [{"name": name, "from_step": 0, "to_step": n - 1}]
        try:
            ch.send(Bye("finished", {"steps": n, "wall_s": wall}))
        except E.PantocosimError as e:  # the run is complete; a controller gone at BYE is only noted
            rec.event("bye_failed", peer=ch.peer, error=str(e))
        ch.close()
        if self.progress is not None:
            self.progress(n)
        return RunOutcome(steps=n, wall_s=wall, controllers=timeline, step_times=times)

    def _lose(self, ch, name, k, error, times, *, timeout=False):
        """The active controller is gone or broke the protocol: record it, tell it, abort."""
        detail = error.message
        if timeout and times:
            p99 = sorted(times)[int(0.99 * (len(times) - 1))]
            detail += f" (deadline {self.opts.step_deadline:g} s; p99 step time so far {p99 * 1e6:.0f} µs)"
        self.rec.event("controller_lost", peer=ch.peer, name=name, step=k, error=detail,
                       error_code=error.code, error_type=type(error).__name__)
        if isinstance(error, E.RemoteProtocolError):
            ch.fail(error)
        else:
            ch.close()
        raise RunFailed(f"controller {name!r} lost at step {k} [{error.code}]: {detail} ({ch.peer})",
                        step=k) from None
