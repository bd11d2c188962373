"""Raw Zenoh ping-pong (no framework): does answering *inside* the subscriber callback
(on Zenoh's rx thread) save a thread hand-off per message?

    python bench/zenoh_callback_pingpong.py [--n 20000] [--repeat 3] [--size 100] [--only MODE]

Modes (initiator = the plant's role, it listens; responder = the controller's, it connects):
  fifo          both sides block in a FIFO channel's recv() (what the transport does today)
  resp-cb       the responder answers from its subscriber callback; initiator FIFO recv()
  both-cb       both answer from callbacks (the initiator's sends the next ping); the main
                threads wait on an Event with a timeout
  poll          both sides spin on try_recv() with os.sched_yield() between tries (no futex
                wake for the Python thread; the CPU is never idle while waiting)
  tcp           plain TCP sockets, for reference
Callback modes run with indirect=False (on the rx thread) and indirect=True (Zenoh hands
the sample to a Python thread), each under the shipped ZENOH_RUNTIME (one thread) and the
notes' runtime (one rx worker); plus one row where the responder's zenoh thread keeps its
Python thread state, and three on Zenoh's default (queued) transport. Every configuration
is a fresh pair of processes pinned to one CPU; the table shows medians over the repeats.
Numbers, not assertions. Result (docs/zenoh.md): no callback variant beats fifo.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from protocol.transports.zenoh.config import (CONFIG_ENV, LOW_LATENCY_RUNTIME, NOTES_RUNTIME, free_port,
                                              zenoh_api, make_config)  # noqa: E402

RUNTIMES = {"shipped": LOW_LATENCY_RUNTIME, "notes": NOTES_RUNTIME}
WARMUP = 200


def pct(values, p):
    s = sorted(values)
    return s[min(len(s) - 1, int(p * (len(s) - 1)))]


def _pub(zs, key):
    z = zenoh_api()
    return zs.declare_publisher(key, express=True, congestion_control=z.CongestionControl.BLOCK)


def _wait_matched(pub, timeout=10.0):
    end = time.monotonic() + timeout
    while not pub.matching_status.matching:
        if time.monotonic() > end:
            raise SystemExit("publisher never matched")
        time.sleep(0.001)


_kept: set[int] = set()


def _keep_tstate() -> None:
    """Experiment: an extra PyGILState_Ensure, never released, so that the zenoh thread keeps
    its Python thread state instead of creating and freeing one per callback."""
    ident = threading.get_ident()
    if ident not in _kept:
        import ctypes
        ctypes.pythonapi.PyGILState_Ensure()
        _kept.add(ident)


def _next(sub, poll: bool):
    """The next sample: blocking recv(), or spinning on try_recv() and yielding the CPU."""
    if not poll:
        return sub.recv()
    while (sample := sub.try_recv()) is None:
        os.sched_yield()
    return sample


# --- responder (child process) ---------------------------------------------------------


def responder(mode: str, indirect: bool, port: int, n: int, size: int, lowlat: bool) -> None:
    z = zenoh_api()
    zs = z.open(make_config(connect=[f"tcp/127.0.0.1:{port}"], low_latency=lowlat))
    pub = _pub(zs, "bench/c2s")
    reply = b"c" * size
    total = n + 1  # +1: the initiator's "go"
    if mode in ("fifo", "poll"):
        sub = zs.declare_subscriber("bench/s2c")
        _wait_matched(pub)
        pub.put(b"ready")
        for _ in range(total):
            _next(sub, mode == "poll")
            pub.put(reply)
        time.sleep(0.2)
        sub.undeclare()
    else:
        done, count = threading.Event(), [0]
        keep = _keep_tstate if os.environ.get("BENCH_KEEP_TSTATE") else (lambda: None)

        def on_ping(sample) -> None:
            keep()
            sample.payload.to_bytes()  # what a real handler would read
            pub.put(reply)
            count[0] += 1
            if count[0] == total:
                done.set()
        sub = zs.declare_subscriber("bench/s2c", z.handlers.Callback(on_ping, indirect=indirect))
        _wait_matched(pub)
        pub.put(b"ready")
        if not done.wait(120):
            print(f"responder: only {count[0]} of {total} pings", file=sys.stderr)
        time.sleep(0.2)
        sub.undeclare()  # an indirect callback's thread would otherwise keep us alive
    zs.close()


# --- initiator (one fresh process per configuration) ------------------------------------


def initiator(mode: str, indirect: bool, n: int, size: int, lowlat: bool) -> list[float]:
    z = zenoh_api()
    port = free_port("127.0.0.1")
    zs = z.open(make_config(listen=[f"tcp/127.0.0.1:{port}"], low_latency=lowlat))
    pub = _pub(zs, "bench/s2c")
    ping, clock, times = b"s" * size, time.perf_counter, []
    resp_mode = mode if mode in ("fifo", "poll") else "cb"
    child = subprocess.Popen([sys.executable, __file__, "--respond", resp_mode, str(int(indirect)), str(port),
                              str(n), str(size), str(int(lowlat))])
    if mode in ("fifo", "resp-cb", "poll"):
        poll = mode == "poll"
        sub = zs.declare_subscriber("bench/c2s")
        sub.recv()  # "ready"
        _wait_matched(pub)
        pub.put(b"go")
        sub.recv()
        for _ in range(n):
            t = clock()
            pub.put(ping)
            _next(sub, poll)
            times.append(clock() - t)
    else:  # both-cb: the initiator's callback sends the next ping
        ready, done, state = threading.Event(), threading.Event(), {"t": 0.0, "started": False}

        def on_reply(sample) -> None:
            now = clock()
            sample.payload.to_bytes()
            if not state["started"]:
                ready.set()  # "ready"
                return
            if state["t"]:
                times.append(now - state["t"])
            if len(times) >= n:
                done.set()
                return
            state["t"] = clock()
            pub.put(ping)
        sub = zs.declare_subscriber("bench/c2s", z.handlers.Callback(on_reply, indirect=indirect))
        if not ready.wait(20):
            raise SystemExit("responder never said ready")
        _wait_matched(pub)
        state["started"] = True
        pub.put(b"go")  # its reply starts the chain
        while not done.wait(1.0):  # the main thread only waits, with a deadline
            if child.poll() is not None:
                raise SystemExit(f"responder ended after {len(times)} round trips")
    child.wait(30)
    sub.undeclare()
    zs.close()
    return times[WARMUP:]


def tcp_pingpong(n: int, size: int) -> list[float]:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    child = subprocess.Popen([sys.executable, __file__, "--respond", "tcp", "0", str(port), str(n), str(size), "1"])
    s, _ = srv.accept()
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    ping, clock, times = b"s" * size, time.perf_counter, []
    for _ in range(n):
        t = clock()
        s.sendall(ping)
        got = 0
        while got < size:
            got += len(s.recv(65536))
        times.append(clock() - t)
    child.wait(10)
    s.close()
    srv.close()
    return times[WARMUP:]


def tcp_responder(port: int, n: int, size: int) -> None:
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    reply = b"c" * size
    for _ in range(n):
        got = 0
        while got < size:
            got += len(s.recv(65536))
        s.sendall(reply)
    s.close()


# --- driver ---------------------------------------------------------------------------------

_MODES = (("fifo", False), ("resp-cb", False), ("resp-cb", True), ("both-cb", False), ("both-cb", True))
CONFIGS = [  # label, mode, indirect, runtime, low-latency transport, keep the thread state
    ("tcp (reference)", "tcp", False, None, True, False),
    *[(f"{m}{'' if m == 'fifo' else (', indirect' if ind else ', direct')} [{rt}]", m, ind, rt, True, False)
      for rt in ("shipped", "notes") for m, ind in _MODES],
    ("resp-cb, direct, thread state kept [shipped]", "resp-cb", False, "shipped", True, True),
    ("poll (try_recv + sched_yield) [shipped]", "poll", False, "shipped", True, False),
    # Zenoh's default transport queues a put for the tx task instead of writing at once
    *[(f"{m}{'' if m == 'fifo' else ', direct'} [shipped, default transport]", m, False, "shipped", False, False)
      for m in ("fifo", "resp-cb", "both-cb")],
]


def run_config(mode: str, indirect: bool, runtime: str | None, lowlat: bool, keep: bool, n: int, size: int) -> dict:
    env = dict(os.environ)
    env.pop(CONFIG_ENV, None)
    env.pop("BENCH_KEEP_TSTATE", None)
    if keep:
        env["BENCH_KEEP_TSTATE"] = "1"
    if runtime:
        env["ZENOH_RUNTIME"] = RUNTIMES[runtime]
    out = subprocess.run([sys.executable, __file__, "--init", mode, str(int(indirect)), str(n), str(size),
                          str(int(lowlat))],
                         capture_output=True, text=True, env=env, timeout=300)
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--only", action="append", help="only configurations whose label contains this")
    ap.add_argument("--init", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument("--respond", nargs=6, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.respond:
        mode, ind, port, n, size, ll = args.respond
        if mode == "tcp":
            return tcp_responder(int(port), int(n), int(size))
        return responder(mode, ind == "1", int(port), int(n), int(size), ll == "1")
    if args.init:
        mode, ind, n, size, ll = args.init[0], args.init[1] == "1", int(args.init[2]), int(args.init[3]), args.init[4]
        ts = tcp_pingpong(n, size) if mode == "tcp" else initiator(mode, ind, n, size, ll == "1")
        print(json.dumps({"rt_s": 1 / statistics.mean(ts), "p50": pct(ts, 0.5) * 1e6, "p99": pct(ts, 0.99) * 1e6}))
        return
    cpu = sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {cpu})  # children inherit it: both sides on one CPU
    print(f"pinned to CPU {cpu}; load average {os.getloadavg()[0]:.2f}; {args.n} round trips, "
          f"{args.size} B each way, median of {args.repeat} interleaved runs")
    configs = [c for c in CONFIGS if not args.only or any(o in c[0] for o in args.only)]
    res: dict[str, list[dict]] = {c[0]: [] for c in configs}
    for _ in range(args.repeat):
        for label, mode, ind, rt, ll, keep in configs:
            res[label].append(run_config(mode, ind, rt, ll, keep, args.n, args.size))
    print(f"{'configuration':44s} {'rt/s':>9s} {'p50 µs':>8s} {'p99 µs':>8s}")
    for label, rs in res.items():
        ok = [r for r in rs if "error" not in r]
        if not ok:
            print(f"{label:44s} FAILED: {rs[0]['error']}")
            continue
        med = lambda k: statistics.median(r[k] for r in ok)  # noqa: E731
        print(f"{label:44s} {med('rt_s'):9,.0f} {med('p50'):8.1f} {med('p99'):8.1f}   (p50 runs: "
              + ", ".join(f"{r['p50']:.1f}" for r in ok) + (f"; {len(rs) - len(ok)} failed" if len(ok) < len(rs) else "")
              + ")")


if __name__ == "__main__":
    main()
