"""An in-process controller standing in for a lost one (on_controller_loss = "fallback").

It looks like a connected peer to the serving loop: its `channel` takes STATE and
answers CONTROL by calling the controller directly, so the loop has no special case.
The controller is any object with the controller contract (controller_client/controller.py:
reset(welcome), __call__(k, y) -> u); its answers obey the same vector rule as a remote one's.
Nothing stands behind the fallback: when it fails (an exception, a NaN) the run fails, as a
RunFailed like any other loss, so that the summary is written.
"""
from __future__ import annotations

from protocol.messages import PROTOCOL, Hello, Step, Welcome
from protocol.vectors import fits

from plant_server.serving.options import RunFailed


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
        try:
            u = [float(v) for v in self.controller(k, y)]
        except Exception as e:  # its own bug: there is no one left to take over
            raise RunFailed(f"the fallback controller {self.name!r} failed at step {k}: "
                            f"{type(e).__name__}: {e}", step=k) from None
        if not fits(u, self.n_controls):
            raise RunFailed(f"the fallback controller {self.name!r} returned {u!r} for step {k}: it must "
                            f"return {self.n_controls} finite value(s)", step=k)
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
    proven = True  # it answers every step it is asked (serving/server.py trusts it like a Peer that did)
    displaced = False

    def __init__(self, controller, welcome: Welcome, k: int, name: str | None = None):
        self.name = name or f"fallback:{type(controller).__name__.lower()}"
        try:
            controller.reset(welcome)
        except Exception as e:
            raise RunFailed(f"the fallback controller {self.name!r} failed to start at step {k}: "
                            f"{type(e).__name__}: {e}", step=k) from None
        self.channel = _DirectChannel(controller, self.name, len(welcome.controls))
        self.hello = Hello(PROTOCOL, "controller", self.name)

    def answer(self, k: int, y) -> list[float]:
        self.channel.send_state(k, y)
        return self.channel.recv_step(0.0, 0).values
