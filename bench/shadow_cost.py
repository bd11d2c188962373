"""What a shadow costs the active loop: the quickstart over TCP with no shadow, then with one
passive shadow ([[standby]] shadow = true), several rounds interleaved, one pinned CPU for the
plant (controllers elsewhere when there is another CPU). Then the loop's own work per step and
shadow for the two ways of collecting answers without blocking: the queue put of
serving/shadows.py (the shadow's thread does the I/O) against a non-blocking poll of the
shadow's socket (a receive that finds nothing yet, the usual case, plus the send of STATE).

    python bench/shadow_cost.py [--steps 20000] [--rounds 3]

Numbers, not assertions. docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.config.scenario import load_scenario  # noqa: E402
from plant_server.launch import pin_to_one_cpu, run_scenario  # noqa: E402
from protocol.codec import encode_state  # noqa: E402
from protocol.transports.tcp import TcpConnection  # noqa: E402


def loop_side_cost(n: int = 20000) -> dict[str, float]:
    """µs per step on the loop thread, best of 5, over loopback TCP whose far end only reads."""
    import socket
    import threading
    from queue import SimpleQueue
    srv = socket.create_server(("127.0.0.1", 0))
    a = socket.create_connection(srv.getsockname())
    b, _ = srv.accept()
    srv.close()
    threading.Thread(target=lambda: [None for _ in iter(lambda: b.recv(1 << 20), b"")], daemon=True).start()
    conn, y = TcpConnection(a, peer="shadow"), [1.0] * 6
    q: SimpleQueue = SimpleQueue()

    def put():
        q.put((0, y))

    def poll():  # MSG_DONTWAIT: a 0 s SO_RCVTIMEO (TcpConnection.recv(0)) waits a kernel tick, ms
        conn.send(encode_state(0, y))
        try:
            a.recv(1 << 16, socket.MSG_DONTWAIT)
        except BlockingIOError:
            pass

    out = {}
    for name, work in (("queue put (thread)", put), ("non-blocking poll + send", poll)):
        best = 1e9
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(n):
                work()
            best = min(best, (time.perf_counter() - t) / n)
            while not q.empty():
                q.get()
        out[name] = best * 1e6
    a.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    pin_to_one_cpu()
    sets = [f"run.duration={args.steps * 0.001}", "controller.name=passive", "output.plots=false"]
    cases = {"no shadow": [], "one passive shadow": ['standby=[{name = "s", controller = "passive", shadow = true}]']}
    rates: dict[str, list[float]] = {name: [] for name in cases}
    p50: dict[str, list[float]] = {name: [] for name in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name, extra in cases.items():
                sc = load_scenario(ROOT / "scenarios" / "quickstart.toml", sets + extra)
                s = run_scenario(sc, out_dir=Path(tmp) / f"{r}-{len(extra)}", transport="tcp", pin=False,
                                 plots=False).summary
                rates[name].append(s["steps_per_s"])
                p50[name].append(s["step_time_us"]["p50"])
    print(f"{'':24s} {'steps/s (median)':>17s} {'p50 µs (median)':>16s}")
    for name in cases:
        print(f"{name:24s} {statistics.median(rates[name]):17,.0f} {statistics.median(p50[name]):16.1f}")
    print(f"\n{'loop-side work per step and shadow':36s} {'µs':>6s}")
    for name, us in loop_side_cost(min(args.steps, 20000)).items():
        print(f"{name:36s} {us:6.2f}")


if __name__ == "__main__":
    main()
