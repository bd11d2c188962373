"""Round trips through the Zenoh transport's own connections (listen/connect, sealing and
all), between two processes on one pinned CPU: what the transport costs per lockstep step
without the plant. Run it from two checkouts to compare their transports.

    python bench/zenoh_connection_pingpong.py [--n 5000] [--repeat 3] [--token]

A 185-byte message one way (a STATE's size), a 30-byte one back (a CONTROL's); medians
of the repeats, each a fresh process pair. Numbers, not assertions: this is not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def echo(address: str, n: int, token: bytes | None) -> None:
    """Child: connect and answer every message with 30 bytes."""
    from protocol.transports import connect
    c = connect(address, 10.0, token=token) if token else connect(address, 10.0)
    for _ in range(n):
        c.recv(10.0)
        c.send(b"c" * 30)
    c.recv(10.0)  # the close
    c.close()


def one(n: int, token: bytes | None) -> dict:
    from protocol.transports import listen
    lst = listen("zenoh://127.0.0.1:0", token=token) if token else listen("zenoh://127.0.0.1:0")
    env = dict(os.environ)
    if token:
        env["PANTOCOSIM_TOKEN"] = token.decode()
    child = subprocess.Popen([sys.executable, __file__, "--echo", lst.address, str(n)], env=env)
    s = lst.accept(30.0)
    state = b"s" * 185
    times = []
    for _ in range(n):
        t = time.perf_counter()
        s.send(state)
        s.recv(10.0)
        times.append(time.perf_counter() - t)
    s.close()
    child.wait(30)
    lst.close()
    times.sort()
    return {"rt_per_s": n / sum(times), "p50": times[n // 2] * 1e6, "p99": times[int(n * 0.99)] * 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--token", action="store_true", help="plant and client with a token")
    ap.add_argument("--echo", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    token = os.environ.get("PANTOCOSIM_TOKEN", "").encode() or None
    if a.echo:
        return echo(a.echo[0], int(a.echo[1]), token)
    if a.one:
        print(json.dumps(one(a.n, token)))
        return
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})  # children inherit it
    env = dict(os.environ)
    if a.token:
        env["PANTOCOSIM_TOKEN"] = "bench-token"
    runs = []
    for _ in range(a.repeat):
        out = subprocess.run([sys.executable, __file__, "--one", "--n", str(a.n)], capture_output=True, text=True,
                             env=env, timeout=600)
        if out.returncode != 0:
            raise SystemExit(out.stderr)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(f"{a.n} round trips x {a.repeat}, load {os.getloadavg()[0]:.1f}: {med['rt_per_s']:,.0f} round trips/s, "
          f"p50 {med['p50']:.1f} µs, p99 {med['p99']:.1f} µs (runs: "
          + ", ".join(f"{r['rt_per_s']:,.0f}" for r in runs) + ")")


if __name__ == "__main__":
    main()
