"""Protocol v1 messages: one frozen dataclass per message type (see SPEC.md).

The per-step messages (State, Control) are the hot path and stay tiny; the handshake
messages carry maps so that they can grow optional fields without a version bump.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, NamedTuple

PROTOCOL = "pantocosim/1"
REVISION = 19  # the compatible additions this code knows (SPEC.md §11): one integer, announced in SERVER_HELLO

ROLES = ("controller", "admin", "observer")


class MsgType(IntEnum):
    SERVER_HELLO = 1
    HELLO = 2
    WELCOME = 3
    REJECT = 4
    STATE = 5
    CONTROL = 6
    SWAP = 7
    SWAP_RESULT = 8
    ACTIVATE = 9
    DEACTIVATE = 10
    BYE = 11
    ERROR = 12
    NOTICE = 13  # to an observer that asked for it (HELLO watch): steps dropped, who is active


@dataclass(frozen=True, slots=True)
class ServerHello:
    protocol: str
    server: str
    nonce: bytes
    revision: int | None = None  # None: a server that announces none (before revision 18)
    type = MsgType.SERVER_HELLO


@dataclass(frozen=True, slots=True)
class Hello:
    protocol: str
    role: str
    name: str
    auth: bytes | None = None
    standby: bool = False   # connect without taking over; wait to be activated
    shadow: bool = False    # while standby, receive every STATE and answer it (recorded only)
    takeover: bool = False  # become the active controller at the next step boundary
    watch: bool = False     # observer: also CONTROL copies and NOTICE; slow observers lose steps
    group: str | None = None  # controller: the channel group (pantograph) it answers; None: every channel
    type = MsgType.HELLO


@dataclass(frozen=True, slots=True)
class Signal:
    name: str
    unit: str


@dataclass(frozen=True, slots=True)
class ControlSignal:
    name: str
    unit: str
    lo: float
    hi: float


@dataclass(frozen=True, slots=True)
class Welcome:
    session: str
    dt: float
    t0: float
    n_steps: int
    measurements: tuple[Signal, ...]
    controls: tuple[ControlSignal, ...]
    model: dict[str, Any]
    scenario_hash: str
    active: bool
    start_step: int = 0
    step_deadline: float = 5.0
    params: dict[str, Any] = field(default_factory=dict)  # the controller's [controller.params]
    group: str | None = None     # the group this controller answers (its HELLO's); None: every channel
    hold_wait: float = 0.0       # s the next STATE may come late while another group's controller is held for
    type = MsgType.WELCOME

    def measurement_index(self, name: str) -> int:
        """Index of a measurement by name; a KeyError that lists what the plant offers."""
        for i, s in enumerate(self.measurements):
            if s.name == name:
                return i
        offered = ", ".join(s.name for s in self.measurements)
        raise KeyError(f"the plant has no measurement {name!r}; it offers: {offered}")


@dataclass(frozen=True, slots=True)
class Reject:
    code: str
    reason: str
    type = MsgType.REJECT


@dataclass(frozen=True, slots=True)
class State:
    k: int
    y: tuple[float, ...]
    type = MsgType.STATE


@dataclass(frozen=True, slots=True)
class Control:
    k: int
    u: tuple[float, ...]
    type = MsgType.CONTROL


@dataclass(frozen=True, slots=True)
class Swap:
    to: str
    at_step: int | None = None
    timeout: float | None = None  # s the admin waits: the server withdraws the swap after it
    group: str | None = None      # the channel group whose controller is swapped; None: the only one
    type = MsgType.SWAP


@dataclass(frozen=True, slots=True)
class SwapResult:
    ok: bool
    to: str
    requested_step: int | None
    effective_step: int | None
    reason: str = ""
    type = MsgType.SWAP_RESULT


@dataclass(frozen=True, slots=True)
class Activate:
    k: int
    history: tuple[tuple[float, ...], ...] = ()  # recent [k, y...] rows for a warm start
    type = MsgType.ACTIVATE


@dataclass(frozen=True, slots=True)
class Deactivate:
    k: int
    leave: bool = False
    type = MsgType.DEACTIVATE


@dataclass(frozen=True, slots=True)
class Bye:
    reason: str
    summary: dict[str, Any] = field(default_factory=dict)
    type = MsgType.BYE


@dataclass(frozen=True, slots=True)
class Error:
    code: str
    message: str
    type = MsgType.ERROR


@dataclass(frozen=True, slots=True)
class Notice:
    dropped: int               # steps not sent to this observer since the last NOTICE
    active: str | None = None  # the active controller from the next STATE on
    type = MsgType.NOTICE


Message = (ServerHello | Hello | Welcome | Reject | State | Control | Swap | SwapResult
           | Activate | Deactivate | Bye | Error | Notice)


class Step(NamedTuple):
    """One step as the receiving side of the lockstep gets it (Channel.recv_step): the step
    index and the values of the STATE (measurements y) or CONTROL (controls u) that opened or
    closed it, already checked against the session (right step, right length, all finite).

    A tuple, so it unpacks (`k, u = step`) and is built on the hot path without a Python-level
    __init__ (`Step._make((k, values))`)."""

    k: int
    values: list[float]
