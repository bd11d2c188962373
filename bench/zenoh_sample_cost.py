"""The Zenoh transport's own cost per message: CPU µs of ZenohConnection.send() and recv()
(the seal and open with AES-GCM, the checks, the pieces logic) on stand-in publisher and
subscriber objects, so Zenoh itself is not in the figure. Thread CPU time, not the wall
clock: a loaded machine barely moves it. Run it from two checkouts to compare them.

    python bench/zenoh_sample_cost.py [--n 100000] [--repeat 3] [--size 185]

Numbers, not assertions: this is not a test.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.transports.zenoh.keys import Ephemeral  # noqa: E402
from protocol.transports.zenoh.link import ZenohConnection  # noqa: E402


class _Payload:
    def __init__(self, data: bytes):
        self._data = data

    def to_bytes(self) -> bytes:
        return self._data


class _Sample:
    attachment = None

    def __init__(self, data: bytes):
        self.payload = _Payload(data)


class _Pub:
    def __init__(self):
        self.sent: list[bytes] = []

    def put(self, data: bytes) -> None:
        self.sent.append(data)


class _Sub:
    def __init__(self):
        self.queue: list = []
        self.at = 0

    def try_recv(self):
        if self.at < len(self.queue):
            self.at += 1
            return self.queue[self.at - 1]
        return None


class _Token:
    def undeclare(self) -> None:
        pass


class _Z:
    """What ZenohConnection asks of a zenoh session, answered by the stand-ins."""

    def __init__(self):
        self.pub, self.sub = _Pub(), _Sub()

    def declare_subscriber(self, key, handler):
        return self.sub

    def declare_publisher(self, key, **kw):
        return self.pub

    def liveliness(self):
        return self

    def declare_token(self, key):
        return _Token()


class _Session:
    next_check = float("inf")

    def __init__(self):
        self.z = _Z()

    def track(self, conn) -> None:
        pass

    def poke(self, conn=None) -> None:
        pass


def _pair():
    a, b = Ephemeral(), Ephemeral()
    keys = a.keys(b.public, b"bench-token", "p", "cid", a.public, b.public)
    ends = []
    for in_key, out_key in (("p/cid/s2c", "p/cid/c2s"), ("p/cid/c2s", "p/cid/s2c")):
        s = _Session()
        c = ZenohConnection(s, in_key=in_key, out_key=out_key, token_key="p/cid/alive", peer="bench",
                            max_frame=1 << 20, owns_session=False)
        try:
            c.use_keys(keys, a.public, b.public)
        except TypeError:  # trees before the public-value arguments
            c.use_keys(keys)
        ends.append((c, s))
    return ends


def one(n: int, size: int) -> tuple[float, float]:
    (client, cs), (server, ss) = _pair()
    msg = b"s" * size
    t = time.thread_time()
    for _ in range(n):
        client.send(msg)
    send = (time.thread_time() - t) / n
    ss.z.sub.queue = [_Sample(x) for x in cs.z.pub.sent]
    t = time.thread_time()
    for _ in range(n):
        server.recv(5.0)
    recv = (time.thread_time() - t) / n
    return send * 1e6, recv * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", type=int, default=185, help="bytes per message (a STATE's size)")
    a = ap.parse_args()
    runs = [one(a.n, a.size) for _ in range(a.repeat)]
    send, recv = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
    print(f"{Path(__file__).resolve().parents[1].name}: send {send:.2f} µs, recv {recv:.2f} µs CPU per "
          f"{a.size}-byte message (median of {a.repeat} x {a.n:,}); per lockstep step (2 sends, 2 recvs) "
          f"{2 * (send + recv):.1f} µs")


if __name__ == "__main__":
    main()
