"""Lockstep over Zenoh beside TCP and memory: steps/s and per-step p50/p99 on the
quickstart, every process on one pinned CPU (the controllers inherit the affinity).

    python bench/zenoh_lockstep.py [--steps 20000] [--repeat 3] [--no-pin] [--recv]

Each row runs `plant_server.launch.run_scenario` in a fresh process (Zenoh reads
ZENOH_RUNTIME once per process), repeated and interleaved; the table shows the medians.
Rows: memory, tcp, zenoh as shipped (low-latency transport, every runtime task on one
thread, a pool of four rx buffers, no shared memory), zenoh with the notes' runtime pools
(one rx worker), the shipped config with Zenoh's one rx buffer or with shared memory on
(set through $PANTOCOSIM_ZENOH_TUNING, the security kept), zenoh low-latency with the
default runtime, and zenoh with Zenoh's own transport defaults (still peer mode, loopback
only, no scouting; these two use a config file, so without Zenoh's login). Each row's
steps/s is also given relative to tcp's in the same repeat (a shared machine's load
moves both alike), with the spread over the repeats. `--recv` adds the raw ping-pong that chose how ZenohConnection.recv
waits (blocking recv + watchdog, polling, callback, reader thread). Numbers, not
assertions: this is not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lockstep import pct, plant_cost  # noqa: E402

from plant_server.launch import pin_to_one_cpu  # noqa: E402
from plant_server.config.scenario import load_scenario  # noqa: E402
from protocol.transports.zenoh.config import (CONFIG_ENV, NOTES_RUNTIME, TUNING_ENV, free_port,  # noqa: E402
                                              make_config, zenoh_api)

ZENOH_DEFAULT_TRANSPORT = """{
  mode: "peer",
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  listen: { endpoints: { peer: [] } },
}
"""
LOWLAT_FILE = """{
  mode: "peer",
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  listen: { endpoints: { peer: [] } },
  transport: { unicast: { lowlatency: true, qos: { enabled: false } } },
}
"""
# label -> (kind, env overrides); a config file (written at start) leaves ZENOH_RUNTIME alone.
ROWS = {
    "lockstep memory": ("memory", {}),
    "lockstep tcp": ("tcp", {}),
    "lockstep zenoh (shipped defaults)": ("zenoh", {}),
    "lockstep zenoh, runtime of the notes (rx1)": ("zenoh", {"runtime": NOTES_RUNTIME}),
    "lockstep zenoh, one rx buffer (zenoh default)": ("zenoh", {"tuning": {"transport/link/rx/buffer_size": 65535}}),
    "lockstep zenoh, shared memory on (default)": ("zenoh", {"tuning": {"transport/shared_memory/enabled": True}}),
    "lockstep zenoh lowlatency, default runtime": ("zenoh", {"config": LOWLAT_FILE}),
    "lockstep zenoh, zenoh transport defaults": ("zenoh", {"config": ZENOH_DEFAULT_TRANSPORT}),
}


def scenario(path: str, steps: int):
    return load_scenario(path, [f"run.duration={steps * 0.001}", "controller.name=passive", "output.plots=false"])


def one(kind: str, path: str, steps: int) -> None:
    """Child mode: one run, the summary as JSON on stdout."""
    from plant_server.launch import run_scenario
    with tempfile.TemporaryDirectory() as tmp:
        res = run_scenario(scenario(path, steps), out_dir=Path(tmp) / kind, transport=kind, pin=False, plots=False)
    s = res.summary
    print(json.dumps({"ok": res.ok, "error": res.error, "steps_per_s": s.get("steps_per_s"),
                      "p50": s["step_time_us"]["p50"], "p99": s["step_time_us"]["p99"],
                      "sha": s.get("trace_sha256")}))


def run_row(kind: str, extra: dict, path: str, steps: int, tmp: Path) -> dict:
    env = dict(os.environ)
    env.pop("ZENOH_RUNTIME", None)
    env.pop(CONFIG_ENV, None)
    env.pop(TUNING_ENV, None)
    if "tuning" in extra:  # the built-in config (and its security) with these settings changed
        env[TUNING_ENV] = json.dumps(extra["tuning"])
    if "runtime" in extra:
        env["ZENOH_RUNTIME"] = extra["runtime"]
    if "config" in extra:
        f = tmp / f"zenoh-{abs(hash(extra['config']))}.json5"
        f.write_text(extra["config"])
        env[CONFIG_ENV] = str(f)
    out = subprocess.run([sys.executable, __file__, "--one", kind, "--steps", str(steps), "--scenario", path],
                         capture_output=True, text=True, env=env, timeout=600)
    if out.returncode != 0:
        raise SystemExit(f"{kind} run failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- raw ping-pong: how to wait for a sample with a deadline ---------------------------


class _Rx:
    """One receive strategy on a subscriber; recv(timeout) -> bytes."""

    def __init__(self, zs, key: str, how: str):
        z = zenoh_api()
        self.how = how
        if how == "callback":
            self.q, self.c = deque(), threading.Condition()

            def cb(sample):
                with self.c:
                    self.q.append(sample.payload.to_bytes())
                    self.c.notify()
            self.sub = zs.declare_subscriber(key, z.handlers.Callback(cb, indirect=False))
        else:
            self.sub = zs.declare_subscriber(key)
        if how == "thread":
            self.q, self.c = deque(), threading.Condition()

            def loop():
                try:
                    while True:
                        smp = self.sub.recv()
                        with self.c:
                            self.q.append(smp.payload.to_bytes())
                            self.c.notify()
                except Exception:
                    pass
            threading.Thread(target=loop, daemon=True).start()
        self.deadline = None

    def recv(self, timeout: float) -> bytes:
        how = self.how
        if how == "block":  # no deadline at all: the floor
            return self.sub.recv().payload.to_bytes()
        if how == "watchdog":  # what ZenohConnection does on the hot path
            smp = self.sub.try_recv()
            if smp is None:
                self.deadline = time.monotonic() + timeout
                smp = self.sub.recv()
                self.deadline = None
            return smp.payload.to_bytes()
        if how.startswith("poll"):
            nap = float(how[4:]) * 1e-6
            end = time.monotonic() + timeout
            while True:
                smp = self.sub.try_recv()
                if smp is not None:
                    return smp.payload.to_bytes()
                if time.monotonic() > end:
                    raise TimeoutError
                time.sleep(nap)
        with self.c:
            if not self.q:
                self.c.wait_for(lambda: self.q, timeout)
            return self.q.popleft()


def _pp_conf(listen, connect):
    return make_config(listen=listen, connect=connect)


def _pp_echo(how: str, port: int, n: int) -> None:
    z = zenoh_api()
    zs = z.open(_pp_conf([], [f"tcp/127.0.0.1:{port}"]))
    rx = _Rx(zs, "bench/s2c", how)
    pub = zs.declare_publisher("bench/c2s", express=True, congestion_control=z.CongestionControl.BLOCK)
    while not pub.matching_status.matching:
        time.sleep(0.001)
    pub.put(b"ready")
    reply = b"c" * 12
    for _ in range(n):
        rx.recv(5.0)
        pub.put(reply)
    time.sleep(0.2)
    zs.close()


def pingpong(how: str, n: int) -> list[float]:
    z = zenoh_api()
    port = free_port("127.0.0.1")
    zs = z.open(_pp_conf([f"tcp/127.0.0.1:{port}"], []))
    rx = _Rx(zs, "bench/c2s", how)
    pub = zs.declare_publisher("bench/s2c", express=True, congestion_control=z.CongestionControl.BLOCK)
    child = subprocess.Popen([sys.executable, __file__, "--echo", how, str(port), str(n)])
    rx.recv(10.0)
    while not pub.matching_status.matching:
        time.sleep(0.001)
    ping, times, clock = b"s" * 30, [], time.perf_counter
    for _ in range(n):
        t = clock()
        pub.put(ping)
        rx.recv(5.0)
        times.append(clock() - t)
    child.wait(10)
    zs.close()
    return times[200:]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--no-pin", action="store_true")
    ap.add_argument("--recv", action="store_true", help="also the raw ping-pong of the recv strategies")
    ap.add_argument("--only", action="append", help="run only rows whose label contains this (repeatable)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--echo", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        return one(args.one, args.scenario, args.steps)
    if args.echo:
        return _pp_echo(args.echo[0], int(args.echo[1]), int(args.echo[2]))
    if not args.no_pin:
        print(f"pinned to CPU {pin_to_one_cpu()}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (other work on the machine shows up as tail)")
    cost = plant_cost(scenario(args.scenario, args.steps), args.steps)
    rows = {k: v for k, v in ROWS.items() if not args.only or any(o in k for o in args.only)}
    results: dict[str, list[dict]] = {k: [] for k in rows}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for label, (kind, extra) in rows.items():
                results[label].append(run_row(kind, extra, args.scenario, args.steps, Path(tmp)))
    print(f"\n{args.steps} steps, median of {args.repeat} interleaved runs")
    print(f"{'':44s} {'steps/s':>10s} {'p50 µs':>8s} {'p99 µs':>8s}")
    print(f"{'plant.step alone':44s} {'-':>10s} {pct(cost, 0.5) * 1e6:8.1f} {pct(cost, 0.99) * 1e6:8.1f}")
    shas = set()
    for label, rs in results.items():
        bad = [r["error"] for r in rs if not r["ok"]]
        if bad:
            print(f"{label:44s} FAILED: {bad[0]}")
            continue
        shas.update(r["sha"] for r in rs)
        med = lambda key: statistics.median(r[key] for r in rs)  # noqa: E731
        print(f"{label:44s} {med('steps_per_s'):10,.0f} {med('p50'):8.1f} {med('p99'):8.1f}"
              "   (steps/s runs: " + ", ".join(f"{r['steps_per_s']:,.0f}" for r in rs) + ")")
    print(f"traces: {'all identical' if len(shas) == 1 else f'{len(shas)} different hashes!'}")
    tcp = results.get("lockstep tcp")
    if tcp:  # each repeat ran every row back to back: the ratio within a repeat shares its load
        print("\nsteps/s relative to tcp in the same repeat: median (min-max) [each repeat]")
        for label, rs in results.items():
            if label == "lockstep tcp" or not all(r["ok"] for r in rs + tcp):
                continue
            ratios = [r["steps_per_s"] / t["steps_per_s"] for r, t in zip(rs, tcp)]
            print(f"{label:44s} {statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f}) "
                  f"[{', '.join(f'{x:.3f}' for x in ratios)}]")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.recv:
        print(f"\nraw zenoh ping-pong (30 B / 12 B), shipped config, {args.steps} round trips")
        print(f"{'recv strategy':44s} {'rt/s':>10s} {'p50 µs':>8s} {'p99 µs':>8s}")
        for how, what in (("block", "blocking recv(), no deadline (floor)"),
                          ("watchdog", "blocking recv() + deadline for a watchdog"),
                          ("poll0", "try_recv() + sleep(0)"),
                          ("poll50", "try_recv() + sleep(50 µs)"),
                          ("callback", "Callback -> Condition.wait(timeout)"),
                          ("thread", "reader thread -> Condition.wait(timeout)")):
            ts = pingpong(how, args.steps)
            print(f"{what:44s} {1 / statistics.mean(ts):10,.0f} {pct(ts, 0.5) * 1e6:8.1f} {pct(ts, 0.99) * 1e6:8.1f}")


if __name__ == "__main__":
    main()
