"""An in-process controller standing in for a lost one (on_controller_loss = "fallback").

It looks like a connected peer to the serving loop: its `channel` takes STATE and
answers CONTROL by calling the controller directly, so the loop has no special case.
The controller is any object with the controller contract (controller_client/controller.py:
reset(welcome), __call__(k, y) -> u); its answers obey the same vector rule as a remote one's.
"""
from __future__ import annotations

from protocol.messages import PROTOCOL, Hello, Step, Welcome
from protocol.vectors import bad_answer, fits


class _DirectChannel:
    def __init__(self, controller, name: str, n_controls: int):
        self.controller = controller
        self.name = name
        self.peer = f"in-process fallback {name!r}"
        self.n_controls = n_controls
        self._pending = None

    def send_state(self, k: int, y) -> None:
        self._pending = (k, y)

    def recv_step(self, timeout: float, code: int, *, step=None) -> Step:
        k, y = self._pending
        u = [float(v) for v in self.controller(k, y)]
        if not fits(u, self.n_controls):
            raise bad_answer(self.name, u, k, self.n_controls)
        return Step(k, u)

    def send(self, message) -> None:  # BYE, DEACTIVATE: nothing to tell a function
        pass

    def give_up(self, error) -> None:
        pass

    def fail(self, error) -> None:
        pass

    def close(self) -> None:
        pass


class InProcessPeer:
    shadow = False

    def __init__(self, controller, welcome: Welcome, k: int, name: str | None = None):
        self.name = name or f"fallback:{type(controller).__name__.lower()}"
        controller.reset(welcome)
        self.channel = _DirectChannel(controller, self.name, len(welcome.controls))
        self.hello = Hello(PROTOCOL, "controller", self.name)

    def answer(self, k: int, y) -> list[float]:
        self.channel.send_state(k, y)
        return self.channel.recv_step(0.0, 0).values
