"""Handshake churn against a running plant: steps/s of the active run while N threads open and
refuse handshakes as fast as they can, against the same run quiet. The plant (scenarios/ci/
passive.toml, 600 s) and its passive controller are real processes over TCP, as in
tests/plant_server/serving/test_strangers.py, which only checks that the run goes on.

    python bench/churn.py [--threads 4] [--seconds 2] [--repeat 3]

Numbers, not assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgpack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from protocol.framing import frame  # noqa: E402


def steps(trace: Path) -> int:
    return trace.read_text().count("\n") - 1


def rate(trace: Path, seconds: float) -> float:
    n0, t0 = steps(trace), time.monotonic()
    time.sleep(seconds)
    return (steps(trace) - n0) / (time.monotonic() - t0)


def refused_hello(host: str, port: int) -> None:
    """One stranger: connect, read SERVER_HELLO, send a HELLO with a role the plant refuses."""
    with socket.create_connection((host, port), timeout=10) as s:
        s.recv(65536)
        s.sendall(frame(msgpack.packb([2, {"protocol": "pantocosim/1", "role": "nobody", "name": "churn"}])))
        s.recv(65536)


def measure(args, out: Path) -> tuple[float, float, int]:
    py = [sys.executable, "-m"]
    plant = subprocess.Popen(py + ["plant_server", "serve", str(ROOT / "scenarios" / "ci" / "passive.toml"),
                                   "--endpoint", "tcp://127.0.0.1:0", "--out", str(out), "--no-plots", "--quiet",
                                   "--set", "output.flush_every=0.02", "--set", "run.duration=600"],
                             stderr=subprocess.PIPE, text=True)
    ctl = None
    try:
        ep = plant.stderr.readline().split("listening on ")[1].split()[0]
        host, port = ep.removeprefix("tcp://").rsplit(":", 1)
        ctl = subprocess.Popen(py + ["controller_client", "passive", "--endpoint", ep, "--quiet"])
        trace = out / "trace.csv"
        while not trace.exists() or steps(trace) < 200:
            time.sleep(0.05)
        quiet = rate(trace, args.seconds)
        stop, done = threading.Event(), [0] * args.threads

        def churn(i):
            while not stop.is_set():
                try:
                    refused_hello(host, int(port))
                    done[i] += 1
                except OSError:
                    pass

        threads = [threading.Thread(target=churn, args=(i,), daemon=True) for i in range(args.threads)]
        for t in threads:
            t.start()
        time.sleep(0.5)
        busy = rate(trace, args.seconds)
        stop.set()
        for t in threads:
            t.join(10)
        return quiet, busy, sum(done)
    finally:
        plant.kill()
        if ctl:
            ctl.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, CPUs {len(os.sched_getaffinity(0))}")
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            quiet, busy, n = measure(args, Path(tmp) / "run")
        print(f"quiet {quiet:,.0f} steps/s, churn ({args.threads} threads, {n} refused handshakes) "
              f"{busy:,.0f} steps/s = {busy / quiet:.2f} of quiet")


if __name__ == "__main__":
    main()
