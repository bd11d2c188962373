"""What the client loop (client.py) asks of a controller: the Controller protocol, and the
optional WarmStart. Every shipped controller (controllers/) and a user's own class
('path/file.py:Class', examples/my_controller.py) is one; the plant's in-process fallback
(plant_server/serving/fallback.py) calls a controller the same way.
"""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

from protocol.messages import Welcome

__all__ = ["Controller", "WarmStart", "Closes", "ChecksPlant", "actuator_kind"]


@runtime_checkable
class Controller(Protocol):
    """A controller: built with its parameters as keyword arguments (the scenario's
    [controller.params], or --set KEY=VALUE), then driven by the client loop.

    `reset(welcome)` is called once, after the handshake and before any step. WELCOME is all
    a controller learns of the plant: measurement names and units (`welcome.measurements`,
    `welcome.measurement_index(name)`), the controls with their limits (`welcome.controls`),
    dt, t0, the number of steps, the plant's model description (`welcome.model`) and the
    scenario's parameters (`welcome.params`). A controller never imports plant code.

    `__call__(k, y)` answers the STATE of step k: `y` holds one float per measurement, in
    WELCOME's order; the answer is u, one finite float per control (a list, or any sequence of
    numbers). It is called once per step, k increasing, while the controller is active or a
    shadow; an answer of the wrong length or with a non-finite value ends the run (the
    client sends ERROR and raises LocalProtocolError). The step deadline
    (`welcome.step_deadline`) bounds the time an answer may take; only the first answer after
    becoming active may take the longer start deadline (e.g. a gain design).
    """

    def reset(self, welcome: Welcome) -> None: ...

    def __call__(self, k: int, y: Sequence[float]) -> Sequence[float]: ...


@runtime_checkable
class WarmStart(Protocol):
    """Optional, beside Controller: a controller with memory (filters, integrators, an
    observer) that takes over a running plant starts from the recent past (bumpless transfer).

    `warm_start(k, history)` is called when the controller becomes active at step k (ACTIVATE,
    after a swap or a takeover), before its first `__call__(k, y)`. `history` holds the last
    measurement rows the plant sent, oldest first, each `[j, y_j...]` (j as a float) for the
    steps j < k. A controller without the method simply starts from its reset state.
    """

    def warm_start(self, k: int, history: Sequence[Sequence[float]]) -> None: ...


@runtime_checkable
class Closes(Protocol):
    """Optional, beside Controller: a controller that holds something outside Python's reach (an
    FMU's instance and its extracted files, controllers/fmu.py). `close()` is called once when
    the run ends for it, however it ends (BYE, an error, the plant lost)."""

    def close(self) -> None: ...


@runtime_checkable
class ChecksPlant(Protocol):
    """Optional, beside Controller: a controller made for some plants only says so from the model
    description alone, before reset (pid-ideal: no actuator, or no stable default loop).

    `plant_problems(model)` gets WELCOME's `model` (the plant's describe()) and returns what
    about the plant it cannot control, each with the fix ([] = fine). The plant asks it before
    a run starts, for every controller the run would start (its own, standbys, shadows, swap
    targets: a class with the method is built for that); the client asks it on WELCOME, before
    reset, so that a controller connecting to a plant it cannot control says so at once (exit
    2), not at its swap."""

    def plant_problems(self, model: dict) -> list[str]: ...


def actuator_kind(model: dict) -> str | None:
    """The actuator of a model description: 'head', 'frame', 'air-spring', 'none' (None: not said)."""
    act = (model or {}).get("actuator")
    return act.get("kind") if isinstance(act, dict) else act if isinstance(act, str) else None
