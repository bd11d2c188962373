"""Shared pieces of the transport tests: one endpoint per transport kind, a tiny plant,
a deadline on a call expected to raise (raises_within), and a child process that holds one end of a connection (run as a script).

    python tests/protocol/transports/transport_kit.py connect ENDPOINT   # send b"ready", then wait
    python tests/protocol/transports/transport_kit.py listen KIND        # print address, accept, send b"ready", wait
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
KIT = Path(__file__).resolve()  # this file, as a controller spec: f"{KIT}:SlowGain"


def spawn(spec: str, address: str, name: str) -> subprocess.Popen:
    """A controller-client process for `spec`, connecting to `address` as `name`."""
    return subprocess.Popen([sys.executable, "-m", "controller_client", spec, "--endpoint", address,
                             "--name", name, "--quiet", "--connect-timeout", "20"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)


def raises_within(exc, seconds: float, fn, *args):
    """`fn(*args)` raises `exc` within `seconds` (a deadline: a call that blocks for good fails
    the test instead of hanging it). Returns (the error, seconds it took)."""
    box: dict = {}

    def call():
        t0 = time.monotonic()
        try:
            fn(*args)
        except BaseException as e:  # noqa: BLE001 - checked below, in the test's thread
            box["e"] = e
        box["took"] = time.monotonic() - t0
    t = threading.Thread(target=call, daemon=True)
    t.start()
    t.join(seconds)
    assert "took" in box, f"{getattr(fn, '__name__', fn)} still blocked after {seconds} s (expected {exc.__name__})"
    assert isinstance(box.get("e"), exc), f"expected {exc.__name__}, got {box.get('e')!r}"
    return box["e"], box["took"]


KINDS = ("memory", "tcp", "zenoh")
PROCESS_KINDS = ("tcp", "zenoh")  # transports that cross a process boundary
RUN_KINDS = KINDS + ("inline",)  # what a whole run may use (inline: no Connection of its own to test alone)


def endpoint(kind: str) -> str:
    return {"memory": f"memory://conformance-{uuid.uuid4().hex[:8]}", "tcp": "tcp://127.0.0.1:0",
            "zenoh": "zenoh://127.0.0.1:0"}[kind]


class TinyPlant:
    """x' = -x + u, Euler: the smallest plant with a measurement and a control."""

    dt = 0.001
    measurements = (("x", "m"), ("u_seen", "N"))
    controls = (("force", "N", -10.0, 10.0),)

    def reset(self):
        self.x = 1.0
        return [self.x, 0.0]

    def step(self, u):
        self.x += self.dt * (-self.x + u[0])
        return [self.x, u[0]]

    def describe(self):
        return {"model": "tiny"}


class Gain:
    """u = -2 x, a deterministic controller for TinyPlant."""

    def reset(self, welcome):
        self.ix = welcome.measurement_index("x")

    def __call__(self, k, y):
        return [-2.0 * y[self.ix]]


class SlowGain(Gain):
    """Gain, 1 ms per step: a run that lasts long enough to be killed in the middle."""

    def __call__(self, k, y):
        time.sleep(0.001)
        return super().__call__(k, y)


def child(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.Popen([sys.executable, __file__, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=ROOT)


def _main(argv: list[str]) -> int:
    from protocol.transports import connect, listen
    if argv[0] == "connect":
        conn = connect(argv[1], 10.0)
        conn.send(b"ready")
    else:
        lst = listen(endpoint(argv[1]))
        print(lst.address, flush=True)
        conn = lst.accept(10.0)
        conn.send(b"ready")
    time.sleep(60)  # the test kills us
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
