"""Plays the Simulink side of a raw+tcp:// run, the way Simulink's TCP/IP blocks do: bare
numbers, a fixed count per sample, no header, no step index. Standard library only.

    plant-server serve scenarios/pd.toml --endpoint raw+tcp://127.0.0.1:7448
    plant-server describe scenarios/pd.toml          # the block settings: counts, order, indices
    python examples/simulink_like_client.py --endpoint raw+tcp://127.0.0.1:7448 --n-y 16 --head 10 --frame 8

(scenarios/pd.toml: 16 measurements, z_head at index 10, vz_frame at 8, as `describe` lists them.)
The model inside is the PD of controller_client/controllers/pd.py, with the measurement
indices a Simulink Selector block would hold: u = -(kp (y[head] - y0[head]) + kd y[frame]),
saturated to [lo, hi]. It runs until the plant closes the connection (the end of the run).
With --first controller the model sends before it receives (a Send block first): its k-th
frame was computed from the measurements of sample k - 1.

Nothing on the wire says how many values a frame has, so a wrong --n-y would shift every value
silently or wait forever; this client checks what it can: the first frame must be exactly
--n-y values (no more bytes behind it, none missing), and every wait has a deadline (--timeout).
It exits 1 saying what arrived and what to set.
"""
from __future__ import annotations

import argparse
import socket
import struct
import sys
import time


def connect(host: str, port: int, timeout: float = 30.0) -> socket.socket:
    deadline = time.monotonic() + timeout
    while True:
        try:
            s = socket.create_connection((host, port), timeout=max(0.1, deadline - time.monotonic()))
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
            return s
        except (ConnectionRefusedError, socket.timeout):
            if time.monotonic() > deadline:
                raise SystemExit(f"simulink_like_client: nobody listens on {host}:{port}")
            time.sleep(0.05)


class WrongSize(Exception):
    """The plant's frames are not the size this client was told (--n-y, --dtype)."""


def read_exact(s: socket.socket, n: int, timeout: float, itemsize: int) -> bytes | None:
    """One frame of n bytes; None when the plant closed between frames (the end of the run)."""
    buf = bytearray()
    deadline = time.monotonic() + timeout
    while len(buf) < n:
        s.settimeout(max(0.0, deadline - time.monotonic()))
        try:
            chunk = s.recv(n - len(buf))
        except socket.timeout:
            if buf:
                raise WrongSize(f"{len(buf)} bytes ({len(buf) / itemsize:g} values) of a {n}-byte frame arrived, "
                                f"then nothing for {timeout:g} s: the plant's frame is shorter") from None
            raise TimeoutError(f"no frame from the plant for {timeout:g} s") from None
        if not chunk:
            if buf:
                raise WrongSize(f"the plant closed after {len(buf)} bytes ({len(buf) / itemsize:g} values) of "
                                f"a {n}-byte frame")
            return None  # the plant closed: the run is over
        buf += chunk
    return bytes(buf)


def more_behind(s: socket.socket, wait: float = 0.2) -> int:
    """Bytes already waiting after a whole frame. The plant sends one frame and then waits for
    the controls, so any byte here means its frames are longer than this client reads."""
    s.settimeout(wait)
    try:
        return len(s.recv(65536, socket.MSG_PEEK))
    except socket.timeout:
        return 0


class PD:
    def __init__(self, kp, kd, head, frame, lo, hi):
        self.kp, self.kd, self.head, self.frame, self.lo, self.hi = kp, kd, head, frame, lo, hi
        self.ref = None

    def __call__(self, y):
        z = y[self.head]
        if self.ref is None:
            self.ref = z
        u = -(self.kp * (z - self.ref) + self.kd * y[self.frame])
        return min(self.hi, max(self.lo, u))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--endpoint", required=True, help="raw+tcp://HOST:PORT")
    p.add_argument("--n-y", type=int, required=True, help="measurements per frame (plant-server describe)")
    p.add_argument("--n-u", type=int, default=1, help="controls per frame (the PD fills the first, zeros the rest)")
    p.add_argument("--byte-order", choices=("big", "little"), default="big")
    p.add_argument("--dtype", choices=("f64", "f32"), default="f64")
    p.add_argument("--connections", type=int, choices=(1, 2), default=1,
                   help="2: a Receive block on PORT (measurements) and a Send block on PORT + 1 (controls)")
    p.add_argument("--first", choices=("plant", "controller"), default="plant")
    p.add_argument("--head", type=int, required=True, help="index of z_head in the frame")
    p.add_argument("--frame", type=int, required=True, help="index of vz_frame in the frame")
    p.add_argument("--kp", type=float, default=2000.0)
    p.add_argument("--kd", type=float, default=100.0)
    p.add_argument("--lo", type=float, default=-2000.0)
    p.add_argument("--hi", type=float, default=2000.0)
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="seconds to wait for the plant (to connect, and for each frame); default 30")
    a = p.parse_args(argv)
    host, _, port = a.endpoint.removeprefix("raw+tcp://").rpartition(":")
    order, code = {"big": ">", "little": "<"}[a.byte_order], {"f64": "d", "f32": "f"}[a.dtype]
    y_fmt, u_fmt = struct.Struct(f"{order}{a.n_y}{code}"), struct.Struct(f"{order}{a.n_u}{code}")
    if not 0 <= a.head < a.n_y or not 0 <= a.frame < a.n_y:
        p.error(f"--head {a.head} and --frame {a.frame} must be indices into the {a.n_y} measurements (--n-y)")
    rx = connect(host.strip("[]"), int(port), a.timeout)
    tx = connect(host.strip("[]"), int(port) + 1, a.timeout) if a.connections == 2 else rx
    law = PD(a.kp, a.kd, a.head, a.frame, a.lo, a.hi)
    rest = [0.0] * (a.n_u - 1)
    u, samples = [0.0] * a.n_u, 0
    try:
        while True:
            if a.first == "controller":
                tx.sendall(u_fmt.pack(*u))
            data = read_exact(rx, y_fmt.size, a.timeout, y_fmt.size // a.n_y)
            if data is None:
                break
            if samples == 0 and (extra := more_behind(rx)):
                raise WrongSize(f"{extra} more bytes came after the first {y_fmt.size}-byte frame: "
                                "the plant's frame is longer")
            u = [law(y_fmt.unpack(data)), *rest]
            if a.first == "plant":
                tx.sendall(u_fmt.pack(*u))
            samples += 1
    except (BrokenPipeError, ConnectionResetError):
        pass  # the plant closed while we were sending: the run is over
    except WrongSize as e:
        print(f"simulink_like_client: {e}, not --n-y {a.n_y} values of {a.dtype} "
              f"({y_fmt.size} bytes); `plant-server describe SCENARIO` says how many values and which type",
              file=sys.stderr)
        return 1
    except TimeoutError as e:
        print(f"simulink_like_client: {e} (after {samples} samples); is the plant's run still going?",
              file=sys.stderr)
        return 1
    print(f"simulink_like_client: {samples} samples, the plant closed the connection", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
