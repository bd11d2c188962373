"""The protocol's own cost of one lockstep step, without a transport or a plant: the plant's
Channel sends STATE, the controller's Channel takes it (recv_step) and sends CONTROL, the
plant's takes that, over a connection that only hands payloads across (one thread, no
locks). What is left is codec + state machine + checks, both sides, per step.

    python bench/channel_step.py [--steps 50000] [--repeat 7] [--measurements 16]

Numbers, not assertions. Timed in CPU time of this thread (time.thread_time: time spent
descheduled by other jobs on a shared machine is not counted); best and median of --repeat.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.channel import Channel  # noqa: E402
from protocol.lockstep import Side  # noqa: E402
from protocol.messages import (PROTOCOL, ControlSignal, Hello, MsgType, ServerHello, Signal,  # noqa: E402
                               Welcome)

STATE, CONTROL = int(MsgType.STATE), int(MsgType.CONTROL)


class Hand:
    """One end of a connection that hands payloads to the other end's queue."""

    def __init__(self, inbox: deque, outbox: deque, peer: str):
        self._in, self._out, self.peer = inbox, outbox, peer

    def send(self, payload: bytes) -> None:
        self._out.append(payload)

    def recv(self, timeout: float) -> bytes:
        return self._in.popleft()

    def close(self) -> None:
        pass


def pair(n_meas: int, n_ctrl: int) -> tuple[Channel, Channel]:
    a, b = deque(), deque()
    plant, ctl = Channel(Hand(a, b, "controller"), Side.SERVER), Channel(Hand(b, a, "plant"), Side.CLIENT)
    welcome = Welcome("s", 0.001, 0.0, 10 ** 9, tuple(Signal(f"m{i}", "") for i in range(n_meas)),
                      tuple(ControlSignal(f"c{i}", "", -1.0, 1.0) for i in range(n_ctrl)), {}, "h", True)
    for m, tx, rx in ((ServerHello(PROTOCOL, "p", b"n"), plant, ctl), (Hello(PROTOCOL, "controller", "c"), ctl, plant),
                      (welcome, plant, ctl)):
        tx.send(m)
        rx.recv(0.0)
    return plant, ctl


def run(steps: int, n_meas: int) -> float:
    plant, ctl = pair(n_meas, 1)
    y, u = [0.5] * n_meas, [0.25]
    clock = time.thread_time
    t = clock()
    for k in range(steps):
        plant.send_state(k, y)
        got = ctl.recv_step(1.0, STATE)
        ctl.send_control(got[0], u)
        u = plant.recv_step(1.0, CONTROL)[1]
    return (clock() - t) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--measurements", type=int, default=16, help="STATE length (the quickstart plant: 16)")
    a = ap.parse_args()
    runs = sorted(run(a.steps, a.measurements) for _ in range(a.repeat))
    print(f"protocol cost per lockstep step (both sides, {a.measurements} measurements, 1 control): "
          f"best {runs[0] * 1e6:.2f} µs, median {runs[len(runs) // 2] * 1e6:.2f} µs of {a.repeat} x {a.steps} steps")


if __name__ == "__main__":
    main()
