"""What a run is given (ServeOptions, scheduled swaps, a RunRecorder) and what it gives back
(RunOutcome, RunFailed): the serving loop's contract with the run builder (plant_run.py)."""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from typing import Any, Protocol, Sequence, runtime_checkable

from protocol import errors as E
from protocol.channel import Tap
from protocol.framing import DEFAULT_MAX_FRAME

# ACTIVATE's history by default: the last 2 s of rows. A controller with a running state starts
# from it where it would be had it run all along; pd's running mean (1 s) needs about a span
# of rows (the head rises and falls with the stiffness over every span): 2 s is one span at
# 117 km/h and more. A row costs 9 bytes per value (msgpack float 64).
SWAP_HISTORY_S = 2.0


def history_rows(asked: int | None, dt: float, n_measurements: int) -> int:
    """The rows ACTIVATE carries: `asked` (run.swap_history), else SWAP_HISTORY_S of steps (at
    least 10); never more than fill half a default frame (a client's limit: 1 MiB)."""
    rows = asked if asked is not None else max(10, round(SWAP_HISTORY_S / dt))
    fits = (DEFAULT_MAX_FRAME // 2) // (9 * (n_measurements + 1) + 3)
    return max(1, min(rows, fits))


@dataclass(frozen=True)
class ScheduledSwap:
    step: int
    to: str
    group: str | None = None  # the channel group whose controller it swaps (None: a run of one lane)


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
    swaps: tuple[ScheduledSwap, ...] = ()
    history: int | None = None        # rows sent with ACTIVATE (bumpless transfer); None: history_rows
    on_controller_loss: str = "abort"  # abort | hold | fallback
    hold_timeout: float = 60.0
    wait_for: tuple = ()              # controllers started with the run, all there before step 0: names,
                                      # or (group, name) pairs in a run with one controller per group
    per_group: bool = False           # a grouped plant: one controller per channel group (HELLO group)
    group_params: dict[str, dict] = field(default_factory=dict)  # per group: its [controllers.GROUP.params]
    start_deadline: float = 60.0      # s for the first CONTROL of a newly active controller (gain design)
    shadow_lag: int = 1000            # steps a shadow may fall behind before it is dropped
    controller_token: bytes | None = None  # what controllers must prove instead of `token` (run's secret)
    realtime: float | None = None     # pace step k to t0 + k*dt/realtime of wall time (pacing.py)
    overrun: str = "warn"             # a paced step that lost its slot: warn (event, counted) | abort


class RunFailed(E.PantocosimError):
    """The run could not finish (controller lost, protocol violation, plant failure)."""

    code = "run-failed"
    peer_said: bool = False  # the message carries the lost controller's own words (its ERROR)

    def _render(self) -> str:  # the message already names the controller and the step
        return self.message


class RunStopped(RunFailed):
    """The run was told to stop (a signal: Ctrl-C, SIGTERM, SIGHUP) and stopped at a step boundary."""

    code = "stopped"

    def __init__(self, message: str, *, reason: str, step: int | None = None):
        super().__init__(message, step=step)
        self.reason = reason


@dataclass
class RunOutcome:
    steps: int
    wall_s: float
    controllers: list[dict]
    step_times: array  # wall seconds per step, round trip + plant
    realtime: dict | None = None  # pacing.Pacer.report() of a paced run


@runtime_checkable
class RunRecorder(Protocol):
    """Where the serving loop puts what happens (plant_server/results/recorder.py's Recorder
    writes it to the results folder). The loop calls these from its own thread, except
    `event`, `shadow` and `tap_for`'s taps, which other threads call too: those must be
    thread-safe. None of them may block a step for long (the step deadline runs).

    `step(k, y, u)`: the row of step k: the measurements y the plant sent and the control u
    it applied; once per step, k increasing from 0, never twice (a held step is recorded
    when it is finally answered).
    `active_controller(name)`: from the next row on, controller `name` answers.
    `shadow(k, name, u)`: shadow controller `name`'s answer to step k (recorded, not applied),
    called from that shadow's own thread (serving/shadows.py): thread-safe too.
    `event(kind, **fields)`: one event (connected, swap, controller_lost, hold, ...), in order
    with the rows (every row before it is recorded first); fields are JSON-able.
    `tap_for(conn)`: a Tap that records every payload of connection `conn` both ways (the
    wire recording), or None to record none.
    """

    def step(self, k: int, y: Sequence[float], u: Sequence[float]) -> None: ...

    def active_controller(self, name: str) -> None: ...

    def shadow(self, k: int, name: str, u: Sequence[float]) -> None: ...

    def event(self, kind: str, **fields: Any) -> None: ...

    def tap_for(self, conn: str) -> Tap | None: ...
