"""The serving core in one process, on the memory transport: the transport tests' TinyPlant, a
recorder that keeps everything in lists, controllers that do what a test needs (crash, wait,
remember), and `Run`, which serves one run on this thread with every controller on its own
thread.

Real parts: the PlantServer, Roster, Admission and Channel of the product, the real client loop
(controller_client.client.run_controller) and the real memory transport; only the recorder and
the plant are small stand-ins written to their contracts (RunRecorder, Plant)."""
from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass, field

from controller_client.client import ClientResult, run_controller
from plant_server.serving.options import RunFailed, RunOutcome, ServeOptions
from plant_server.serving.server import PlantServer
from protocol.transports import listen
from tests.protocol.transports.transport_kit import TinyPlant  # x' = -x + u: a measurement, a control, nothing to compute

WAIT = 10.0  # s: the deadline of every wait in these tests (they take milliseconds)


class ListRecorder:
    """A RunRecorder that keeps rows, events and shadow answers in lists. `hooks[kind](fields)`
    runs when an event of that kind is recorded (on the thread that records it)."""

    def __init__(self):
        self.rows: list[tuple[int, list[float], list[float], str | None]] = []
        self.events: list[dict] = []
        self.shadows: list[tuple[int, str, list[float]]] = []
        self.hooks: dict = {}
        self._active: str | None = None
        self._lock = threading.Lock()

    def step(self, k, y, u):
        self.rows.append((k, list(y), list(u), self._active))

    def active_controller(self, name):
        self._active = name

    def shadow(self, k, name, u):
        self.shadows.append((k, name, list(u)))

    def event(self, kind, **fields):
        with self._lock:
            self.events.append({"event": kind, **fields})
        if kind in self.hooks:
            self.hooks[kind](fields)

    def tap_for(self, conn):
        return None

    def kinds(self) -> list[str]:
        return [e["event"] for e in self.events]

    def first(self, kind: str) -> dict:
        return next(e for e in self.events if e["event"] == kind)


class Gain:
    """u = -2 x: memoryless, so any hand-over between two of them leaves the trace unchanged.
    Remembers the steps it answered and its warm starts; `crash_at` raises in that step;
    `hold_at[k]()` runs before answering step k (a test's way to stop the loop there)."""

    def __init__(self, crash_at: int | None = None, hold_at: dict | None = None, bias: float = 0.0):
        self.crash_at, self.hold_at, self.bias = crash_at, hold_at or {}, bias
        self.steps: list[int] = []
        self.warm: list[tuple[int, tuple]] = []

    def reset(self, welcome):
        self.ix = welcome.measurement_index("x")

    def warm_start(self, k, history):
        self.warm.append((k, tuple(history)))

    def __call__(self, k, y):
        if k in self.hold_at:
            self.hold_at[k]()
        if k == self.crash_at:
            raise RuntimeError(f"crashed on purpose at step {k}")
        self.steps.append(k)
        return [-2.0 * y[self.ix] + self.bias]


def admin_asks_at(run: "Run", swap, box: dict):
    """A hook for a controller's step (Gain's hold_at): an admin asks for `swap` (a Swap, or the
    name of the controller to swap to; swap_result(box) is its SWAP_RESULT), and the step waits
    until the request is in the loop's inbox, so the loop answers it at the next step boundary
    (without the wait a loaded machine can end the run before the admin is in)."""
    from protocol.handshake import client_handshake
    from protocol.messages import Swap
    from protocol.transports import connect

    def admin():
        conn = connect(run.address, WAIT)
        ch, _ = client_handshake(conn, name="ops", role="admin", token=None, timeout=WAIT)
        ch.send(swap if isinstance(swap, Swap) else Swap(swap))
        box["result"] = ch.recv(WAIT)
        ch.close()

    def hook():
        box["admin"] = threading.Thread(target=admin, daemon=True)
        box["admin"].start()
        wait_until(lambda: run.server.roster.inbox, "the admin's request")
    return hook


def swap_result(box: dict):
    """The SWAP_RESULT admin_asks_at's admin got (its thread may still be reading it when the
    run returns: joined, within WAIT)."""
    assert "admin" in box, "the admin never asked (its step was not reached)"
    box["admin"].join(WAIT)
    assert "result" in box, f"the admin got no SWAP_RESULT within {WAIT} s"
    return box["result"]


def wait_until(cond, what: str, timeout: float = WAIT) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(0.001)


@dataclass
class Client:
    """One controller thread: run_controller's result, or the error it raised."""
    name: str
    controller: object
    thread: threading.Thread | None = None
    result: ClientResult | None = None
    error: BaseException | None = None


@dataclass
class Run:
    """One run served on the calling thread: `Run(...).serve()` -> RunOutcome or RunFailed."""
    n_steps: int = 200
    options: dict = field(default_factory=dict)
    plant: object = field(default_factory=TinyPlant)
    fallback: object = None

    def __post_init__(self):
        self.rec = ListRecorder()
        self.listener = listen(f"memory://core-{uuid.uuid4().hex[:8]}")
        opts = {"step_deadline": WAIT, "connect_timeout": WAIT, "handshake_timeout": WAIT, "hold_timeout": WAIT,
                "start_deadline": WAIT, **self.options}
        self.server = PlantServer(self.plant, self.listener, ServeOptions(n_steps=self.n_steps, dt=self.plant.dt,
                                                                          **opts), self.rec, fallback=self.fallback)
        self.clients: list[Client] = []

    @property
    def address(self) -> str:
        return self.listener.address

    def controller(self, name: str, controller=None, **kw) -> Client:
        """Start `controller` (a Gain by default) on its own thread, connecting as `name`."""
        c = Client(name, controller if controller is not None else Gain())

        def target():
            try:
                c.result = run_controller(c.controller, self.address, name=name, connect_timeout=WAIT, **kw)
            except BaseException as e:  # noqa: BLE001 - the test looks at it
                c.error = e
        c.thread = threading.Thread(target=target, name=f"test-controller-{name}", daemon=True)
        c.thread.start()
        self.clients.append(c)
        return c

    def serve(self) -> RunOutcome | RunFailed:
        try:
            return self.server.serve()
        except RunFailed as e:
            return e
        finally:
            self.listener.close()
            for c in self.clients:
                c.thread.join(WAIT)
                assert not c.thread.is_alive(), f"controller {c.name!r} still running after the run"

    def trace(self) -> list[tuple[int, list[float], list[float]]]:
        return [(k, y, u) for k, y, u, _ in self.rec.rows]


def uninterrupted(n_steps: int) -> list[tuple[int, list[float], list[float]]]:
    """The trace of one Gain answering every step: what any hand-over between Gains must give."""
    run = Run(n_steps)
    run.controller("ref")
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    return run.trace()
